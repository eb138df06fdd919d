"""2-D keypoints to 3-D points: depth look-up (registered depth) or epipolar search (unregistered).

Step 2 of the registration of consecutive RGB-D frames (issue 4). Configuration:
:class:`indoormap.config.CorrespondConfig`; depth noise:
:class:`~indoormap.cloud.camera.KinectNoise`.
Depth images are float arrays in metres, 0 (or NaN) where missing, as
:mod:`indoormap.cloud.io` delivers them. Every function returns ``X`` (N, 3) in the colour-camera
frame and ``z`` (N,) its depth (metres), row i for keypoint i, all NaN where rejected.

* Registered depth (the depth image on the colour image's pixel grid: TUM, Redwood, Kinect SDK
  registration), :func:`points_registered`: the depth of the nearest pixel, back-projected
  through the keypoint's own (undistorted) ray.
* Unregistered depth, the method of Khoshelham, dos Santos & Vosselman ("Generation and weighting
  of 3D point correspondences for improved registration of RGB-D data", slides 6-9),
  :func:`points_epipolar`: the colour ray of the keypoint between the minimum and the maximum
  depth projects to a segment of the epipolar line in the depth image; every depth pixel in a
  band of +-1 px along it (3 x 3 pixels around samples spaced at most 0.7 px along the possibly
  curved, distorted line) is back-projected with its depth, moved into the colour frame
  (``X_color = R X_depth + t``), reprojected into the colour image (with its distortion); the
  pixel whose reprojection lies closest to the keypoint wins, if within
  ``cfg.epipolar_max_px``. A numba kernel loops over keypoints and band pixels without
  temporaries (1000 keypoints, 0.5-5 m, 2.5 cm baseline: ~10 ms on 2 cores; the look-up of
  registered depth: < 1 ms). By default the returned point lies on the keypoint's ray at the winning point's
  colour depth (``on_ray=True``), as in the registered case; ``on_ray=False`` returns the
  winning pixel's own 3-D point (the paper's literal rule), off the ray by up to the
  reprojection distance. One check beyond the paper: when a candidate nearer to the colour
  camera (by more than the edge threshold) also reprojects within ``cfg.epipolar_max_px``, the
  winner is a surface the depth camera sees around an occluding edge but the colour camera does
  not, and the keypoint is rejected.

Rejections (NaN rows): keypoint outside the image or not finite; depth missing (<= 0, NaN);
depth outside ``[cfg.min_depth_m, cfg.max_depth_m]`` (Kinect v1 operating range); the depth
pixel on a depth edge: a missing pixel in its 3 x 3 neighbourhood (image border included), or
the neighbourhood's depths spanning more than ``cfg.edge_sigmas * sigma_Z(z) + cfg.edge_floor_m``.
"""

from __future__ import annotations

import logging
import math

import numba
import numpy as np

from ..config import CorrespondConfig
from .camera import KINECT_V1_NOISE, Camera, KinectNoise, Rig

log = logging.getLogger(__name__)

#: largest spacing (depth-image pixels) of the samples along the epipolar segment; with a 3 x 3
#: block around each rounded sample, every pixel within 1 px of the line is visited
EPIPOLAR_STEP_PX = 0.7

_grids: dict[Camera, tuple[np.ndarray, np.ndarray]] = {}


