"""The session simulator: one building feeding the plans, the walk and the captures, with the truth.

Named scenes (seeded):
* ``route_420``: seed 3, the default 420 m route only (no IMU, no plans);
* ``written``: seed 5, a short (>= 60 m) session written to disk with 800 x 600 plan photos,
  one 30-frame 160 x 120 RGB-D capture when :mod:`indoormap.sim.capture` is present (else 0).
The wall checks here are independent of :func:`indoormap.sim.indoor_route.route_violations`.
"""

from __future__ import annotations

import importlib.util
import json
import math
import tomllib

import numpy as np
import pytest
from shapely.geometry import LineString, Point, shape

from indoormap.errors import InputError
from indoormap.sim.indoor_route import plan_geometry_local, route_violations
from indoormap.sim.plan_render import apply_h
from indoormap.sim.session import make_session, parse_size, simulate_session, true_model

HAVE_CAPTURE = importlib.util.find_spec("indoormap.sim.capture") is not None


@pytest.fixture(scope="module")
def route_420():
    return make_session(seed=3, captures=0, imu=False, plans=False)


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    out = tmp_path_factory.mktemp("sess") / "s5"
    body = simulate_session(out, seed=5, length_m=60.0, photo_size=(800, 600), frames=30,
                            captures=1 if HAVE_CAPTURE else 0, rgbd_size=(160, 120))
    return out, body


def _walls_local(sess):
    ir = sess.route
    w = sess.floors[0].wall_mask_polygon(with_doors=True).buffer(-0.02, join_style="mitre")
    return plan_geometry_local(w, ir.plan_to_local)


def test_route_length_walls_outline_and_stairs(route_420):
    sess = route_420
    r = sess.route.route
    assert r.horizontal_length_m >= 420.0
    assert r.horizontal_length_m <= 1.1 * 420.0
    walls = _walls_local(sess)
    segs = [LineString([r.heel[i, :2], r.heel[i + 1, :2]]) for i in range(r.n - 1)]
    crossing = [i for i, s in enumerate(segs) if s.intersects(walls)]
    assert crossing == []
    for q in sess.route.walking_line:
        assert not LineString(q[:, :2]).intersects(walls)
    outline = plan_geometry_local(sess.floors[0].outline, sess.route.plan_to_local)
    assert all(outline.contains(Point(p)) for p in r.heel[:, :2])
    # floor changes only inside the stair space; up to floor 1 and back down to floor 0
    stair = plan_geometry_local(sess.floors[0].spaces[sess.route.stair_index].polygon, sess.route.plan_to_local)
    H = r.floor_height_m
    assert np.isclose(r.heel[:, 2].max(), H) and r.heel[0, 2] == 0.0 and r.heel[-1, 2] == 0.0
    off_level = np.abs(r.heel[:, 2] / H - np.round(r.heel[:, 2] / H)) > 1e-9
    for i in range(r.n - 1):
        if off_level[i] or off_level[i + 1] or abs(r.heel[i, 2] - r.heel[i + 1, 2]) > 1e-9:
            assert stair.buffer(1e-6).contains(segs[i]), i
    assert len(r.flights) == 4 and {f["direction"] for f in r.flights} == {1, -1}
    assert abs(r.riser_m - H / 18) < 1e-12 and r.tread_m == 0.29
    assert route_violations(sess.route, sess.floors[0]) == []


def test_route_passes_doors_perpendicularly(route_420):
    sess = route_420
    T = sess.route.plan_to_local
    fl = sess.floors[0]
    lines = [LineString(q[:, :2]) for q in sess.route.walking_line]
    crossings = 0
    for d in fl.doors:
        dl = plan_geometry_local(LineString([d.a, d.b]), T)
        a, b = np.asarray(dl.coords)
        n = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
        for ln in lines:
            hit = ln.intersection(dl)
            for p in getattr(hit, "geoms", [hit]):
                if p.is_empty:
                    continue
                crossings += 1
                pt = np.array(p.coords[0])
                assert min(np.linalg.norm(pt - a), np.linalg.norm(pt - b)) >= 0.25
                s = ln.project(p)
                q0, q1 = np.array(ln.interpolate(s - 0.1).coords[0]), np.array(ln.interpolate(s + 0.1).coords[0])
                u = (q1 - q0) / np.linalg.norm(q1 - q0)
                assert abs(float(u @ n)) > math.cos(math.radians(10))
    # every room round goes in and out through its door, plus the stair door 4 times
    assert crossings >= 2 * len(sess.route.visits) + 4
    assert len(sess.route.visits) >= 8


