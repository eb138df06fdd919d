"""``indoormap run`` / ``indoormap demo`` end to end on the bundled sample session
(``samples/session``: a simulated two-floor building, seed 3, with two plan photos, a foot-IMU
walk of 187 footfalls and three RGB-D captures, plus its truth).

The session is run once per module (:func:`sample_run`, ~25 s) into a temporary OUT; every
other test reads that output, or re-runs into a copy of it (the stages are then reused by their
content keys, so a re-run takes a few seconds). ``samples/session`` itself is never modified:
a test that needs a changed input copies it first.

Truth: ``truth/steps.csv`` is relative to the sensor at t = 0 (add
``truth/session.json["imu_origin_local"]``); the run's local frame differs from the truth's
local frame by ``summary.origin - truth.origin`` (E, N).
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import math
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from indoormap.cli.main import main
from indoormap.config import load_config
from indoormap.fusion.pipeline import run
from indoormap.fusion.session import read_session

SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "session"
EXPORT_TESTS = Path(__file__).resolve().parents[1] / "export"
# the contract's outputs, plus steps_matched.csv, in the order the run writes them
OUTPUTS = ("model.geojson", "model.gpkg", "model.kmz", "model.glb", "cloud.laz", "steps_matched.csv",
           "track_matched.tum", "report.html", "summary.json")
CAPTURES = ("room_104_kitchen", "room_253_server", "room_103_server")
STAGE_FOLDERS = {"imu": "imu", "plan floor 0": "plan/floor_0", "plan floor 1": "plan/floor_1",
                 **{f"cloud {c}": f"cloud/{c}" for c in CAPTURES}}


def _export_helpers(name: str):
    """A helper module of ``tests/export`` (imported, not copied)."""
    if str(EXPORT_TESTS) not in sys.path:
        sys.path.insert(0, str(EXPORT_TESTS))
    return __import__(name)


@pytest.fixture(scope="module")
def sample_run(tmp_path_factory):
    """(RunReport, OUT, wall seconds) of the sample session run once with the default config."""
    out = tmp_path_factory.mktemp("pipeline") / "out"
    t0 = time.perf_counter()
    rep = run(read_session(SAMPLE), load_config(None), out)
    return rep, out, time.perf_counter() - t0


def _copy_out(sample_run, tmp_path: Path) -> Path:
    """A copy of the fixture's OUT (re-runs into it reuse the stages without touching OUT)."""
    dst = tmp_path / "out"
    shutil.copytree(sample_run[1], dst)
    return dst


def _copy_session(tmp_path: Path) -> Path:
    dst = tmp_path / "session"
    shutil.copytree(SAMPLE, dst, ignore=shutil.ignore_patterns("truth"))
    return dst


def _status(rep) -> dict[str, str]:
    return {s.name: s.status for s in rep.stages if s.name in STAGE_FOLDERS}


def _no_fusion(cfg):
    """The configuration with map matching and the capture fits off (a faster re-run; no stage
    key depends on the fusion section)."""
    f = cfg.fusion
    return dataclasses.replace(cfg, fusion=dataclasses.replace(
        f, match=dataclasses.replace(f.match, enabled=False), align=dataclasses.replace(f.align, enabled=False)))


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# ------------------------------------------------------------------------------ 1. the run


