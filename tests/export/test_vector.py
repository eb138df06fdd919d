"""The session's vector layers (:mod:`indoormap.export.vector`) on the two-floor office of
``scene.py``: layer contents against the scene, RFC 7946 GeoJSON (WGS 84 near Stuttgart, CCW
rings, no ``crs``, every feature with ``floor``, 3-D tracks), GeoPackage round trip."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import LinearRing, shape

sys.path.insert(0, str(Path(__file__).resolve().parent))
import scene  # noqa: E402

from indoormap.export import vector  # noqa: E402
from indoormap.export.gpkg import read_layers  # noqa: E402
from indoormap.geo import transform_points  # noqa: E402
from indoormap.model.results import SessionResult  # noqa: E402


@pytest.fixture(scope="module")
def result():
    return scene.session_result(seed=0)


def test_layers_match_the_scene(result):
    lay = vector.layers(result)
    m = result.model
    assert list(lay) == list(vector.LAYERS)
    assert len(lay["rooms"]) == sum(len(f.rooms) for f in m.floors) == 12
    assert len(lay["walls"]) == 28 and len(lay["doors"]) == 10 and len(lay["stairs"]) == 2
    assert len(lay["symbols"]) == 2
    # steps: one per footfall, CRS = local + origin, raw_x/raw_y from xyz_raw
    s = result.steps
    assert len(lay["steps"]) == s.n
    xy = np.array([f["geometry"]["coordinates"] for f in lay["steps"]])
    np.testing.assert_allclose(xy, s.xyz[:, :2] + np.array(scene.ORIGIN[:2]), atol=1e-9)
    raw = np.array([[f["properties"]["raw_x"], f["properties"]["raw_y"]] for f in lay["steps"]])
    np.testing.assert_allclose(raw, s.xyz_raw[:, :2] + np.array(scene.ORIGIN[:2]), atol=1e-9)
    p0 = lay["steps"][0]["properties"]
    assert p0["heading"] is None and p0["step"] == 0 and p0["room"] == "Corridor 0"
    assert [f["properties"]["floor"] for f in lay["steps"]] == s.floor.tolist()
    assert sum(f["properties"]["stair"] for f in lay["steps"]) == int(s.stair.sum()) > 0
    # track: one piece per floor, 3-D, contiguous (shared boundary sample), z = local height
    tr = lay["track"]
    assert [f["properties"]["floor"] for f in tr] == [0, 1]
    assert all(f["properties"]["matched"] is True for f in tr)
    assert [f["properties"]["matched"] for f in lay["track_raw"]] == [False, False]
    c0, c1 = (np.array(f["geometry"]["coordinates"]) for f in tr)
    assert c0.shape[1] == 3
    np.testing.assert_array_equal(c0[-1], c1[0])
    assert tr[0]["properties"]["t_end"] == tr[1]["properties"]["t_start"]
    # thinned to a 1 cm Douglas-Peucker: every full-rate sample within 1 cm of the line
    props = [f["properties"]["samples"] for f in tr]
    assert props[0] + props[1] - 1 == len(result.track.t) and len(c0) + len(c1) < len(result.track.t)
    from shapely.geometry import LineString, Point
    full = result.track.xyz[:, :2] + np.array(scene.ORIGIN[:2])
    line = LineString(np.vstack([c0[:, :2], c1[1:, :2]]))
    assert max(line.distance(Point(*p)) for p in full) <= vector.TRACK_TOLERANCE_M + 1e-9
    np.testing.assert_allclose(c1[-1], result.track.xyz[-1] + np.array([*scene.ORIGIN[:2], 0.0]), atol=1e-9)
    assert 0.0 < c0[-1, 2] < 3.0  # the floor changes half-way up the stairs
    # captures: first camera position, figures
    cap = lay["captures"]
    assert [f["properties"]["name"] for f in cap] == ["room_001", "room_104"]
    assert [f["properties"]["floor"] for f in cap] == [0, 1]
    assert [f["properties"]["points"] for f in cap] == [3000, 2400]
    assert cap[1]["properties"]["flagged"] is True and cap[1]["properties"]["breaks"] == 1
    np.testing.assert_allclose(cap[0]["geometry"]["coordinates"],
                               result.captures[0].position[:2] + np.array(scene.ORIGIN[:2]))
    for name, fs in lay.items():
        for f in fs:
            assert isinstance(f["properties"]["floor"], int), (name, f["properties"])


def _ccw(ring) -> bool:
    return LinearRing(ring).is_ccw


def test_geojson_is_rfc7946(result, tmp_path):
    path = tmp_path / "session.geojson"
    vector.write_model_geojson(path, result)
    doc = json.loads(path.read_text())
    assert doc["type"] == "FeatureCollection" and "crs" not in doc
    lon0, lat0, lon1, lat1 = doc["bbox"]
    assert 9.15 < lon0 < lon1 < 9.20 and 48.74 < lat0 < lat1 < 48.79
    n = {name: len(v) for name, v in vector.layers(result).items()}
    got: dict[str, int] = {}
    for f in doc["features"]:
        p = f["properties"]
        got[p["layer"]] = got.get(p["layer"], 0) + 1
        assert "floor" in p
        g = f["geometry"]
        if g["type"] == "Polygon":
            assert _ccw(g["coordinates"][0]), p
    assert got == {k: v for k, v in n.items() if v}
    # a room corner transforms exactly; tracks keep their height
    room = next(f for f in doc["features"] if f["properties"]["layer"] == "rooms")
    corners = np.array(shape(room["geometry"]).exterior.coords)
    src = np.array(result.model.floors[0].rooms[0].polygon.exterior.coords) + np.array(scene.ORIGIN[:2])
    ll = transform_points(src, scene.CRS, "EPSG:4326")
    d = np.abs(corners[:, None, :] - ll[None, :, :]).sum(axis=2).min(axis=1)
    assert d.max() < 1e-8
    tr = [f for f in doc["features"] if f["properties"]["layer"] == "track"]
    z = np.array([c[2] for f in tr for c in f["geometry"]["coordinates"]])
    assert z.min() == 0.0 and z.max() == pytest.approx(3.0)


def test_gpkg_round_trip(result, tmp_path):
    path = vector.write_model_gpkg(tmp_path / "session.gpkg", result)
    back = read_layers(path)
    lay = vector.layers(result)
    assert set(back) == set(lay)
    for name, fs in lay.items():
        geoms, props, crs = back[name]
        assert crs.to_epsg() == 25832, name
        assert len(geoms) == len(fs), name
        for g, f in zip(geoms, fs):
            a = np.array(shape(f["geometry"]).coords if f["geometry"]["type"] != "Polygon"
                         else shape(f["geometry"]).exterior.coords)
            b = np.array(g.coords if g.geom_type != "Polygon" else g.exterior.coords)
            np.testing.assert_allclose(b, a, atol=1e-6, err_msg=name)
    steps = back["steps"][1]
    assert [p["floor"] for p in steps] == result.steps.floor.tolist()
    assert np.isnan(steps[0]["heading"]) and steps[5]["stride"] == pytest.approx(result.steps.stride[5])
    assert back["track"][0][0].has_z


def test_empty_session_writes_empty_layers(result, tmp_path):
    bare = SessionResult(model=result.model)
    lay = vector.layers(bare)
    assert lay["track"] == lay["steps"] == lay["captures"] == []
    back = read_layers(vector.write_model_gpkg(tmp_path / "bare.gpkg", bare))
    assert set(back) == set(vector.LAYERS)
    assert len(back["steps"][0]) == 0 and len(back["rooms"][0]) == 12
    doc = vector.write_model_geojson(tmp_path / "bare.geojson", bare)
    assert {f["properties"]["layer"] for f in doc["features"]} == {"rooms", "walls", "doors", "stairs",
                                                                    "symbols", "outline"}
