"""Simulated RGB-D captures inside a generated building, on the IMU clock (issue 5).

A field user stops in a room, holds the Kinect at about ``camera_height_m`` (1.4 m) and sweeps
it around for 1-2 s. :func:`render_capture` renders such a capture with the RGB-D simulator of
:mod:`indoormap.sim.rgbd` (scene, ray casting, shading, Kinect v1 depth noise: see that module);
:func:`write_capture` writes it as a TUM folder that ``indoormap cloud`` and a session's
``[[rgbd]]`` entry read.

Frames: the *plan frame* of :class:`~indoormap.sim.floorplan.Floor` (x right, y down, m) is
mapped to the *local frame* (x east, y north, z up, m) by ``plan_to_local`` (3, 3), a rotation
(with or without a reflection) plus a translation; rings are made counter-clockwise after the
mapping. The scene is built with its floor at z = 0 and its poses are lifted by ``z_floor_m``, so
that in :attr:`RenderedCapture.poses` the room's floor is at ``z = z_floor_m`` and its ceiling
at ``z_floor_m + height_m``. Poses are colour-camera-to-local ``T_wc`` (camera x right, y down,
z forward); yaw is counter-clockwise from local x (east), as ``heading`` in
:mod:`indoormap.model.results`.

The room and its doors: the space's free-area polygon, and every door of the floor whose
opening lies within half its wall's thickness (+1 cm) of it, its jambs projected onto the
room's boundary (as :func:`~indoormap.sim.rgbd.room_from_floor` finds them). Furniture: the
boxes :mod:`~indoormap.sim.rgbd` places against the walls, those closer than
:data:`CaptureConfig.furniture_clearance_m` (0.8 m) to the stand point dropped (re-drawn up to
:data:`CaptureConfig.furniture_tries` times while fewer than two are left).

Motion (:func:`sweep_poses`): the user stands at ``stand_xy`` and turns on the spot; the camera
is ``forward_m`` (0.15 m) in front of the body axis along the current yaw, ``camera_height_m``
above the floor. The yaw sweeps from ``centre - A`` to ``centre + A`` (or back, ``direction``)
with a velocity profile that is flat except for cosine ramps over the first and last
``ramp`` (8 %) of the capture, A drawn in 35..45 deg and reduced when the frames are too few for
it at :data:`CaptureConfig.max_step_deg` (2.4 deg) between frames (shown in ``meta["sweep"]``);
pitch a draw in -12..-8 deg plus a slow oscillation of 2.5 deg (within -5..-15 deg), roll
within 1.5 deg, a slow body sway of 1.5 cm, and hand shake as in the handheld loop of
:mod:`~indoormap.sim.rgbd` (sinusoids of 1-3 Hz, 3 mm and 0.3 deg RMS per axis). The result is
checked: the largest rotation and translation between consecutive frames must stay within
``max_step_deg`` and ``max_step_m`` (3 cm), else the sweep is narrowed.

View (:func:`choose_view`): the sweep is centred on ``heading_rad`` unless the room does not
allow it: the median true depth of the first frame must lie in 1..5 m and that of every probed
frame (first, middle, last) be at least 0.8 m with half the pixels in the Kinect's range
(0.4..6 m). At the heading, the sweep starts on the side that sees farther. When the heading
fails, the centre turns towards the room: of the centres 15, 30 .. 180 deg either way (both
directions each) that pass, the one whose worst probed median depth (capped at 3 m) is
largest, less 2 cm per 15 deg turned. When none passes, the best-scoring one is used and a
warning is left in ``meta["warnings"]``.

Depth is *registered* (rendered from the colour camera, the IR projector 10 cm to its left, as
:func:`~indoormap.sim.rgbd.make_sequence` with ``registered=True``); colour images are RGB
(the channel order of :func:`~indoormap.sim.rgbd.render`).

Output (:func:`write_capture`), the TUM layout of :func:`~indoormap.sim.rgbd.simulate_rgbd`:
``rgb/<stamp>.png``, ``depth/<stamp>.png`` (uint16, metres x 5000, 0 = missing), ``rgb.txt``,
``depth.txt``, ``camera.json`` (``width, height, fx, fy, cx, cy``, ``distortion`` when any),
stamps with 6 decimals on the IMU clock; ``truth/trajectory.tum`` (colour camera to local,
TUM ``t tx ty tz qx qy qz qw``) and ``truth/capture.json`` (``meta``).
"""

