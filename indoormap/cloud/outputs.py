"""The files of ``indoormap cloud`` (docs/formats.md): ``trajectory.tum``, ``pairs.csv``,
``cloud.ply`` (and ``mesh.ply`` with ``fuse.tsdf``), ``registration.png`` and ``summary.json``."""

from __future__ import annotations

import csv
import logging
from pathlib import Path

import numpy as np

from ..errors import IndoorMapError
from ..output import write_summary
from . import se3
from .pipeline import Registration

log = logging.getLogger(__name__)

PAIR_COLUMNS = ["i", "j", "mode", "matches", "inliers", "fitness", "rmse", "seconds",
                "features", "sigma0", "translation_m", "rotation_deg", "sigma_translation_m",
                "sigma_rotation_deg", "note"]


def write_trajectory(path: Path, reg: Registration) -> None:
    """``trajectory.tum``: the camera pose of every frame (camera-to-reference)."""
    pieces = len(np.unique(reg.component))
    comment = "camera-to-first-frame (x right, y down, z forward)"
    if pieces > 1:
        comment += f"; {pieces} pieces, see summary.json 'segments'"
    se3.write_tum(path, reg.t, reg.poses, comment=comment)


def _stamp(t: np.ndarray, k: int) -> str:
    v = float(t[k])
    return str(int(v)) if v.is_integer() and abs(v) < 1e9 else f"{v:.6f}"


def write_pairs(path: Path, reg: Registration) -> None:
    """``pairs.csv``: one row per consecutive pair, then one per loop closure."""
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(PAIR_COLUMNS)
        for p in list(reg.pairs) + list(reg.loops):
            d = a = st = sr = float("nan")
            if p.T is not None:
                d, ang = float(np.linalg.norm(p.T[:3, 3])), se3.rotation_angle(p.T[:3, :3])
                a = float(np.degrees(ang))
            if p.cov is not None and np.all(np.isfinite(p.cov)):
                st = float(np.sqrt(max(np.trace(p.cov[3:, 3:]), 0.0)))
                sr = float(np.degrees(np.sqrt(max(np.trace(p.cov[:3, :3]), 0.0))))
            w.writerow([_stamp(reg.t, p.i), _stamp(reg.t, p.j), p.mode, p.matches, p.inliers,
                        _fmt(p.fitness, 4), _fmt(p.rmse, 5), _fmt(p.seconds, 4), p.kind,
                        _fmt(p.sigma0, 3), _fmt(d, 5), _fmt(a, 4), _fmt(st, 5), _fmt(sr, 4),
                        p.note])


def _fmt(v: float, digits: int) -> str:
    return "" if v is None or not np.isfinite(v) else f"{v:.{digits}f}"


def segments(reg: Registration) -> list[dict]:
    """The segments of the trajectory: first and last stamp, frames, piece (component)."""
    out = []
    for s in np.unique(reg.segment):
        sel = np.flatnonzero(reg.segment == s)
        out.append({"segment": int(s), "first": float(reg.t[sel[0]]), "last": float(reg.t[sel[-1]]),
                    "frames": int(len(sel)), "piece": int(reg.component[sel[0]])})
    return out


def summary_body(reg: Registration, seq, rig, fused: dict, loop: bool) -> dict:
    """The figures of ``summary.json``."""
    modes: dict[str, int] = {}
    for p in reg.pairs:
        modes[p.mode] = modes.get(p.mode, 0) + 1
    n = len(reg.t)
    ok_pairs = [p for p in reg.pairs if p.ok]
    registered = 1 + len(ok_pairs) if n else 0
    pair_s = np.array([p.seconds for p in reg.pairs]) if reg.pairs else np.zeros(0)
    steps = np.linalg.norm(np.diff(reg.poses[:, :3, 3], axis=0), axis=1) if n > 1 else np.zeros(0)
    same = reg.segment[1:] == reg.segment[:-1] if n > 1 else np.zeros(0, bool)
    body = {
        "folder": str(seq.folder), "layout": seq.layout, "depth_scale": seq.depth_scale,
        "camera": rig.color.name, "registered_depth": rig.registered,
        "frames": n, "registered": registered, "breaks": reg.breaks,
        "segments": segments(reg), "pieces": int(len(np.unique(reg.component))),
        "pair_modes": modes, "loop_closures": len(reg.loops), "keyframes": len(reg.keyframes),
        "pose_graph": reg.graph,
        "path_length_m": float(np.sum(steps[same])) if len(steps) else 0.0,
        "median_inliers": float(np.median([p.inliers for p in ok_pairs])) if ok_pairs else None,
        "median_icp_rmse_m": _nanmedian([p.rmse for p in ok_pairs]),
        "median_icp_fitness": _nanmedian([p.fitness for p in ok_pairs]),
        "pairs_per_second": (float(len(pair_s) / reg.timings["wall_registration"])
                             if reg.timings.get("wall_registration") else None),
        "stage_seconds": {k: round(v, 4) for k, v in reg.timings.items()},
        "loop": loop, **fused,
        "unpaired": seq.unpaired,
        "warnings": list(seq.warnings) + list(reg.warnings),
    }
    if loop:
        body.update(reg.closing)
    return body


def _nanmedian(v) -> float | None:
    a = np.asarray(v, dtype=float)
    a = a[np.isfinite(a)]
    return float(np.median(a)) if a.size else None


def write_cloud(path: Path, cloud) -> None:
    """A coloured cloud as binary PLY; raises when Open3D cannot write it."""
    import open3d as o3d  # noqa: PLC0415

    if not o3d.io.write_point_cloud(str(path), cloud, write_ascii=False, compressed=False):
        raise IndoorMapError(f"{path}: cannot write the point cloud")


