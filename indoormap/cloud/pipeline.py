"""``register_sequence``: an RGB-D sequence to camera poses, pair records and loop closures.

Frames are read one at a time (:meth:`RgbdSequence.load`), prepared once
(:func:`odometry.prepare_frame`), and registered to their predecessor
(:func:`odometry.register_pair`); the relative poses are chained into poses camera-to-first-frame
(or camera-to-world with ``initial_pose``). A failed pair is a **break**: the next frame starts a
new segment, first at the identity of its own frame; the break is re-bridged when that frame
registers to one of the last keyframes before it (mode ``loop``), otherwise the segment stays
apart (``summary.json`` says so).

Keyframes are taken every ``keyframe_distance_m`` / ``keyframe_angle_deg``; each new keyframe is
registered to up to ``loop_max_candidates`` earlier keyframes near it (loop closures). With
``loop=True`` (the walk ends where it started) the last frame is also registered to the first.
When loops were found, the pose graph (:mod:`indoormap.cloud.posegraph`) is optimised. The closing
error of a loop is reported before (chained) and after (optimised).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field, replace
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from typing import Callable

import numpy as np

from ..config import CloudConfig
from . import posegraph, se3
from .camera import KINECT_V1_NOISE, KinectNoise, Rig
from .io import RgbdSequence
from .odometry import Frame, PairResult, prepare_frame, register_pair

log = logging.getLogger(__name__)


def fast_preset(cfg: CloudConfig) -> CloudConfig:
    """The ``--fast`` settings: ORB keypoints (500, on the full image), a coarser depth cloud
    (every 4th pixel) and one ICP level at 5 cm with 3 iterations."""
    return replace(cfg, features=replace(cfg.features, kind="orb", max_keypoints=500,
                                         detect_scale=1.0),
                   icp=replace(cfg.icp, stride=4, voxels_m=(0.05,), iterations=(3,)))


@dataclass
class Registration:
    """The result of :func:`register_sequence`.

    ``t`` (n,) frame stamps; ``poses`` (n, 4, 4) final camera poses (NaN for frames never
    registered: none today, every frame at least starts a segment); ``odometry_poses`` the chained
    poses before the pose graph; ``segment`` (n,) segment number of each frame (0, 1, ... after
    each break); ``component`` (n,) the pose-graph component (segments joined by loop
    closures share one); ``pairs`` the consecutive pairs, ``loops`` the loop-closure attempts that
    succeeded; ``keyframes`` frame indices; ``timings`` seconds per stage; ``closing`` figures
    when ``loop``; ``warnings``."""

    t: np.ndarray
    poses: np.ndarray
    odometry_poses: np.ndarray
    segment: np.ndarray
    component: np.ndarray
    pairs: list[PairResult]
    loops: list[PairResult]
    keyframes: list[int]
    timings: dict[str, float]
    closing: dict = field(default_factory=dict)
    graph: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    @property
    def breaks(self) -> int:
        return sum(1 for p in self.pairs if not p.ok)


def register_sequence(seq: RgbdSequence, rig: Rig, cfg: CloudConfig, loop: bool = False,
                      initial_pose: np.ndarray | None = None,
                      noise: KinectNoise = KINECT_V1_NOISE,
                      progress: Callable[[int], None] | None = None,
                      frames: list[int] | None = None) -> Registration:
    """Register ``seq`` (or its ``frames`` positions) frame by frame; see the module text."""
    idx = list(range(len(seq))) if frames is None else list(frames)
    n = len(idx)
    if n == 0:
        raise ValueError("no frames to register")
    pg_cfg = cfg.posegraph
    timings = {"load": 0.0, "prepare": 0.0, "features": 0.0, "photometric": 0.0, "icp": 0.0,
               "geometric": 0.0, "loop_closure": 0.0, "pose_graph": 0.0}
    first_kind = "orb" if cfg.features.kind == "auto" else cfg.features.kind
    t = np.array([seq.frames[k].t for k in idx], dtype=float)
    poses = np.full((n, 4, 4), np.nan)
    segment = np.zeros(n, dtype=int)
    pairs: list[PairResult] = []
    loops: list[PairResult] = []
    edges: list[posegraph.Edge] = []
    keyframes: list[tuple[int, np.ndarray, Frame]] = []
    warnings: list[str] = []
    state = {"prev": None, "first": None, "velocity": None, "segment": 0}

    def add(m: int, cur: Frame, frame_s: float) -> None:
        """Chain frame m to its predecessor; keyframes and loop closures."""
        prev = state["prev"]
        new_keyframe = False
        if prev is None:
            poses[m] = np.eye(4) if initial_pose is None else np.asarray(initial_pose, float)
            new_keyframe = True
            state["first"] = cur
        else:
            dt = float(t[m] - t[m - 1]) if seq.layout == "tum" else None
            res = register_pair(prev, cur, rig, cfg, prior=state["velocity"], noise=noise, dt=dt)
            res.seconds += frame_s
            for key in ("photometric", "icp", "geometric"):
                timings[key] += res.stages.get(key, 0.0)
            pairs.append(res)
            if res.ok:
                poses[m] = poses[m - 1] @ res.T
                state["velocity"] = res.T
                edges.append(posegraph.Edge(m - 1, m, res.T, res.cov))
            else:
                state["segment"] += 1
                poses[m] = np.eye(4)
                state["velocity"] = None
                new_keyframe = True
                msg = (f"break between frames {prev.index} and {m} (t {prev.t:.3f} -> "
                       f"{cur.t:.3f}): {res.note}")
                warnings.append(msg)
                log.warning(msg)
            segment[m] = state["segment"]
        if not new_keyframe and keyframes and posegraph.moved(keyframes[-1][1], poses[m], pg_cfg):
            new_keyframe = True
        if new_keyframe:
            tick = time.perf_counter()
            if pg_cfg.loop_closure and m > 0:
                _close_loops(cur, poses, segment, keyframes, rig, cfg, noise, loops, edges)
            timings["loop_closure"] += time.perf_counter() - tick
            keyframes.append((m, poses[m].copy(), cur))
            cur.cloud.compact(_levels(cfg))
        if prev is not None:
            prev.release()
        state["prev"] = cur
        if progress is not None:
            progress(m)

    def load(m: int):
        """Read and prepare frame m (runs in the prefetch thread)."""
        tick = time.perf_counter()
        rgb, depth = seq.load(idx[m])
        load_s = time.perf_counter() - tick
        frame = prepare_frame(m, float(t[m]), rgb, depth, rig, cfg)
        prep_s = time.perf_counter() - tick - load_s
        frame.features(first_kind, rig, cfg, noise)
        feat_s = time.perf_counter() - tick - load_s - prep_s
        return frame, load_s, prep_s, feat_s

    # the next frames are read, turned into clouds and their keypoints found in two worker
    # threads while the current pair registers (OpenCV and Open3D release the GIL)
    ahead = 2
    pool = ThreadPoolExecutor(max_workers=ahead)
    pending = deque(pool.submit(load, m) for m in range(min(ahead, n)))
    wall0 = time.perf_counter()
    try:
        for m in range(n):
            cur, load_s, prep_s, feat_s = pending.popleft().result()
            if m + ahead < n:
                pending.append(pool.submit(load, m + ahead))
            timings["load"] += load_s
            timings["prepare"] += prep_s
            timings["features"] += feat_s
            add(m, cur, load_s + prep_s + feat_s)
    finally:
        for f in pending:
            f.cancel()
        pool.shutdown(wait=True)
    prev, first = state["prev"], state["first"]
    timings["wall_registration"] = time.perf_counter() - wall0
    odometry = poses.copy()
    closing: dict = {}
    if loop and n > 2:
        tick = time.perf_counter()
        closing = _closing(prev, first, poses, segment, rig, cfg, noise, loops, edges)
        timings["loop_closure"] += time.perf_counter() - tick
    tick = time.perf_counter()
    graph = {"loop_edges": len(loops), "loop_edges_kept": 0,
             "components": int(len(np.unique(posegraph.components(n, edges))))}
    if loops and pg_cfg.optimize:
        poses, graph = posegraph.optimize(poses, edges, pg_cfg)
    timings["pose_graph"] = time.perf_counter() - tick
    component = posegraph.components(n, edges)
    if closing:
        d, a = posegraph.closing_error(se3.invert(poses[0]) @ poses[-1], closing.pop("_measured"))
        closing.update(closing_distance_after_m=d, closing_angle_after_deg=float(np.degrees(a)))
    if len(np.unique(component)) > 1:
        warnings.append(f"{len(np.unique(component))} separate pieces: breaks that no loop "
                        f"closure bridged; each piece's poses are relative to its first frame")
    return Registration(t, poses, odometry, segment, component, pairs, loops,
                        [k for k, _, _ in keyframes], timings, closing, graph, warnings)


def _levels(cfg: CloudConfig) -> tuple[float, ...]:
    """Every voxel size a kept frame's cloud may be asked for."""
    return tuple(cfg.icp.voxels_m) + tuple(cfg.geometric.icp_voxels_m) + (cfg.geometric.voxel_m,)


