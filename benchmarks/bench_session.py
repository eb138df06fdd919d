"""Simulated sessions end to end: ``indoormap run`` against the simulator's truth (issue 5).

Targets, per seed (``indoormap simulate session --seed N``, default sizes):

* matched-track footfalls within 0.3 m RMS of the truth (the raw track, after the start and
  heading from the plan only, is reported beside it);
* the floor right for every footfall;
* no matched stride through a wall of the TRUE model;
* clouds within 5 cm RMS of their true world position after the fit to the model: the RMS over
  the capture's points ``p`` (in its first camera's frame) of ``|T_est p - T_true p|``;
* georeferenced model walls within 0.15 m of the truth: the distance of points every 10 cm along
  the plan's wall centre-lines to the nearest true centre-line of the same floor (median, RMS,
  95th percentile; pieces shorter than 0.3 m are left out).

Footfalls are paired with the truth's by time (the true stance that contains the estimated
stance's middle; unpaired ones are counted). Sessions are simulated once into ``--cache``.

    python benchmarks/bench_session.py [--seeds 0-4] [--cache /tmp/indoormap-bench-session] [--json F]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _plan_common import parse_seeds  # noqa: E402


def simulate(seed: int, cache: Path, **kw) -> Path:
    from indoormap.sim.session import simulate_session

    d = cache / f"seed{seed}"
    if not (d / "session.toml").is_file():
        simulate_session(d, seed=seed, overwrite=True, **kw)
    return d


def _truth_steps(d: Path) -> dict:
    """True footfalls in the TRUE local frame (steps.csv is relative to the sensor at t = 0)."""
    a = np.genfromtxt(d / "truth" / "steps.csv", delimiter=",", names=True)
    out = {k: np.asarray(a[k], dtype=float) for k in a.dtype.names}
    off = json.loads((d / "truth" / "session.json").read_text())["imu_origin_local"]
    out["x"], out["y"] = out["x"] + off[0], out["y"] + off[1]
    return out


def shift_of(model, truth_model) -> np.ndarray:
    """Our local frame -> the true local frame: add this (the origins differ by the error of the
    georeferenced "you are here")."""
    return np.asarray(model.origin[:2]) - np.asarray(truth_model.origin[:2])


def footfall_figures(steps, truth: dict, shift=(0.0, 0.0)) -> dict:
    mid = 0.5 * (steps.t_start + steps.t_end)
    k = np.searchsorted(truth["t_start"], mid, side="right") - 1
    ok = (k >= 0) & (mid <= truth["t_end"][np.clip(k, 0, None)] + 0.05)
    k = k[ok]
    tx = np.column_stack([truth["x"][k], truth["y"][k]])
    e = np.linalg.norm(steps.xyz[ok, :2] + shift - tx, axis=1)
    er = np.linalg.norm(steps.xyz_raw[ok, :2] + shift - tx, axis=1)
    floor_ok = steps.floor[ok] == truth["floor"][k].astype(int)
    return {"paired": int(ok.sum()), "unpaired": int((~ok).sum()),
            "matched_rms_m": float(np.sqrt(np.mean(e ** 2))), "matched_max_m": float(e.max()),
            "raw_rms_m": float(np.sqrt(np.mean(er ** 2))), "raw_max_m": float(er.max()),
            "floor_wrong": int((~floor_ok).sum())}


def cloud_figures(capture, d: Path, shift=(0.0, 0.0)) -> dict:
    from indoormap.cloud.se3 import read_tum

    t, T = read_tum(d / "rgbd" / capture.name / "truth" / "trajectory.tum")
    k = int(np.argmin(np.abs(t - capture.t[0])))
    Te = capture.poses[0].copy()
    inv = np.linalg.inv(Te)
    p = capture.points @ inv[:3, :3].T + inv[:3, 3]  # first-camera frame
    pt = p @ T[k][:3, :3].T + T[k][:3, 3]
    Te[:2, 3] += shift
    e = np.linalg.norm(capture.points + np.r_[shift, 0.0] - pt, axis=1)
    return {"name": capture.name, "rms_m": float(np.sqrt(np.mean(e ** 2))), "fitness": capture.fitness,
            "rmse_m": capture.rmse_m, "flagged": capture.flagged,
            "camera_error_m": float(np.linalg.norm(Te[:3, 3] - T[k][:3, 3]))}


def wall_figures(model, truth_model) -> dict:
    from shapely.affinity import translate
    from shapely.ops import unary_union

    dx, dy = shift_of(model, truth_model)
    d_all = []
    for f in model.floors:
        tf = truth_model.floor(f.level)
        if tf is None:
            continue
        lines = unary_union([w.line for w in tf.walls])
        for w in f.walls:
            if w.line.length < 0.3:
                continue
            line = translate(w.line, dx, dy)
            n = max(int(line.length / 0.1), 2)
            for s in np.linspace(0, 1, n):
                d_all.append(lines.distance(line.interpolate(s, normalized=True)))
    d = np.asarray(d_all)
    return {"wall_median_m": float(np.median(d)), "wall_rms_m": float(np.sqrt(np.mean(d ** 2))),
            "wall_p95_m": float(np.percentile(d, 95)), "wall_points": int(len(d))}


def in_our_frame(truth_model, model):
    """The true model moved into our local frame (origins differ by the georeferencing error)."""
    from dataclasses import replace

    from shapely.affinity import translate

    dx, dy = -shift_of(model, truth_model)

    def mv(g):
        return None if g is None else translate(g, dx, dy)

    floors = tuple(replace(f, walls=tuple(replace(w, line=mv(w.line)) for w in f.walls),
                           doors=tuple(replace(d, line=mv(d.line)) for d in f.doors),
                           rooms=tuple(replace(r, polygon=mv(r.polygon)) for r in f.rooms),
                           symbols=tuple(replace(y, point=mv(y.point)) for y in f.symbols),
                           outline=mv(f.outline), you_are_here=mv(f.you_are_here)) for f in truth_model.floors)
    return replace(truth_model, origin=model.origin, floors=floors)


def oracle_clouds(res, tm, d: Path, session, cfg) -> list[dict]:
    """The captures fitted to the TRUE model (same first guesses): what the fit achieves when the
    model is right, apart from the plan's errors."""
    from indoormap.fusion.pipeline import _place_capture

    truth_here = in_our_frame(tm, res.model)
    axis = math.radians(90.0 - json.loads((d / "truth" / "session.json").read_text())["building_azimuth_deg"])
    out = []
    for spec in session.rgbd:
        cap = _place_capture(spec.name, res_out(res) / "cloud" / spec.name, spec, truth_here, res.steps, axis, cfg)
        out.append(cloud_figures(cap, d, shift_of(res.model, tm)))
    return out


