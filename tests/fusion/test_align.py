"""The cloud-to-model fit (indoormap.fusion.align) on rendered rooms with known poses."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.affinity import rotate, translate
from shapely.geometry import LineString, box

from indoormap.cloud.camera import camera_preset
from indoormap.config import AlignConfig
from indoormap.fusion.align import align_capture, gravity
from indoormap.model.indoor import Door, Floor, IndoorModel, Room
from indoormap.sim.rgbd import make_room_scene, render

CAM = camera_preset("kinect-v1").scaled(320, 240)


def _pose(xy, z, yaw, pitch):
    """Camera-to-world with the optical axis at ``yaw`` (CCW from east) and ``pitch`` (up +)."""
    f = np.array([math.cos(yaw) * math.cos(pitch), math.sin(yaw) * math.cos(pitch), math.sin(pitch)])
    right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    down = np.cross(f, right)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([right, down, f])
    T[:3, 3] = [xy[0], xy[1], z]
    return T


def _scene(seed: int, angle_deg: float, z0: float):
    room = translate(rotate(box(0, 0, 5.5, 4.2), angle_deg, origin=(0, 0)), 12.0, -3.0)
    c = np.asarray(room.exterior.coords)
    door = (tuple(c[0] + 0.25 * (c[1] - c[0])), tuple(c[0] + 0.42 * (c[1] - c[0])))
    scene = make_room_scene(room, [door], height_m=2.7, rng=np.random.default_rng(seed), boxes=[])
    floor = Floor(level=1, z_m=z0, height_m=3.0, rooms=(Room(room, "room", "R1"),),
                  doors=(Door(LineString([door[0], door[1]]), 0.9),), outline=room.buffer(0.3))
    model = IndoorModel("EPSG:25832", (513000.0, 5402000.0, 0.0), (floor,))
    return room, scene, model


def _cloud(scene, poses, z0):
    pts = []
    for T in poses:
        _rgb, d = render(scene, CAM, T)
        v, u = np.nonzero(d > 0)
        z = d[v, u]
        X = np.column_stack([(u - CAM.cx) / CAM.fx * z, (v - CAM.cy) / CAM.fy * z, z])
        Xw = X[::3] @ T[:3, :3].T + T[:3, 3]
        pts.append(Xw)
    Pw = np.vstack(pts)
    Pw[:, 2] += z0
    T0 = poses[0].copy()
    T0[2, 3] += z0
    Tinv = np.linalg.inv(T0)
    return Pw @ Tinv[:3, :3].T + Tinv[:3, 3], T0


@pytest.mark.parametrize("seed,angle,yaw_off", [(0, 20.0, 25.0), (1, -35.0, -30.0), (2, 67.0, 10.0)])
def test_align_recovers_the_pose(seed, angle, yaw_off):
    z0 = 3.0
    room, scene, model = _scene(seed, angle, z0)
    c = np.asarray(room.centroid.coords[0])
    a = math.radians(angle)
    yaw = a + math.radians(15.0)
    poses = [_pose(c - 0.6 * np.array([math.cos(yaw), math.sin(yaw)]), 1.45, yaw + math.radians(k), math.radians(-10))
             for k in range(-30, 31, 10)]
    P, T_true = _cloud(scene, poses, z0)
    rng = np.random.default_rng(seed)
    foot = T_true[:2, 3] - 0.2 * np.array([math.cos(yaw), math.sin(yaw)]) + rng.normal(0, 0.25, 2)
    res = align_capture(P, model, 1, foot, yaw + math.radians(30 + yaw_off), 1.4, a, AlignConfig())
    dt = np.linalg.norm(res.T[:3, 3] - T_true[:3, 3])
    dR = np.degrees(np.arccos(np.clip((np.trace(res.T[:3, :3].T @ T_true[:3, :3]) - 1) / 2, -1, 1)))
    assert not res.flagged, res.note
    assert dt < 0.03 and dR < 1.0, (dt, dR, res.figures)
    assert res.fitness > 0.75 and res.rmse_m < 0.03


def test_gravity_from_the_floor():
    room, scene, model = _scene(0, 0.0, 0.0)
    c = np.asarray(room.centroid.coords[0])
    T = _pose(c, 1.3, 0.3, math.radians(-15))
    P, T0 = _cloud(scene, [T], 0.0)
    up, h, n = gravity(P)
    up_true = T0[:3, :3].T @ np.array([0, 0, 1.0])
    assert math.degrees(math.acos(np.clip(up @ up_true, -1, 1))) < 1.0
    assert h == pytest.approx(1.3, abs=0.02)


def test_poor_fit_is_flagged_not_forced():
    room, scene, model = _scene(3, 10.0, 0.0)
    # the model's room is somewhere else entirely: the cloud cannot fit it
    other = Floor(level=1, z_m=0.0, height_m=3.0, rooms=(Room(translate(box(0, 0, 12, 2.0), 30, 30), "corridor", "C"),))
    model = IndoorModel("EPSG:25832", (0.0, 0.0, 0.0), (other,))
    c = np.asarray(room.centroid.coords[0])
    P, T0 = _cloud(scene, [_pose(c, 1.4, 0.2, -0.15)], 0.0)
    res = align_capture(P, model, 1, (36.0, 31.0), 0.0, 1.4, 0.0, AlignConfig())
    assert res.flagged and "first guess" in res.note
    assert np.allclose(res.T, res.guess)