def write_mesh(path: Path, mesh) -> None:
    import open3d as o3d  # noqa: PLC0415

    if not o3d.io.write_triangle_mesh(str(path), mesh):
        raise IndoorMapError(f"{path}: cannot write the mesh")


def plot_registration(path: Path, reg: Registration, cloud_points: np.ndarray | None = None) -> None:
    """``registration.png``: the track from above over the fused cloud (segments, keyframes,
    loop closures, breaks) and, per pair, inliers, ICP RMSE and the mode."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    P = reg.poses[:, :3, 3]
    # the camera's y axis points down: "up" is the mean of -y over the frames
    up = -np.nanmean(reg.poses[:, :3, 1], axis=0)
    up /= max(np.linalg.norm(up), 1e-9)
    e1 = np.cross(up, [0.0, 0.0, 1.0]) if abs(up[2]) < 0.9 else np.cross(up, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up, e1)

    def flat(X):
        return np.column_stack([X @ e1, X @ e2])

    fig = Figure(figsize=(12, 5.5), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 2, 1)
    if cloud_points is not None and len(cloud_points):
        rng = np.random.default_rng(0)
        sel = cloud_points if len(cloud_points) < 60000 else cloud_points[
            rng.choice(len(cloud_points), 60000, replace=False)]
        h = sel @ up
        lo, hi = np.percentile(h, [5, 95]) if len(h) else (0, 0)
        band = sel[(h > lo + 0.15 * (hi - lo)) & (h < hi - 0.15 * (hi - lo))]
        q = flat(band)
        ax.scatter(q[:, 0], q[:, 1], s=0.2, c="0.7", linewidths=0, rasterized=True,
                   label="fused cloud (middle height band)")
    for s in np.unique(reg.segment):
        sel = reg.segment == s
        q = flat(P[sel])
        ax.plot(q[:, 0], q[:, 1], "-", lw=1.3, label=f"segment {s}" if s < 6 else None)
    kf = flat(P[reg.keyframes])
    ax.plot(kf[:, 0], kf[:, 1], "o", ms=3, mfc="none", mec="k", mew=0.6, label="keyframes")
    for n_loop, p in enumerate(reg.loops):
        a, b = flat(P[[p.i, p.j]])
        ax.plot([a[0], b[0]], [a[1], b[1]], "m--", lw=0.8,
                label="loop closures" if n_loop == 0 else None)
    failed = [p.j for p in reg.pairs if not p.ok]
    if failed:
        q = flat(P[failed])
        ax.plot(q[:, 0], q[:, 1], "rx", ms=7, label="breaks")
    q0 = flat(P[:1])
    ax.plot(q0[:, 0], q0[:, 1], "k*", ms=10, label="first frame")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("m")
    ax.set_ylabel("m")
    ax.set_title("camera track from above")
    ax.legend(fontsize=7, loc="upper left", framealpha=0.85)
    ax.grid(alpha=0.3)

    ax2 = fig.add_subplot(2, 2, 2)
    j = np.array([p.j for p in reg.pairs])
    colors = {"photometric": "tab:blue", "icp": "tab:orange", "geometric": "tab:green",
              "failed": "tab:red", "loop": "m"}
    if len(j):
        inl = np.array([p.inliers for p in reg.pairs], dtype=float)
        for mode, c in colors.items():
            sel = np.array([p.mode == mode for p in reg.pairs])
            if sel.any():
                ax2.scatter(j[sel], np.maximum(inl[sel], 0.8), s=6, c=c, label=mode)
        ax2.set_yscale("log")
        ax2.legend(fontsize=7, ncol=4)
    ax2.set_ylabel("photometric inliers")
    ax2.set_title("per pair (frame number)")
    ax2.grid(alpha=0.3)
    ax3 = fig.add_subplot(2, 2, 4, sharex=ax2)
    if len(j):
        rmse = np.array([p.rmse for p in reg.pairs], dtype=float) * 100
        fit = np.array([p.fitness for p in reg.pairs], dtype=float)
        ax3.plot(j, rmse, ".", ms=3, c="tab:blue", label="ICP RMSE (cm)")
        ax3b = ax3.twinx()
        ax3b.plot(j, fit, ".", ms=3, c="tab:gray", label="ICP fitness")
        ax3b.set_ylim(0, 1.05)
        ax3b.set_ylabel("fitness")
        ax3.legend(fontsize=7, loc="lower left", framealpha=0.85)
    ax3.set_xlabel("frame")
    ax3.set_ylabel("ICP RMSE (cm)")
    ax3.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(str(path))


def write_cloud_outputs(out: Path, reg: Registration, seq, rig, cloud, mesh, fused: dict,
                        config: dict, inputs: list[Path], loop: bool) -> dict:
    """Write every file into ``out`` (an empty temporary folder); returns the summary body."""
    write_trajectory(out / "trajectory.tum", reg)
    write_pairs(out / "pairs.csv", reg)
    write_cloud(out / "cloud.ply", cloud)
    if mesh is not None and len(mesh.triangles):
        write_mesh(out / "mesh.ply", mesh)
    elif mesh is not None:
        reg.warnings.append("the TSDF volume is empty: no mesh.ply")
    plot_registration(out / "registration.png", reg, np.asarray(cloud.points))
    body = summary_body(reg, seq, rig, fused, loop)
    write_summary(out, body, config, inputs)
    return body
