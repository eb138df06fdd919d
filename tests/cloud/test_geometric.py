"""indoormap.cloud.geometric: frame clouds with grid normals, point-to-plane ICP, evaluate,
FPFH + RANSAC, against rendered frames of named scenes (``scenes_rgbd``)."""

from __future__ import annotations

import sys
from pathlib import Path

from dataclasses import replace

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import scenes_rgbd as sc  # noqa: E402

from indoormap.cloud import geometric, se3  # noqa: E402
from indoormap.cloud.camera import KINECT_V1_NOISE  # noqa: E402
from indoormap.config import CloudConfig  # noqa: E402

CFG = CloudConfig()


@pytest.fixture(scope="module")
def corner():
    """The corner view of ``corner_room``: (T_wc, rgb, depth, true depth, surface ids, cloud)."""
    scene = sc.corner_room()
    T = sc.corner_view()
    rgb, depth, true_depth, sid = sc.render_frame(scene, T, seed=0)
    cloud = geometric.frame_cloud(depth, sc.RIG, stride=2, rgb=rgb)
    return scene, T, rgb, depth, true_depth, sid, cloud


def _moved(scene, T0, dm, seed):
    rgb, depth, _, _ = sc.render_frame(scene, T0 @ dm, seed=seed)
    return geometric.frame_cloud(depth, sc.RIG, stride=2)


def test_frame_cloud_points_lie_on_the_true_surfaces(corner):
    scene, T, rgb, depth, true_depth, sid, cloud = corner
    assert len(cloud) > 10000 and cloud.colors.shape == (len(cloud), 3)
    # each point back on its pixel: its depth is the true depth there within the Kinect noise
    uv = np.rint(sc.CAM.project(cloud.points)).astype(int)
    z_true = true_depth[uv[:, 1], uv[:, 0]]
    err = cloud.points[:, 2] - z_true
    sig = KINECT_V1_NOISE.sigma_z(z_true)
    assert np.median(np.abs(err)) < 0.7 * np.median(sig) + 0.002
    assert np.mean(np.abs(err) < 4 * sig + 0.005) > 0.99
    # in the world: floor pixels at z ~ 0, their normals up
    Pw = cloud.points @ T[:3, :3].T + T[:3, 3]
    Nw = cloud.normals @ T[:3, :3].T
    kinds = np.array([scene.surfaces[s]["kind"] for s in range(len(scene.surfaces))])
    floor = kinds[sid[uv[:, 1], uv[:, 0]]] == "floor"
    assert floor.sum() > 1000
    print(f"floor z: median {np.median(np.abs(Pw[floor, 2])) * 1000:.1f} mm")
    assert np.median(np.abs(Pw[floor, 2])) < 0.01
    assert np.median(Nw[floor, 2]) > 0.95
    # colours are the image's
    np.testing.assert_allclose(cloud.colors * 255, rgb[uv[:, 1], uv[:, 0]], atol=1.01)


def test_frame_cloud_normals_are_unit_and_face_the_camera(corner):
    cloud = corner[-1]
    np.testing.assert_allclose(np.linalg.norm(cloud.normals, axis=1), 1.0, atol=1e-9)
    assert np.all(np.einsum("ij,ij->i", cloud.normals, cloud.points) <= 0)


