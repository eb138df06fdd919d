"""Named synthetic RGB-D scenes for the registration tests (``tests/cloud/test_geometric.py``,
``test_odometry.py``, ``test_posegraph.py``, ``test_pipeline.py``, ``test_cli_cloud.py``).

Everything is rendered by :mod:`indoormap.sim.rgbd` on a small camera (``CAM``: the Kinect v1
preset scaled to 320 x 240) so that a frame costs ~20 ms:

* ``corner_room()``: a 5 m x 4 m room, 2.7 m high, no doors, a cupboard in the far corner and a
  table against the east wall, rich textures (seed 11); :func:`corner_view` looks into the
  (5, 4) corner from (2, 1.5, 1.4): three planes and two boxes, a well-constrained view for ICP
  and FPFH;
* ``loop_sequence(texture)``: the room :func:`~indoormap.sim.rgbd.room_from_floor` draws for
  ``SEED`` (1), its furniture and handheld loop (``make_sequence``), rich or poor textures, with
  :class:`MemorySequence` as the ``RgbdSequence``-like object that ``register_sequence`` reads
  (``frames[k].t``, ``len``, ``load(k)``); frames can be replaced by another scene's images to
  force a break.

Truth helpers: :func:`truth_rel` (``T_ij`` of the sim's poses, the project's convention: frame j
into frame i), :func:`rigid_fit` (least-squares rotation + translation of two point sets, no
scale: an independent alignment for trajectory errors), :func:`room_planes` (the room's wall,
floor and ceiling planes in world coordinates, from ``truth/scene.json``'s ``room`` and
``height_m``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from shapely.geometry import box as shapely_box

from indoormap.cloud.camera import Rig, camera_preset
from indoormap.sim import rgbd

CAM = camera_preset("kinect-v1").scaled(320, 240)
RIG = Rig(CAM)
SEED = 1


def look(c, yaw_deg: float, pitch_deg: float = 0.0) -> np.ndarray:
    """T_wc of a camera at ``c`` (world, z up) looking along ``yaw_deg`` (counter-clockwise from
    world x) and ``pitch_deg`` (up positive), no roll; camera x right, y down, z forward."""
    yaw, pitch = math.radians(yaw_deg), math.radians(pitch_deg)
    f = np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw),
                  math.sin(pitch)])
    x = np.cross(f, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(f, x), f])
    T[:3, 3] = c
    return T


def motion(rx_deg: float = 0.0, ry_deg: float = 0.0, rz_deg: float = 0.0, t=(0.0, 0.0, 0.0)):
    """A 4x4 rigid motion: rotation about the camera axes x, then y, then z (degrees), then a
    translation ``t`` (m)."""
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [rx_deg, ry_deg, rz_deg], degrees=True).as_matrix()
    T[:3, 3] = t
    return T


@lru_cache(maxsize=2)
def corner_room(texture: str = "rich") -> rgbd.RoomScene:
    """The 5 m x 4 m room with a cupboard in the (5, 4) corner and a table on the east wall."""
    boxes = [rgbd.Box("cupboard", (4.45, 3.2), 0.8, 0.5, 2.0, math.pi),  # front face at y = 2.95
             rgbd.Box("table", (4.55, 1.2), 1.2, 0.8, 0.75, math.pi / 2)]  # front face at x = 4.15
    return rgbd.make_room_scene(shapely_box(0.0, 0.0, 5.0, 4.0), doors=(), boxes=boxes,
                                texture=texture, rng=np.random.default_rng(11))


def corner_view() -> np.ndarray:
    """T_wc looking into the (5, 4) corner of :func:`corner_room` from (2, 1.5, 1.4)."""
    return look([2.0, 1.5, 1.4], 38.0, -20.0)


def render_frame(scene: rgbd.RoomScene, T_wc: np.ndarray, seed: int = 0, camera=CAM):
    """(rgb, Kinect depth, true depth, surface ids) of ``scene`` seen from ``T_wc``."""
    hits = rgbd.cast(scene, camera, T_wc)
    rgb, _ = rgbd.render(scene, camera, T_wc, rng=np.random.default_rng([seed, 1]))
    depth = rgbd.kinect_depth(hits.depth, hits.incidence, np.random.default_rng([seed, 2]),
                              camera=camera, projector_x_m=rgbd.PROJECTOR_X_M
                              + rgbd.COLOR_FROM_DEPTH_T[0])
    return rgb, depth, hits.depth, hits.surface


@lru_cache(maxsize=4)
def loop_sequence(texture: str = "rich", seed: int = SEED, step: int = 1,
                  frames: int | None = None) -> rgbd.SimulatedRgbd:
    """The handheld loop of ``room_from_floor(seed)`` on ``CAM`` (nothing rendered yet)."""
    return rgbd.make_sequence(seed, texture, frames, camera=CAM, step=step)


def truth_rel(sim, i: int, j: int) -> np.ndarray:
    """True ``T_ij`` (frame j into frame i) of the sim's colour-camera poses."""
    from indoormap.cloud import se3

    return se3.invert(sim.poses[i]) @ sim.poses[j]


