"""RGB-D registration on simulated closed loops (issue 4 targets).

For each seed a hand-held loop around a room of a generated building (``indoormap simulate
rgbd``, Kinect v1 noise, 30 Hz) is rendered once into the cache folder, then:

1. the experiment of Khoshelham et al.: features, RANSAC and least squares chained frame to
   frame (no ICP, no switching, no loop closure), with the paper's depth weights
   (``--weights depth``), without (``none``), and with our ray-shaped weights (``ray``);
   closing distance and angle of each, averaged over the loops (the paper: 6.42 -> 3.80 cm and
   6.32 -> 4.74 deg; target: weighted at least 30 % better on both);
2. the default pipeline with ``--loop``: ATE RMSE with evo as the oracle
   (``--t_max_diff 0.02``, SE(3) alignment), target <= 2 cm;
3. Open3D's RGB-D odometry chained over the same frames (legacy ``compute_rgbd_odometry``
   hybrid and tensor ``rgbd_odometry_multi_scale`` hybrid): ATE ratio ours / Open3D (target
   <= 1.0) and the speed ratio;
4. texture-poor rooms (``--texture poor``): breaks with switching versus photometric only.

Usage: python benchmarks/bench_cloud_sim.py [--seeds 0-5] [--poor-seeds 0-1]
       [--loop-fraction 0.3] [--cache DIR] [--skip-open3d]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _cloud_common import ate_evo, closing, open3d_odometry, ours, paper_config  # noqa: E402

from indoormap.cloud.camera import rig as make_rig  # noqa: E402
from indoormap.cloud.io import read_rgbd  # noqa: E402
from indoormap.config import Config  # noqa: E402
from indoormap.sim.rgbd import simulate_rgbd  # noqa: E402


def seeds(spec: str) -> list[int]:
    if "-" in spec:
        a, b = spec.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in spec.split(",") if s]


def sequence(cache: Path, seed: int, texture: str, loop_fraction: float) -> Path:
    """The cached sequence folder (rendered on first use)."""
    folder = cache / f"{texture}_seed{seed}_loop{loop_fraction:g}"
    if not (folder / "summary.json").exists():
        t0 = time.perf_counter()
        simulate_rgbd(folder, seed=seed, texture=texture, overwrite=True,
                      loop_options={"loop_fraction": loop_fraction})
        print(f"  rendered {folder.name} in {time.perf_counter() - t0:.0f} s", flush=True)
    return folder


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="0-5")
    ap.add_argument("--poor-seeds", default="0-1")
    ap.add_argument("--loop-fraction", type=float, default=0.3,
                    help="share of the room the loop spans (the simulator's default is 0.5)")
    ap.add_argument("--cache", type=Path, default=Path("/tmp/indoormap-bench-rgbd"))
    ap.add_argument("--open3d-seeds", default=None,
                    help="seeds on which Open3D's odometry runs too (default: all; its legacy "
                    "hybrid odometry takes about 4 min per 460-frame loop here)")
    ap.add_argument("--skip-open3d", action="store_true")
    args = ap.parse_args()
    cfg = Config().cloud
    args.cache.mkdir(parents=True, exist_ok=True)
    rows = []
    for seed in seeds(args.seeds):
        folder = sequence(args.cache, seed, "rich", args.loop_fraction)
        seq = read_rgbd(folder)
        rig = make_rig(folder / "camera.json")
        truth = folder / "truth" / "trajectory.tum"
        row = {"seed": seed, "frames": len(seq)}
        for w in ("depth", "none", "ray"):
            reg, sec = ours(seq, rig, paper_config(cfg, w))
            d, a = closing(reg.odometry_poses) if reg.breaks == 0 else (float("nan"),) * 2
            row[f"close_{w}"] = (d, a)
            row[f"breaks_{w}"] = reg.breaks
        reg, sec = ours(seq, rig, cfg, loop=True)
        row["ate"] = ate_evo(reg.t, reg.poses, truth)
        row["ate_chained"] = ate_evo(reg.t, reg.odometry_poses, truth)
        row["close_default"] = closing(reg.odometry_poses)
        row["sec"] = sec
        row["breaks"] = reg.breaks
        row["modes"] = {m: sum(p.mode == m for p in reg.pairs) for m in {p.mode for p in reg.pairs}}
        run_o3d = not args.skip_open3d and (args.open3d_seeds is None
                                            or seed in seeds(args.open3d_seeds))
        if run_o3d:
            for method in ("hybrid", "tensor"):
                poses, s, fails = open3d_odometry(seq, rig, method)
                row[f"ate_{method}"] = ate_evo(reg.t, poses, truth)
                row[f"sec_{method}"] = s
                row[f"fail_{method}"] = fails
        rows.append(row)
        print(f"seed {seed}: {row['frames']} frames; closing depth {row['close_depth'][0] * 100:.2f} cm "
              f"{row['close_depth'][1]:.2f} deg, none {row['close_none'][0] * 100:.2f} cm "
              f"{row['close_none'][1]:.2f} deg, ray {row['close_ray'][0] * 100:.2f} cm {row['close_ray'][1]:.2f} deg; "
              f"default ATE {row['ate'] * 100:.2f} cm (chained {row['ate_chained'] * 100:.2f}), {row['sec']:.0f} s, "
              f"modes {row['modes']}"
              + ("" if not run_o3d else
                 f"; Open3D hybrid ATE {row['ate_hybrid'] * 100:.2f} cm ({row['sec_hybrid']:.0f} s), "
                 f"tensor {row['ate_tensor'] * 100:.2f} cm ({row['sec_tensor']:.0f} s)"), flush=True)

    print("\n1. Khoshelham et al.'s experiment (features only, chained): average closing error")
    for w in ("none", "depth", "ray"):
        d = np.nanmean([r[f"close_{w}"][0] for r in rows]) * 100
        a = np.nanmean([r[f"close_{w}"][1] for r in rows])
        br = sum(r[f"breaks_{w}"] for r in rows)
        print(f"   weights {w:<6} {d:6.2f} cm  {a:6.2f} deg   ({br} breaks)")
    dn = np.nanmean([r["close_none"][0] for r in rows])
    an = np.nanmean([r["close_none"][1] for r in rows])
    for w in ("depth", "ray"):
        dw = np.nanmean([r[f"close_{w}"][0] for r in rows])
        aw = np.nanmean([r[f"close_{w}"][1] for r in rows])
        gd, ga = 1 - dw / dn, 1 - aw / an
        print(f"   {w} vs none: distance {gd * 100:+.0f} %, angle {ga * 100:+.0f} % better "
              f"(target >= 30 % on both: {'met' if gd >= 0.3 and ga >= 0.3 else 'MISSED'}); "
              f"loops better on distance {sum(r[f'close_{w}'][0] < r['close_none'][0] for r in rows)}"
              f"/{len(rows)}, on angle {sum(r[f'close_{w}'][1] < r['close_none'][1] for r in rows)}/{len(rows)}")
    ates = [r["ate"] for r in rows]
    print(f"\n2. default pipeline with --loop: ATE RMSE median {statistics.median(ates) * 100:.2f} cm, "
          f"worst {max(ates) * 100:.2f} cm (target <= 2 cm: "
          f"{sum(a <= 0.02 for a in ates)}/{len(ates)} met); chained before the pose graph: median "
          f"{statistics.median(r['ate_chained'] for r in rows) * 100:.2f} cm")
    o3d_rows = [r for r in rows if "ate_hybrid" in r]
    if o3d_rows:
        print(f"\n3. against Open3D's chained odometry on the same frames ({len(o3d_rows)} loops)")
        for method in ("hybrid", "tensor"):
            ratio = [r["ate"] / r[f"ate_{method}"] for r in o3d_rows]
            speed = [r[f"sec_{method}"] / r["sec"] for r in o3d_rows]
            print(f"   {method:<7} ATE median {statistics.median(r[f'ate_{method}'] for r in o3d_rows) * 100:.2f} cm; "
                  f"ATE ratio ours/Open3D median {statistics.median(ratio):.3f}, worst {max(ratio):.3f} "
                  f"(target <= 1.0: {sum(x <= 1.0 for x in ratio)}/{len(ratio)}); speed: ours "
                  f"{statistics.median(speed):.2f}x Open3D's pairs per second (wall time, loop "
                  f"closure and pose graph included)")
    print("\n4. texture-poor rooms: breaks")
    for seed in seeds(args.poor_seeds):
        folder = sequence(args.cache, seed, "poor", args.loop_fraction)
        seq = read_rgbd(folder)
        rig = make_rig(folder / "camera.json")
        truth = folder / "truth" / "trajectory.tum"
        sw, _ = ours(seq, rig, cfg, loop=True)
        photo_cfg = replace(cfg, geometric=replace(cfg.geometric, enabled=False))
        ph, _ = ours(seq, rig, photo_cfg, loop=True)
        modes = {m: sum(p.mode == m for p in sw.pairs) for m in {p.mode for p in sw.pairs}}
        where = [p.j for p in ph.pairs if not p.ok]
        still = [p.j for p in sw.pairs if not p.ok and p.j in where]
        ate = ate_evo(sw.t, sw.poses, truth) if sw.breaks == 0 else float("nan")
        print(f"   seed {seed}: {len(seq)} frames; photometric only {ph.breaks} breaks, with switching "
              f"{sw.breaks} breaks ({len(still)} where photometric-only broke; target 0: "
              f"{'met' if not still else 'MISSED'}); switching modes {modes}; ATE "
              f"{ate * 100:.1f} cm")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