def test_frame_cloud_of_a_tilted_plane_and_a_step():
    """A hand-made depth image: a plane tilted about the camera's x axis on the left half,
    a step 1 m further on the right half, one missing pixel; stride 1."""
    cam = sc.CAM
    v, u = np.mgrid[0:cam.height, 0:cam.width]
    y = (v - cam.cy) / cam.fy
    # plane z = 1.5 + 0.5 y_cam (normal along (0, -0.5, 1)): Z (1 - 0.5 y) = 1.5
    z = 1.5 / (1 - 0.5 * y)
    depth = z.astype(np.float64)
    depth[:, cam.width // 2:] += 1.0
    depth[100, 60] = 0.0
    c = geometric.frame_cloud(depth, sc.RIG, stride=1, min_depth=0.3, max_depth=4.0)
    n_true = np.array([0.0, -0.5, 1.0]) / np.linalg.norm([0.0, -0.5, 1.0])
    n_true = -n_true  # towards the camera
    left = c.points[:, 0] < 0
    assert np.all(c.normals[left] @ n_true > 0.9999)
    # no point between the two levels (the edge columns are dropped), none beside the hole
    jump = depth[:, cam.width // 2] - depth[:, cam.width // 2 - 1]
    assert np.all(jump > 0.9)
    uv = np.rint(cam.project(c.points)).astype(int)
    cols = uv[:, 0]
    assert not np.any((cols == cam.width // 2 - 1) | (cols == cam.width // 2))
    near_hole = (np.abs(uv[:, 0] - 60) + np.abs(uv[:, 1] - 100)) <= 1
    assert not np.any(near_hole)
    # border pixels have no grid neighbours
    assert uv[:, 0].min() >= 1 and uv[:, 1].min() >= 1
    assert uv[:, 0].max() <= cam.width - 2 and uv[:, 1].max() <= cam.height - 2
    # max_depth drops the far half
    far = geometric.frame_cloud(depth, sc.RIG, stride=1, max_depth=2.2)
    assert far.points[:, 2].max() <= 2.2 and np.all(far.points[:, 0] < 0.01)


def test_frame_cloud_refuses_a_depth_image_of_another_size():
    with pytest.raises(ValueError, match="320x240"):
        geometric.frame_cloud(np.ones((480, 640)), sc.RIG)


def test_icp_recovers_a_small_motion_from_identity(corner):
    scene, T0, *_, cloud = corner
    dm = sc.motion(1.5, -2.0, 1.0, (0.03, -0.01, 0.02))  # 3.7 cm, 2.7 deg
    moved = _moved(scene, T0, dm, seed=1)
    # from a guess ICP runs coarse to fine (the geometric branch's levels)
    icp_cfg = replace(CFG.icp, voxels_m=CFG.geometric.icp_voxels_m,
                      iterations=CFG.geometric.icp_iterations)
    res = geometric.icp(moved, cloud, np.eye(4), icp_cfg, sc.CAM)
    d, a = se3.pose_error(dm, res.T)
    print(f"ICP from identity: {d * 1000:.2f} mm / {np.degrees(a):.3f} deg, "
          f"fitness {res.fitness:.3f}, rmse {res.rmse * 100:.2f} cm")
    assert res.converged and not res.poor(CFG.icp)
    assert d < 0.005 and np.degrees(a) < 0.2
    assert res.fitness > 0.9 and res.rmse < 0.025
    assert res.information.shape == (6, 6) and np.all(np.linalg.eigvalsh(res.information) > 0)


def test_evaluate_of_the_truth_fits_and_of_the_identity_does_not(corner):
    scene, T0, *_, cloud = corner
    dm = sc.motion(0.0, 20.0, 0.0, (0.2, 0.0, 0.0))
    moved = _moved(scene, T0, dm, seed=2)
    good = geometric.evaluate(moved, cloud, dm, CFG.icp, sc.CAM)
    bad = geometric.evaluate(moved, cloud, np.eye(4), CFG.icp, sc.CAM)
    assert good.fitness > 0.97 and good.rmse < 0.025 and not good.poor(CFG.icp)
    assert bad.fitness < 0.4
    np.testing.assert_array_equal(good.T, dm)  # evaluate does not move the pose


def test_fpfh_ransac_finds_a_large_motion_and_icp_refines_it(corner):
    scene, T0, *_, cloud = corner
    dm = sc.motion(0.0, 20.0, 0.0, (0.2, 0.0, 0.0))  # 20 deg about the vertical-ish axis, 20 cm
    moved = _moved(scene, T0, dm, seed=2)
    start = geometric.icp(moved, cloud, np.eye(4), CFG.icp, sc.CAM)
    d0, _ = se3.pose_error(dm, start.T)
    assert d0 > 0.1  # ICP alone does not get there from the identity
    coarse = geometric.fpfh_ransac(moved, cloud, CFG.geometric, seed=0)
    d1, a1 = se3.pose_error(dm, coarse.T)
    fine = geometric.icp(moved, cloud, coarse.T, CFG.icp, sc.CAM)
    d2, a2 = se3.pose_error(dm, fine.T)
    print(f"FPFH+RANSAC {d1 * 100:.1f} cm / {np.degrees(a1):.2f} deg, then ICP "
          f"{d2 * 1000:.1f} mm / {np.degrees(a2):.3f} deg")
    assert d1 < 0.15 and np.degrees(a1) < 6.0
    assert d2 < 0.01 and np.degrees(a2) < 0.3 and not fine.poor(CFG.icp)


def test_fpfh_ransac_of_a_nearly_empty_cloud_is_none():
    depth = np.zeros((sc.CAM.height, sc.CAM.width))
    depth[100:112, 100:112] = 1.0
    tiny = geometric.frame_cloud(depth, sc.RIG)
    assert 0 < len(tiny) < 30
    assert geometric.fpfh_ransac(tiny, tiny, CFG.geometric) is None
    res = geometric.icp(tiny, tiny, np.eye(4), CFG.icp)
    assert not res.converged and res.poor(CFG.icp)


def test_an_empty_cloud_gives_empty_levels_not_an_error():
    empty = geometric.frame_cloud(np.zeros((sc.CAM.height, sc.CAM.width)), sc.RIG)
    assert len(empty) == 0
    res = geometric.icp(empty, empty, np.eye(4), CFG.icp)  # caches level 0.04
    assert not res.converged
    assert geometric.fpfh_ransac(empty, empty, CFG.geometric) is None  # level 0.05


def test_compact_keeps_the_levels(corner):
    scene, T0, rgb, depth, *_ = corner
    c = geometric.frame_cloud(depth, sc.RIG, stride=2)
    before = {v: np.asarray(c.level(v).points).copy() for v in (0.04, 0.02)}
    c.compact((0.04, 0.02, 0.05))
    assert len(c) == 0 and c.colors is None
    for v, pts in before.items():
        np.testing.assert_array_equal(np.asarray(c.level(v).points), pts)
    assert len(c.level(0.05).points) > 100
    with pytest.raises(ValueError, match="not kept"):
        c.level(0.03)
    # a compacted keyframe still registers
    dm = sc.motion(1.0, 1.0, 0.0, (0.02, 0.0, 0.0))
    moved = _moved(scene, T0, dm, seed=3)
    res = geometric.icp(moved, c, np.eye(4), CFG.icp, sc.CAM)
    assert se3.pose_error(dm, res.T)[0] < 0.005
