"""KMZ of the two-floor office (:mod:`indoormap.export.kml`), read back with zipfile and
ElementTree: a folder per floor with its rooms, walls, doors and symbols at the floor's
altitude, coordinates equal to the pyproj transform of the model, the tracks and captures."""

from __future__ import annotations

import sys
import zipfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import scene  # noqa: E402

from indoormap.export.kml import KmlConfig, floor_altitude, write_kmz  # noqa: E402
from indoormap.geo import transform_points  # noqa: E402

NS = {"k": "http://www.opengis.net/kml/2.2"}


def _coords(el) -> np.ndarray:
    txt = el.find(".//k:coordinates", NS).text.split()
    return np.array([[float(v) for v in c.split(",")] for c in txt])


def _sub(folder, name):
    return next(f for f in folder.findall("k:Folder", NS) if f.findtext("k:name", namespaces=NS) == name)


@pytest.fixture(scope="module")
def doc(tmp_path_factory):
    result = scene.session_result(seed=0)
    path = write_kmz(tmp_path_factory.mktemp("kml") / "session.kmz", result)
    with zipfile.ZipFile(path) as z:
        assert z.namelist() == ["doc.kml"]
        root = ET.fromstring(z.read("doc.kml"))
    return result, root.find("k:Document", NS)


def test_floor_folders(doc):
    result, d = doc
    m = result.model
    floors = {f.findtext("k:name", namespaces=NS): f for f in d.findall("k:Folder", NS)}
    assert set(floors) == {"Floor 0", "Floor 1", "Track", "Captures"}
    for f in m.floors:
        fol = floors[f"Floor {f.level}"]
        alt = scene.ORIGIN[2] + f.z_m + 0.05
        assert floor_altitude(result, f.level) == pytest.approx(alt)
        rooms = _sub(fol, "Rooms").findall("k:Placemark", NS)
        assert [p.findtext("k:name", namespaces=NS) for p in rooms] == [r.name for r in f.rooms]
        assert len(_sub(fol, "Walls").findall("k:Placemark", NS)) == len(f.walls) == 14
        assert len(_sub(fol, "Doors").findall("k:Placemark", NS)) == len(f.doors) == 5
        n_sym = len(f.symbols) + (f.you_are_here is not None)
        assert len(_sub(fol, "Symbols").findall("k:Placemark", NS)) == n_sym
        assert len(fol.findall(".//k:Polygon", NS)) == len(f.rooms) == 6
        for pm, room in zip(rooms, f.rooms):
            poly = pm.find("k:Polygon", NS)
            assert poly.findtext("k:altitudeMode", namespaces=NS) == "relativeToGround"
            assert poly.findtext("k:extrude", namespaces=NS) == "0"
            c = _coords(poly)
            np.testing.assert_allclose(c[:, 2], alt, atol=1e-9)
            ll = transform_points(np.asarray(room.polygon.exterior.coords) + np.array(scene.ORIGIN[:2]),
                                  scene.CRS, "EPSG:4326")
            # same ring (perhaps from another start / direction): every vertex within 1e-7 deg
            dist = np.abs(c[:, None, :2] - ll[None, :, :]).max(axis=2).min(axis=1)
            assert dist.max() < 1e-7
        for pm in _sub(fol, "Walls").findall("k:Placemark", NS):
            np.testing.assert_allclose(_coords(pm)[:, 2], alt, atol=1e-9)
    # room fill colours differ by space; "you are here" has its own style
    f0 = floors["Floor 0"]
    styles = {p.findtext("k:name", namespaces=NS): p.findtext("k:styleUrl", namespaces=NS)
              for p in f0.findall(".//k:Placemark", NS)}
    assert len({styles["0.01"], styles["Corridor 0"], styles["Stair 0"]}) == 3
    assert styles["0.01"] == styles["0.02"]
    assert styles["you are here"] != styles["fire_equipment F001"]
    yah = next(p for p in f0.findall(".//k:Placemark", NS) if p.findtext("k:name", namespaces=NS) == "you are here")
    ll = transform_points(np.array([[2.0, 5.0]]) + np.array(scene.ORIGIN[:2]), scene.CRS, "EPSG:4326")
    np.testing.assert_allclose(_coords(yah)[0, :2], ll[0], atol=1e-7)


def test_track_and_captures(doc):
    result, d = doc
    tf = next(f for f in d.findall("k:Folder", NS) if f.findtext("k:name", namespaces=NS) == "Track")
    lines = {p.findtext("k:name", namespaces=NS): p for p in tf.findall("k:Placemark", NS)}
    assert set(lines) == {"matched track, floor 0", "matched track, floor 1", "raw track, floor 0",
                          "raw track, floor 1"}
    assert lines["matched track, floor 0"].findtext("k:styleUrl", namespaces=NS) != \
        lines["raw track, floor 0"].findtext("k:styleUrl", namespaces=NS)
    c = np.concatenate([_coords(lines["matched track, floor 0"]), _coords(lines["matched track, floor 1"])[1:]])
    tr = result.track
    assert len(c) == len(tr.t)
    np.testing.assert_allclose(c[:, 2], scene.ORIGIN[2] + tr.xyz[:, 2] + 0.05, atol=1e-9)
    ll = transform_points(tr.xyz[:, :2] + np.array(scene.ORIGIN[:2]), scene.CRS, "EPSG:4326")
    np.testing.assert_allclose(c[:, :2], ll, atol=1e-7)
    cf = next(f for f in d.findall("k:Folder", NS) if f.findtext("k:name", namespaces=NS) == "Captures")
    caps = cf.findall("k:Placemark", NS)
    assert [p.findtext("k:name", namespaces=NS) for p in caps] == ["room_001", "room_104"]
    assert caps[0].findtext("k:styleUrl", namespaces=NS) != caps[1].findtext("k:styleUrl", namespaces=NS)
    assert "flagged" in caps[1].findtext("k:description", namespaces=NS)
    np.testing.assert_allclose(_coords(caps[1])[0, 2], scene.ORIGIN[2] + result.captures[1].position[2])


def test_without_origin_height(tmp_path):
    result = scene.session_result(seed=1)
    path = write_kmz(tmp_path / "s.kmz", result, KmlConfig(add_origin_height=False, lift_m=0.0))
    with zipfile.ZipFile(path) as z:
        d = ET.fromstring(z.read("doc.kml")).find("k:Document", NS)
    alts = {f.findtext("k:name", namespaces=NS): np.unique(np.concatenate(
        [_coords(p)[:, 2] for p in f.findall(".//k:Polygon", NS)])) for f in d.findall("k:Folder", NS)[:2]}
    assert alts["Floor 0"].tolist() == [0.0] and alts["Floor 1"].tolist() == [3.0]