def test_run_writes_the_contract(sample_run):
    rep, out, secs = sample_run
    print(f"sample run: {secs:.1f} s, stages {[(s.name, s.status, s.seconds) for s in rep.stages]}")
    assert rep.exit_code == 0 and rep.failures == [], rep.failures
    for f in OUTPUTS:
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    assert sorted(p.name for p in (out / "cloud").iterdir()) == sorted(CAPTURES)
    keys = {}
    for name, folder in STAGE_FOLDERS.items():
        doc = json.loads((out / folder / "summary.json").read_text(encoding="utf-8"))
        assert doc["stage"]["name"] == name and len(doc["stage"]["key"]) == 64, (folder, doc.get("stage"))
        keys[name] = doc["stage"]["key"]
    assert len(set(keys.values())) == len(keys)  # one key per stage

    s = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert s["command"] == "indoormap run"
    assert s["crs"] == "EPSG:25832"
    truth = json.loads((SAMPLE / "truth" / "session.json").read_text(encoding="utf-8"))
    E, N, H = s["origin"]
    assert abs(E - truth["origin"]["E"]) < 2.0 and abs(N - truth["origin"]["N"]) < 2.0 and H == 0.0
    assert s["floors"] == [0, 1]
    assert s["failures"] == []
    assert s["outputs"] == [f for f in OUTPUTS if f != "summary.json"]
    assert isinstance(s["warnings"], list) and all(isinstance(w, str) for w in s["warnings"])
    assert s["config"]["fusion"]["match"]["particles"] == 1500 and "imu" in s["config"]
    recorded = {x["name"]: (x["status"], x["folder"], x["key"]) for x in s["stages"]}
    for name, folder in STAGE_FOLDERS.items():
        assert recorded[name] == ("ok", folder, keys[name]), name
    # inputs: every file session.toml names, with its SHA-256
    hashes = {Path(x["path"]).resolve(): x["sha256"] for x in s["inputs"]}
    named = [SAMPLE / n for n in ("session.toml", "imu.csv", "footprint.geojson", "plan_0.jpg", "plan_1.jpg")]
    for p in named:
        assert hashes.get(p.resolve()) == _sha256(p), p


# ------------------------------------------------------------------------------ 2. against the truth


def _truth_steps() -> np.ndarray:
    with open(SAMPLE / "truth" / "steps.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    return np.array([[float(r["t_start"]), float(r["t_end"]), float(r["x"]), float(r["y"]), float(r["z"]),
                      float(r["floor"])] for r in rows])


def test_matched_track_against_the_truth(sample_run):
    from indoormap.fusion.mapmatch import wall_crossings
    from indoormap.sim.session import true_model

    rep, out, _ = sample_run
    truth = json.loads((SAMPLE / "truth" / "session.json").read_text(encoding="utf-8"))
    st = rep.result.steps
    T = _truth_steps()
    # truth local frame -> the run's local frame
    shift = np.array([truth["origin"]["E"] - rep.summary["origin"][0], truth["origin"]["N"] - rep.summary["origin"][1]])
    true_xy = T[:, 2:4] + np.asarray(truth["imu_origin_local"][:2]) + shift
    # pair by time (the middle of the stance)
    mid, tmid = 0.5 * (st.t_start + st.t_end), 0.5 * (T[:, 0] + T[:, 1])
    j = np.abs(tmid[None, :] - mid[:, None]).argmin(axis=1)
    dt = np.abs(tmid[j] - mid)
    assert st.n == len(T) and len(np.unique(j)) == st.n and dt.max() < 0.1, (st.n, len(T), dt.max())
    err = np.hypot(*(st.xyz[:, :2] - true_xy[j]).T)
    raw = np.hypot(*(st.xyz_raw[:, :2] - true_xy[j]).T)
    rms, raw_rms = float(np.sqrt(np.mean(err ** 2))), float(np.sqrt(np.mean(raw ** 2)))
    wrong_floor = int(np.sum(st.floor != T[j, 5].astype(int)))
    # strides of the matched track against the true model (in the truth's local frame)
    model = true_model(truth)
    crossings = wall_crossings(st.xyz[:, :2] - shift, st.floor, model)
    print(f"footfalls {st.n}: matched RMS {rms:.3f} m (max {err.max():.3f} m), raw {raw_rms:.3f} m; "
          f"floor wrong {wrong_floor}; strides through true walls {len(crossings)} {crossings.tolist()}")
    assert rms < 0.5
    assert wrong_floor == 0
    assert len(crossings) == 0
    assert rep.summary["wall_crossings"] == 0 and rep.summary["steps"] == st.n


# ------------------------------------------------------------------------------ 3. caching


def test_rerun_reuses_every_stage(sample_run, tmp_path):
    rep0, _, _ = sample_run
    out = _copy_out(sample_run, tmp_path)
    rep = run(read_session(SAMPLE), load_config(None), out, overwrite=True)
    assert rep.exit_code == 0, rep.failures
    assert _status(rep) == {n: "cached" for n in STAGE_FOLDERS}
    first = {s.name: s.seconds for s in rep0.stages if s.name in STAGE_FOLDERS}
    again = {s.name: s.seconds for s in rep.stages if s.name in STAGE_FOLDERS}
    print(f"stage seconds: first run {sum(first.values()):.2f}, re-run {sum(again.values()):.3f}; "
          f"totals {rep0.summary['total_seconds']} vs {rep.summary['total_seconds']} s")
    assert sum(again.values()) < 0.1 * sum(first.values())
    # the same stage keys, and the same fused results
    assert {s.name: s.key for s in rep.stages if s.name in STAGE_FOLDERS} == \
        {s.name: s.key for s in rep0.stages if s.name in STAGE_FOLDERS}
    np.testing.assert_allclose(rep.result.steps.xyz, rep0.result.steps.xyz, atol=1e-9)