def _close_loops(cur: Frame, poses, segment, keyframes, rig, cfg, noise, loops, edges) -> None:
    """Try loop closures of ``cur`` against earlier keyframes: near it in the same segment, or,
    for the first frame of a new segment, the last keyframes before the break."""
    pg_cfg = cfg.posegraph
    m = cur.index
    if segment[m] != segment[m - 1]:  # first frame after a break: try to re-bridge it
        tries = [k for k, _, _ in keyframes[-pg_cfg.loop_max_candidates:]][::-1]
    else:
        same = [(k, P) for k, P, _ in keyframes if segment[k] == segment[m]]
        tries = posegraph.loop_candidates(poses[m], m, same, pg_cfg)
    frames = {k: f for k, _, f in keyframes}
    # a loop closure must stand on photometric inliers: in planar rooms a depth-only fit of two
    # views far apart can be confidently wrong
    loop_cfg = replace(cfg, geometric=replace(cfg.geometric, enabled=False))
    for k in tries:
        res = register_pair(frames[k], cur, rig, loop_cfg, noise=noise, loop=True)
        if not res.ok:
            continue
        if segment[k] == segment[m]:
            # a loop closure must agree with the chain within plausible drift
            d, a = se3.pose_error(se3.invert(poses[k]) @ poses[m], res.T)
            travel = _travel(poses, k, m)
            if d > 0.1 + 0.05 * travel or np.degrees(a) > 5.0 + 1.0 * travel:
                log.info("loop %d-%d rejected: %.2f m / %.1f deg from the chain", k, m, d,
                         np.degrees(a))
                continue
        loops.append(res)
        edges.append(posegraph.Edge(k, m, res.T, res.cov, uncertain=True))
        if segment[k] != segment[m]:
            _rebase(poses, segment, m, poses[k] @ res.T)
            break