def test_capture_stops_in_three_rooms(route_420):
    sess = route_420
    r = sess.route.route
    caps = sess.route.captures
    assert len(caps) == 3
    assert len({c["space_index"] for c in caps}) == 3
    assert sorted(c["level"] for c in caps) == [0, 0, 1]
    frames = sess.params.frames
    for c in caps:
        i = c["footfall"]
        assert r.pause_s[i] >= frames / 30 + 2.0
        room = plan_geometry_local(sess.floors[c["level"]].spaces[c["space_index"]].polygon, sess.route.plan_to_local)
        p = Point(r.heel[i, :2])
        assert room.contains(p) and room.exterior.distance(p) >= 1.2
        assert np.allclose(r.heel[i, :2], c["stand_xy"])
        assert r.heel[i, 2] == c["level"] * r.floor_height_m
        assert c["label"].startswith(str(c["level"] + 1))
    others = np.delete(r.pause_s, [0, r.n - 1] + [c["footfall"] for c in caps])
    assert np.all(others == 0.0)


def test_written_session(written):
    out, body = written
    toml = tomllib.loads((out / "session.toml").read_text())
    assert toml["building"]["crs"] == "EPSG:25832"
    for rel in [toml["building"]["footprint"], toml["imu"]["file"]] + [p["file"] for p in toml["plan"]]:
        assert (out / rel).is_file(), rel
    assert [p["floor"] for p in toml["plan"]] == [0, 1]
    truth = json.loads((out / "truth" / "session.json").read_text())
    origin = np.array([truth["origin"]["E"], truth["origin"]["N"]])
    # the you-are-here tip of plan 0 (photo pixels, through the true georef) is the walk's start
    feats = json.loads((out / "truth" / "plan_0" / "plan_pixels.geojson").read_text())["features"]
    tip = [f for f in feats if f["properties"].get("category") == "you_are_here"][0]["geometry"]["coordinates"]
    H = np.array(json.loads((out / "truth" / "plan_0" / "georef.json").read_text())["pixel_to_crs"])
    assert np.linalg.norm(apply_h(H, [tip])[0] - origin) < 0.01
    # the footprint (CRS) is the outline of the model (local) shifted by the origin
    fp = shape(json.loads((out / "footprint.geojson").read_text())["features"][0]["geometry"])
    model = true_model(out)
    assert [f.level for f in model.floors] == [0, 1]
    assert model.geometry_to_crs(model.floors[0].outline).symmetric_difference(fp).area < 1e-6
    names = [r.name for r in model.floors[1].rooms if r.space == "room"]
    assert names and all(n.startswith("2") for n in names)
    assert sum(r.space == "stair" for r in model.floors[0].rooms) == 1
    gj = json.loads((out / "truth" / "model_local.geojson").read_text())
    assert gj["frame"] == "local_enu"
    assert {f["properties"]["kind"] for f in gj["features"]} >= {"wall", "room", "door", "stair"}
    # the IMU truth: one step per footfall, at the footfalls (sensor offset from the heel < 0.3 m)
    steps = np.loadtxt(out / "truth" / "steps.csv", delimiter=",", skiprows=1)
    heel = make_session(seed=5, length_m=60.0, captures=0, imu=False, plans=False).route.route.heel
    assert len(steps) == len(heel)
    xy = steps[:, 3:5] + np.asarray(truth["imu_origin_local"])[:2]
    assert np.max(np.hypot(*(xy - heel[:, :2]).T)) < 0.3
    assert body["length_m"] >= 60.0 and body["flights"] == 4
    t_end = float(np.loadtxt(out / "imu.csv", delimiter=",", skiprows=1, usecols=0)[-1])
    for c in truth["captures"]:
        assert c["stance_s"][0] < c["t0"] < c["t1"] < c["stance_s"][1] <= t_end
    if HAVE_CAPTURE:
        (rg,) = toml["rgbd"]
        assert (out / rg["folder"] / "rgb.txt").is_file() and rg["camera_height_m"] == 1.4
        stamps = [float(l.split()[0]) for l in (out / rg["folder"] / "rgb.txt").read_text().splitlines()
                  if l and not l.startswith("#")]
        c = [c for c in truth["captures"] if c["rendered"]][0]
        assert len(stamps) == 30 and abs(stamps[0] - c["t0"]) < 1e-6
        pose = np.loadtxt(out / rg["folder"] / "truth" / "trajectory.tum", comments="#")[0]
        assert np.hypot(*(pose[1:3] - c["stand_xy"])) < 0.4 and abs(pose[3] - 1.4 - 3.0 * c["floor"]) < 0.2
    else:
        assert "rgbd" not in toml


