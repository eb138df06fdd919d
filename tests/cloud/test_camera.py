"""Tests of indoormap.cloud.camera: projection, distortion, presets, camera files, depth noise."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from indoormap.cloud.camera import (
    KINECT_V1_NOISE,
    PRESETS,
    Camera,
    KinectNoise,
    Rig,
    camera,
    camera_preset,
    pair_weights,
    read_camera,
    read_rig,
    rig,
    sigma_z,
)
from indoormap.errors import FormatError, InputError

DATA = Path(__file__).resolve().parents[2] / "../shared/data"
REDWOOD = DATA / "rgbd/redwood_livingroom/camera_primesense.json"


def _pixels_and_depths(cam: Camera, seed: int, n: int = 500):
    """n pixels spread over the whole image (corners included) with depths 0.5-5 m."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(0, cam.width - 1, n)
    v = rng.uniform(0, cam.height - 1, n)
    u[:4], v[:4] = [0, cam.width - 1, 0, cam.width - 1], [0, 0, cam.height - 1, cam.height - 1]
    return u, v, rng.uniform(0.5, 5.0, n)


def test_K_layout():
    cam = Camera(640, 480, 500.0, 510.0, 320.5, 240.25)
    assert np.array_equal(cam.K, [[500.0, 0, 320.5], [0, 510.0, 240.25], [0, 0, 1]])


@pytest.mark.parametrize("name", ["kinect-v1", "tum-fr1", "tum-fr2"])
def test_backproject_then_project_returns_the_pixels(name):
    cam = camera_preset(name)
    u, v, z = _pixels_and_depths(cam, seed=3)
    pts = cam.backproject(u, v, z)
    assert pts.shape == (u.size, 3) and np.allclose(pts[:, 2], z)
    assert np.allclose(cam.project(pts), np.column_stack([u, v]), atol=1e-6)


def test_backproject_without_distortion_is_the_pinhole_formula():
    cam = camera_preset("kinect-v1")
    pts = cam.backproject([319.5, 844.5], [239.5, 239.5], [2.0, 1.0])
    assert np.allclose(pts, [[0, 0, 2.0], [1.0, 0, 1.0]])


def test_project_with_distortion_matches_opencv():
    cam = camera_preset("tum-fr1")
    rng = np.random.default_rng(7)
    rays = np.column_stack([rng.uniform(-0.5, 0.5, (200, 2)), np.ones(200)])
    pts = rays * rng.uniform(0.5, 5, (200, 1))
    ref, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), cam.K, np.array(cam.distortion))
    assert np.allclose(cam.project(pts), ref.reshape(-1, 2), atol=1e-9)
    assert not np.allclose(cam.project(pts), camera_preset("tum-fr3").project(pts), atol=1.0)


def test_undistort_points_inverts_the_distortion_and_agrees_with_opencv():
    cam = camera_preset("tum-fr2")
    u, v, _ = _pixels_and_depths(cam, seed=11)
    uv = np.column_stack([u, v])
    ideal = cam.undistort_points(uv)
    # re-distorting the ideal pixels gives the input back
    pinhole = Camera(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy)
    again = cam.project(pinhole.backproject(ideal[:, 0], ideal[:, 1], np.ones(len(u))))
    assert np.allclose(again, uv, atol=1e-7)
    ref = cv2.undistortPoints(uv.reshape(-1, 1, 2), cam.K, np.array(cam.distortion), P=cam.K)
    assert np.allclose(ideal, ref.reshape(-1, 2), atol=0.05)  # OpenCV's 5 fixed-point steps
    assert np.abs(ideal - uv).max() > 5.0  # the distortion is not negligible at the corners


def test_missing_or_negative_depth_gives_nan_rows_in_place():
    cam = camera_preset("kinect-v1")
    pts = cam.backproject([10, 20, 30, 40, np.nan], [5, 5, 5, 5, 5], [1.0, 0.0, -2.0, np.nan, 1.0])
    assert pts.shape == (5, 3)
    assert np.isfinite(pts[0]).all() and np.isnan(pts[1:]).all()
    assert np.isnan(cam.project([[0.0, 0.0, -1.0]])).all()


def test_scaled_camera_maps_pixel_centres_consistently():
    cam = camera_preset("tum-fr1")
    half = cam.scaled(320, 240)
    assert (half.width, half.height) == (320, 240)
    assert half.fx == pytest.approx(cam.fx / 2)
    assert half.cx == pytest.approx((cam.cx + 0.5) / 2 - 0.5)
    pts = cam.backproject([100.0, 500.0], [50.0, 400.0], [2.0, 3.0])
    full, small = cam.project(pts), half.project(pts)
    assert np.allclose((full + 0.5) / 2 - 0.5, small, atol=1e-9)
    assert half.distortion == cam.distortion


