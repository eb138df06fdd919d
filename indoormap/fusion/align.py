"""An RGB-D capture's room cloud fitted to the model's faces (Haala et al., sec. 4: the track
gives each cloud its first guess; the cloud is then fitted to the coarse model by ICP).

The room cloud comes from :mod:`indoormap.cloud` in the frame of the capture's first camera. Its
first guess in the local frame:

1. **Gravity** from the cloud itself: the normals of the floor (and ceiling) cluster around the
   camera's up direction (-y at zero pitch); their mean, refined in a narrowing window, gives
   the up axis, and the floor points' distance below the camera its height (the measured
   height is used when a floor is seen, else ``camera_height_m`` of the session).
2. **Heading** from the walls: the horizontal normals of the walls, levelled, give the room's
   axes modulo 90 degrees (the circular mean of 4 theta); the model's building axis (the plan
   outline's long side) fixes them up to a quarter turn; the four candidates are tried in the
   order of their closeness to the walking direction of the matched track before the capture.
3. **Position**: the matched foot position at the capture's first stamp, ``forward_m`` ahead
   along the walking direction, at the floor's z plus the camera height.

Then point-to-plane ICP (Open3D) against points sampled on the faces of the room the walker
stands in (:func:`indoormap.model.sample.room_faces`: walls with their door openings left out,
floor, ceiling), coarse to fine (``voxels_m`` / ``max_distance_m``), from each heading candidate
and from starts ``offsets_m`` off in x and y; the best coarse fit is refined. The fit's
``fitness`` is the share of cloud points within the finest distance of a face, ``rmse`` their
RMS distance. A fit with ``fitness < min_fitness``, ``rmse > max_rmse_m`` or moved more than
``max_shift_m`` from its first guess is **flagged** and not applied: the capture stays at its
first guess.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from ..config import AlignConfig
from ..model.indoor import Floor, IndoorModel, Room
from ..model.sample import room_faces

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class AlignResult:
    """``T`` (4, 4) first-camera-to-local as applied (the fit, or the guess when flagged);
    ``guess`` (4, 4) the first guess; ``fitness``, ``rmse_m`` of the fit; ``flagged``, ``note``;
    ``room`` the model room used; ``figures`` (up-axis source, camera height, candidates ...)."""

    T: np.ndarray
    guess: np.ndarray
    fitness: float
    rmse_m: float
    flagged: bool
    note: str
    room: str
    figures: dict = field(default_factory=dict)
    poses: np.ndarray | None = None


def _o3d():
    import open3d as o3d

    return o3d


def _cloud(points: np.ndarray, normals: np.ndarray | None = None):
    o3d = _o3d()
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    if normals is not None:
        pc.normals = o3d.utility.Vector3dVector(np.asarray(normals, dtype=np.float64))
    return pc


def _rot_to_z(u: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector ``u`` to +z."""
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(u, z)
    s, c = float(np.linalg.norm(v)), float(u @ z)
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]]) / s
    a = math.atan2(s, c)
    return np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def gravity(points: np.ndarray, voxel: float = 0.05) -> tuple[np.ndarray, float | None, int]:
    """Up axis (3,) in the camera frame, the camera height above the floor (None when no floor
    is seen) and the number of floor/ceiling points behind the estimate."""
    pc = _cloud(points).voxel_down_sample(voxel)
    o3d = _o3d()
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=3 * voxel, max_nn=30))
    pc.orient_normals_towards_camera_location(np.zeros(3))
    P, N = np.asarray(pc.points), np.asarray(pc.normals)
    u = np.array([0.0, -1.0, 0.0])
    n_used = 0
    for window in (40.0, 20.0, 10.0):
        c = math.cos(math.radians(window))
        up_like = N @ u > c  # floor: normals towards the camera point up
        down_like = N @ u < -c  # ceiling
        n_used = int(up_like.sum() + down_like.sum())
        if n_used < 50:
            break
        m = N[up_like].sum(0) - N[down_like].sum(0)
        u = m / np.linalg.norm(m)
    floor = (N @ u > math.cos(math.radians(10.0))) & (P @ u < -0.5)
    height = float(np.median(-(P[floor] @ u))) if floor.sum() >= 50 else None
    return u, height, n_used