from __future__ import annotations

import json
import logging
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.polygon import orient

from ..cloud.camera import KINECT_V1_SIGMA_D, Camera, camera_preset
from ..errors import InputError, OutputExistsError
from . import rgbd
from .rgbd import (COLOR_FROM_DEPTH_T, DISPARITY_C0, DISPARITY_C1, PROJECTOR_X_M,
                   TEXTURES, Box, RoomScene, cast, kinect_depth, make_room_scene)

log = logging.getLogger(__name__)

__all__ = ["RenderedCapture", "CaptureConfig", "render_capture", "write_capture", "sweep_poses",
           "choose_view", "room_in_local", "slug", "step_sizes"]

#: The projector in the colour camera's frame for registered depth (the IR camera 2.5 cm to the
#: left of the colour camera, its projector 7.5 cm further left).
_PROJECTOR_COLOR_X_M = PROJECTOR_X_M + COLOR_FROM_DEPTH_T[0]


@dataclass(frozen=True)
class CaptureConfig:
    """Constants of the capture simulator (not user configuration; see the module text).

    Angles in degrees, lengths in metres, frequencies in Hz."""

    forward_m: float = 0.15
    sweep_deg: tuple[float, float] = (35.0, 45.0)
    ramp: float = 0.08
    pitch_deg: tuple[float, float] = (-12.0, -8.0)
    pitch_wave_deg: float = 2.5
    roll_deg: float = 1.5
    sway_m: float = 0.015
    sway_hz: tuple[float, float] = (0.3, 0.8)
    shake_m: float = 0.003
    shake_deg: float = 0.3
    shake_hz: tuple[float, float] = (1.0, 3.0)
    max_step_deg: float = 2.4
    max_step_m: float = 0.03
    furniture_clearance_m: float = 0.8
    furniture_tries: int = 6
    view_first_m: tuple[float, float] = (1.0, 5.0)
    view_min_m: float = 0.8
    view_step_deg: float = 15.0
    view_open_m: float = 3.0
    color_noise: float = 2.0


CONFIG = CaptureConfig()


@dataclass(frozen=True)
class RenderedCapture:
    """A rendered capture.

    name : slug of the room label (``"room_103_office"``); label : the room's label; stamps :
    (K,) s on the IMU clock (rounded to the microsecond, as written); poses : (K, 4, 4)
    colour-camera-to-local ``T_wc`` (local: x east, y north, z up; the floor at ``z_floor_m``);
    camera : the colour camera; color : K images (H, W, 3) uint8 **RGB**; depth : K images
    (H, W) float32 m, 0 = missing (Kinect v1 noise, registered to the colour camera); meta :
    plain data (room polygon and doors in local, floor level, z_floor, stand point, heading,
    view centre, sweep, furniture, camera, noise; see ``truth/capture.json``).
    """

    name: str
    label: str
    stamps: np.ndarray
    poses: np.ndarray
    camera: Camera
    color: list[np.ndarray]
    depth: list[np.ndarray]
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.stamps)


# ============================================================================ room and view


def slug(label: str) -> str:
    """``"103 Office"`` -> ``"room_103_office"`` (lower case, runs of other characters ``_``)."""
    s = re.sub(r"[^a-z0-9]+", "_", str(label).lower()).strip("_") or "unnamed"
    return s if s.startswith("room") else f"room_{s}"