def test_presets_and_unknown_name():
    assert set(PRESETS) == {"kinect-v1", "tum-fr1", "tum-fr2", "tum-fr3"}
    fr1 = camera_preset("tum-fr1")
    assert (fr1.fx, fr1.fy, fr1.cx, fr1.cy) == (517.3, 516.5, 318.6, 255.3)
    assert fr1.distortion == (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)
    assert camera_preset("tum-fr2").distortion[4] == 0.9172
    assert not camera_preset("tum-fr3").has_distortion and camera_preset("tum-fr3").fy == 539.2
    k = camera_preset("kinect-v1")
    assert (k.width, k.height, k.fx, k.fy, k.cx, k.cy) == (640, 480, 525.0, 525.0, 319.5, 239.5)
    with pytest.raises(InputError, match="kinect-v1, tum-fr1, tum-fr2, tum-fr3"):
        camera_preset("kinect-v2")


def _write(tmp_path, data, name="cam.json"):
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


def test_simple_json_camera(tmp_path):
    path = _write(tmp_path, {"fx": 500, "fy": 501, "cx": 320, "cy": 240, "width": 640,
                             "height": 480, "distortion": [0.1, -0.2, 0.001, 0.002]})
    cam = read_camera(path)
    assert (cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height) == (500, 501, 320, 240, 640, 480)
    assert cam.distortion == (0.1, -0.2, 0.001, 0.002, 0.0)
    assert camera(str(path)) == cam and camera("tum-fr3") is PRESETS["tum-fr3"]


def test_open3d_json_is_read_column_major(tmp_path):
    K = np.array([[600.0, 0, 330.0], [0, 610.0, 250.0], [0, 0, 1]])
    path = _write(tmp_path, {"width": 640, "height": 480,
                             "intrinsic_matrix": K.flatten(order="F").tolist()})
    assert np.array_equal(read_camera(path).K, K)
    bad = _write(tmp_path, {"width": 640, "height": 480,
                            "intrinsic_matrix": K.flatten(order="C").tolist()}, "rowmajor.json")
    with pytest.raises(InputError, match="column-major"):
        read_camera(bad)


@pytest.mark.skipif(not REDWOOD.is_file(), reason="real data folder ../shared/data is absent")
def test_redwood_primesense_file_is_the_kinect_camera():
    cam = read_camera(REDWOOD)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (525.0, 525.0, 319.5, 239.5)
    assert (cam.width, cam.height) == (640, 480) and not cam.has_distortion
    assert np.array_equal(cam.K, camera_preset("kinect-v1").K)


@pytest.mark.parametrize("data, key", [
    ({"fy": 500, "cx": 320, "cy": 240, "width": 640, "height": 480}, "fx"),
    ({"fx": -500, "fy": 500, "cx": 320, "cy": 240, "width": 640, "height": 480}, "fx"),
    ({"fx": 500, "fy": 500, "cx": 320, "cy": 240, "width": 640}, "height"),
    ({"fx": 500, "fy": 500, "cx": 0, "cy": 240, "width": 640, "height": 480}, "cx"),
    ({"fx": 500, "fy": "x", "cx": 320, "cy": 240, "width": 640, "height": 480}, "fy"),
    ({"fx": 500, "fy": 500, "cx": 320, "cy": 240, "width": 640.5, "height": 480}, "width"),
    ({"width": 640, "height": 480, "intrinsic_matrix": [-525, 0, 0, 0, 525, 0, 319.5, 239.5, 1]},
     "intrinsic_matrix"),
    ({"width": 640, "height": 480, "intrinsic_matrix": [525, 0, 0]}, "intrinsic_matrix"),
])
def test_bad_camera_file_names_the_file_and_the_key(tmp_path, data, key):
    path = _write(tmp_path, data)
    with pytest.raises(InputError) as err:
        read_camera(path)
    text = str(err.value)
    assert "\n" not in text and str(path) in text and f"'{key}'" in text


def test_not_json_and_missing_file(tmp_path):
    with pytest.raises(FormatError, match="not a JSON"):
        read_camera(_write(tmp_path, "fx: 525\n"))
    with pytest.raises(FormatError, match="JSON object"):
        read_camera(_write(tmp_path, "[1, 2]", "list.json"))
    with pytest.raises(InputError, match="neither a preset"):
        camera(tmp_path / "absent.json")


def test_sigma_z_grows_quadratically_with_the_hand_computed_value():
    z = np.array([0.5, 1.0, 2.0, 4.0])
    s = sigma_z(z)
    assert np.allclose(s[1:] / s[:-1], 4.0)
    # (m/(f b)) z^2 sigma_d = 2.85e-3 1/m * (2 m)^2 * 0.5 = 5.7 mm
    assert s[2] == pytest.approx(2.85e-3 * 4 * 0.5) and s[2] == pytest.approx(0.0057)
    # the paper's order of magnitude: a few mm at 1 m, about 4 cm at 5 m
    assert 1e-3 < sigma_z(1.0) < 3e-3 and 0.03 < sigma_z(5.0) < 0.045
    assert np.isnan(sigma_z([0.0, -1.0])).all()
    assert KinectNoise(m_over_fb=5.7e-3).sigma_z(2.0) == pytest.approx(2 * s[2])


