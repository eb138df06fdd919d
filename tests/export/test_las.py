"""LAZ of the capture clouds (:mod:`indoormap.export.las`) read back with laspy: CRS
coordinates within 1 mm, 16-bit colours, counts, point source ids, the CRS of the model."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import scene  # noqa: E402

from indoormap.errors import InputError  # noqa: E402
from indoormap.export.las import write_laz, write_session_laz  # noqa: E402
from indoormap.geo import check_crs  # noqa: E402
from indoormap.model.results import SessionResult  # noqa: E402

laspy = pytest.importorskip("laspy")


@pytest.fixture(scope="module")
def result():
    return scene.session_result(seed=0)


def test_session_laz_round_trip(result, tmp_path):
    path = write_session_laz(tmp_path / "clouds.laz", result)
    las = laspy.read(path)
    h = las.header
    assert (h.version.major, h.version.minor) == (1, 4) and h.point_format.id == 7
    with laspy.open(path) as fh:
        assert fh.header.are_points_compressed
    np.testing.assert_allclose(h.scales, 0.001)
    assert h.parse_crs() == check_crs(result.model.crs) and h.parse_crs().to_epsg() == 25832
    pts = np.concatenate([c.points for c in result.captures]) + np.array(scene.ORIGIN)
    assert h.point_count == len(las.x) == len(pts) == 5400
    got = np.stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)], axis=1)
    err = np.abs(got - pts).max()
    assert err <= 0.0005 + 1e-9, err  # half the 1 mm scale
    assert np.all(np.abs(h.offsets - pts.min(axis=0)) < 1.0)  # offsets near the data
    cols = np.concatenate([c.colors for c in result.captures]).astype(np.float64)
    rgb = np.stack([las.red, las.green, las.blue], axis=1).astype(np.float64)
    np.testing.assert_allclose(rgb / 65535.0, cols, atol=0.5 / 65535 + 1e-6)
    sid = np.asarray(las.point_source_id)
    assert (sid[:3000] == 1).all() and (sid[3000:] == 2).all()
    np.testing.assert_allclose(np.unique(las.gps_time), [3.0, 50.0])
    vlr = next(v for v in h.vlrs if v.user_id == "indoormap")
    idx = json.loads(vlr.record_data)
    assert [(d["point_source_id"], d["name"], d["points"], d["flagged"]) for d in idx] == \
        [(1, "room_001", 3000, False), (2, "room_104", 2400, True)]


def test_write_laz_bytes_colours_and_classification(tmp_path):
    rng = np.random.default_rng(3)
    p = rng.uniform(-5, 5, (500, 3))
    c = rng.integers(0, 256, (500, 3))
    path = write_laz(tmp_path / "a.laz", p, c, "EPSG:25832", (513000.0, 5402000.0, 250.0), classification=6)
    las = laspy.read(path)
    np.testing.assert_array_equal(np.asarray(las.red), c[:, 0] * 257)
    assert (np.asarray(las.classification) == 6).all()
    np.testing.assert_allclose(np.asarray(las.z), p[:, 2] + 250.0, atol=0.0005 + 1e-9)


def test_no_captures_is_an_input_error(result, tmp_path):
    with pytest.raises(InputError, match="no RGB-D capture points"):
        write_session_laz(tmp_path / "none.laz", SessionResult(model=result.model))
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(InputError, match="not finite"):
        write_laz(tmp_path / "bad.laz", np.array([[0.0, np.nan, 0.0]]), None, "EPSG:25832", (0, 0, 0))
    assert list(tmp_path.iterdir()) == []