def wall_axis(points: np.ndarray, R_level: np.ndarray, voxel: float = 0.05) -> tuple[float, int]:
    """The walls' direction modulo pi/2 (rad, in the levelled camera frame) and their point
    count."""
    o3d = _o3d()
    pc = _cloud(points @ R_level.T).voxel_down_sample(voxel)
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=3 * voxel, max_nn=30))
    N = np.asarray(pc.normals)
    wall = np.abs(N[:, 2]) < 0.15
    if wall.sum() < 50:
        return 0.0, int(wall.sum())
    th = np.arctan2(N[wall, 1], N[wall, 0])
    a = math.atan2(np.sin(4 * th).mean(), np.cos(4 * th).mean()) / 4.0
    return float(a), int(wall.sum())


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _room(floor: Floor, xy) -> Room | None:
    r = floor.room_at(*xy)
    if r is not None:
        return r
    from shapely.geometry import Point

    p = Point(*xy)
    near = [(rm.polygon.distance(p), rm) for rm in floor.rooms]
    near = [x for x in near if x[0] < 1.0]
    return min(near, key=lambda x: x[0])[1] if near else None


def align_capture(points: np.ndarray, model: IndoorModel, level: int, foot_xy, walk_heading: float,
                  camera_height_m: float, building_axis_rad: float, cfg: AlignConfig,
                  rng: np.random.Generator | None = None, frame_points: list[np.ndarray] | None = None,
                  chain: np.ndarray | None = None) -> AlignResult:
    """Fit the room cloud ``points`` (P, 3, first-camera frame) to the model (see the module
    doc). ``foot_xy`` the matched foot position (local) at the capture's first stamp,
    ``walk_heading`` rad CCW from east, ``building_axis_rad`` the building's x axis (CCW from
    east). With ``frame_points`` (each frame's points in its camera frame) and ``chain`` (K, 4,
    4) the registration's frame-to-first poses, the rigid fit is followed by
    :func:`refine_drift` (``cfg.drift``) and ``poses`` holds every frame's pose; the fitness and
    RMSE are then those of the frames' points at their refined poses."""
    o3d = _o3d()
    reg = o3d.pipelines.registration
    rng = rng if rng is not None else np.random.default_rng(0)
    floor = model.floor(level)
    fig: dict = {}
    if floor is None:
        raise ValueError(f"no floor {level} in the model")
    P = np.asarray(points, dtype=np.float64)
    up, h_meas, n_up = gravity(P)
    R_level = _rot_to_z(up)
    theta, n_wall = wall_axis(P, R_level)
    height = h_meas if h_meas is not None and 0.3 < h_meas < 2.5 else float(camera_height_m)
    fig.update(up_points=n_up, wall_points=n_wall, camera_height_m=round(height, 3),
               camera_height_source="floor plane" if height == h_meas else "session")
    fwd = np.array([math.cos(walk_heading), math.sin(walk_heading)])
    c = np.array([*(np.asarray(foot_xy, dtype=np.float64) + cfg.forward_m * fwd), floor.z_m + height])
    cands = []
    for k in range(4):
        psi = building_axis_rad - theta + k * math.pi / 2
        R = _rz(psi) @ R_level
        look = R @ np.array([0.0, 0.0, 1.0])
        dev = abs(_wrap(math.atan2(look[1], look[0]) - walk_heading))
        cands.append((dev, R))
    cands.sort(key=lambda x: x[0])
    guess = np.eye(4)
    guess[:3, :3], guess[:3, 3] = cands[0][1], c
    room = _room(floor, foot_xy)
    if room is None:
        return AlignResult(guess, guess, float("nan"), float("nan"), True,
                           "no room of the model at the capture position", "", fig)
    tP, tN = room_faces(floor, room, cfg.sample_spacing_m, cfg.slab_m, cfg.door_height_m, rng=rng)
    target = _cloud(tP, tN)
    src_full = _cloud(P).voxel_down_sample(cfg.cloud_voxel_m)
    est = reg.TransformationEstimationPointToPlane()

    def run(T0, levels):
        T = T0
        for vox, dist, it in levels:
            s = src_full.voxel_down_sample(vox) if vox > cfg.cloud_voxel_m else src_full
            r = reg.registration_icp(s, target, dist, T, est,
                                     reg.ICPConvergenceCriteria(max_iteration=int(it)))
            T = np.asarray(r.transformation)
        return T

    levels = list(zip(cfg.voxels_m, cfg.max_distance_m, cfg.iterations))
    coarse = levels[:1]
    starts = []
    off = float(cfg.offsets_m)
    shifts = [(0.0, 0.0)] + ([(off, 0), (-off, 0), (0, off), (0, -off)] if off > 0 else [])
    def coarse_from(pairs):
        for dev, R, dx, dy in pairs:
            T0 = np.eye(4)
            T0[:3, :3], T0[:3, 3] = R, c + np.array([dx, dy, 0.0])
            T1 = run(T0, coarse)
            ev = reg.evaluate_registration(src_full, target, cfg.max_distance_m[0] / 2, T1)
            starts.append((ev.fitness, -ev.inlier_rmse, dev, T1))

    # the four headings from the first guess's position; the offset starts only when none of
    # them fits well (a first guess far off, e.g. in a long room)
    coarse_from([(dev, R, 0.0, 0.0) for dev, R in cands])
    if max(s[0] for s in starts) < cfg.good_coarse_fitness:
        coarse_from([(dev, R, dx, dy) for dev, R in cands for dx, dy in shifts[1:]])
    # the best coarse fit; among fits about as good (a symmetric room fits a half turn as well),
    # the heading closest to the walking direction
    best_fit = max(s[0] for s in starts)
    starts.sort(key=lambda s: (s[0] < best_fit - cfg.tie_fitness, s[2], -s[0]))
    fig["candidates"] = [{"fitness_coarse": round(s[0], 3), "heading_offset_deg": round(math.degrees(s[2]), 1)}
                         for s in starts[:4]]
    T = run(starts[0][3], levels[1:]) if len(levels) > 1 else starts[0][3]
    ev = reg.evaluate_registration(src_full, target, cfg.max_distance_m[-1], T)
    fitness, rmse = float(ev.fitness), float(ev.inlier_rmse)
    fig.update(rigid_fitness=round(fitness, 4), rigid_rmse_m=round(rmse, 4))
    poses = None
    if frame_points is not None and chain is not None and cfg.drift and len(chain) > 2:
        dr = refine_drift(frame_points, chain, T, tP, tN, cfg.max_distance_m[-1],
                          math.radians(cfg.drift_prior_deg), cfg.drift_prior_m)
        T, poses = dr.T, dr.poses
        allp = np.concatenate([p @ W[:3, :3].T + W[:3, 3] for p, W in zip(frame_points, poses)])
        ev = reg.evaluate_registration(_cloud(allp).voxel_down_sample(cfg.cloud_voxel_m), target,
                                       cfg.max_distance_m[-1], np.eye(4))
        fitness, rmse = float(ev.fitness), float(ev.inlier_rmse)
        fig.update(drift_deg_per_step=[round(math.degrees(v), 4) for v in dr.drift[:3]],
                   drift_m_per_step=[round(float(v), 5) for v in dr.drift[3:]],
                   drift_rms_before_m=round(dr.rms_before_m, 4), drift_rms_after_m=round(dr.rms_after_m, 4))
    shift = float(np.linalg.norm(T[:3, 3] - guess[:3, 3]))
    fig["shift_from_guess_m"] = round(shift, 3)
    notes = []
    if fitness < cfg.min_fitness:
        notes.append(f"fitness {fitness:.2f} < {cfg.min_fitness}")
    if rmse > cfg.max_rmse_m:
        notes.append(f"RMSE {rmse * 100:.1f} cm > {cfg.max_rmse_m * 100:.1f} cm")
    if shift > cfg.max_shift_m:
        notes.append(f"moved {shift:.2f} m from the first guess (> {cfg.max_shift_m} m)")
    flagged = bool(notes)
    note = ("poor fit, left at the first guess: " + "; ".join(notes)) if flagged else ""
    log.info("capture fitted to %s: fitness %.3f, RMSE %.1f cm, shift %.2f m%s", room.name, fitness,
             rmse * 100, shift, " (flagged)" if flagged else "")
    if flagged:
        poses = None if chain is None else np.einsum("ij,njk->nik", guess, chain)
    return AlignResult(guess if flagged else T, guess, fitness, rmse, flagged, note, room.name, fig, poses)


