"""Tests of indoormap.cloud.correspond: depth look-up and the epipolar search, on scenes rendered
analytically (ray-plane and ray-box intersection) in this file."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from indoormap.cloud.camera import KINECT_V1_NOISE, Camera, Rig, camera_preset
from indoormap.cloud.correspond import points_3d, points_epipolar, points_registered
from indoormap.cloud.features import detect, match
from indoormap.config import CorrespondConfig, FeatureConfig

REDWOOD = Path(__file__).resolve().parents[2] / "../shared/data/rgbd/redwood_livingroom"
CFG = CorrespondConfig()


# --- a tiny ray caster ----------------------------------------------------------------------

def _plane(normal, point):
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    return ("plane", n, float(n @ np.asarray(point, float)))


def _box(lo, hi):
    return ("box", np.asarray(lo, float), np.asarray(hi, float))


def _cast(origin, dirs, scene):
    """Parameter s (N,) of the nearest hit of rays origin + s dirs (dirs with camera z = 1, so s
    is the camera depth) with the scene (planes n.X = d, axis-aligned boxes); inf when none."""
    s = np.full(len(dirs), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for kind, a, b in scene:
            if kind == "plane":
                hit = (b - origin @ a) / (dirs @ a)
            else:
                t1, t2 = (a - origin) / dirs, (b - origin) / dirs
                near = np.nanmax(np.minimum(t1, t2), axis=1)
                far = np.nanmin(np.maximum(t1, t2), axis=1)
                hit = np.where((far >= near) & (far > 0), near, np.inf)
            s = np.where((hit > 0) & (hit < s), hit, s)
    return s


def _render_depth(cam: Camera, R, t, scene) -> np.ndarray:
    """Depth image (metres, float32, 0 = nothing hit) of a camera with X_world = R X_cam + t."""
    v, u = np.mgrid[0:cam.height, 0:cam.width].astype(float)
    rays = cam.backproject(u.ravel(), v.ravel(), np.ones(u.size))  # camera frame, z = 1
    s = _cast(np.asarray(t, float), rays @ np.asarray(R, float).T, scene)
    return np.where(np.isfinite(s), s, 0.0).reshape(cam.height, cam.width).astype(np.float32)


def _truth(cam: Camera, uv, scene):
    """True colour-frame points of the keypoints uv (colour camera at the world origin)."""
    rays = cam.backproject(uv[:, 0], uv[:, 1], np.ones(len(uv)))
    return rays * _cast(np.zeros(3), rays, scene)[:, None]


def _keypoints(cam: Camera, n: int, seed: int, margin: float = 20.0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(margin, cam.width - 1 - margin, n),
                            rng.uniform(margin, cam.height - 1 - margin, n)])


SLANTED = [_plane([0.35, -0.25, -1.0], [0.0, 0.0, 2.2])]
BOX_ROOM = [_plane([0, 0, -1.0], [0, 0, 3.2]), _box([-0.45, -0.35, 1.6], [0.35, 0.3, 2.1])]


def _in_view(rig: Rig, X) -> np.ndarray:
    """Points X (colour frame) whose depth pixel and its 3 x 3 neighbours are in the depth image."""
    uv = rig.depth.project((X - rig.translation) @ rig.rotation)
    c, r = np.floor(uv[:, 0] + 0.5), np.floor(uv[:, 1] + 0.5)
    return (c >= 1) & (c <= rig.depth.width - 2) & (r >= 1) & (r <= rig.depth.height - 2)


def _unregistered_rig(shift=-0.025, angle_deg=1.0) -> Rig:
    """Kinect-like rig: depth camera f = 580 (640 x 480), ``shift`` m along x of the colour
    camera (negative: to its left), turned ``angle_deg`` about y; colour: kinect-v1 (f = 525)."""
    a = np.radians(angle_deg)
    R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    depth = Camera(640, 480, 580.0, 580.0, 314.5, 242.5, name="ir")
    return Rig(camera_preset("kinect-v1"), depth, R, (shift, 0.004, -0.002))


# --- registered depth -----------------------------------------------------------------------

def test_registered_plane_at_2m_is_exact():
    cam = camera_preset("kinect-v1")
    depth = np.full((480, 640), 2.0, np.float32)
    uv = _keypoints(cam, 300, seed=1, margin=1.0)
    X, z = points_registered(uv, depth, cam, CFG)
    truth = np.column_stack([(uv[:, 0] - cam.cx) / cam.fx * 2, (uv[:, 1] - cam.cy) / cam.fy * 2,
                             np.full(len(uv), 2.0)])
    assert np.isfinite(X).all() and np.abs(X - truth).max() < 1e-9 and np.all(z == 2.0)


def test_registered_range_missing_and_outside_are_rejected_in_place():
    cam = camera_preset("kinect-v1")
    depth = np.full((480, 640), 2.0, np.float32)
    depth[100:140, 100:140] = 0.3  # too near
    depth[100:140, 300:340] = 6.0  # too far
    depth[300:340, 100:140] = 0.0  # missing
    depth[300:340, 300:340] = np.nan  # missing
    uv = np.array([[120, 120], [320, 120], [120, 320], [320, 320], [500, 400], [-3, 200],
                   [200, 479.6], [np.nan, 10], [639.4, 0.2]], float)
    X, z = points_registered(uv, depth, cam, CFG)
    assert X.shape == (9, 3) and z.shape == (9,)
    valid = np.isfinite(z)
    assert valid.tolist() == [False, False, False, False, True, False, False, False, False]
    assert np.isnan(X[~valid]).all() and np.isfinite(X[valid]).all()
    # the range bounds come from the configuration
    wide = CorrespondConfig(min_depth_m=0.2, max_depth_m=8.0)
    assert np.isfinite(points_registered(uv[:2], depth, cam, wide)[1]).all()


def test_registered_depth_step_is_an_edge_but_a_small_one_is_not():
    cam = camera_preset("kinect-v1")
    depth = np.full((480, 640), 2.0, np.float32)
    depth[:, 320:] = 2.5  # 50 cm step at column 320
    depth[:, 100:] += np.float32(0.01)  # a 1 cm step at column 100: well within 3 sigma + 2 cm
    uv = np.array([[319.2, 200], [320.4, 200], [318.4, 200], [321.6, 200], [99.6, 200],
                   [100.4, 200], [250, 200], [400, 200]])
    _, z = points_registered(uv, depth, cam, CFG)
    assert np.isnan(z[:2]).all()  # neighbourhood straddles the step
    assert np.isfinite(z[2:]).all()
    assert z[2] == pytest.approx(2.01) and z[3] == pytest.approx(2.51)
    # sigma_Z grows with depth: the same 8 cm step passes at 4.6 m but not at 1 m
    for base, expect in [(1.0, False), (4.6, True)]:
        d = np.full((480, 640), base, np.float32)
        d[:, 320:] += np.float32(0.08)
        assert np.isfinite(points_registered([[320.0, 100.0]], d, cam, CFG)[1][0]) == expect


def test_registered_distortion_back_projects_through_the_undistorted_pixel():
    cam = camera_preset("tum-fr1")
    depth = np.full((480, 640), 2.0, np.float32)
    uv = np.array([[30.0, 25.0], [600.0, 450.0], [320.0, 240.0], [15.0, 400.0]])
    X, z = points_registered(uv, depth, cam, CFG)
    ideal = cv2.undistortPoints(uv.reshape(-1, 1, 2), cam.K, np.array(cam.distortion),
                                P=cam.K).reshape(-1, 2)
    through = np.column_stack([cam.fx * X[:, 0] / z + cam.cx, cam.fy * X[:, 1] / z + cam.cy])
    assert np.allclose(through, ideal, atol=0.05)  # OpenCV's iterative undistortion
    assert np.allclose(cam.project(X), uv, atol=1e-7)
    assert np.abs(through - uv).max() > 8.0  # the naive pinhole would be far off


# --- unregistered depth: the epipolar search ------------------------------------------------

@pytest.mark.parametrize("scene_name", ["slanted", "box"])
def test_epipolar_recovers_the_points_within_millimetres(scene_name):
    scene = {"slanted": SLANTED, "box": BOX_ROOM}[scene_name]
    rig = _unregistered_rig()
    depth = _render_depth(rig.depth, rig.rotation, rig.translation, scene)
    uv = _keypoints(rig.color, 1000, seed=5)
    truth = _truth(rig.color, uv, scene)
    X, z = points_epipolar(uv, depth, rig, CFG)
    ok = np.isfinite(z)
    err = np.linalg.norm(X[ok] - truth[ok], axis=1)
    # the depth camera (f 580) sees less than the colour camera (f 525): ~5 % fall outside it
    in_view = _in_view(rig, truth)
    assert in_view.mean() > 0.9 and not ok[~in_view].any()
    assert ok[in_view].mean() > (0.98 if scene_name == "slanted" else 0.95)
    assert np.allclose(z[ok], X[ok, 2])
    assert np.percentile(err, 95) < 0.004 and err.max() < 0.010
    # the paper's literal rule (the winning pixel's own point) is off the ray: larger errors
    X2, _ = points_epipolar(uv, depth, rig, CFG, on_ray=False)
    err2 = np.linalg.norm(X2[ok] - truth[ok], axis=1)
    assert np.median(err2) > np.median(err)
    # the front door picks the method
    X3, _ = points_3d(uv, depth, rig, CFG)
    assert np.array_equal(X3, X, equal_nan=True)


def test_epipolar_rejects_keypoints_whose_depth_is_missing():
    rig = _unregistered_rig()
    depth = _render_depth(rig.depth, rig.rotation, rig.translation, SLANTED)
    uv = _keypoints(rig.color, 1000, seed=8)
    # blank the depth pixels where the keypoints of an 80 x 80 colour block find their depth
    hole = (uv[:, 0] > 280) & (uv[:, 0] < 360) & (uv[:, 1] > 180) & (uv[:, 1] < 260)
    X0, _ = points_epipolar(uv[hole], depth, rig, CFG)
    cols = rig.depth.project((X0 - rig.translation) @ rig.rotation)
    c0, r0 = np.nanmin(cols, axis=0).astype(int) - 10
    c1, r1 = np.nanmax(cols, axis=0).astype(int) + 10
    holed = depth.copy()
    holed[r0:r1, c0:c1] = 0.0
    _, z = points_epipolar(uv, holed, rig, CFG)
    assert hole.sum() > 15 and np.isfinite(X0).all() and np.isnan(z[hole]).all()
    assert np.isfinite(z[~hole]).mean() > 0.9


def test_epipolar_needs_the_relative_orientation():
    rig = _unregistered_rig()
    depth = _render_depth(rig.depth, rig.rotation, rig.translation, SLANTED)
    uv = _keypoints(rig.color, 600, seed=9)
    truth = _truth(rig.color, uv, SLANTED)

    def errors(r):
        X, z = points_epipolar(uv, depth, r, CFG)
        ok = np.isfinite(z)
        return ok.mean(), np.linalg.norm(X[ok] - truth[ok], axis=1)

    good_rate, good = errors(rig)
    wrong = Rig(rig.color, rig.depth, rig.R, (0.0, 0.0, 0.0))  # the 2.5 cm shift forgotten
    bad_rate, bad = errors(wrong)
    assert np.median(good) < 0.002
    assert np.median(bad) > 10 * np.median(good) and np.median(bad) > 0.005
    assert bad_rate <= good_rate


def test_a_registered_rig_uses_the_look_up():
    cam = camera_preset("kinect-v1")
    depth = _render_depth(cam, np.eye(3), np.zeros(3), SLANTED)
    uv = _keypoints(cam, 200, seed=2)
    X1, z1 = points_registered(uv, depth, cam, CFG)
    for r in (Rig(cam), cam):
        X2, z2 = points_3d(uv, depth, r, CFG)
        assert np.array_equal(X1, X2, equal_nan=True)
    X3, _ = points_epipolar(uv, depth, Rig(cam), CFG)
    assert np.array_equal(X1, X3, equal_nan=True)
    err = np.linalg.norm(X1 - _truth(cam, uv, SLANTED), axis=1)
    assert np.nanmax(err) < 0.01  # nearest-pixel depth on a slanted plane


def test_wrong_depth_size_and_empty_keypoints():
    rig = _unregistered_rig()
    with pytest.raises(ValueError, match="does not fit"):
        points_epipolar([[1.0, 2.0]], np.ones((240, 320), np.float32), rig, CFG)
    X, z = points_epipolar(np.zeros((0, 2)), np.ones((480, 640), np.float32), rig, CFG)
    assert X.shape == (0, 3) and z.shape == (0,)
    X, z = points_registered([], np.ones((480, 640), np.float32), rig.color, CFG)
    assert X.shape == (0, 3) and z.shape == (0,)


# --- real frames ----------------------------------------------------------------------------

@pytest.mark.skipif(not (REDWOOD / "color/00001.jpg").exists(), reason="Redwood frames absent")
def test_redwood_frames_give_3d_pairs():
    cam = Camera(640, 480, 525.0, 525.0, 319.5, 239.5)
    cfg = FeatureConfig()
    frames = []
    for i in (0, 1):
        rgb = cv2.cvtColor(cv2.imread(str(REDWOOD / f"color/{i:05d}.jpg")), cv2.COLOR_BGR2RGB)
        depth = cv2.imread(str(REDWOOD / f"depth/{i:05d}.png"), cv2.IMREAD_UNCHANGED) / 1000.0
        kp = detect(rgb, cfg, "sift")
        frames.append((kp, points_registered(kp.uv, depth, cam, CFG, KINECT_V1_NOISE)[0]))
    m = match(frames[0][0], frames[1][0], cfg)
    A, B = frames[0][1][m[:, 0]], frames[1][1][m[:, 1]]
    both = np.isfinite(A).all(axis=1) & np.isfinite(B).all(axis=1)
    print(f"redwood 0-1: {len(frames[0][0])}/{len(frames[1][0])} keypoints, {len(m)} matches, "
          f"{both.sum()} valid 3-D pairs")
    assert both.sum() >= 100
    # consecutive frames 33 ms apart: the matched points barely move
    assert np.median(np.linalg.norm(A[both] - B[both], axis=1)) < 0.05
