"""Shared helpers of the RGB-D benchmarks: our registration, Open3D's odometry as the
reference, evo's ATE, relative-pose errors."""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from indoormap.cloud import se3
from indoormap.cloud.camera import Rig
from indoormap.cloud.io import RgbdSequence
from indoormap.cloud.pipeline import Registration, register_sequence
from indoormap.config import CloudConfig


def ours(seq: RgbdSequence, rig: Rig, cfg: CloudConfig, loop: bool = False,
         frames: list[int] | None = None) -> tuple[Registration, float]:
    """Our registration and its wall time (s)."""
    t0 = time.perf_counter()
    reg = register_sequence(seq, rig, cfg, loop=loop, frames=frames)
    return reg, time.perf_counter() - t0


def paper_config(cfg: CloudConfig, weights: str) -> CloudConfig:
    """The experiment of Khoshelham et al.: features, RANSAC and (un)weighted least squares
    chained frame to frame, with no ICP, no geometric switching and no loop closure."""
    return replace(cfg, estimate=replace(cfg.estimate, weights=weights),
                   icp=replace(cfg.icp, enabled=False),
                   geometric=replace(cfg.geometric, enabled=False),
                   posegraph=replace(cfg.posegraph, loop_closure=False))


def open3d_odometry(seq: RgbdSequence, rig: Rig, method: str = "hybrid", depth_max: float = 4.0,
                    frames: list[int] | None = None) -> tuple[np.ndarray, float, int]:
    """Open3D's RGB-D odometry chained over consecutive frames: ``method`` ``hybrid``
    (legacy ``compute_rgbd_odometry`` with the hybrid Jacobian) or ``tensor``
    (``t.pipelines.odometry.rgbd_odometry_multi_scale``, hybrid). Returns poses
    camera-to-first-frame (n, 4, 4), the wall time (s, images loaded included), and the number
    of pairs Open3D reported as failed (chained with the identity)."""
    import open3d as o3d

    cam = rig.color
    idx = list(range(len(seq))) if frames is None else list(frames)
    poses = [np.eye(4)]
    failures = 0
    t0 = time.perf_counter()
    if method == "hybrid":
        intr = o3d.camera.PinholeCameraIntrinsic(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy)
        option = o3d.pipelines.odometry.OdometryOption()
        option.depth_max = depth_max
        jac = o3d.pipelines.odometry.RGBDOdometryJacobianFromHybridTerm()

        def image(k):
            rgb, depth = seq.load(k)
            return o3d.geometry.RGBDImage.create_from_color_and_depth(
                o3d.geometry.Image(np.ascontiguousarray(rgb)),
                o3d.geometry.Image(np.ascontiguousarray(depth.astype(np.float32))),
                depth_scale=1.0, depth_trunc=depth_max, convert_rgb_to_intensity=True)

        prev = image(idx[0])
        for k in idx[1:]:
            cur = image(k)
            ok, T, _info = o3d.pipelines.odometry.compute_rgbd_odometry(
                cur, prev, intr, np.eye(4), jac, option)
            if not ok:
                failures += 1
                T = np.eye(4)
            poses.append(poses[-1] @ np.asarray(T))
            prev = cur
    elif method == "tensor":
        tod = o3d.t.pipelines.odometry
        K = o3d.core.Tensor(cam.K, o3d.core.Dtype.Float64)
        criteria = [tod.OdometryConvergenceCriteria(n) for n in (10, 5, 3)]

        def image(k):
            rgb, depth = seq.load(k)
            d = np.round(depth * 1000.0).astype(np.uint16)
            return o3d.t.geometry.RGBDImage(o3d.t.geometry.Image(np.ascontiguousarray(rgb)),
                                            o3d.t.geometry.Image(d))

        prev = image(idx[0])
        for k in idx[1:]:
            cur = image(k)
            try:
                res = tod.rgbd_odometry_multi_scale(
                    cur, prev, K, o3d.core.Tensor(np.eye(4)), 1000.0, depth_max, criteria,
                    tod.Method.Hybrid)
                T = res.transformation.numpy()
                if not np.all(np.isfinite(T)) or res.fitness == 0:
                    failures += 1
                    T = np.eye(4)
            except RuntimeError:
                failures += 1
                T = np.eye(4)
            poses.append(poses[-1] @ T)
            prev = cur
    else:
        raise ValueError(method)
    return np.array(poses), time.perf_counter() - t0, failures


def ate_evo(t_est: np.ndarray, poses_est: np.ndarray, truth_path: Path,
            t_max_diff: float = 0.02) -> float:
    """ATE RMSE (m) with evo as the oracle: associate within ``t_max_diff`` s, SE(3) Umeyama
    alignment (no scale), APE of the translation part (``evo_ape tum ref est -a
    --t_max_diff 0.02``)."""
    from evo.core import metrics, sync
    from evo.core.trajectory import PoseTrajectory3D
    from evo.tools import file_interface

    ref = file_interface.read_tum_trajectory_file(str(truth_path))
    q = np.array([se3.to_tum_row(T)[3:] for T in poses_est])  # qx qy qz qw
    est = PoseTrajectory3D(positions_xyz=poses_est[:, :3, 3],
                           orientations_quat_wxyz=q[:, [3, 0, 1, 2]], timestamps=np.asarray(t_est))
    ref, est = sync.associate_trajectories(ref, est, max_diff=t_max_diff)
    est.align(ref, correct_scale=False)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    return float(ape.get_statistic(metrics.StatisticsType.rmse))


def relative_errors(poses_est: np.ndarray, poses_true: np.ndarray) -> np.ndarray:
    """(n-1, 2): translation (m) and angle (rad) error of each consecutive relative pose."""
    out = []
    for k in range(len(poses_est) - 1):
        Te = se3.invert(poses_est[k]) @ poses_est[k + 1]
        Tt = se3.invert(poses_true[k]) @ poses_true[k + 1]
        out.append(se3.pose_error(Tt, Te))
    return np.array(out, dtype=float).reshape(-1, 2)


def closing(poses: np.ndarray) -> tuple[float, float]:
    """Closing distance (m) and angle (deg) of a chained loop that truly closes: the
    transform from the last frame into the first against the identity."""
    d, a = se3.pose_error(np.eye(4), se3.invert(poses[0]) @ poses[-1])
    return float(d), float(np.degrees(a))
