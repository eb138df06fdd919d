"""Simulated RGB-D captures in a generated building (indoormap.sim.capture): the sweep stays in
the room and within the registration limits, the rendered depth lands on the room's geometry in
the local frame, the TUM folder reads back with the cloud reader, the frame-to-frame
registration recovers the sweep, bad arguments are refused.

Named scenes (seeded):
* ``FLOOR``: ``generate_floor(default_rng(7), 0.3, 0.12)``; ``PLAN_TO_LOCAL``: plan y flipped
  (a reflection), rotated 37 deg, shifted by (412.5, -38.25) m;
* ``sweep`` : 30 frames, 320 x 240, in the smallest room of ``FLOOR``, the user at the room's
  representative point facing its far side, floor at z = 3.0 m (level 1), t0 = 1234.5 s;
* ``near_wall``: the same room, the user 0.45 m from a long wall facing it, the default 640 x 480
  camera, 4 frames.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from shapely import affinity
from shapely.geometry import Point, Polygon
from shapely.geometry.polygon import orient

from indoormap.cloud import se3
from indoormap.cloud.camera import (KINECT_V1_M_OVER_FB, KINECT_V1_SIGMA_D, Rig, camera_preset,
                                    read_camera, rig)
from indoormap.cloud.io import read_rgbd
from indoormap.cloud.pipeline import register_sequence
from indoormap.config import CloudConfig
from indoormap.errors import InputError, OutputExistsError
from indoormap.sim.capture import RenderedCapture, render_capture, slug, write_capture
from indoormap.sim.floorplan import generate_floor

CAM = camera_preset("kinect-v1").scaled(320, 240)
FLOOR = generate_floor(np.random.default_rng(7), 0.3, 0.12)
_A = math.radians(37.0)
PLAN_TO_LOCAL = (np.array([[math.cos(_A), -math.sin(_A), 412.5],
                           [math.sin(_A), math.cos(_A), -38.25], [0.0, 0.0, 1.0]])
                 @ np.diag([1.0, -1.0, 1.0]))
Z_FLOOR, T0, HEIGHT = 3.0, 1234.5, 2.7
# FPFH RANSAC capped as in tests/cloud/test_pipeline.py, to keep the registration fast
CFG = dataclasses.replace(CloudConfig(), geometric=dataclasses.replace(
    CloudConfig().geometric, ransac_max_iterations=5000))


def to_local(xy) -> np.ndarray:
    return PLAN_TO_LOCAL[:2, :2] @ np.asarray(xy, float) + PLAN_TO_LOCAL[:2, 2]


def room_truth(k: int) -> Polygon:
    """The room polygon mapped to local independently of the module (shapely affinity)."""
    a, b, tx = PLAN_TO_LOCAL[0]
    c, d, ty = PLAN_TO_LOCAL[1]
    return orient(affinity.affine_transform(FLOOR.spaces[k].polygon, [a, b, c, d, tx, ty]), 1.0)


ROOM = min((k for k, s in enumerate(FLOOR.spaces) if s.space == "room"),
           key=lambda k: FLOOR.spaces[k].polygon.area)


def forward(T: np.ndarray) -> np.ndarray:
    return T[..., :3, 2]


@pytest.fixture(scope="module")
def sweep():
    room = room_truth(ROOM)
    stand = np.array(room.representative_point().coords[0])
    c = np.array(room.centroid.coords[0])
    far = max(room.exterior.coords, key=lambda p: math.dist(p, stand))
    heading = math.atan2(far[1] - stand[1], far[0] - stand[0])
    cap = render_capture(FLOOR, ROOM, PLAN_TO_LOCAL, Z_FLOOR, stand, heading, T0,
                         np.random.default_rng(51), frames=30, camera=CAM, level=1,
                         height_m=HEIGHT)
    assert np.linalg.norm(c - stand) < 3.0
    return cap, stand, heading


@pytest.fixture(scope="module")
def written(sweep, tmp_path_factory):
    cap = sweep[0]
    out = tmp_path_factory.mktemp("capture") / cap.name
    write_capture(out, cap)
    return out


# ------------------------------------------------------------------------------------------


def test_sweep_stays_in_the_room_at_the_right_height_and_within_the_limits(sweep):
    cap, stand, heading = sweep
    assert isinstance(cap, RenderedCapture)
    K = 30
    assert cap.name == slug(FLOOR.spaces[ROOM].label) and cap.name.startswith("room_")
    assert cap.label == FLOOR.spaces[ROOM].label
    assert cap.stamps.shape == (K,) and cap.poses.shape == (K, 4, 4)
    np.testing.assert_allclose(cap.stamps, T0 + np.arange(K) / 30.0, atol=1e-6)
    assert len(cap.color) == len(cap.depth) == K
    assert cap.color[0].shape == (240, 320, 3) and cap.color[0].dtype == np.uint8
    assert cap.depth[0].shape == (240, 320) and cap.depth[0].dtype == np.float32
    # the room polygon in local, counter-clockwise, as the independent mapping gives it
    room = room_truth(ROOM)
    meta_room = Polygon(cap.meta["room"])
    assert meta_room.exterior.is_ccw
    assert meta_room.symmetric_difference(room).area < 1e-6
    # poses: inside the room, near the stand point, camera height above z_floor
    xy = cap.poses[:, :2, 3]
    inner = room.buffer(-0.1)
    assert all(inner.contains(Point(p)) for p in xy)
    assert np.linalg.norm(xy - stand, axis=1).max() < 0.2
    ref = stand + 0.15 * np.array([math.cos(heading), math.sin(heading)])
    assert np.linalg.norm(xy - ref, axis=1).max() < 0.35
    np.testing.assert_allclose(cap.poses[:, 2, 3], Z_FLOOR + 1.4, atol=0.03)
    # rotations are proper; yaw sweeps smoothly around the view centre; pitch; roll
    R = cap.poses[:, :3, :3]
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)
    f = forward(cap.poses)
    yaw = np.unwrap(np.arctan2(f[:, 1], f[:, 0]))
    centre = cap.meta["view"]["centre_yaw_rad"]
    rel = np.degrees((yaw - centre + np.pi) % (2 * np.pi) - np.pi)
    assert np.abs(rel).max() <= 45.0
    assert rel.max() - rel.min() >= 45.0  # a real sweep, not a stare
    assert abs(rel[0] + rel[-1]) < 8.0  # centred
    d = np.diff(rel)
    assert np.all(np.sign(d[3:-3]) == np.sign(rel[-1] - rel[0]))  # one way
    pitch = np.degrees(np.arcsin(f[:, 2]))
    assert pitch.min() >= -15.5 and pitch.max() <= -4.5
    roll = np.degrees(np.arcsin(np.abs(cap.poses[:, 2, 0])))  # camera x against the horizon
    assert roll.max() < 3.0
    # inter-frame motion registrable by the pipeline
    Rr = np.einsum("kji,kjl->kil", R[:-1], R[1:])
    ang = np.degrees(np.arccos(np.clip((np.trace(Rr, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    step = np.linalg.norm(np.diff(cap.poses[:, :3, 3], axis=0), axis=1)
    print(f"sweep +-{cap.meta['sweep']['amplitude_deg']:.1f} deg, steps <= {ang.max():.2f} deg, "
          f"{step.max() * 100:.2f} cm; first median depth {cap.meta['first_median_depth_m']:.2f} m")
    assert ang.max() <= 2.5 and step.max() <= 0.03
    assert ang.mean() > 1.0  # it moves
    # the camera sees the room: first frame 1..5 m, plenty of valid depth
    first = cap.depth[0][cap.depth[0] > 0]
    assert 1.0 <= np.median(first) <= 5.0 and first.size > 0.6 * cap.depth[0].size
    # furniture clear of the stand point
    for b in cap.meta["boxes"]:
        assert Polygon(b["footprint"]).distance(Point(stand)) >= 0.8 - 1e-9


def _residuals(cap: RenderedCapture, k: int):
    """World points of frame k's depth and their distance to the room's walls, floor and
    ceiling (nan for points on furniture or outside the room polygon)."""
    v, u = np.nonzero(cap.depth[k] > 0)
    z = cap.depth[k][v, u]
    X = cap.camera.backproject(u, v, z)
    T = cap.poses[k]
    P = X @ T[:3, :3].T + T[:3, 3]
    room = room_truth(ROOM)
    from shapely import contains_xy, distance, points

    inside = contains_xy(room.buffer(0.1), P[:, 0], P[:, 1])  # wall points: on the boundary
    beyond = np.maximum(0.0, np.maximum(Z_FLOOR - P[:, 2], P[:, 2] - Z_FLOOR - HEIGHT))
    d_wall = np.hypot(distance(room.exterior, points(P[:, :2])), beyond)  # walls: floor..ceiling
    d_floor = np.abs(P[:, 2] - Z_FLOOR)
    d_ceil = np.abs(P[:, 2] - (Z_FLOOR + HEIGHT))
    res = np.minimum(np.minimum(d_wall, d_floor), d_ceil)
    on_box = np.zeros(len(P), bool)
    for b in cap.meta["boxes"]:
        fp = Polygon(b["footprint"]).buffer(0.05)
        on_box |= contains_xy(fp, P[:, 0], P[:, 1]) & (P[:, 2] < Z_FLOOR + b["height_m"] + 0.05)
    res = np.where(inside & ~on_box, res, np.nan)
    return P, res, z, inside, on_box


def test_depth_backprojects_onto_the_room_in_the_local_frame(sweep):
    cap = sweep[0]
    for k in (0, 15, 29):
        P, res, z, inside, on_box = _residuals(cap, k)
        assert inside.mean() > 0.9  # only door openings show beyond the room
        ok = np.isfinite(res)
        assert ok.mean() > 0.5
        r = res[ok]
        # Kinect v1 noise: sigma_Z = (m / f b) Z^2 sigma_d, x1.155 with the disparity rounding
        sigma = KINECT_V1_M_OVER_FB * KINECT_V1_SIGMA_D * 1.155 * z[ok] ** 2
        ratio = r / sigma  # the distance to the nearest face is at most the error along the ray
        print(f"frame {k}: median {np.median(r) * 1000:.1f} mm = {np.median(ratio):.2f} sigma, "
              f"95% {np.quantile(r, 0.95) * 1000:.1f} mm, on furniture {on_box.mean():.0%}")
        assert np.median(ratio) < 0.8  # |N(0, 1)| has median 0.67
        assert np.mean(r < 3 * sigma + 0.005) > 0.95
        # the floor is at z_floor: low points away from walls and furniture lie on it
        from shapely import distance, points

        room = room_truth(ROOM)
        away = distance(room.exterior, points(P[:, :2])) > 0.3
        low = P[ok & away & (P[:, 2] < Z_FLOOR + 0.5), 2]
        assert low.size > 100 and np.median(np.abs(low - Z_FLOOR)) < 0.01


def test_write_read_round_trip_with_the_cloud_reader(sweep, written, tmp_path):
    cap = sweep[0]
    seq = read_rgbd(written)
    assert seq.layout == "tum" and len(seq) == len(cap.stamps) and seq.depth_scale == 5000.0
    t = np.array([f.t for f in seq.frames])
    np.testing.assert_allclose(t, cap.stamps, atol=1e-9)
    assert t[0] == pytest.approx(T0, abs=1e-9)
    for k in (0, 17):
        rgb, depth = seq.load(k)
        np.testing.assert_array_equal(rgb, cap.color[k])
        assert np.array_equal(depth > 0, cap.depth[k] > 0)
        assert np.abs(depth - cap.depth[k]).max() <= 0.5 / 5000 + 1e-6
    lines = (written / "rgb.txt").read_text().splitlines()
    assert lines[3] == f"{T0:.6f} rgb/{T0:.6f}.png"
    cam = read_camera(written / "camera.json")
    for key in ("width", "height", "fx", "fy", "cx", "cy", "distortion"):
        assert getattr(cam, key) == getattr(CAM, key)
    assert rig(str(written / "camera.json")).registered  # as 'indoormap cloud --camera FILE'
    # the truth
    text = (written / "truth" / "trajectory.tum").read_text().splitlines()
    rows = [list(map(float, line.split())) for line in text if not line.startswith("#")]
    tum = np.array(rows)
    np.testing.assert_allclose(tum[:, 0], cap.stamps, atol=1e-9)
    np.testing.assert_allclose(tum[:, 1:4], cap.poses[:, :3, 3], atol=2e-6)
    from scipy.spatial.transform import Rotation

    np.testing.assert_allclose(Rotation.from_quat(tum[:, 4:]).as_matrix(), cap.poses[:, :3, :3],
                               atol=1e-6)
    meta = json.loads((written / "truth" / "capture.json").read_text())
    assert meta["name"] == cap.name and meta["z_floor_m"] == Z_FLOOR and meta["level"] == 1
    assert meta["color_order"] == "RGB" and meta["t0"] == T0
    # no partial folders left; a non-empty folder is refused, an empty one is filled
    assert [p.name for p in written.parent.iterdir()] == [written.name]
    with pytest.raises(OutputExistsError):
        write_capture(written, cap)
    short = dataclasses.replace(cap, stamps=cap.stamps[:2], poses=cap.poses[:2],
                                color=cap.color[:2], depth=cap.depth[:2])
    (tmp_path / "empty").mkdir()
    write_capture(tmp_path / "empty", short)
    assert len(read_rgbd(tmp_path / "empty")) == 2


def test_registration_recovers_the_sweep(sweep, written):
    cap = sweep[0]
    seq = read_rgbd(written)
    reg = register_sequence(seq, Rig(CAM), CFG)
    assert reg.breaks == 0 and np.all(np.isfinite(reg.poses))
    truth = se3.invert(cap.poses[0]) @ cap.poses
    est = se3.invert(reg.poses[0]) @ reg.poses
    err_t = np.linalg.norm(est[:, :3, 3] - truth[:, :3, 3], axis=1)
    dR = np.einsum("kji,kjl->kil", est[:, :3, :3], truth[:, :3, :3])
    err_r = np.degrees(np.arccos(np.clip((np.trace(dR, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    print(f"registration: max {err_t.max() * 100:.2f} cm, RMS "
          f"{np.sqrt(np.mean(err_t ** 2)) * 100:.2f} cm, max {err_r.max():.2f} deg")
    # measured 1.87 cm RMS, 2.41 cm max, 0.59 deg (seeds 52-56: RMS 1.1-1.9 cm, one 4.6 cm)
    assert np.sqrt(np.mean(err_t ** 2)) < 0.02
    assert err_t.max() < 0.03
    assert err_r.max() < 1.0


def test_a_view_into_a_near_wall_turns_towards_the_room():
    room = room_truth(ROOM)
    ring = np.asarray(room.exterior.coords)
    edges = [(ring[i], ring[i + 1]) for i in range(len(ring) - 1)]
    p, q = max(edges, key=lambda e: np.linalg.norm(e[1] - e[0]))
    e = (q - p) / np.linalg.norm(q - p)
    n_in = np.array([-e[1], e[0]])  # counter-clockwise ring: interior on the left
    stand = (p + q) / 2 + 0.45 * n_in
    heading = math.atan2(-n_in[1], -n_in[0])  # facing the wall, 0.3 m in front of the camera
    cap = render_capture(FLOOR, ROOM, PLAN_TO_LOCAL, 0.0, stand, heading, 5.0,
                         np.random.default_rng(52), frames=4, height_m=HEIGHT)
    assert cap.color[0].shape == (480, 640, 3) and cap.depth[0].shape == (480, 640)
    assert cap.camera == camera_preset("kinect-v1")
    turned = abs(cap.meta["view"]["turned_deg"])
    assert cap.meta["view"]["ok"] and turned >= 60
    med = [float(np.median(d[d > 0])) for d in cap.depth]
    print(f"turned {cap.meta['view']['turned_deg']:+.0f} deg, median depths "
          + ", ".join(f"{m:.2f}" for m in med))
    assert 1.0 <= med[0] <= 5.0 and min(med) >= 0.8
    c = cap.meta["view"]["centre_yaw_rad"]
    assert math.cos(c) * n_in[0] + math.sin(c) * n_in[1] > 0.2  # into the room, not along the wall
    f = forward(cap.poses)[:, :2]
    assert np.all(f @ n_in > 0.0)
    for b in cap.meta["boxes"]:
        assert Polygon(b["footprint"]).distance(Point(stand)) >= 0.8 - 1e-9


def test_bad_arguments_are_refused():
    room = room_truth(ROOM)
    stand = np.array(room.representative_point().coords[0])
    corridor = next(k for k, s in enumerate(FLOOR.spaces) if s.space == "corridor")
    stair = next(k for k, s in enumerate(FLOOR.spaces) if s.space == "stair")
    rng = np.random.default_rng(0)
    args = dict(plan_to_local=PLAN_TO_LOCAL, z_floor_m=0.0, heading_rad=0.0, t0=0.0, rng=rng,
                camera=CAM)
    for index, words in ((corridor, "corridor"), (stair, "stair"),
                         (len(FLOOR.spaces), "outside"), (-1, "outside")):
        with pytest.raises(InputError, match=words):
            render_capture(FLOOR, index, stand_xy=stand, **args)
    for frames in (1, 0, 2.5):
        with pytest.raises(InputError, match="frames"):
            render_capture(FLOOR, ROOM, stand_xy=stand, frames=frames, **args)
    with pytest.raises(InputError, match="outside room"):
        render_capture(FLOOR, ROOM, stand_xy=stand + [50.0, 0.0], **args)
    # a plan point that is inside the room in the plan frame but not mapped: outside in local
    plan_pt = FLOOR.spaces[ROOM].polygon.representative_point().coords[0]
    with pytest.raises(InputError, match="outside room"):
        render_capture(FLOOR, ROOM, stand_xy=plan_pt, **args)
    with pytest.raises(InputError, match="plan_to_local"):
        render_capture(FLOOR, ROOM, stand_xy=stand, **{**args, "plan_to_local": np.diag([2, 2, 1])})
    with pytest.raises(InputError, match="camera height"):
        render_capture(FLOOR, ROOM, stand_xy=stand, camera_height_m=2.6, **args)
