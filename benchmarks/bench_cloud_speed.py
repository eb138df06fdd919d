"""RGB-D registration speed (issue 4 targets: >= 10 frame pairs per second with the default
pipeline, >= 30 with ``--fast``, 640x480), with the per-stage breakdown, and Open3D's tensor
RGB-D odometry (``rgbd_odometry_multi_scale``, hybrid) on the same frames for the ratio.

The frames are the first ``--frames`` of a simulated loop (rendered into the cache on first
use, as bench_cloud_sim.py does). Each configuration runs ``--repeat`` times; the medians are
printed. Pairs per second = pairs / wall time of the registration loop (reading the images,
depth clouds, keypoints, matching, RANSAC, least squares, ICP, keyframes and loop closures;
not the fusion of cloud.ply or writing files).

Usage: python benchmarks/bench_cloud_speed.py [--frames 300] [--repeat 3] [--seed 0]
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _cloud_common import open3d_odometry, ours  # noqa: E402
from bench_cloud_sim import sequence  # noqa: E402

from indoormap.cloud.camera import rig as make_rig  # noqa: E402
from indoormap.cloud.io import read_rgbd  # noqa: E402
from indoormap.cloud.pipeline import fast_preset  # noqa: E402
from indoormap.config import Config  # noqa: E402

STAGES = ("load", "prepare", "features", "photometric", "icp", "geometric", "loop_closure",
          "pose_graph")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--loop-fraction", type=float, default=0.3)
    ap.add_argument("--cache", type=Path, default=Path("/tmp/indoormap-bench-rgbd"))
    args = ap.parse_args()
    folder = sequence(args.cache, args.seed, "rich", args.loop_fraction)
    seq = read_rgbd(folder)
    rig = make_rig(folder / "camera.json")
    frames = list(range(min(args.frames, len(seq))))
    pairs = len(frames) - 1
    print(f"{folder.name}: {len(frames)} frames of 640x480, {pairs} pairs, {args.repeat} runs each")
    base = Config().cloud
    results = {}
    for name, cfg, target in (("default", base, 10.0), ("--fast", fast_preset(base), 30.0)):
        rates, stages = [], {k: [] for k in STAGES}
        for _ in range(args.repeat):
            reg, _sec = ours(seq, rig, cfg, frames=frames)
            rates.append(pairs / reg.timings["wall_registration"])
            for k in STAGES:
                stages[k].append(reg.timings.get(k, 0.0) / pairs * 1000)
        rate = statistics.median(rates)
        results[name] = rate
        print(f"\n{name}: {rate:.1f} pairs/s median (runs {', '.join(f'{r:.1f}' for r in rates)}); "
              f"target >= {target:g}: {'met' if rate >= target else 'MISSED'}; modes "
              f"{ {m: sum(p.mode == m for p in reg.pairs) for m in {p.mode for p in reg.pairs}} }")
        print("  ms per pair (summed over threads; load, prepare and features run in two worker "
              "threads beside the rest):")
        print("  " + "  ".join(f"{k} {statistics.median(v):.1f}" for k, v in stages.items()))
    o3d_rates = []
    for _ in range(args.repeat):
        _poses, sec, _fails = open3d_odometry(seq, rig, "tensor", frames=frames)
        o3d_rates.append(pairs / sec)
    o3d = statistics.median(o3d_rates)
    print(f"\nOpen3D tensor odometry (multi-scale hybrid, images read included): {o3d:.1f} pairs/s; "
          f"ratio ours/Open3D: default {results['default'] / o3d:.2f}, --fast {results['--fast'] / o3d:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