def _check_plan_to_local(plan_to_local) -> np.ndarray:
    M = np.asarray(plan_to_local, dtype=float)
    if M.shape != (3, 3) or not np.all(np.isfinite(M)):
        raise InputError(f"plan_to_local must be a finite 3x3 matrix, got shape {M.shape}")
    A = M[:2, :2]
    if not np.allclose(M[2], [0.0, 0.0, 1.0], atol=1e-9) or \
            not np.allclose(A.T @ A, np.eye(2), atol=1e-6):
        raise InputError("plan_to_local must be a rotation (with or without a reflection) plus "
                         "a translation in metres: [[a, b, tx], [c, d, ty], [0, 0, 1]] with "
                         "[[a, b], [c, d]] orthonormal")
    return M


def room_in_local(floor, space_index: int, plan_to_local) -> tuple[Polygon, list, str]:
    """The room ``floor.spaces[space_index]`` in the local frame: (polygon counter-clockwise,
    doors ``[((x0, y0), (x1, y1)), ...]`` on its boundary, label). Raises InputError when the
    index is out of range or the space is not a room (a corridor or a stair)."""
    M = _check_plan_to_local(plan_to_local)
    n = len(floor.spaces)
    if isinstance(space_index, bool) or int(space_index) != space_index or \
            not 0 <= int(space_index) < n:
        raise InputError(f"space index {space_index!r} is outside 0..{n - 1}")
    sp = floor.spaces[int(space_index)]
    if sp.space != "room" or sp.polygon is None:
        raise InputError(f"space {int(space_index)} ({sp.label!r}) is a {sp.space}, not a room")

    def to_local(p):
        x, y = float(p[0]), float(p[1])
        return (M[0, 0] * x + M[0, 1] * y + M[0, 2], M[1, 0] * x + M[1, 1] * y + M[1, 2])

    ring = sp.polygon.exterior
    doors = []
    for d in floor.doors:
        t = floor.walls[d.wall].thickness_m
        if LineString([d.a, d.b]).distance(sp.polygon) <= t / 2 + 0.01:
            pa = ring.interpolate(ring.project(Point(d.a))).coords[0]
            pb = ring.interpolate(ring.project(Point(d.b))).coords[0]
            doors.append((to_local(pa), to_local(pb)))
    room = orient(Polygon([to_local(p) for p in ring.coords]), 1.0)
    return room, doors, sp.label


def _furniture(rng: np.random.Generator, room: Polygon, doors, stand, height_m: float,
               cfg: CaptureConfig) -> tuple[list[Box], int]:
    """Boxes against the walls (as :func:`~indoormap.sim.rgbd.make_room_scene` places them),
    none nearer than ``cfg.furniture_clearance_m`` to ``stand``; (boxes, draws used)."""
    p = Point(stand)
    best: list[Box] = []
    for k in range(max(1, cfg.furniture_tries)):
        boxes = rgbd._place_boxes(rng, room, doors, 0.8, height_m)
        keep = [b for b in boxes if b.footprint().distance(p) >= cfg.furniture_clearance_m]
        if len(keep) > len(best):
            best = keep
        if len(best) >= 2 or len(keep) == len(boxes):
            return best, k + 1
    return best, max(1, cfg.furniture_tries)


# ============================================================================ motion


def _waves(rng: np.random.Generator, channels: int, band: tuple[float, float], rms: float,
           n: int = 4):
    """Random sinusoids (channels, n): frequencies in ``band`` Hz, phases, amplitudes scaled to
    ``rms`` per channel."""
    f = rng.uniform(band[0], band[1], (channels, n))
    ph = rng.uniform(0.0, 2 * np.pi, (channels, n))
    a = rng.standard_normal((channels, n))
    a *= rms / np.sqrt((a ** 2).sum(axis=1, keepdims=True) / 2.0)
    return f, a, ph


def _eval(w, t: np.ndarray) -> np.ndarray:
    f, a, ph = w
    return (a[:, :, None] * np.sin(2 * np.pi * f[:, :, None] * t[None, None, :]
                                   + ph[:, :, None])).sum(axis=1)