def _travel(poses, k: int, m: int) -> float:
    """Distance travelled along the chained poses from frame k to m (m)."""
    p = poses[k:m + 1, :3, 3]
    p = p[np.all(np.isfinite(p), axis=1)]
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0


def _rebase(poses, segment, m: int, pose_m: np.ndarray) -> None:
    """Move the segment that starts at frame m so that frame m sits at ``pose_m``, and merge it
    into the segment before (a re-bridged break)."""
    seg = segment[m]
    sel = np.flatnonzero(segment == seg)
    corr = pose_m @ se3.invert(poses[m])
    for q in sel:
        poses[q] = corr @ poses[q]
    segment[sel] = segment[m - 1]


def _closing(last: Frame, first: Frame, poses, segment, rig, cfg, noise, loops, edges) -> dict:
    """Closing figures of a loop walk: chained end-to-start transform against the identity
    (``closing_distance_m``, ``closing_angle_deg``: the paper's measure) and against a direct
    registration of the last frame to the first, which is also added to the graph."""
    n = len(poses)
    T_chain = se3.invert(poses[0]) @ poses[-1]
    d, a = posegraph.closing_error(T_chain)
    out = {"closing_distance_m": float(d), "closing_angle_deg": float(np.degrees(a)),
           "closing_connected": bool(segment[0] == segment[-1]), "_measured": None}
    res = register_pair(first, last, rig, cfg, noise=noise, loop=True)
    if res.ok:
        loops.append(res)
        edges.append(posegraph.Edge(0, n - 1, res.T, res.cov, uncertain=True))
        d2, a2 = posegraph.closing_error(T_chain, res.T)
        out.update(closing_measured_distance_m=float(d2),
                   closing_measured_angle_deg=float(np.degrees(a2)),
                   closing_measured_mode=res.mode)
        out["_measured"] = res.T
    return out