@dataclass(frozen=True)
class _Frame:
    t: float


class MemorySequence:
    """An ``RgbdSequence``-like view of a :class:`~indoormap.sim.rgbd.SimulatedRgbd`: positions
    ``picks`` of the sim (default all), rendered on demand and cached; ``replace`` maps a
    position to ``(other_sim, other_position)`` or to ``"blank"`` (black colour, zero depth) or ``"patch"`` (black, depth only on a
    12 x 12 pixel patch)."""

    layout = "tum"  # stamps are times (s): the pipeline's motion-plausibility test applies

    def __init__(self, sim, picks=None, replace: dict | None = None):
        self.sim = sim
        self.picks = list(range(len(sim))) if picks is None else list(picks)
        self.replace = dict(replace or {})
        self.frames = [_Frame(float(sim.stamps[k])) for k in self.picks]
        self._cache: dict = {}
        self.loads = 0

    def __len__(self) -> int:
        return len(self.picks)

    def poses(self) -> np.ndarray:
        """True camera-to-world poses of the positions."""
        return self.sim.poses[self.picks]

    def load(self, k: int):
        self.loads += 1
        if k not in self._cache:
            what = self.replace.get(k)
            if what in ("blank", "patch"):
                rgb, depth = self.sim.frame(self.picks[k])
                depth = np.zeros_like(depth)
                if what == "patch":  # a few points of depth only: too few for ICP
                    depth[100:112, 100:112] = 1.0
                self._cache[k] = (np.zeros_like(rgb), depth)
            elif what is not None:
                other, m = what
                self._cache[k] = other.frame(m)
            else:
                self._cache[k] = self.sim.frame(self.picks[k])
        rgb, depth = self._cache[k]
        return rgb.copy(), depth.copy()


def rigid_fit(P: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R, t minimising sum |R P_k + t - Q_k|^2 (Kabsch, no scale); P, Q (N, 3)."""
    cp, cq = P.mean(axis=0), Q.mean(axis=0)
    H = (P - cp).T @ (Q - cq)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, cq - R @ cp


def trajectory_rmse(est_positions: np.ndarray, true_positions: np.ndarray) -> float:
    """RMSE (m) of estimated positions after the best rigid alignment onto the truth."""
    R, t = rigid_fit(est_positions, true_positions)
    d = est_positions @ R.T + t - true_positions
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


def room_planes(room_xy, height_m: float) -> list[tuple[np.ndarray, float]]:
    """(unit normal n, offset c) of the planes n . X = c bounding the room: each wall edge of
    the polygon ``room_xy`` (list of (x, y)), the floor z = 0 and the ceiling z = height_m."""
    planes = [(np.array([0.0, 0.0, 1.0]), 0.0), (np.array([0.0, 0.0, 1.0]), float(height_m))]
    pts = np.asarray(room_xy, float)
    for a, b in zip(pts, np.roll(pts, -1, axis=0)):
        e = b - a
        n = np.array([-e[1], e[0], 0.0]) / np.linalg.norm(e)
        planes.append((n, float(n[:2] @ a)))
    return planes


def plane_distance(points: np.ndarray, planes) -> np.ndarray:
    """Distance (m) of each of ``points`` (N, 3) to the nearest of ``planes``."""
    d = np.stack([np.abs(points @ n - c) for n, c in planes], axis=1)
    return d.min(axis=1)
