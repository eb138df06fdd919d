"""Registration from depth alone: frame clouds, point-to-plane ICP, FPFH + RANSAC.

Each frame's depth image becomes a cloud in the colour camera's frame once
(:func:`frame_cloud`): every ``stride``-th pixel back-projected through the camera's (undistorted)
ray grid, with normals from the image grid (cross product of the neighbours' differences, which
costs a few milliseconds where a k-d tree normal estimate costs tens), pixels at depth edges
dropped, then voxel-downsampled by Open3D for each ICP level (normals averaged per voxel).

:func:`icp` refines a relative pose with Open3D's point-to-plane ICP, coarse to fine
(``IcpConfig.voxels_m``), and reports the fitness over the part of the source that the target
camera can see (so a wide baseline with little overlap is not mistaken for a poor fit) and the
inlier RMSE. :func:`fpfh_ransac` registers two clouds with no initial guess (Rusu et al. 2009
FPFH features, Open3D's feature-matching RANSAC), the geometric branch of the switching of
Yousif et al. (2014) when photometric features fail.

Poses follow the project's convention: ``T_ij`` maps points of frame j (source) into frame i
(target), X_i = R X_j + t.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from ..config import GeometricConfig, IcpConfig
from .camera import Camera, Rig

log = logging.getLogger(__name__)

_EDGE_REL = 0.05  # a grid neighbour further than 5 % of the depth (+ 2 cm) is across an edge
_EDGE_ABS = 0.02


def _o3d():
    import open3d as o3d  # noqa: PLC0415 (heavy; imported where used)

    return o3d


@lru_cache(maxsize=8)
def _ray_grid(cam: Camera, stride: int) -> np.ndarray:
    """(h, w, 3) rays (x/z, y/z, 1) of every ``stride``-th pixel, undistorted."""
    v, u = np.mgrid[0:cam.height:stride, 0:cam.width:stride]
    rays = cam.backproject(u.ravel(), v.ravel(), np.ones(u.size))
    return rays.reshape(u.shape + (3,))


@dataclass
class FrameCloud:
    """A frame's depth as points and normals in the colour camera frame, plus the
    voxel-downsampled Open3D clouds per voxel size (built on first use)."""

    points: np.ndarray  # (N, 3) float64
    normals: np.ndarray  # (N, 3) unit, towards the camera
    colors: np.ndarray | None = None  # (N, 3) float in [0, 1]
    compacted: bool = False
    _levels: dict = field(default_factory=dict, repr=False)
    _fpfh: dict = field(default_factory=dict, repr=False)

    def level(self, voxel: float):
        """The Open3D cloud downsampled to ``voxel`` metres (cached)."""
        pc = self._levels.get(voxel)
        if pc is None and self.compacted:
            raise ValueError(f"level {voxel} m was not kept when the cloud was compacted")
        if pc is None:
            o3d = _o3d()
            full = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(self.points))
            full.normals = o3d.utility.Vector3dVector(self.normals)
            pc = full.voxel_down_sample(voxel)
            pc.normalize_normals()
            self._levels[voxel] = pc
        return pc

    def compact(self, voxels) -> None:
        """Build the levels of ``voxels`` now and drop the full-resolution points (a keyframe
        kept for loop closures needs only its levels)."""
        for v in voxels:
            self.level(v)
        self.points = self.points[:0]
        self.normals = self.normals[:0]
        self.colors = None
        self.compacted = True

    def fpfh(self, voxel: float, radius: float):
        """FPFH features of the ``voxel`` level (cached)."""
        key = (voxel, radius)
        feat = self._fpfh.get(key)
        if feat is None:
            o3d = _o3d()
            feat = o3d.pipelines.registration.compute_fpfh_feature(
                self.level(voxel), o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=100))
            self._fpfh[key] = feat
        return feat

    def __len__(self) -> int:
        return len(self.points)


def frame_cloud(depth: np.ndarray, rig: Rig, stride: int = 2, min_depth: float = 0.3,
                max_depth: float = 4.0, rgb: np.ndarray | None = None) -> FrameCloud:
    """The cloud of depth image ``depth`` (metres, 0 = missing) in the colour camera frame.

    Pixels beyond [min_depth, max_depth], with a missing grid neighbour, or across a depth edge
    from one (more than 5 % of the depth plus 2 cm) are dropped: their normals are not defined.
    For an unregistered rig the depth camera's points are moved into the colour frame
    (X_color = R X_depth + t); ``rgb`` colours are then not attached (they belong to the colour
    image's grid)."""
    cam = rig.color if rig.registered else rig.depth
    if depth.shape != (cam.height, cam.width):
        raise ValueError(f"depth image is {depth.shape[1]}x{depth.shape[0]}, the camera "
                         f"{cam.width}x{cam.height}")
    rays = _ray_grid(cam, stride)
    z = depth[::stride, ::stride].astype(np.float64)
    X = rays * z[..., None]
    dx = X[1:-1, 2:] - X[1:-1, :-2]
    dy = X[2:, 1:-1] - X[:-2, 1:-1]
    n = np.cross(dx, dy)
    norm = np.linalg.norm(n, axis=2)
    c = X[1:-1, 1:-1]
    zc = z[1:-1, 1:-1]
    ok = (zc >= min_depth) & (zc <= max_depth) & (norm > 0)
    for nb in (z[1:-1, 2:], z[1:-1, :-2], z[2:, 1:-1], z[:-2, 1:-1]):
        ok &= (nb > 0) & (np.abs(nb - zc) < _EDGE_REL * zc + _EDGE_ABS)
    n = n[ok] / norm[ok][:, None]
    p = c[ok]
    flip = np.einsum("ij,ij->i", n, p) > 0
    n[flip] *= -1.0
    colors = None
    if rgb is not None and rig.registered:
        colors = rgb[::stride, ::stride][1:-1, 1:-1][ok].astype(np.float64) / 255.0
    if not rig.registered:
        R, t = rig.rotation, rig.translation
        p = p @ R.T + t
        n = n @ R.T
    return FrameCloud(p, n, colors)


@dataclass
class IcpResult:
    """Point-to-plane ICP: ``T`` (target <- source), ``fitness`` (share of the source points the
    target camera sees that found a partner within the finest level's distance), ``rmse`` (m, of
    those partners), ``correspondences``, ``information`` (6x6, Open3D's, rotation first, unit
    noise) and ``converged`` (False when there were too few correspondences)."""

    T: np.ndarray
    fitness: float
    rmse: float
    correspondences: int
    information: np.ndarray
    converged: bool = True

    def poor(self, cfg: IcpConfig) -> bool:
        """Whether this fit is too poor to chain (fitness or RMSE outside the config's limits)."""
        return (not self.converged) or self.fitness < cfg.min_fitness or self.rmse > cfg.max_rmse_m


def icp(source: FrameCloud, target: FrameCloud, T0: np.ndarray, cfg: IcpConfig,
        target_camera: Camera | None = None) -> IcpResult:
    """Refine ``T0`` (target <- source) by point-to-plane ICP over ``cfg.voxels_m``.

    With ``target_camera`` the fitness counts only source points that land inside the target's
    image in front of it (the overlap); without, over all source points (Open3D's fitness)."""
    o3d = _o3d()
    reg = o3d.pipelines.registration
    T = np.asarray(T0, dtype=np.float64).copy()
    result = None
    for voxel, iters in zip(cfg.voxels_m, cfg.iterations):
        src, tgt = source.level(voxel), target.level(voxel)
        if len(src.points) < 10 or len(tgt.points) < 10:
            return IcpResult(T, 0.0, float("inf"), 0, np.zeros((6, 6)), converged=False)
        result = reg.registration_icp(
            src, tgt, cfg.max_distance_voxels * voxel, T, reg.TransformationEstimationPointToPlane(),
            reg.ICPConvergenceCriteria(relative_fitness=1e-6, relative_rmse=1e-6,
                                       max_iteration=int(iters)))
        T = np.asarray(result.transformation).copy()
    return _result(source, target, T, result, cfg, target_camera)


def evaluate(source: FrameCloud, target: FrameCloud, T: np.ndarray, cfg: IcpConfig,
             target_camera: Camera | None = None) -> IcpResult:
    """The ICP measures of pose ``T`` as it is (no iteration), at the finest level of ``cfg``:
    see :class:`IcpResult`."""
    o3d = _o3d()
    voxel = cfg.voxels_m[-1]
    src, tgt = source.level(voxel), target.level(voxel)
    T = np.asarray(T, dtype=np.float64)
    if len(src.points) < 10 or len(tgt.points) < 10:
        return IcpResult(T, 0.0, float("inf"), 0, np.zeros((6, 6)), converged=False)
    ev = o3d.pipelines.registration.evaluate_registration(
        src, tgt, cfg.max_distance_voxels * voxel, T)
    return _result(source, target, T, ev, cfg, target_camera)


def _result(source, target, T, reg_result, cfg: IcpConfig, target_camera) -> IcpResult:
    """IcpResult from an Open3D registration result at the finest level: the point-to-plane
    information sum_k J_k^T J_k, J_k = [p_k x n_k, n_k] (p the moved source point, n the target
    normal; rotation first), and the fitness over the visible part of the source."""
    voxel = cfg.voxels_m[-1]
    src, tgt = source.level(voxel), target.level(voxel)
    corr = np.asarray(reg_result.correspondence_set)
    if len(corr) < 6:
        return IcpResult(T, 0.0, float("inf"), len(corr), np.zeros((6, 6)), converged=False)
    p = np.asarray(src.points)[corr[:, 0]] @ T[:3, :3].T + T[:3, 3]
    nrm = np.asarray(tgt.normals)[corr[:, 1]]
    J = np.hstack([np.cross(p, nrm), nrm])
    info = J.T @ J
    visible = len(src.points)
    if target_camera is not None:
        visible = max(visible_count(np.asarray(src.points), T, target_camera), 1)
    fitness = min(1.0, len(corr) / visible)
    return IcpResult(T, float(fitness), float(reg_result.inlier_rmse), len(corr), info)


def visible_count(points: np.ndarray, T: np.ndarray, cam: Camera, margin: int = 0) -> int:
    """How many of ``points`` (source frame), moved by ``T`` into the target camera, land in its
    image (``margin`` px inside) in front of it."""
    q = points @ T[:3, :3].T + T[:3, 3]
    front = q[:, 2] > 0.1
    uv = cam.project(q[front])
    inside = ((uv[:, 0] >= margin) & (uv[:, 0] <= cam.width - 1 - margin)
              & (uv[:, 1] >= margin) & (uv[:, 1] <= cam.height - 1 - margin))
    return int(np.count_nonzero(inside))


@dataclass
class FpfhResult:
    """FPFH + RANSAC: ``T`` (target <- source), its ``fitness`` and ``rmse`` at the RANSAC
    distance, and the number of feature ``correspondences`` it kept."""

    T: np.ndarray
    fitness: float
    rmse: float
    correspondences: int


def fpfh_ransac(source: FrameCloud, target: FrameCloud, cfg: GeometricConfig,
                seed: int = 0) -> FpfhResult | None:
    """Global registration of two frame clouds by FPFH features and RANSAC (no initial guess);
    None when either cloud has too few points."""
    o3d = _o3d()
    reg = o3d.pipelines.registration
    voxel = cfg.voxel_m
    src, tgt = source.level(voxel), target.level(voxel)
    if len(src.points) < 30 or len(tgt.points) < 30:
        return None
    radius = cfg.fpfh_radius_voxels * voxel
    fs, ft = source.fpfh(voxel, radius), target.fpfh(voxel, radius)
    dist = 1.5 * voxel
    o3d.utility.random.seed(int(seed))
    result = reg.registration_ransac_based_on_feature_matching(
        src, tgt, fs, ft, True, dist, reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
         reg.CorrespondenceCheckerBasedOnDistance(dist)],
        reg.RANSACConvergenceCriteria(int(cfg.ransac_max_iterations), float(cfg.ransac_confidence)))
    return FpfhResult(np.asarray(result.transformation).copy(), float(result.fitness),
                      float(result.inlier_rmse), len(result.correspondence_set))