def test_deterministic_per_seed():
    a = make_session(seed=11, length_m=150.0, captures=0, imu=False, plans=False)
    b = make_session(seed=11, length_m=150.0, captures=0, imu=False, plans=False)
    c = make_session(seed=12, length_m=150.0, captures=0, imu=False, plans=False)
    assert np.array_equal(a.route.route.heel, b.route.route.heel)
    assert a.truth == b.truth
    assert a.truth["origin"] != c.truth["origin"]


@pytest.mark.parametrize("kw", [{"length_m": 10.0}, {"floor_height_m": 9.0}, {"photo_size": (10, 10)},
                                {"captures": 4}, {"frames": 1}, {"seed": -1}, {"length_m": float("nan")}])
def test_bad_arguments(kw):
    with pytest.raises(InputError):
        make_session(**{"captures": 0, "imu": False, "plans": False, **kw})


def test_parse_size():
    assert parse_size("640x480") == (640, 480)
    with pytest.raises(InputError):
        parse_size("640 by 480")


def test_cli(tmp_path):
    import indoormap.cli.main as cli  # registers every command

    out = tmp_path / "cli"
    rc = cli.main(["simulate", "session", "-o", str(out), "--seed", "2", "--length", "60",
                   "--photo-size", "640x480", "--captures", "0"])
    assert rc == 0
    assert (out / "session.toml").is_file() and (out / "summary.json").is_file()
    assert json.loads((out / "summary.json").read_text())["flights"] == 4
    assert cli.main(["simulate", "session", "-o", str(tmp_path / "bad"), "--photo-size", "big"]) == 2
    assert cli.main(["simulate", "session", "-o", str(tmp_path / "bad"), "--captures", "9"]) == 2
    assert not (tmp_path / "bad").exists()


@pytest.mark.parametrize("n", [14, 18, 21, 22])
def test_no_footfall_on_the_half_storey_riser(n):
    """The dog-leg's first flight is chosen so that the instrumented foot (two risers a stride)
    never stands on riser n/2, where floor(z / H + 1/2) would be a coin flip. (With n/2 even,
    e.g. 16 or 20 risers, the descent from the top passes riser n/2 whatever the split: there
    the 40 % split is kept.)"""
    from indoormap.sim.indoor_route import _half_riser_footfall

    n1 = int(min(max(round(0.4 * n), 2), n - 2))
    chosen = next(c for c in (n1, n1 + 1, n1 - 1) if not _half_riser_footfall(n, c))
    assert abs(chosen - 0.4 * n) <= 1.5
    assert _half_riser_footfall(18, 7)  # the old split of 18 risers: a footfall at riser 9 going up
    assert not _half_riser_footfall(18, 8)
