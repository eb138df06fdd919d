"""session.toml: the schema, and one test per bad input the reader refuses."""

from __future__ import annotations

import numpy as np
import pytest

from indoormap.errors import InputError
from indoormap.fusion.session import check_capture_times, read_session

GOOD = """
name = "test building"
[building]
crs = "EPSG:25832"
footprint = "footprint.geojson"
floor_height_m = 3.2
[imu]
file = "imu.csv"
floor-height = 3.2
loop = false
[[plan]]
file = "plan_0.jpg"
floor = 0
[[plan]]
file = "plan_1.jpg"
floor = 1
plan_azimuth = 120.0
[[rgbd]]
folder = "rgbd/room_1"
camera = "kinect-v1"
camera_height_m = 1.4
"""


def _png(path):
    import cv2

    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.zeros((4, 4, 3), np.uint8))


def _session(tmp_path, text=GOOD, stamps=(10.0, 10.033, 10.067)):
    (tmp_path / "session.toml").write_text(text)
    (tmp_path / "footprint.geojson").write_text("{}")
    (tmp_path / "imu.csv").write_text("t,ax,ay,az,gx,gy,gz\n")
    for n in ("plan_0.jpg", "plan_1.jpg"):
        (tmp_path / n).write_bytes(b"x")
    room = tmp_path / "rgbd" / "room_1"
    lines = []
    import cv2

    (room / "depth").mkdir(parents=True, exist_ok=True)
    for t in stamps:
        _png(room / "rgb" / f"{t:.6f}.png")
        cv2.imwrite(str(room / "depth" / f"{t:.6f}.png"), np.full((4, 4), 5000, np.uint16))
        lines.append(t)
    (room / "rgb.txt").write_text("".join(f"{t:.6f} rgb/{t:.6f}.png\n" for t in lines))
    (room / "depth.txt").write_text("".join(f"{t:.6f} depth/{t:.6f}.png\n" for t in lines))
    return tmp_path


def test_good_session_is_read(tmp_path):
    s = read_session(_session(tmp_path))
    assert s.crs == "EPSG:25832" and s.floor_height_m == 3.2 and s.name == "test building"
    assert [p.floor for p in s.plans] == [0, 1] and s.plans[1].plan_azimuth == 120.0
    assert s.imu_options == {"floor_height": 3.2, "loop": False}
    assert s.rgbd[0].name == "room_1" and s.rgbd[0].camera_height_m == 1.4
    assert check_capture_times(s, 0.0, 100.0) == {"room_1": (10.0, 10.067)}


@pytest.mark.parametrize("edit,where,words", [
    (lambda t: t.replace('file = "imu.csv"', 'file = "nope.csv"'), "[imu].file", "not found"),
    (lambda t: t.replace('floor_height_m = 3.2', 'floor_height_m = 3.2\ncolour = "red"'), "[building].colour",
     "unknown key"),
    (lambda t: t.replace('loop = false', 'loop = false\nspeed = 3'), "[imu].speed", "unknown key"),
    (lambda t: t.replace('"EPSG:25832"', '"EPSG:999999"'), "[building].crs", "unknown CRS"),
    (lambda t: t.replace('"EPSG:25832"', '"EPSG:4326"'), "[building].crs", "not a projected CRS"),
    (lambda t: t.replace('floor = 1', 'floor = 0'), "[[plan]]", "two plans for floor 0"),
    (lambda t: t.replace('camera_height_m = 1.4', 'camera_height_m = 14'), "[[rgbd]] #1.camera_height_m",
     "outside"),
    (lambda t: t.replace('camera = "kinect-v1"', 'camera = "kinect-v9"'), "[[rgbd]] #1.camera", "neither a preset"),
    (lambda t: t.replace('folder = "rgbd/room_1"', 'folder = "rgbd/room_2"'), "[[rgbd]] #1.folder", "not found"),
    (lambda t: t.replace('[imu]\nfile = "imu.csv"', '[imu]\nfile = 3'), "[imu].file", "non-empty string"),
    (lambda t: t.replace('loop = false', 'loop = "yes"'), "[imu].loop", "true or false"),
    (lambda t: t.replace('footprint = "footprint.geojson"\n', ''), "[building].footprint", "footprint or control"),
    (lambda t: t + "\n[[plan]]\nfile = \"plan_0.jpg\"\nfloor = 1.5\n", "[[plan]] #3.floor", "integer"),
])
def test_bad_session_names_the_key(tmp_path, edit, where, words):
    _session(tmp_path)
    (tmp_path / "session.toml").write_text(edit(GOOD))
    with pytest.raises(InputError) as ei:
        read_session(tmp_path)
    msg = str(ei.value)
    assert "session.toml" in msg and where in msg and words in msg, msg


def test_not_toml_and_missing_file(tmp_path):
    with pytest.raises(InputError, match="no session.toml"):
        read_session(tmp_path)
    (tmp_path / "session.toml").write_text("[building\ncrs=")
    with pytest.raises(InputError, match="not valid TOML"):
        read_session(tmp_path)
    with pytest.raises(InputError, match="session folder not found"):
        read_session(tmp_path / "nope")


def test_capture_outside_the_imu_recording(tmp_path):
    s = read_session(_session(tmp_path, stamps=(250.0, 250.033)))
    with pytest.raises(InputError) as ei:
        check_capture_times(s, 0.0, 200.0)
    msg = str(ei.value)
    assert "room_1" in msg and "outside the IMU recording" in msg and "[[rgbd]] #1" in msg