def test_imu_config_change_recomputes_the_imu_stage_only(sample_run, tmp_path):
    out = _copy_out(sample_run, tmp_path)
    cfg = load_config(None)
    det = dataclasses.replace(cfg.imu.detector, shoe_threshold=cfg.imu.detector.shoe_threshold * 0.9)
    cfg = _no_fusion(dataclasses.replace(cfg, imu=dataclasses.replace(cfg.imu, detector=det)))
    rep = run(read_session(SAMPLE), cfg, out, overwrite=True)
    assert rep.exit_code == 0, rep.failures
    assert _status(rep) == {n: ("ok" if n == "imu" else "cached") for n in STAGE_FOLDERS}
    doc = json.loads((out / "imu" / "summary.json").read_text(encoding="utf-8"))
    assert doc["config"]["imu"]["detector"]["shoe_threshold"] == pytest.approx(det.shoe_threshold)
    assert doc["stage"]["key"] != json.loads((sample_run[1] / "imu" / "summary.json").read_text())["stage"]["key"]


def test_fusion_config_change_recomputes_no_stage(sample_run, tmp_path):
    rep0, _, _ = sample_run
    out = _copy_out(sample_run, tmp_path)
    cfg = load_config(None)
    f = cfg.fusion
    cfg = dataclasses.replace(cfg, fusion=dataclasses.replace(
        f, match=dataclasses.replace(f.match, particles=700), align=dataclasses.replace(f.align, enabled=False)))
    rep = run(read_session(SAMPLE), cfg, out, overwrite=True)
    assert rep.exit_code == 0, rep.failures
    assert _status(rep) == {n: "cached" for n in STAGE_FOLDERS}
    assert rep.summary["match_particles"] != rep0.summary["match_particles"]  # the matching did run again
    assert json.loads((out / "summary.json").read_text())["config"]["fusion"]["match"]["particles"] == 700


def test_changed_input_file_recomputes_the_imu_stage_only(sample_run, tmp_path):
    session = _copy_session(tmp_path)
    imu = session / "imu.csv"
    lines = imu.read_text(encoding="utf-8").splitlines(keepends=True)
    cols = lines[5000].rstrip("\n").split(",")
    cols[1] = f"{float(cols[1]) + 0.001:.5f}"  # ax of one sample, 1 mm/s^2 more
    lines[5000] = ",".join(cols) + "\n"
    imu.write_text("".join(lines), encoding="utf-8")
    out = _copy_out(sample_run, tmp_path)
    rep = run(read_session(session), _no_fusion(load_config(None)), out, overwrite=True)
    assert rep.exit_code == 0, rep.failures
    assert _status(rep) == {n: ("ok" if n == "imu" else "cached") for n in STAGE_FOLDERS}
    hashes = {Path(x["path"]).name: x["sha256"] for x in json.loads((out / "summary.json").read_text())["inputs"]}
    assert hashes["imu.csv"] == _sha256(imu) != _sha256(SAMPLE / "imu.csv")


# ------------------------------------------------------------------------------ 4. failure isolation


def test_one_broken_capture_fails_alone(sample_run, tmp_path):
    session = _copy_session(tmp_path)
    broken = "room_253_server"
    depth = sorted((session / "rgbd" / broken / "depth").iterdir())[3]
    depth.write_bytes(depth.read_bytes()[:100])
    out = _copy_out(sample_run, tmp_path)
    rep = run(read_session(session), load_config(None), out, overwrite=True)
    print("failures:", rep.failures)
    assert rep.exit_code == 3
    steps = [f["step"] for f in rep.failures]
    assert f"cloud {broken}" in steps and all(broken in s for s in steps), steps
    st = _status(rep)
    assert st.pop(f"cloud {broken}") == "failed" and set(st.values()) == {"cached"}, st
    s = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert [f["step"] for f in s["failures"]] == steps
    for f in ("model.geojson", "model.gpkg", "model.kmz", "model.glb", "cloud.laz", "track_matched.tum",
              "report.html"):
        assert (out / f).is_file() and f in s["outputs"], f
    assert sorted(c["name"] for c in s["captures"]) == sorted(c for c in CAPTURES if c != broken)
    html = (out / "report.html").read_text(encoding="utf-8")
    assert f"cloud {broken}" in html, "the report does not show the failure"