def _profile(K: int, ramp: float) -> np.ndarray:
    """(K,) sweep positions -1..1: flat velocity with cosine ramps over ``ramp`` of each end."""
    s = np.linspace(0.0, 1.0, 4001)
    v = np.ones_like(s)
    if ramp > 0:
        r = float(ramp)
        v = np.where(s < r, 0.5 * (1 - np.cos(np.pi * s / r)), v)
        v = np.where(s > 1 - r, 0.5 * (1 - np.cos(np.pi * (1 - s) / r)), v)
    x = np.concatenate([[0.0], np.cumsum((v[1:] + v[:-1]) / 2 * np.diff(s))])
    x = 2 * x / x[-1] - 1
    return np.interp(np.linspace(0.0, 1.0, K), s, x)


@dataclass(frozen=True)
class _Motion:
    """The random draws of a sweep (independent of its centre, direction and amplitude)."""

    amplitude: float  # rad, the drawn half-sweep before the frame-rate limit
    pitch: float
    pitch_wave: tuple
    roll_wave: tuple
    sway: tuple
    shake_p: tuple
    shake_r: tuple


def _draw_motion(rng: np.random.Generator, cfg: CaptureConfig) -> _Motion:
    amp = math.radians(float(rng.uniform(*cfg.sweep_deg)))
    pitch = math.radians(float(rng.uniform(*cfg.pitch_deg)))
    slow = (0.2, 0.6)
    pw = _waves(rng, 1, slow, 1.0, 2)
    rw = _waves(rng, 1, slow, 1.0, 2)
    # scale slow waves to their peak over a long span, so that the bounds hold for any capture
    tt = np.linspace(0.0, 10.0, 2001)
    pw = (pw[0], pw[1] * math.radians(cfg.pitch_wave_deg) / np.abs(_eval(pw, tt)).max(), pw[2])
    rw = (rw[0], rw[1] * math.radians(cfg.roll_deg) / np.abs(_eval(rw, tt)).max(), rw[2])
    sway = _waves(rng, 3, cfg.sway_hz, 1.0, 2)
    sway = (sway[0], sway[1] * cfg.sway_m / np.abs(_eval(sway, tt)).max(axis=1)[:, None], sway[2])
    shake_p = _waves(rng, 3, cfg.shake_hz, cfg.shake_m)
    shake_r = _waves(rng, 3, cfg.shake_hz, math.radians(cfg.shake_deg))
    return _Motion(amp, pitch, pw, rw, sway, shake_p, shake_r)