def test_pair_weights_symmetry_value_and_missing_depth():
    rng = np.random.default_rng(5)
    z1, z2 = rng.uniform(0.5, 5, 100), rng.uniform(0.5, 5, 100)
    assert np.array_equal(pair_weights(z1, z2), pair_weights(z2, z1))
    assert pair_weights(2.0, 2.0) == pytest.approx(1 / (2 * 0.0057**2))  # 15389.4 1/m^2
    assert KINECT_V1_NOISE.pair_weights(1.0, 1.0) > KINECT_V1_NOISE.pair_weights(1.0, 3.0)
    w = pair_weights([1.0, 0.0, 2.0], [1.0, 1.0, np.nan])
    assert w[0] > 0 and w[1] == 0 and w[2] == 0


# --- rigs ------------------------------------------------------------------------------------

def _rig_file(tmp_path, **depth_changes):
    a = np.radians(2.0)
    R = [[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]]
    depth = {"width": 640, "height": 480, "fx": 580.0, "fy": 581.0, "cx": 314.5, "cy": 242.0,
             "rotation": np.ravel(R).tolist(), "translation": [-0.025, 0.001, 0.0],
             "distortion": [-0.1, 0.02, 0.0, 0.0]}
    depth.update(depth_changes)
    depth = {k: v for k, v in depth.items() if v is not None}
    data = {"fx": 525.0, "fy": 525.0, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480,
            "depth": depth}
    return _write(tmp_path, data, "rig.json"), np.array(R)


def test_rig_file_with_a_depth_camera(tmp_path):
    path, R = _rig_file(tmp_path)
    r = rig(path)
    assert not r.registered and r == read_rig(path)
    assert np.allclose(r.rotation, R) and r.rotation.shape == (3, 3)
    assert np.array_equal(r.translation, [-0.025, 0.001, 0.0])
    assert (r.depth.fx, r.depth.fy, r.depth.cx, r.depth.cy) == (580.0, 581.0, 314.5, 242.0)
    assert r.depth.distortion == (-0.1, 0.02, 0.0, 0.0, 0.0) and r.depth_camera is r.depth
    T = r.T
    X = np.array([0.3, -0.2, 2.0])
    assert np.allclose(T[:3, :3] @ X + T[:3, 3], R @ X + [-0.025, 0.001, 0.0])
    # the colour part is still a plain camera file
    assert read_camera(path) == r.color and r.color.K[0, 0] == 525.0


def test_registered_rigs_from_presets_cameras_and_plain_files(tmp_path):
    r = rig("tum-fr1")
    assert r.registered and r.color is PRESETS["tum-fr1"] and r.depth_camera is r.color
    assert np.array_equal(r.rotation, np.eye(3)) and np.array_equal(r.translation, np.zeros(3))
    plain = _write(tmp_path, {"fx": 500, "fy": 501, "cx": 320, "cy": 240, "width": 640,
                              "height": 480})
    assert rig(plain).registered and rig(plain).color == read_camera(plain)
    cam = camera_preset("kinect-v1")
    assert rig(cam) == Rig(cam) and rig(Rig(cam)) == Rig(cam)
    nested = Rig(cam, cam, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], [0.1, 0, 0])
    assert nested.R == (0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    with pytest.raises(InputError, match="neither a preset"):
        rig(tmp_path / "absent.json")


@pytest.mark.parametrize("changes, key, message", [
    ({"rotation": [1, 0, 0, 0, 1, 0, 0, 0, 1.01]}, "depth.rotation", "not a rotation"),
    ({"rotation": [1, 0, 0, 0, 1, 0, 0, 0, -1]}, "depth.rotation", "det"),  # a reflection
    ({"rotation": [1, 0, 0, 0, 1, 0, 0, 0]}, "depth.rotation", "9 numbers"),
    ({"rotation": [1, 0, 0, 0, 1, 0, 0, 0, "x"]}, "depth.rotation", "finite"),
    ({"rotation": None}, "depth.rotation", "missing"),
    ({"translation": None}, "depth.translation", "missing"),
    ({"translation": [0.0, float("nan"), 0.0]}, "depth.translation", "finite"),
    ({"fx": None}, "depth.fx", "missing"),
    ({"height": -480}, "depth.height", "positive"),
    ({"distortion": [0.1]}, "depth.distortion", "4 or 5"),
])
def test_bad_rig_file_names_the_file_and_the_key(tmp_path, changes, key, message):
    path, _ = _rig_file(tmp_path, **changes)
    with pytest.raises(InputError, match=message) as err:
        rig(path)
    text = str(err.value)
    assert "\n" not in text and str(path) in text and f"'{key}'" in text


def test_rig_constructor_checks_the_rotation():
    cam = camera_preset("kinect-v1")
    with pytest.raises(InputError, match="not a rotation"):
        Rig(cam, cam, np.diag([1.0, 1.0, 1.001]).tolist())
    with pytest.raises(InputError, match="3x3"):
        Rig(cam, cam, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0))