# ------------------------------------------------------------------------------ 5. bad input


def test_unknown_key_is_refused_before_anything(tmp_path, capsys):
    session = _copy_session(tmp_path)
    toml = session / "session.toml"
    toml.write_text(toml.read_text(encoding="utf-8").replace("floor_height_m = 3.0",
                                                             "floor_height_m = 3.0\nflor_height = 3.0"), encoding="utf-8")
    out = tmp_path / "o"
    assert main(["run", str(session), "-o", str(out)]) == 2
    assert not out.exists()
    err = capsys.readouterr().err
    assert "session.toml" in err and "flor_height" in err, err


def test_existing_out_needs_overwrite(sample_run, tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert main(["run", str(SAMPLE), "-o", str(out)]) == 2
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]
    assert "--overwrite" in capsys.readouterr().err


def test_capture_outside_the_imu_recording(tmp_path, capsys):
    session = _copy_session(tmp_path)
    cap = session / "rgbd" / "room_103_server"
    for name in ("rgb.txt", "depth.txt"):
        p = cap / name
        lines = []
        for line in p.read_text(encoding="utf-8").splitlines():
            if line and not line.startswith("#"):
                t, f = line.split(" ", 1)
                line = f"{float(t) + 100.0:.6f} {f}"  # 280 s: the walk lasts 203 s
            lines.append(line)
        p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    out = tmp_path / "o"
    assert main(["run", str(session), "-o", str(out)]) == 2
    assert not out.exists()
    err = capsys.readouterr().err
    assert "room_103_server" in err and "outside the IMU recording" in err, err


# ------------------------------------------------------------------------------ 7. outputs read back


def test_geojson_rfc7946(sample_run):
    _, out, _ = sample_run
    doc = json.loads((out / "model.geojson").read_text(encoding="utf-8"))
    assert doc["type"] == "FeatureCollection" and "crs" not in doc
    feats = doc["features"]
    kinds = {f["properties"].get("kind") for f in feats}
    assert {"room", "wall", "door", "step", "track", "capture"} <= kinds, kinds
    assert all(isinstance(f["properties"].get("floor"), int) for f in feats)
    assert {f["properties"]["floor"] for f in feats} == {0, 1}
    pts = []

    def ring_area(r):
        r = np.asarray(r, float)
        return 0.5 * float(np.sum(r[:-1, 0] * r[1:, 1] - r[1:, 0] * r[:-1, 1]))

    n_poly = 0
    for f in feats:
        g = f["geometry"]
        if g["type"] == "Polygon":
            polys = [g["coordinates"]]
        elif g["type"] == "MultiPolygon":
            polys = g["coordinates"]
        else:
            polys = []
            c = np.asarray(g["coordinates"], float).reshape(-1, np.asarray(g["coordinates"]).shape[-1])
            pts.append(c[:, :2])
        for p in polys:
            n_poly += 1
            assert p[0][0] == p[0][-1] and ring_area(p[0]) > 0, f["properties"]  # exterior CCW
            for hole in p[1:]:
                assert ring_area(hole) < 0
            pts.append(np.asarray(p[0], float)[:, :2])
    P = np.concatenate(pts)
    assert n_poly >= 2
    assert np.all(np.abs(P[:, 0] - 9.17) < 0.05) and np.all(np.abs(P[:, 1] - 48.77) < 0.05), (P.min(0), P.max(0))