def sweep_poses(stand_xy, centre_yaw: float, amplitude: float, direction: int, K: int,
                rate_hz: float, camera_height_m: float, motion: _Motion,
                cfg: CaptureConfig = CONFIG) -> tuple[np.ndarray, np.ndarray]:
    """Camera-to-world poses (K, 4, 4) of a sweep (floor at z = 0) and the swept yaw (K,) rad:
    yaw from ``centre_yaw - direction * amplitude`` to ``centre_yaw + direction * amplitude``,
    the camera ``cfg.forward_m`` ahead of the body axis at ``stand_xy``."""
    from scipy.spatial.transform import Rotation

    t = np.arange(K) / float(rate_hz)
    yaw = centre_yaw + direction * amplitude * _profile(K, cfg.ramp)
    pitch = motion.pitch + _eval(motion.pitch_wave, t)[0]
    roll = _eval(motion.roll_wave, t)[0]
    f = np.column_stack([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), np.sin(pitch)])
    x = np.cross(f, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(f, x)
    R = np.stack([x, y, f], axis=2)
    rv = _eval(motion.shake_r, t).T
    rv[:, 2] += roll
    R = R @ Rotation.from_rotvec(rv).as_matrix()
    T = np.tile(np.eye(4), (K, 1, 1))
    T[:, :3, :3] = R
    T[:, 0, 3] = stand_xy[0] + cfg.forward_m * np.cos(yaw)
    T[:, 1, 3] = stand_xy[1] + cfg.forward_m * np.sin(yaw)
    T[:, 2, 3] = camera_height_m
    T[:, :3, 3] += (_eval(motion.sway, t) + _eval(motion.shake_p, t)).T
    return T, yaw


def step_sizes(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation angles (K-1,) rad and translations (K-1,) m between consecutive poses."""
    Rr = np.einsum("kji,kjl->kil", poses[:-1, :3, :3], poses[1:, :3, :3])
    cosang = np.clip((np.trace(Rr, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)
    return np.arccos(cosang), np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)


def _fit_amplitude(stand, centre, motion, K, rate_hz, height, cfg) -> float:
    """The drawn half-sweep, narrowed until the steps stay within the limits (rad)."""
    flat = 2.0 / (1.0 - cfg.ramp)  # peak velocity of the profile, per unit of the capture
    amp = min(motion.amplitude, math.radians(cfg.max_step_deg) * (K - 1) / flat)
    for _ in range(150):
        worst_ang, worst_dist = 0.0, 0.0
        for direction in (1, -1):
            T, _ = sweep_poses(stand, centre, amp, direction, K, rate_hz, height, motion, cfg)
            ang, dist = step_sizes(T)
            worst_ang, worst_dist = max(worst_ang, ang.max()), max(worst_dist, dist.max())
        if worst_ang <= math.radians(cfg.max_step_deg) and worst_dist <= cfg.max_step_m:
            return amp
        amp *= 0.98
    raise InputError(f"{K} frames at {rate_hz:g} Hz leave no sweep within "
                     f"{cfg.max_step_deg:g} deg / {cfg.max_step_m * 100:g} cm between frames "
                     "(the hand shake alone exceeds it: raise the frame rate)")


def _probe_camera(camera: Camera) -> Camera:
    w = 80
    return camera.scaled(w, max(2, int(round(camera.height * w / camera.width))))


def _view_figures(scene: RoomScene, probe: Camera, poses: np.ndarray) -> list[dict]:
    """Median true depth and fraction of pixels within the Kinect's range (0.4..6 m) of the
    first, middle and last pose."""
    out = []
    for k in (0, len(poses) // 2, len(poses) - 1):
        z = cast(scene, probe, poses[k]).depth
        z = z[z > 0]
        med = float(np.median(z)) if z.size else 0.0
        out.append({"frame": int(k), "median_m": med,
                    "in_range": float(np.mean((z >= 0.4) & (z <= 6.0))) if z.size else 0.0})
    return out


def choose_view(scene: RoomScene, camera: Camera, stand_xy, heading_rad: float, amplitude: float,
                K: int, rate_hz: float, camera_height_m: float, motion: _Motion,
                cfg: CaptureConfig = CONFIG) -> dict:
    """The sweep's centre yaw and direction (see the module text): ``{"centre_yaw_rad",
    "direction", "turned_deg", "probes", "ok"}``."""
    probe = _probe_camera(camera)
    lo, hi = cfg.view_first_m

    def candidate(off: float) -> list[dict]:
        centre = heading_rad + math.radians(off)
        out = []
        for direction in (1, -1):
            T, _ = sweep_poses(stand_xy, centre, amplitude, direction, K, rate_hz,
                               camera_height_m, motion, cfg)
            fig = _view_figures(scene, probe, T)
            first = fig[0]["median_m"]
            ok = (lo <= first <= hi and all(f["median_m"] >= cfg.view_min_m and
                                            f["in_range"] >= 0.5 for f in fig))
            # how open the worst probed view is (capped: beyond cfg.view_open_m all are equal),
            # less a little per step turned away from the heading
            worst = min(min(f["median_m"], cfg.view_open_m) * min(1.0, 2 * f["in_range"])
                        for f in fig)
            score = worst - 0.02 * abs(off) / cfg.view_step_deg - (0.0 if first <= hi else 1.0)
            out.append({"centre_yaw_rad": centre, "direction": direction, "turned_deg": off,
                        "probes": fig, "ok": ok, "_first": first, "_score": score})
        return out

    def pick(cands: list[dict], turned: bool) -> dict:
        good = [c for c in cands if c["ok"]]
        if good and not turned:  # at the heading: start on the side that sees farther
            best = max(good, key=lambda c: c["_first"])
        elif good:  # turned: the most open view, nearest the heading among equals
            best = max(good, key=lambda c: c["_score"])
        else:
            best = max(cands, key=lambda c: c["_score"])
        return {k: v for k, v in best.items() if not k.startswith("_")}

    at_heading = candidate(0.0)
    if any(c["ok"] for c in at_heading):
        return pick(at_heading, False)
    n_steps = int(round(180.0 / cfg.view_step_deg))
    offsets = [j * cfg.view_step_deg for j in range(1, n_steps + 1)]
    offsets += [-o for o in offsets[:-1]]  # 180 and -180 are the same direction
    cands = at_heading + [c for off in offsets for c in candidate(off)]
    return pick(cands, True)


# ============================================================================ rendering


def render_capture(floor, space_index: int, plan_to_local: np.ndarray, z_floor_m: float,
                   stand_xy, heading_rad: float, t0: float, rng: np.random.Generator,
                   frames: int = 36, rate_hz: float = 30.0, camera_height_m: float = 1.4,
                   camera: Camera | None = None, texture: str = "rich", level: int = 0,
                   height_m: float = 2.7) -> RenderedCapture:
    """Render a capture in room ``floor.spaces[space_index]`` of a generated floor.

    floor : :class:`~indoormap.sim.floorplan.Floor` (plan frame, y down); plan_to_local :
    (3, 3) plan (x, y) to local (x, y); z_floor_m : the local z of the room's floor;
    stand_xy : (2,) where the user stands, local m; heading_rad : the direction the user faces,
    counter-clockwise from local x (east); t0 : the first frame's stamp on the IMU clock, s;
    rng : every random draw (furniture, textures, motion, noise); frames, rate_hz : K frames
    at ``t0 + k / rate_hz``; camera : the colour camera (default ``kinect-v1``; any size);
    texture : ``rich`` | ``poor``; level : the floor number (for ``meta``); height_m : floor to
    ceiling. See the module text for the motion and the view. Raises InputError on a space
    index out of range or not a room, frames < 2, a stand point outside the room (or within
    0.2 m of a wall: the camera is 0.15 m ahead of it), a ``plan_to_local`` that is not rigid,
    or bad numbers.
    """
    cfg = CONFIG
    tick = time.perf_counter()
    camera = camera or camera_preset("kinect-v1")
    if not isinstance(camera, Camera):
        raise InputError(f"camera must be an indoormap Camera, got {type(camera).__name__}")
    if isinstance(frames, bool) or int(frames) != frames or frames < 2:
        raise InputError(f"frames {frames!r} must be an integer >= 2")
    K = int(frames)
    for name, v in (("rate_hz", rate_hz), ("z_floor_m", z_floor_m), ("heading_rad", heading_rad),
                    ("t0", t0), ("camera_height_m", camera_height_m), ("height_m", height_m)):
        if not math.isfinite(float(v)):
            raise InputError(f"{name} {v!r} must be a finite number")
    if not 1.0 <= rate_hz <= 120.0:
        raise InputError(f"frame rate {rate_hz} Hz is outside 1..120 Hz")
    if not 2.2 <= height_m <= 6.0:
        raise InputError(f"room height {height_m} m is outside 2.2..6 m")
    if not 0.3 <= camera_height_m <= height_m - 0.2:
        raise InputError(f"camera height {camera_height_m} m is outside 0.3 m..ceiling - 0.2 m")
    if texture not in TEXTURES:
        raise InputError(f"texture {texture!r} must be one of {', '.join(TEXTURES)}")
    room, doors, label = room_in_local(floor, space_index, plan_to_local)
    stand = np.asarray(stand_xy, dtype=float).reshape(-1)
    if stand.shape != (2,) or not np.all(np.isfinite(stand)):
        raise InputError(f"stand point {stand_xy!r} must be two finite numbers (x, y) m")
    if not room.contains(Point(stand)):
        raise InputError(f"stand point ({stand[0]:.2f}, {stand[1]:.2f}) is outside room "
                         f"{label!r} (space {int(space_index)}; bounds "
                         + ", ".join(f"{v:.2f}" for v in room.bounds) + ")")
    wall_m = float(room.exterior.distance(Point(stand)))
    if wall_m < cfg.forward_m + 0.05:
        raise InputError(f"stand point ({stand[0]:.2f}, {stand[1]:.2f}) is {wall_m:.2f} m from a "
                         f"wall of room {label!r}: the camera needs {cfg.forward_m + 0.05:.2f} m")
    boxes, draws = _furniture(rng, room, doors, stand, float(height_m), cfg)
    scene = make_room_scene(room, doors, float(height_m), rng, texture, boxes,
                            meta={"label": label, "space_index": int(space_index)})
    motion = _draw_motion(rng, cfg)
    noise_seed = int(rng.integers(2**62))
    amp = _fit_amplitude(stand, float(heading_rad), motion, K, float(rate_hz),
                         float(camera_height_m), cfg)
    view = choose_view(scene, camera, stand, float(heading_rad), amp, K, float(rate_hz),
                       float(camera_height_m), motion, cfg)
    warnings = []
    if not view["ok"]:
        msg = (f"room {label!r}: no sweep direction from ({stand[0]:.2f}, {stand[1]:.2f}) sees "
               f"walls {cfg.view_first_m[0]:g}..{cfg.view_first_m[1]:g} m away; using the best "
               f"(turned {view['turned_deg']:+.0f} deg)")
        warnings.append(msg)
        log.warning("%s", msg)
    poses0, yaw = sweep_poses(stand, view["centre_yaw_rad"], amp, view["direction"], K,
                              float(rate_hz), float(camera_height_m), motion, cfg)
    color, depth = [], []
    t_render = time.perf_counter()
    for k in range(K):
        hits = cast(scene, camera, poses0[k])
        color.append(rgbd._shade(scene, hits, np.random.default_rng([noise_seed, k, 1]),
                                 cfg.color_noise))
        depth.append(kinect_depth(hits.depth, hits.incidence,
                                  np.random.default_rng([noise_seed, k, 2]), camera=camera,
                                  projector_x_m=_PROJECTOR_COLOR_X_M))
    render_s = time.perf_counter() - t_render
    poses = poses0.copy()
    poses[:, 2, 3] += float(z_floor_m)
    stamps = np.round(float(t0) + np.arange(K) / float(rate_hz), 6)
    ang, dist = step_sizes(poses)
    valid = [float(np.count_nonzero(d)) / d.size for d in depth]
    med0 = float(np.median(depth[0][depth[0] > 0])) if np.any(depth[0] > 0) else 0.0
    M = np.asarray(plan_to_local, float)
    meta = {
        "format": "indoormap simulated RGB-D capture, truth",
        "frame": "local: x east, y north, z up, metres; poses colour camera to local (T_wc)",
        "name": slug(label), "label": label, "space_index": int(space_index), "level": int(level),
        "z_floor_m": float(z_floor_m), "height_m": float(height_m),
        "plan_to_local": M.tolist(),
        "room": [list(p) for p in room.exterior.coords[:-1]], "room_area_m2": float(room.area),
        "doors": [{"a": list(a), "b": list(b)} for a, b in doors],
        "boxes": [b.to_json() for b in boxes], "furniture_draws": draws,
        "lights": (scene.lights + [0.0, 0.0, float(z_floor_m)]).tolist(),
        "texture": texture, "stand_xy": stand.tolist(), "heading_rad": float(heading_rad),
        "camera_height_m": float(camera_height_m), "t0": float(t0), "frames": K,
        "rate_hz": float(rate_hz), "duration_s": float(stamps[-1] - stamps[0]),
        "color_order": "RGB",
        "camera": rgbd._camera_json(camera), "camera_name": camera.name,
        "registered_depth": True,
        "view": {"centre_yaw_rad": float(view["centre_yaw_rad"]),
                 "turned_deg": float(view["turned_deg"]), "ok": bool(view["ok"]),
                 "probes": view["probes"]},
        "sweep": {"profile": f"flat velocity, cosine ramps over {cfg.ramp:g} of each end",
                  "amplitude_deg": math.degrees(amp),
                  "drawn_amplitude_deg": math.degrees(motion.amplitude),
                  "direction": int(view["direction"]),
                  "yaw_start_rad": float(yaw[0]), "yaw_end_rad": float(yaw[-1]),
                  "pitch_deg": math.degrees(motion.pitch), "pitch_wave_deg": cfg.pitch_wave_deg,
                  "roll_deg": cfg.roll_deg, "forward_m": cfg.forward_m, "sway_m": cfg.sway_m,
                  "shake_m": cfg.shake_m, "shake_deg": cfg.shake_deg,
                  "shake_band_hz": list(cfg.shake_hz),
                  "max_step_deg": float(np.degrees(ang.max())),
                  "max_step_m": float(dist.max())},
        "depth_noise": {"model": "Kinect v1, disparity domain (Khoshelham & Elberink 2012)",
                        "c0": DISPARITY_C0, "c1": DISPARITY_C1, "sigma_d": KINECT_V1_SIGMA_D,
                        "projector_x_m": _PROJECTOR_COLOR_X_M},
        "first_median_depth_m": med0, "valid_depth_fraction": float(np.mean(valid)),
        "render_s_per_frame": round(render_s / K, 4),
        "generation_s": round(time.perf_counter() - tick, 3),
        "warnings": warnings,
    }
    log.info("capture %s: %d frames, sweep +-%.0f deg (turned %+.0f deg), %.3f s per frame",
             meta["name"], K, meta["sweep"]["amplitude_deg"], view["turned_deg"], render_s / K)
    return RenderedCapture(slug(label), label, stamps, poses, camera, color, depth, meta)


# ============================================================================ output


def write_capture(out_dir, capture: RenderedCapture) -> None:
    """Write ``capture`` to ``out_dir`` in TUM layout (see the module text). ``out_dir`` must not
    exist or be an empty folder (else OutputExistsError); everything is written to a temporary
    folder beside it that is renamed into place at the end."""
    from ..output import jsonable, output_folder

    out_dir = Path(out_dir)
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        raise OutputExistsError("capture folder exists and is not empty", path=str(out_dir))
    K = len(capture.stamps)
    if not (len(capture.color) == len(capture.depth) == len(capture.poses) == K) or K == 0:
        raise ValueError("a capture needs as many colour, depth images and poses as stamps")
    with output_folder(out_dir, overwrite=out_dir.exists()) as tmp:
        for sub in ("rgb", "depth", "truth"):
            (tmp / sub).mkdir()
        head = "# file: 'indoormap simulated capture' (" + capture.name + ")"
        rgb_lines = ["# color images", head, "# timestamp filename"]
        depth_lines = ["# depth maps", head, "# timestamp filename"]
        for t, rgb, depth in zip(capture.stamps, capture.color, capture.depth):
            line_c, line_d = rgbd.write_frame_pair(tmp, t, t, rgb, depth)
            rgb_lines.append(line_c)
            depth_lines.append(line_d)
        (tmp / "rgb.txt").write_text("\n".join(rgb_lines) + "\n", encoding="utf-8")
        (tmp / "depth.txt").write_text("\n".join(depth_lines) + "\n", encoding="utf-8")
        _dump(tmp / "camera.json", rgbd._camera_json(capture.camera), jsonable)
        traj = ["# ground truth trajectory", head,
                "# timestamp tx ty tz qx qy qz qw (colour camera to local: x east, y north, z up)"]
        traj += [rgbd._tum_line(t, T) for t, T in zip(capture.stamps, capture.poses)]
        (tmp / "truth" / "trajectory.tum").write_text("\n".join(traj) + "\n", encoding="utf-8")
        _dump(tmp / "truth" / "capture.json",
              {**capture.meta, "files": ["rgb/", "depth/", "rgb.txt", "depth.txt", "camera.json",
                                         "truth/trajectory.tum", "truth/capture.json"]}, jsonable)
    log.info("wrote %s: %d frames", out_dir, K)


def _dump(path: Path, doc, jsonable) -> None:
    path.write_text(json.dumps(jsonable(doc), indent=1, allow_nan=False) + "\n", encoding="utf-8")