# ------------------------------------------------------------------------------ drift


@dataclass(frozen=True)
class DriftResult:
    """``poses`` (K, 4, 4) camera-to-local of every frame after the drift-corrected fit;
    ``T`` (4, 4) the first frame's; ``drift`` (6,) the twist added to every frame-to-frame
    step (rotation rad, translation m, in the later frame); ``rms_m`` point-to-plane RMS of the
    inliers before and after; ``points`` residual count."""

    poses: np.ndarray
    T: np.ndarray
    drift: np.ndarray
    rms_before_m: float
    rms_after_m: float
    points: int


def _chain(steps: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Frame poses relative to the first from frame-to-frame steps (K-1, 4, 4), each followed by
    the bias ``B``."""
    out = np.empty((len(steps) + 1, 4, 4))
    out[0] = np.eye(4)
    for k, D in enumerate(steps):
        out[k + 1] = out[k] @ D @ B
    return out


def refine_drift(frame_points: list[np.ndarray], chain: np.ndarray, T: np.ndarray, target: np.ndarray,
                 target_normals: np.ndarray, max_distance_m: float = 0.08, prior_rad: float = 0.003,
                 prior_m: float = 0.005, iterations: int = 8) -> DriftResult:
    """Fit the capture to the model's faces with a rigid correction **and** a constant drift per
    frame-to-frame step: ``W_k = exp(d) T C_k(b)`` with ``C_k(b) = prod_{i<=k} D_i exp(b)``
    (``D_i`` the registration's steps). A chain of photometric steps drifts much like that over
    a short capture (a bias per step: on the simulated sweeps about 0.08 deg and 4 mm per
    step, from the quantized Kinect depth of walls 3-5 m away). Gauss-Newton on the
    point-to-plane distances of the frames' points (inliers within ``max_distance_m`` of their
    nearest face point, re-associated each iteration, Huber-weighted) with a Gaussian prior on
    ``b`` (``prior_rad``, ``prior_m`` per step), so that a room whose faces do not pin a
    direction leaves the drift there at zero. ``frame_points`` (K) arrays (n_k, 3) in each
    camera's frame; ``chain`` (K, 4, 4) the registration's frame-to-first poses."""
    from scipy.spatial import cKDTree

    from ..cloud import se3

    K = len(chain)
    steps = np.einsum("nij,njk->nik", se3.invert(chain[:-1]), chain[1:]) if K > 1 else np.zeros((0, 4, 4))
    tree = cKDTree(target)
    pts = [np.asarray(p, dtype=np.float64) for p in frame_points]
    idx = np.concatenate([np.full(len(p), k) for k, p in enumerate(pts)]) if pts else np.zeros(0, int)
    P = np.concatenate(pts) if pts else np.zeros((0, 3))
    x = np.zeros(12)  # d (6) then b (6)
    prior = np.r_[np.full(3, prior_rad), np.full(3, prior_m)]

    def world(x):
        W = se3.exp(x[:6]) @ T @ _chain(steps, se3.exp(x[6:]))
        return np.einsum("nij,nj->ni", W[idx][:, :3, :3], P) + W[idx][:, :3, 3], W

    def residuals(x, q, n, sel):
        w, _ = world(x)
        return np.einsum("ij,ij->i", w[sel] - q, n)

    rms0 = None
    for _ in range(max(int(iterations), 1)):
        w, _ = world(x)
        dist, j = tree.query(w, distance_upper_bound=max_distance_m)
        sel = np.isfinite(dist)
        if sel.sum() < 100:
            break
        q, n = target[j[sel]], target_normals[j[sel]]
        r0 = residuals(x, q, n, sel)
        if rms0 is None:
            rms0 = float(np.sqrt(np.mean(r0 ** 2)))
        huber = 0.02
        wts = np.where(np.abs(r0) <= huber, 1.0, huber / np.maximum(np.abs(r0), 1e-12))
        J = np.empty((len(r0), 12))
        for i in range(12):
            h = 1e-6
            dx = np.zeros(12)
            dx[i] = h
            J[:, i] = (residuals(x + dx, q, n, sel) - r0) / h
        A = J.T @ (J * wts[:, None])
        g = J.T @ (wts * r0)
        A[6:, 6:] += np.diag(1.0 / prior ** 2)
        g[6:] += x[6:] / prior ** 2
        step = -np.linalg.solve(A + 1e-9 * np.eye(12), g)
        x = x + step
        if np.max(np.abs(step)) < 1e-7:
            break
    w, W = world(x)
    dist, j = tree.query(w, distance_upper_bound=max_distance_m)
    sel = np.isfinite(dist)
    r = np.einsum("ij,ij->i", w[sel] - target[j[sel]], target_normals[j[sel]]) if sel.any() else np.zeros(1)
    return DriftResult(W, W[0], x[6:].copy(), float(rms0 if rms0 is not None else np.nan),
                       float(np.sqrt(np.mean(r ** 2))), int(sel.sum()))