def points_3d(uv, depth, rig, cfg: CorrespondConfig, noise: KinectNoise = KINECT_V1_NOISE,
              on_ray: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """3-D points of keypoints ``uv`` (N, 2; colour-image pixels as given) from ``depth``:
    :func:`points_registered` for a registered rig (or a plain :class:`Camera`),
    :func:`points_epipolar` otherwise. Returns ``(X (N, 3) colour frame, z (N,))``."""
    if isinstance(rig, Camera):
        rig = Rig(rig)
    if rig.registered:
        return points_registered(uv, depth, rig.color, cfg, noise)
    return points_epipolar(uv, depth, rig, cfg, noise, on_ray=on_ray)


def points_registered(uv, depth, cam: Camera, cfg: CorrespondConfig,
                      noise: KinectNoise = KINECT_V1_NOISE) -> tuple[np.ndarray, np.ndarray]:
    """3-D points (colour frame) of keypoints ``uv`` (N, 2) from a depth image ``depth``
    (H x W metres) registered to the colour camera ``cam``: the depth ``z`` of the nearest pixel,
    ``X = cam.backproject(u, v, z)`` (through the undistorted keypoint). Rows of rejected
    keypoints (see the module docstring) are NaN. Returns ``(X (N, 3), z (N,))``."""
    uv = _keypoints(uv)
    depth = _depth(depth, cam, "colour")
    h, w = depth.shape
    col = np.floor(uv[:, 0] + 0.5)
    row = np.floor(uv[:, 1] + 0.5)
    inside = np.isfinite(col) & np.isfinite(row) & (col >= 0) & (col < w) & (row >= 0) & (row < h)
    c = np.where(inside, col, 0).astype(np.intp)
    r = np.where(inside, row, 0).astype(np.intp)
    z = np.where(inside, depth[r, c], np.nan)
    ok = inside & _in_range(z, cfg)
    ok &= _flat(depth, r, c, z, cfg, noise)
    z = np.where(ok, z, np.nan)
    return cam.backproject(uv[:, 0], uv[:, 1], z), z


def points_epipolar(uv, depth, rig: Rig, cfg: CorrespondConfig,
                    noise: KinectNoise = KINECT_V1_NOISE,
                    on_ray: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """3-D points (colour frame) of keypoints ``uv`` (N, 2; colour pixels as given) from a depth
    image ``depth`` (metres) of the rig's depth camera, by the epipolar search of Khoshelham,
    dos Santos & Vosselman (see the module docstring). ``z`` is the colour-frame depth. A
    registered rig falls back to :func:`points_registered`. Returns ``(X (N, 3), z (N,))``."""
    if rig.registered:
        return points_registered(uv, depth, rig.color, cfg, noise)
    uv = _keypoints(uv)
    dcam = rig.depth
    depth = _depth(depth, dcam, "depth")
    n = len(uv)
    X = np.full((n, 3), np.nan)
    if n == 0:
        return X, np.full(0, np.nan)
    R, t = rig.rotation, rig.translation
    xn, yn = rig.color._normalised(uv)
    rays = np.column_stack([xn, yn, np.ones(n)])  # colour frame, z = 1
    good = np.isfinite(rays).all(axis=1)
    rays[~good] = 0.0
    samples = _band_samples(rays, dcam, R, t, cfg)
    samples[~good] = np.nan
    gx, gy = _grid(dcam)
    best_r, best_c, best_d, best_x, front = _epipolar_kernel(
        uv, samples, depth, gx, gy, R, t, rig.color.fx, rig.color.fy, rig.color.cx,
        rig.color.cy, np.array(rig.color.distortion), float(cfg.min_depth_m),
        float(cfg.max_depth_m), float(cfg.epipolar_max_px))
    ok = good & (best_r >= 0) & (best_d <= cfg.epipolar_max_px)
    r, c = np.where(ok, best_r, 0), np.where(ok, best_c, 0)
    zd = np.where(ok, depth[r, c], np.nan)
    ok &= _flat(depth, r, c, zd, cfg, noise)
    # occlusion: a surface in front of the winner also reprojects near the keypoint; the colour
    # camera sees that one, the depth camera sees (around its edge) the one behind it
    with np.errstate(invalid="ignore"):
        occluded = front < best_x[:, 2] - (cfg.edge_sigmas * noise.sigma_z(best_x[:, 2])
                                           + cfg.edge_floor_m)
    if occluded.any():
        log.debug("epipolar search: %d of %d keypoints occluded in the depth camera",
                  int((ok & occluded).sum()), n)
    ok &= ~occluded
    z = np.where(ok, best_x[:, 2], np.nan)
    if on_ray:
        X = rays * z[:, None]
    else:
        X = np.where(ok[:, None], best_x, np.nan)
    return X, z


def _keypoints(uv) -> np.ndarray:
    uv = np.asarray(uv, dtype=float)
    if uv.size == 0:
        return np.zeros((0, 2))
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise ValueError(f"keypoints must be (N, 2) pixel positions, got shape {uv.shape}")
    return uv


def _depth(depth, cam: Camera, which: str) -> np.ndarray:
    depth = np.asarray(depth)
    if depth.shape != (cam.height, cam.width):
        raise ValueError(f"depth image of shape {depth.shape} does not fit the {which} camera "
                         f"{cam.name!r} ({cam.height} x {cam.width})")
    return depth.astype(np.float32, copy=False)


def _in_range(z: np.ndarray, cfg: CorrespondConfig) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return np.isfinite(z) & (z > 0) & (z >= cfg.min_depth_m) & (z <= cfg.max_depth_m)


def _flat(depth: np.ndarray, r: np.ndarray, c: np.ndarray, z: np.ndarray,
          cfg: CorrespondConfig, noise: KinectNoise) -> np.ndarray:
    """True where the 3 x 3 neighbourhood of pixel (r, c) (depth z) is complete and spans at most
    ``edge_sigmas * sigma_Z(z) + edge_floor_m``."""
    h, w = depth.shape
    off = np.arange(-1, 2)
    rr = r[:, None, None] + off[None, :, None]
    cc = c[:, None, None] + off[None, None, :]
    inside = ((rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)).reshape(len(r), 9)
    nb = depth[np.clip(rr, 0, h - 1), np.clip(cc, 0, w - 1)].reshape(len(r), 9).astype(float)
    with np.errstate(invalid="ignore"):
        valid = inside & np.isfinite(nb) & (nb > 0)
        complete = valid.all(axis=1)
        nb = np.where(valid, nb, np.nan)
        span = np.max(nb, axis=1, initial=-np.inf, where=valid) - np.min(
            nb, axis=1, initial=np.inf, where=valid)
        limit = cfg.edge_sigmas * noise.sigma_z(z) + cfg.edge_floor_m
        return complete & (span <= limit)


def _grid(cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Undistorted normalised coordinates (x/z, y/z) of every pixel of ``cam`` (H x W each),
    computed once per camera."""
    g = _grids.get(cam)
    if g is None:
        v, u = np.mgrid[0:cam.height, 0:cam.width].astype(float)
        xn, yn = cam._normalised(np.column_stack([u.ravel(), v.ravel()]))
        g = (xn.reshape(cam.height, cam.width), yn.reshape(cam.height, cam.width))
        if len(_grids) > 8:
            _grids.clear()
        _grids[cam] = g
    return g


def _band_samples(rays: np.ndarray, dcam: Camera, R: np.ndarray, t: np.ndarray,
                  cfg: CorrespondConfig) -> np.ndarray:
    """Positions (N, S, 2) in the depth image of the colour rays (N, 3) between the minimum and
    the maximum depth, uniform in inverse depth (uniform along the line for a sideways baseline),
    S such that neighbouring samples lie at most EPIPOLAR_STEP_PX apart on the longest segment."""
    def at(w):  # depth-image positions of the ray points at colour inverse depth w
        Xc = rays / np.asarray(w, float).reshape(-1, 1)
        return dcam.project((Xc - t) @ R)  # X_depth = R^T (X_color - t)

    w_near, w_far = 1.0 / cfg.min_depth_m, 1.0 / cfg.max_depth_m
    n = len(rays)
    probe = np.linspace(w_far, w_near, 5)
    pts = np.stack([at(np.full(n, wk)) for wk in probe], axis=1)  # (N, 5, 2)
    seg = np.linalg.norm(np.diff(pts, axis=1), axis=2).sum(axis=1)
    seg = seg[np.isfinite(seg)]
    longest = float(seg.max()) if seg.size else 0.0
    s = max(2, int(math.ceil(longest / EPIPOLAR_STEP_PX)) + 1)
    w = np.linspace(w_far, w_near, s)
    Xc = rays[:, None, :] / w[None, :, None]  # (N, S, 3)
    return dcam.project((Xc.reshape(-1, 3) - t) @ R).reshape(n, s, 2)


@numba.njit(cache=True, nogil=True)
def _epipolar_kernel(uv, samples, depth, gx, gy, R, t, fx, fy, cx, cy, dist, zmin, zmax,
                     max_px):
    """For each keypoint: the depth pixel in the 3 x 3 blocks around its band samples whose 3-D
    point (colour frame, depth in [zmin, zmax]) reprojects closest to the keypoint, and the
    smallest colour depth of all candidates reprojecting within ``max_px`` (the front surface)."""
    n, s = samples.shape[0], samples.shape[1]
    h, w = depth.shape
    k1, k2, p1, p2, k3 = dist[0], dist[1], dist[2], dist[3], dist[4]
    best_r = np.full(n, -1, np.int64)
    best_c = np.full(n, -1, np.int64)
    best_d = np.full(n, np.inf)
    best_x = np.full((n, 3), np.nan)
    front = np.full(n, np.inf)
    lim = max_px * max_px
    for i in range(n):
        ku, kv = uv[i, 0], uv[i, 1]
        bd = np.inf
        last_c, last_r = -(1 << 30), -(1 << 30)
        for j in range(s):
            su, sv = samples[i, j, 0], samples[i, j, 1]
            if not (np.isfinite(su) and np.isfinite(sv)):
                continue
            c0 = int(np.floor(su + 0.5))
            r0 = int(np.floor(sv + 0.5))
            if c0 == last_c and r0 == last_r:
                continue  # the same 3 x 3 block as the previous sample
            last_c, last_r = c0, r0
            for r in range(r0 - 1, r0 + 2):
                if r < 0 or r >= h:
                    continue
                for c in range(c0 - 1, c0 + 2):
                    if c < 0 or c >= w:
                        continue
                    zd = depth[r, c]
                    if not (zd > 0.0) or not np.isfinite(zd):
                        continue
                    xd, yd = gx[r, c] * zd, gy[r, c] * zd
                    X = R[0, 0] * xd + R[0, 1] * yd + R[0, 2] * zd + t[0]
                    Y = R[1, 0] * xd + R[1, 1] * yd + R[1, 2] * zd + t[1]
                    Z = R[2, 0] * xd + R[2, 1] * yd + R[2, 2] * zd + t[2]
                    if Z < zmin or Z > zmax:
                        continue
                    x, y = X / Z, Y / Z
                    r2 = x * x + y * y
                    rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
                    xp = x * rad + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
                    yp = y * rad + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
                    du = fx * xp + cx - ku
                    dv = fy * yp + cy - kv
                    d = du * du + dv * dv
                    if d <= lim and Z < front[i]:
                        front[i] = Z
                    if d < bd:
                        bd = d
                        best_r[i], best_c[i] = r, c
                        best_x[i, 0], best_x[i, 1], best_x[i, 2] = X, Y, Z
        if best_r[i] >= 0:
            best_d[i] = np.sqrt(bd)
    return best_r, best_c, best_d, best_x, front
