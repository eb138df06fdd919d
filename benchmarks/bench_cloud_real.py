"""RGB-D registration on the real frames of ../shared/data/rgbd (issue 4 targets).

- redwood_livingroom (5 frames, ICL-NUIM living room with Kinect-like noise): every
  consecutive relative pose against trajectory.log; target 0.3 cm and 0.15 deg each. Open3D's
  dense odometry (legacy hybrid, tensor multi-scale hybrid) in the same run for reference.
- slambook/ch5 (5 real Kinect frames, baselines of 23-73 cm and up to 25 deg): every relative
  pose against pose.txt (approximate, a few cm); target 5 cm and 3 deg each; Open3D alongside.
- tum_single (one TUM frame) read and turned into a cloud; slambook/ch7 (a TUM fr2 pair)
  read and registered.

Usage: python benchmarks/bench_cloud_real.py [--features sift|orb|auto] [--weights depth|none]
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _cloud_common import open3d_odometry, ours, relative_errors  # noqa: E402
from _common import need_data  # noqa: E402

from indoormap.cloud import se3  # noqa: E402
from indoormap.cloud.camera import Camera, Rig, rig as make_rig  # noqa: E402
from indoormap.cloud.geometric import frame_cloud  # noqa: E402
from indoormap.cloud.io import read_rgbd  # noqa: E402
from indoormap.config import Config  # noqa: E402


def read_redwood_log(path: Path) -> np.ndarray:
    """trajectory.log: per frame a line 'i i+1 n' and a 4x4 camera-to-world matrix."""
    lines = [ln for ln in path.read_text().splitlines() if ln.strip()]
    out = []
    for k in range(0, len(lines) - 4, 5):
        out.append(np.array([[float(x) for x in lines[k + r].split()] for r in range(1, 5)]))
    return np.array(out)


def read_pose_txt(path: Path) -> np.ndarray:
    rows = [np.array([float(x) for x in ln.split()]) for ln in path.read_text().splitlines() if ln.strip()]
    return np.array([se3.from_tum_row(r) for r in rows])


def report(name: str, errs: np.ndarray, tol_cm: float, tol_deg: float) -> bool:
    cm, deg = errs[:, 0] * 100, np.degrees(errs[:, 1])
    ok = bool(np.all((cm <= tol_cm) & (deg <= tol_deg)))
    pairs = "  ".join(f"{c:.3f}cm/{d:.3f}deg" for c, d in zip(cm, deg))
    print(f"  {name:<26} max {cm.max():7.3f} cm {deg.max():6.3f} deg   median {np.median(cm):.3f} cm "
          f"{np.median(deg):.3f} deg   {'met' if ok else 'MISSED'}")
    print(f"  {'':<26} per pair: {pairs}")
    return ok


def run_set(title, seq, rig, truth, cfg, tol_cm, tol_deg):
    print(f"\n{title}: {len(seq)} frames; target every relative pose within {tol_cm} cm and {tol_deg} deg")
    reg, sec = ours(seq, rig, cfg)
    modes = [p.mode for p in reg.pairs]
    ok = report("indoormap", relative_errors(reg.poses, truth), tol_cm, tol_deg)
    print(f"  {'':<26} modes {modes}, {sec:.2f} s")
    for method in ("hybrid", "tensor"):
        poses, s, fails = open3d_odometry(seq, rig, method)
        report(f"Open3D odometry ({method})", relative_errors(poses, truth), tol_cm, tol_deg)
        print(f"  {'':<26} {fails} pairs reported failed, {s:.2f} s")
    return ok


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--features", default=None)
    ap.add_argument("--weights", default=None)
    args = ap.parse_args()
    cfg = Config().cloud
    if args.features:
        cfg = replace(cfg, features=replace(cfg.features, kind=args.features))
    if args.weights:
        cfg = replace(cfg, estimate=replace(cfg.estimate, weights=args.weights))
    root = need_data("rgbd")
    results = {}

    rw = root / "redwood_livingroom"
    seq = read_rgbd(rw)
    results["redwood"] = run_set("redwood_livingroom", seq, make_rig(rw / "camera_primesense.json"),
                                 read_redwood_log(rw / "trajectory.log"), cfg, 0.3, 0.15)

    ch5 = root / "slambook" / "ch5"
    seq = read_rgbd(ch5)
    rig5 = Rig(Camera(640, 480, 518.0, 519.0, 325.5, 253.5, name="slambook-ch5"))
    results["slambook_ch5"] = run_set("slambook/ch5", seq, rig5, read_pose_txt(ch5 / "pose.txt"),
                                      cfg, 5.0, 3.0)

    print("\ntum_single and slambook/ch7:")
    single = read_rgbd(root / "tum_single")
    rgb, depth = single.load(0)
    fc = frame_cloud(depth, make_rig("tum-fr1"))
    print(f"  tum_single: {single.layout} layout, {rgb.shape[1]}x{rgb.shape[0]}, "
          f"median depth {np.median(depth[depth > 0]):.2f} m, {len(fc)} cloud points")
    ch7 = read_rgbd(root / "slambook" / "ch7")
    rig7 = Rig(Camera(640, 480, 520.9, 521.0, 325.1, 249.7, name="slambook-ch7"))
    reg, sec = ours(ch7, rig7, cfg)
    p = reg.pairs[0]
    T = p.T if p.T is not None else np.full((4, 4), np.nan)
    print(f"  slambook/ch7: {ch7.layout} layout, {len(ch7)} frames; pair {p.mode}, {p.matches} matches, "
          f"{p.inliers} inliers, ICP fitness {p.fitness:.3f} rmse {p.rmse * 100:.2f} cm; motion "
          f"{np.linalg.norm(T[:3, 3]) * 100:.1f} cm {np.degrees(se3.rotation_angle(T[:3, :3])):.2f} deg "
          f"({sec:.2f} s)")
    results["ch7"] = p.ok
    print("\nsummary: " + ", ".join(f"{k} {'met' if v else 'MISSED'}" for k, v in results.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