def res_out(res) -> Path:
    return Path(res.figures["out"])


def one(seed: int, cache: Path) -> dict:
    from indoormap.config import Config
    from indoormap.fusion.mapmatch import wall_crossings
    from indoormap.fusion.pipeline import run
    from indoormap.fusion.session import read_session
    from indoormap.sim.session import true_model

    d = simulate(seed, cache)
    truth = json.loads((d / "truth" / "session.json").read_text())
    tm = true_model(truth)
    out = cache / f"run{seed}"
    t0 = time.perf_counter()
    session = read_session(d)
    rep = run(session, Config(), out, overwrite=True, rerun=True)
    row = {"seed": seed, "seconds": round(time.perf_counter() - t0, 1), "failures": rep.failures}
    res = rep.result
    if res is None or res.steps is None:
        return row
    sh = shift_of(res.model, tm)
    row.update(footfall_figures(res.steps, _truth_steps(d), sh))
    xy = res.steps.xyz[:, :2] + sh
    row["true_wall_crossings"] = int(len(wall_crossings(xy, res.steps.floor, tm)))
    row["clouds"] = [cloud_figures(c, d, sh) for c in res.captures]
    res.figures["out"] = str(out)
    row["clouds_true_model"] = oracle_clouds(res, tm, d, session, Config())
    row.update(wall_figures(res.model, tm))
    row["origin_error_m"] = float(np.hypot(*(np.asarray(res.model.origin[:2]) - np.asarray(tm.origin[:2]))))
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-4")
    ap.add_argument("--cache", type=Path, default=Path("/tmp/indoormap-bench-session"))
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    rows = []
    for seed in parse_seeds(a.seeds):
        r = one(seed, a.cache)
        rows.append(r)
        if "matched_rms_m" not in r:
            print(f"seed {seed}: no matched track; failures {r['failures']}")
            continue
        cl = ", ".join(f"{c['name']} {c['rms_m'] * 100:.1f} cm{' (flagged)' if c['flagged'] else ''}"
                       for c in r["clouds"])
        print(f"seed {seed}: footfalls matched RMS {r['matched_rms_m']:.3f} m (max {r['matched_max_m']:.2f}), raw "
              f"{r['raw_rms_m']:.2f} m (max {r['raw_max_m']:.2f}); floor wrong {r['floor_wrong']} of {r['paired']}; "
              f"strides through true walls {r['true_wall_crossings']}; clouds {cl}; walls median "
              f"{r['wall_median_m']:.3f} / RMS {r['wall_rms_m']:.3f} / p95 {r['wall_p95_m']:.3f} m; "
              f"{r['seconds']:.0f} s; failures {len(r['failures'])}")
        print("   clouds fitted to the true model instead: " + ", ".join(
            f"{c['name']} {c['rms_m'] * 100:.1f} cm" for c in r["clouds_true_model"]))
    ok = [r for r in rows if "matched_rms_m" in r]
    if ok:
        m = np.array([r["matched_rms_m"] for r in ok])
        c = np.array([c["rms_m"] for r in ok for c in r["clouds"]] or [np.nan])
        w = np.array([r["wall_rms_m"] for r in ok])
        print(f"summary over {len(ok)} seeds: matched RMS median {np.median(m):.3f} max {m.max():.3f} m "
              f"(target 0.3: {'met' if m.max() <= 0.3 else 'missed'}); floor wrong "
              f"{sum(r['floor_wrong'] for r in ok)}; true-wall crossings {sum(r['true_wall_crossings'] for r in ok)}; "
              f"clouds RMS median {np.nanmedian(c) * 100:.1f} max {np.nanmax(c) * 100:.1f} cm (target 5); "
              f"walls RMS max {w.max():.3f} m (target 0.15)")
        o = np.array([c["rms_m"] for r in ok for c in r["clouds_true_model"]] or [np.nan])
        print(f"clouds fitted to the true model: RMS median {np.nanmedian(o) * 100:.1f} max {np.nanmax(o) * 100:.1f} cm")
    if a.json:
        a.json.write_text(json.dumps(rows, indent=2, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