def test_gpkg_layers_and_crs(sample_run):
    from indoormap.export.gpkg import read_layers

    _, out, _ = sample_run
    layers = read_layers(out / "model.gpkg")
    need = ("rooms", "walls", "doors", "stairs", "symbols", "track", "steps", "captures")
    assert set(need) <= set(layers), sorted(layers)
    for name in need:
        geoms, props, crs = layers[name]
        assert crs is not None and crs.to_epsg() == 25832, (name, crs)
    E, N, _ = json.loads((out / "summary.json").read_text())["origin"]
    steps = layers["steps"][0]
    assert len(steps) == 187
    xy = np.array([[g.x, g.y] for g in steps])
    assert np.all(np.abs(xy - [E, N]).max(axis=0) < 60.0)  # projected metres around the origin
    assert len(layers["captures"][0]) == 3 and len(layers["rooms"][0]) > 10


def test_laz_read_back_with_crs(sample_run):
    laspy = pytest.importorskip("laspy")
    rep, out, _ = sample_run
    las = laspy.read(out / "cloud.laz")
    crs = las.header.parse_crs()
    assert crs is not None and crs.to_epsg() == 25832, crs
    n = sum(len(c.points) for c in rep.result.captures)
    assert len(las.points) == n > 1000
    E, N, H = rep.summary["origin"]
    first = rep.result.captures[0]
    sel = np.asarray(las.point_source_id) == 1
    got = np.column_stack([las.x[sel], las.y[sel], las.z[sel]])
    np.testing.assert_allclose(got.mean(axis=0), first.points.mean(axis=0) + [E, N, H], atol=0.002)


def test_track_matched_tum(sample_run):
    from indoormap.cloud.se3 import read_tum

    _, out, _ = sample_run
    t, poses = read_tum(out / "track_matched.tum")
    imu_t = np.loadtxt(SAMPLE / "imu.csv", delimiter=",", skiprows=1, usecols=0)
    assert len(t) == len(imu_t) == 20347
    np.testing.assert_allclose(t, imu_t, atol=1e-6)
    assert np.isfinite(poses).all()
    R = poses[:, :3, :3]
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.broadcast_to(np.eye(3), R.shape), atol=1e-5)


def test_steps_matched_csv(sample_run):
    import csv

    rep, out, _ = sample_run
    rows = list(csv.DictReader((out / "steps_matched.csv").open()))
    s = rep.result.steps
    assert list(rows[0])[:10] == "step,t_start,t_end,x,y,z,heading,stride,floor,stair".split(",")
    assert len(rows) == s.n and {int(r["floor"]) for r in rows} == {0, 1}
    np.testing.assert_allclose([float(r["x"]) for r in rows], s.xyz[:, 0], atol=1e-4)
    assert [r["room"] for r in rows] == [str(x or "") for x in s.room]
    assert (out / "track_matched.tum").read_text().splitlines()[0].startswith("# t tx ty tz qx qy qz qw (ENU")


def test_glb_passes_the_khronos_validator(sample_run):
    pytest.importorskip("pygltflib")
    gltf_tests = _export_helpers("test_gltf")
    rep, out, _ = sample_run
    report = gltf_tests._validate(out / "model.glb")
    issues = report["issues"]
    msgs = [f"{m['code']} {m.get('pointer', '')}: {m['message']}" for m in issues["messages"]]
    assert issues["numErrors"] == 0, "\n".join(msgs)
    assert issues["numWarnings"] == 0, "warnings:\n" + "\n".join(msgs)
    n_points = sum(len(c.points) for c in rep.result.captures)
    assert report["info"]["totalVertexCount"] > n_points > 1000


def test_report_loads_in_chromium(sample_run, tmp_path):
    report_tests = _export_helpers("test_report")
    exe = report_tests._chromium()
    _, out, _ = sample_run
    errors, n_svg = report_tests.console_errors(exe, (out / "report.html").as_uri(), tmp_path / "ud",
                                                evaluate="document.querySelectorAll('svg').length")
    assert errors == []
    assert n_svg >= 2  # a plan per floor at least


# ------------------------------------------------------------------------------ 6. the demo


def test_demo_reuses_the_stages_and_says_what_to_open(sample_run, capsys):
    _, out, _ = sample_run
    assert main(["demo", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    s = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert {x["name"]: x["status"] for x in s["stages"] if x["name"] in STAGE_FOLDERS} == \
        {n: "cached" for n in STAGE_FOLDERS}
    assert s["failures"] == []
    assert f"wrote {out}/" in text
    assert f"Open {out}/report.html first" in text
    for f in ("model.kmz", "model.gpkg", "model.glb", "cloud.laz"):
        assert f"{out}/{f}" in text
