"""Rebuild ``samples/session``: the small simulated session ``indoormap demo`` runs on.

    python scripts/make_sample_session.py [--seed 3] [--out samples/session]

It is ``indoormap simulate session`` with small settings (a walk of at least 60 m, which the
route's three capture stops and two staircases stretch to about 150-200 m; the IMU at 100 Hz;
3000 x 2250 plan photos; three captures of 16 frames at 320 x 240), then made small for the
repository without changing what the pipeline sees beyond the sensor's own resolution:

* ``imu.csv`` rewritten with 5 decimals for the accelerations (1e-5 m/s^2) and 6 for the rates
  (1e-6 rad/s), finer than the simulated MPU-9250's quantization (6e-4 m/s^2, 1.3e-4 rad/s);
* the colour frames as JPEG (quality 92) instead of PNG, ``rgb.txt`` updated; depth stays 16-bit
  PNG (lossless), re-encoded at the highest compression;
* the plan photos re-encoded as JPEG quality 85 (a phone camera's usual setting);
* the full-rate true trajectory (``truth/trajectory.tum``) left out: ``truth/steps.csv``,
  ``truth/session.json`` and ``truth/model_local.geojson`` stay.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np


def shrink(folder: Path) -> None:
    imu = folder / "imu.csv"
    a = np.loadtxt(imu, delimiter=",", skiprows=1)
    with open(imu, "w", encoding="utf-8") as fh:
        fh.write("t,ax,ay,az,gx,gy,gz\n")
        for r in a:
            fh.write(f"{r[0]:.4f},{r[1]:.5f},{r[2]:.5f},{r[3]:.5f},{r[4]:.6f},{r[5]:.6f},{r[6]:.6f}\n")
    for cap in sorted((folder / "rgbd").iterdir()):
        lines = []
        for line in (cap / "rgb.txt").read_text().splitlines():
            if not line.strip() or line.startswith("#"):
                lines.append(line)
                continue
            t, rel = line.split()[:2]
            src = cap / rel
            dst = src.with_suffix(".jpg")
            img = cv2.imread(str(src), cv2.IMREAD_COLOR)
            if img is None or not cv2.imwrite(str(dst), img, [cv2.IMWRITE_JPEG_QUALITY, 92]):
                raise SystemExit(f"{src}: cannot convert")
            src.unlink()
            lines.append(f"{t} {dst.relative_to(cap).as_posix()}")
        (cap / "rgb.txt").write_text("\n".join(lines) + "\n")
        for d in sorted((cap / "depth").glob("*.png")):
            img = cv2.imread(str(d), cv2.IMREAD_UNCHANGED)
            cv2.imwrite(str(d), img, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    for plan in sorted(folder.glob("plan_*.jpg")):
        img = cv2.imread(str(plan), cv2.IMREAD_COLOR)
        if img is None or not cv2.imwrite(str(plan), img, [cv2.IMWRITE_JPEG_QUALITY, 85]):
            raise SystemExit(f"{plan}: cannot re-encode")
    (folder / "truth" / "trajectory.tum").unlink(missing_ok=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "samples" / "session")
    a = ap.parse_args(argv)
    from indoormap.sim.session import simulate_session

    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp) / "session"
        simulate_session(d, seed=a.seed, length_m=60.0, photo_size=(3000, 2250), frames=a.frames,
                         rgbd_size=(320, 240), rate_hz=100.0)
        shrink(d)
        if a.out.exists():
            shutil.rmtree(a.out)
        shutil.copytree(d, a.out)
    size = sum(p.stat().st_size for p in a.out.rglob("*") if p.is_file())
    print(f"wrote {a.out} ({size / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
