"""The fused room cloud: registered frames in one frame, coloured, voxel-downsampled.

Every ``frame_step``-th registered frame contributes every ``stride``-th pixel with a depth in
[min depth, ``max_depth_m``], coloured from its colour image, moved by its pose. Chunks of frames
are voxel-downsampled as they come (Open3D averages the points and colours of a voxel) so that
memory stays bounded, and the union is downsampled once more at the end. ``tsdf`` also integrates
the frames into Open3D's uniform TSDF volume over the cloud's bounds and extracts a triangle
mesh (colour from the images) for viewers that prefer surfaces.
"""

from __future__ import annotations

import logging
from typing import Callable, Iterable

import numpy as np

from ..config import FuseConfig
from .camera import Rig
from .geometric import _ray_grid

log = logging.getLogger(__name__)

_CHUNK_POINTS = 2_000_000
_TSDF_MAX_RES = 320  # voxels along the longest side of the TSDF box (320^3: ~0.7 GB)


def frame_points(rgb: np.ndarray, depth: np.ndarray, rig: Rig, cfg: FuseConfig,
                 min_depth: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 3) in the colour camera frame and colours (N, 3) in [0, 1] of one frame.

    For an unregistered rig the depth camera's points are moved into the colour frame and
    coloured by projecting them into the colour image (nearest pixel); points outside it are
    dropped."""
    s = max(int(cfg.stride), 1)
    cam = rig.color if rig.registered else rig.depth
    z = depth[::s, ::s].astype(np.float64)
    ok = (z >= min_depth) & (z <= cfg.max_depth_m)
    P = (_ray_grid(cam, s) * z[..., None])[ok]
    if rig.registered:
        C = rgb[::s, ::s][ok]
    else:
        P = P @ rig.rotation.T + rig.translation
        uv = np.rint(rig.color.project(P))
        inside = ((uv[:, 0] >= 0) & (uv[:, 0] < rig.color.width)
                  & (uv[:, 1] >= 0) & (uv[:, 1] < rig.color.height))
        P, uv = P[inside], uv[inside].astype(int)
        C = rgb[uv[:, 1], uv[:, 0]]
    return P, C.astype(np.float64) / 255.0


def fuse(frames: Iterable[tuple[np.ndarray, np.ndarray, np.ndarray]], rig: Rig, cfg: FuseConfig,
         progress: Callable[[], None] | None = None):
    """Fuse ``(rgb, depth, pose)`` triples (pose camera-to-reference) into one Open3D cloud;
    returns ``(cloud, frames used)``."""
    import open3d as o3d  # noqa: PLC0415

    acc = o3d.geometry.PointCloud()
    pts, cols, n_pts, used = [], [], 0, 0

    def flush():
        nonlocal acc, pts, cols, n_pts
        if pts:
            chunk = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.concatenate(pts)))
            chunk.colors = o3d.utility.Vector3dVector(np.concatenate(cols))
            acc = (acc + chunk.voxel_down_sample(cfg.voxel_m)).voxel_down_sample(cfg.voxel_m)
        pts, cols, n_pts = [], [], 0

    for rgb, depth, pose in frames:
        P, C = frame_points(rgb, depth, rig, cfg)
        pts.append(P @ pose[:3, :3].T + pose[:3, 3])
        cols.append(C)
        n_pts += len(P)
        used += 1
        if n_pts >= _CHUNK_POINTS:
            flush()
        if progress is not None:
            progress()
    flush()
    return acc, used


def tsdf_mesh(frames: Iterable[tuple[np.ndarray, np.ndarray, np.ndarray]], rig: Rig,
              cfg: FuseConfig, lo: np.ndarray, hi: np.ndarray):
    """A coloured triangle mesh from ``(rgb, depth, pose)`` triples integrated into Open3D's
    uniform TSDF volume over the box ``lo``..``hi`` (e.g. the fused cloud's bounds) with a
    margin; the voxel is ``cfg.tsdf_voxel_m``, coarser when the box would need more than
    ``_TSDF_MAX_RES`` voxels along a side. Registered depth only. Returns ``(mesh, voxel)``.

    (Open3D's scalable volume and the tensor voxel-block grid returned empty meshes on the
    frames tried here, Open3D 0.19/0.20 on the CPU; the uniform volume does not.)"""
    import open3d as o3d  # noqa: PLC0415

    margin = 4 * cfg.tsdf_voxel_m
    lo = np.asarray(lo, float) - margin
    length = float(np.max(np.asarray(hi, float) + margin - lo))
    res = int(min(max(np.ceil(length / cfg.tsdf_voxel_m), 8), _TSDF_MAX_RES))
    voxel = length / res
    volume = o3d.pipelines.integration.UniformTSDFVolume(
        length=length, resolution=res, sdf_trunc=4 * voxel,
        color_type=o3d.pipelines.integration.TSDFVolumeColorType.RGB8, origin=lo)
    cam = rig.color
    intr = o3d.camera.PinholeCameraIntrinsic(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy)
    for rgb, depth, pose in frames:
        img = o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(np.ascontiguousarray(rgb)),
            o3d.geometry.Image(np.ascontiguousarray(depth.astype(np.float32))),
            depth_scale=1.0, depth_trunc=cfg.max_depth_m, convert_rgb_to_intensity=False)
        volume.integrate(img, intr, np.linalg.inv(pose))
    mesh = volume.extract_triangle_mesh()
    mesh.compute_vertex_normals()
    return mesh, voxel
