"""The model from the plan stages (fusion.model), the faces ICP fits to (model.sample) and the
drift-corrected capture fit (fusion.align.refine_drift), on named synthetic scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import LineString, Point, box

from indoormap.cloud import se3
from indoormap.export.gpkg import write_gpkg
from indoormap.fusion.align import refine_drift
from indoormap.fusion.model import PlanStage, build_model, principal_azimuth_deg
from indoormap.model.indoor import Floor, Room, Wall
from indoormap.model.sample import room_faces, snap_to_walls

E0, N0 = 513000.0, 5402000.0


def _feature(geom, **props):
    from shapely.geometry import mapping

    return {"type": "Feature", "geometry": mapping(geom), "properties": props}


def _plan_stage(tmp_path, level, stair: bool, yah=(E0 + 5.0, N0 + 4.0)):
    """A 20 x 8 m building in EPSG:25832: a corridor along y = 4, two rooms, a stair room."""
    folder = tmp_path / f"floor_{level}"
    folder.mkdir()
    layers = {
        "walls": [_feature(LineString([(E0, N0 + 3), (E0 + 20, N0 + 3)]), width_m=0.12, exterior=0),
                  _feature(LineString([(E0 + 10, N0), (E0 + 10, N0 + 3)]), width_m=0.12, exterior=0)],
        "rooms": [_feature(box(E0, N0 + 3, E0 + 20, N0 + 8), space="corridor"),
                  _feature(box(E0, N0, E0 + 10, N0 + 3), space="room"),
                  _feature(box(E0 + 10, N0, E0 + 20, N0 + 3), space="stair" if stair else "room")],
        "doors": [_feature(LineString([(E0 + 3, N0 + 3), (E0 + 4, N0 + 3)]), width_m=1.0)],
        "symbols": [_feature(Point(*yah), category="you_are_here", code=None, score=1.0),
                    _feature(Point(E0 + 1, N0 + 1), category="fire_equipment", code="F001", score=0.9)],
        "outline": [_feature(box(E0, N0, E0 + 20, N0 + 8))],
    }
    write_gpkg(folder / "model.gpkg", layers, "EPSG:25832")
    return PlanStage(level, folder, folder / "plan.jpg", np.eye(3))


def test_model_origin_floors_and_stacked_stairs(tmp_path):
    stages = [_plan_stage(tmp_path, 0, stair=False), _plan_stage(tmp_path, 1, stair=True)]
    model, warnings = build_model(stages, "EPSG:25832", 3.2)
    assert model.origin == (E0 + 5.0, N0 + 4.0, 0.0)  # floor 0's "you are here"
    f0, f1 = model.floor(0), model.floor(1)
    assert (f0.z_m, f1.z_m, f1.height_m) == (0.0, 3.2, 3.2)
    assert f0.you_are_here.equals(Point(0.0, 0.0))
    # local = CRS - origin
    assert f0.outline.bounds == pytest.approx((-5.0, -4.0, 15.0, 4.0))
    # floor 0's plan showed no stair: the room where floor 1 has its stairs is taken as one
    assert len(f0.stairs) == 1 and f0.stairs[0].polygon.equals(f1.stairs[0].polygon)
    assert any("taken as the stairwell" in w for w in warnings)
    assert [s.code for s in f0.symbols if s.category == "fire_equipment"] == ["F001"]
    assert all(r.name for r in f0.rooms)


def test_model_without_any_stair_and_without_you_are_here(tmp_path):
    stages = [_plan_stage(tmp_path, 0, stair=False), _plan_stage(tmp_path, 1, stair=False)]
    model, warnings = build_model(stages, "EPSG:25832", 3.0)
    assert not model.floor(0).stairs and any("no plan shows a stair space" in w for w in warnings)


@pytest.mark.parametrize("angle", [0.0, 23.0, 71.0, 118.0])
def test_principal_azimuth(angle):
    from shapely.affinity import rotate

    # a 30 x 12 m outline whose long side points `angle` degrees clockwise from north
    poly = rotate(box(-6, -15, 6, 15), -angle, origin=(0, 0))
    assert principal_azimuth_deg(poly) == pytest.approx(angle % 180.0, abs=1e-6)


def test_faces_snap_to_the_wall_centre_lines():
    # the plan's room polygon is 6 cm inside the true wall faces on the east side
    walls = (Wall(LineString([(5.06, -1), (5.06, 5)]), 0.12), Wall(LineString([(-1, 0), (6, 0)]), 0.2))
    room = Room(box(0.1, 0.1, 4.94, 4.0))
    fl = Floor(0, 0.0, 3.0, walls=walls, rooms=(room,))
    P, N = room_faces(fl, room, spacing=0.1, ceiling=False)
    east = (np.abs(N[:, 0] + 1) < 1e-6)
    assert np.allclose(P[east, 0], 5.0)  # 5.06 - 0.12 / 2
    south = (np.abs(N[:, 1] - 1) < 1e-6) & (P[:, 2] > 0.01)
    assert np.allclose(P[south, 1], 0.1)  # 0 + 0.2 / 2
    # a side without a wall within reach keeps the polygon's face
    west = np.abs(N[:, 0] - 1) < 1e-6
    assert np.allclose(P[west, 0], 0.1)
    xy, n, ok = snap_to_walls(fl, np.array([[4.94, 2.0], [2.0, 2.0]]), np.array([[-1.0, 0.0], [-1.0, 0.0]]))
    assert ok.tolist() == [True, False] and xy[0, 0] == pytest.approx(5.0)


def _box_room_points(T_wc, rng, n=600):
    """Points on the faces of the 6 x 5 x 2.7 m room [0,6]x[0,5] seen from T_wc, camera frame."""
    faces = []
    for k in range(n):
        f = rng.integers(5)
        u, v = rng.uniform(0, 1, 2)
        if f == 0:
            p = (0.0, 5 * u, 2.7 * v)
        elif f == 1:
            p = (6.0, 5 * u, 2.7 * v)
        elif f == 2:
            p = (6 * u, 0.0, 2.7 * v)
        elif f == 3:
            p = (6 * u, 5.0, 2.7 * v)
        else:
            p = (6 * u, 5 * v, 0.0)
        faces.append(p)
    P = np.asarray(faces)
    Tinv = se3.invert(T_wc)
    return P @ Tinv[:3, :3].T + Tinv[:3, 3]


def test_refine_drift_removes_a_constant_bias_per_step():
    rng = np.random.default_rng(5)
    fl = Floor(0, 0.0, 3.0, rooms=(Room(box(0, 0, 6, 5)),))
    target, normals = room_faces(fl, fl.rooms[0], spacing=0.05, slab_m=0.3, rng=rng)
    K = 30
    # the true sweep: yaw from -40 to +40 degrees at (3, 2.5, 1.4)
    truth = []
    for k in range(K):
        yaw = math.radians(-40 + 80 * k / (K - 1))
        R = np.array([[math.sin(yaw), 0, math.cos(yaw)], [-math.cos(yaw), 0, math.sin(yaw)], [0, -1, 0]])
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, (3.0, 2.5, 1.4)
        truth.append(T)
    truth = np.array(truth)
    frames = [_box_room_points(T, rng) for T in truth]
    # the registration's chain: every true step followed by a bias of 0.08 deg and 4 mm
    bias = se3.exp(np.array([0.0, math.radians(0.08), 0.0, 0.004, 0.0, 0.0]))
    steps = np.einsum("nij,njk->nik", se3.invert(truth[:-1]), truth[1:])
    chain = [np.eye(4)]
    for D in steps:
        chain.append(chain[-1] @ D @ bias)
    chain = np.array(chain)
    T0 = truth[0].copy()
    T0[:3, 3] += (0.03, -0.02, 0.01)  # a rigid fit a few cm off
    before = np.linalg.norm((T0 @ chain[-1])[:3, 3] - truth[-1][:3, 3])
    res = refine_drift(frames, chain, T0, target, normals)
    err = np.linalg.norm(res.poses[:, :3, 3] - truth[:, :3, 3], axis=1)
    ang = np.degrees([se3.rotation_angle(se3.invert(a)[:3, :3] @ b[:3, :3]) for a, b in zip(res.poses, truth)])
    assert before > 0.1  # the chained sweep ends over 10 cm off ...
    assert err.max() < 0.01 and ang.max() < 0.2, (err.max(), ang.max())  # ... the fit within 1 cm
    assert res.rms_after_m < res.rms_before_m
