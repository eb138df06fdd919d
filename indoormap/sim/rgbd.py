"""Simulated RGB-D sequences with ground truth: a room of a generated building rendered on the
CPU, Kinect v1 depth noise, a handheld loop (``indoormap simulate rgbd``, issue 4).

Frames (conventions of :mod:`indoormap.cloud.camera`): world x, y horizontal, z up, metres;
camera x right, y down, z forward; a pose is the camera-to-world 4x4 ``T_wc``. A room comes
from :func:`room_from_floor` (a room of the floor that ``indoormap simulate plan --seed N``
draws, plan y flipped to point up: ``(x, y) -> (x, -y)``) or is any shapely Polygon.

Scene (:func:`make_room_scene`): the room's walls (inner faces, ``height_m`` high) with door
openings ``door_height_m`` (2.0 m) high and their reveals (jambs and soffit) through a wall
``wall_thickness_m`` (0.15 m) thick; behind each door a corridor floor, ceiling and a back wall
``corridor_m`` beyond the wall; floor, ceiling; 2-5 furniture boxes (table, cupboard, shelf,
sideboard) standing against walls, clear of the doors and of the walk loop; an enclosing box 40
m away so that every ray hits something. ``texture="rich"``: procedural textures (fractal value
noise on plastered walls with a skirting board, posters of random shapes and text-like lines,
wood planks on the floor, ceiling tiles, cupboard doors, books on shelves, tiled corridor);
``"poor"``: every surface one uniform colour (all walls the same), so that an image holds only
smooth Lambert shading, the silhouettes of the geometry and sensor noise.

Rendering (:func:`render`, :func:`cast`): Open3D's ``RaycastingScene`` (Embree) on all pixels
at once, with ray directions ``(x/z, y/z, 1)`` so that the hit distance *is* the depth along the
optical axis. Colour = albedo (bilinear texture lookup at the hit's surface coordinates) x
(ambient + Lambert from two point lights below the ceiling, falling off as 1 / (1 + (r/3 m)^2))
+ Gaussian noise (``color_noise`` grey levels, 2), rounded and clipped to uint8. No cast
shadows, no inter-reflection.

Depth (:func:`kinect_depth`), Kinect v1 in the disparity domain (Khoshelham & Elberink 2012):
``d = (1/Z - c0) / c1`` with ``c1 = -KINECT_V1_M_OVER_FB`` (so that ``|dZ/dd| = |c1| Z^2``, the
slope of :class:`~indoormap.cloud.camera.KinectNoise`) and ``c0 = 3.3309495``
(``RgbdLoadConfig.disparity_c0``; 0.4..10 m map to d = 292..1134); ``d + N(0, sigma_d)`` is
rounded to an integer (the disparity quantization) and mapped back. The depth error is thus the
Gaussian term *plus* the rounding: its standard deviation is close to
``|c1| Z^2 sqrt(sigma_d^2 + 1/12)`` (Sheppard; 1.155 sigma_Z for sigma_d = 1/2) and every value
lies on a level ``1 / (c0 + c1 k)``. Missing depth (0): true depth outside
``min_depth_m..max_depth_m`` (0.4..6 m); incidence (ray vs surface normal) above
``max_incidence_deg`` (75); the projector's shadow (the IR projector 7.5 cm left of the IR
camera: a pixel is dark when a surface nearer to the projector covers it, computed per image row
from the projector column ``u + f b / Z``, so the band right of a foreground edge is
``f b (1/Z_near - 1/Z_far)`` pixels wide, as on a real Kinect); a band of ``edge_band_px`` on
the far side of every depth jump above ``edge_jump_m`` (5 cm); random dropout (0.5 %).

Trajectory (:func:`handheld_loop`, :class:`HandheldLoop`): a superellipse (|x/a|^4 + |y/b|^4 =
1, a rounded rectangle) inscribed in the largest rectangle that keeps ``clearance_m`` (0.8 m)
from the walls and the furniture, walked counter-clockwise at ``speed_mps`` and sampled at
``rate_hz``; the camera ``camera_height_m`` above the floor, yaw along the outward normal plus
a smooth offset (3 loop harmonics, at most ``yaw_offset_deg`` = 30), pitch ``pitch_deg`` (-10)
plus 3 deg of slow harmonics, roll within 2 deg; hand shake as a sum of sinusoids at the
loop's harmonics inside ``shake_band_hz`` (1-3 Hz), ``shake_m`` (3 mm) and ``shake_deg``
(0.3 deg) RMS per axis. Every term is periodic in the loop period, so the motion is smooth
across the closing point; the last frame is the first frame's pose exactly (the closing error of
an estimate is its end-to-start transform).

Unregistered depth (``registered=False``): the depth image comes from a separate IR camera
(640x480, f = 580, c = (319.5, 239.5), scaled with the colour camera) with
``X_color = R X_depth + t``, R = I, t = (-0.025, 0, 0) (the colour camera 2.5 cm right of the IR
camera). Registered depth is rendered from the colour camera (the projector then 10 cm to its
left).

Output (:func:`simulate_rgbd`), TUM layout: ``rgb/<stamp>.png``, ``depth/<stamp>.png``
(uint16, metres x 5000, 0 = missing), ``rgb.txt``, ``depth.txt``, ``camera.json``
(``width, height, fx, fy, cx, cy``, and ``depth`` when unregistered), ``truth/trajectory.tum``
(the colour camera's ``T_wc`` at the rgb stamps), ``truth/scene.json``, ``summary.json``.
"""

from __future__ import annotations

import functools
import json
import logging
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import cv2
import numba
import numpy as np
from shapely import contains_xy
from shapely.geometry import LineString, Point, Polygon, box as shapely_box
from shapely.geometry.polygon import orient
from shapely.ops import unary_union

from ..cloud.camera import KINECT_V1_M_OVER_FB, KINECT_V1_SIGMA_D, Camera, camera_preset
from ..errors import InputError, OutputExistsError

log = logging.getLogger(__name__)

__all__ = [
    "Box", "RoomScene", "FloorRoom", "Hits", "HandheldLoop", "SimulatedRgbd",
    "make_room_scene", "room_from_floor", "cast", "render", "kinect_depth", "handheld_loop",
    "make_loop", "make_sequence", "simulate_rgbd", "disparity_levels",
    "DISPARITY_C0", "DISPARITY_C1", "KINECT_IR_CAMERA", "COLOR_FROM_DEPTH_T", "PROJECTOR_X_M",
]

#: Z = 1 / (c0 + c1 d): c0 of ``RgbdLoadConfig.disparity_c0`` (1/m), c1 = -m/(f b) of
#: :data:`~indoormap.cloud.camera.KINECT_V1_M_OVER_FB` (1/m per disparity unit).
DISPARITY_C0 = 3.3309495
DISPARITY_C1 = -KINECT_V1_M_OVER_FB
DISPARITY_MAX = 2047  # 11-bit; 2047 means "no measurement"
#: The Kinect v1 IR (depth) camera: 640x480, f = 580 px (Konolige & Mihelich).
KINECT_IR_CAMERA = Camera(640, 480, 580.0, 580.0, 319.5, 239.5, name="kinect-v1-ir")
#: X_color = R X_depth + t: the colour camera 2.5 cm to the right of the IR camera.
COLOR_FROM_DEPTH_T = (-0.025, 0.0, 0.0)
#: x of the IR projector in the IR camera frame (7.5 cm to its left).
PROJECTOR_X_M = -0.075
DEPTH_SCALE = 5000.0  # TUM: depth units per metre
TEXTURES = ("rich", "poor")
BOX_KINDS = ("table", "cupboard", "shelf", "sideboard")

_TEXEL_M = 0.004
_AMBIENT = 0.32
_LIGHT_POWER = 0.85
_LIGHT_FALLOFF_M = 3.0
_FAR_M = 40.0


# ================================================================================ scene


@dataclass(frozen=True)
class Box:
    """A furniture box: ``kind`` (table|cupboard|shelf|sideboard), footprint centre ``centre``
    (x, y) m, ``width`` along ``yaw`` (rad, counter-clockwise from world x), ``depth`` across it
    (the front face at +depth/2 along yaw + 90 deg), ``height`` m, standing on the floor."""

    kind: str
    centre: tuple[float, float]
    width: float
    depth: float
    height: float
    yaw: float

    def footprint(self) -> Polygon:
        """The footprint rectangle (counter-clockwise)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        ew, ed = np.array([c, s]), np.array([-s, c])
        o = np.asarray(self.centre, float)
        hw, hd = self.width / 2, self.depth / 2
        pts = [o - ew * hw - ed * hd, o + ew * hw - ed * hd, o + ew * hw + ed * hd,
               o - ew * hw + ed * hd]
        return Polygon(pts)

    def to_json(self) -> dict:
        return {"kind": self.kind, "centre": list(self.centre), "width_m": self.width,
                "depth_m": self.depth, "height_m": self.height, "yaw_rad": self.yaw,
                "footprint": [list(p) for p in self.footprint().exterior.coords[:-1]]}


@dataclass
class RoomScene:
    """A room ready to ray-cast: its geometry (``room`` polygon counter-clockwise, ``doors`` as
    ``((x0, y0), (x1, y1))`` on the boundary, ``boxes``), ``height_m``, ``texture``, the
    point ``lights`` (L, 3) and the parameters in ``meta``. The mesh, per-triangle surface ids,
    surface frames and the texture atlas are private."""

    room: Polygon
    doors: list[tuple[tuple[float, float], tuple[float, float]]]
    height_m: float
    boxes: list[Box]
    texture: str
    lights: np.ndarray
    meta: dict
    clearance_m: float
    _rc: object = field(repr=False)
    _tri_surface: np.ndarray = field(repr=False)
    _surf: dict = field(repr=False)
    _atlas: np.ndarray = field(repr=False)
    surfaces: list[dict] = field(default_factory=list, repr=False)  # name, kind per surface id

    def line_of_sight(self, origin, points, tol_m: float = 1e-3) -> np.ndarray:
        """(N,) bool: the segment from ``origin`` (3,) to each of ``points`` (N, 3), world m,
        meets no surface more than ``tol_m`` before the point."""
        import open3d as o3d

        pts = np.asarray(points, float).reshape(-1, 3)
        o = np.asarray(origin, float).reshape(3)
        d = pts - o
        dist = np.linalg.norm(d, axis=1)
        rays = np.concatenate([np.broadcast_to(o, pts.shape), d / dist[:, None]], axis=1)
        t = self._rc.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
        return ~(t < dist - tol_m)

    def to_json(self) -> dict:
        """The scene as plain data for ``truth/scene.json``."""
        return {
            "frame": "world: x, y horizontal, z up, metres",
            "room": [list(p) for p in self.room.exterior.coords[:-1]],
            "room_area_m2": self.room.area,
            "height_m": self.height_m,
            "doors": [{"a": list(a), "b": list(b), "height_m": self.meta["door_height_m"]}
                      for a, b in self.doors],
            "boxes": [b.to_json() for b in self.boxes],
            "texture": self.texture,
            "lights": self.lights.tolist(),
            **{k: v for k, v in self.meta.items() if k != "door_height_m"},
            "door_height_m": self.meta["door_height_m"],
        }


class _Builder:
    """Collects planar rectangular surfaces (a frame and a texture each) and their triangles."""

    def __init__(self):
        self.verts: list[np.ndarray] = []
        self.tris: list[np.ndarray] = []
        self.tri_surface: list[int] = []
        self.origin, self.e1, self.e2, self.texel, self.textures, self.info = [], [], [], [], [], []

    def surface(self, origin, e1, e2, texture: np.ndarray, texel: float, name: str, kind: str) -> int:
        self.origin.append(np.asarray(origin, float))
        self.e1.append(np.asarray(e1, float) / np.linalg.norm(e1))
        self.e2.append(np.asarray(e2, float) / np.linalg.norm(e2))
        self.textures.append(np.ascontiguousarray(texture, dtype=np.uint8))
        self.texel.append(float(texel))
        self.info.append({"name": name, "kind": kind})
        return len(self.origin) - 1

    def quad(self, sid: int, s1a: float, s1b: float, s2a: float, s2b: float) -> None:
        if s1b - s1a < 1e-9 or s2b - s2a < 1e-9:
            return
        o, e1, e2 = self.origin[sid], self.e1[sid], self.e2[sid]
        base = sum(len(v) for v in self.verts)
        v = np.array([o + e1 * s1a + e2 * s2a, o + e1 * s1b + e2 * s2a,
                      o + e1 * s1b + e2 * s2b, o + e1 * s1a + e2 * s2b])
        self.verts.append(v)
        self.tris.append(np.array([[0, 1, 2], [0, 2, 3]]) + base)
        self.tri_surface += [sid, sid]

    def build(self):
        import open3d as o3d

        verts = np.concatenate(self.verts).astype(np.float32)
        tris = np.concatenate(self.tris).astype(np.uint32)
        rc = o3d.t.geometry.RaycastingScene()
        rc.add_triangles(o3d.core.Tensor(verts), o3d.core.Tensor(tris))
        sizes = [t.shape[0] * t.shape[1] for t in self.textures]
        offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        atlas = np.concatenate([t.reshape(-1, 3) for t in self.textures])
        e1, e2 = np.array(self.e1), np.array(self.e2)
        normal = np.cross(e1, e2)
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        surf = {
            "origin": np.array(self.origin, np.float32), "e1": e1.astype(np.float32),
            "e2": e2.astype(np.float32), "normal": normal.astype(np.float32),
            "inv_texel": (1.0 / np.array(self.texel)).astype(np.float32),
            "tw": np.array([t.shape[1] for t in self.textures], np.int64),
            "th": np.array([t.shape[0] for t in self.textures], np.int64), "offset": offsets,
        }
        return rc, np.asarray(self.tri_surface, np.int64), surf, atlas


def _check_room(room, doors, height_m, texture):
    if not isinstance(room, Polygon) or room.is_empty or not room.is_valid or room.area <= 0:
        raise InputError("the room must be a valid, non-empty shapely Polygon (metres)")
    if texture not in TEXTURES:
        raise InputError(f"texture {texture!r} must be one of {', '.join(TEXTURES)}")
    if not (math.isfinite(height_m) and 2.2 <= height_m <= 6.0):
        raise InputError(f"room height {height_m} m is outside 2.2..6 m")
    ring = orient(room, 1.0).exterior
    out = []
    for k, (a, b) in enumerate(doors):
        a, b = (float(a[0]), float(a[1])), (float(b[0]), float(b[1]))
        if ring.distance(Point(a)) > 0.05 or ring.distance(Point(b)) > 0.05:
            raise InputError(f"door {k} {a}-{b} is not on the room boundary (within 5 cm)")
        if not 0.5 <= math.dist(a, b) <= 3.0:
            raise InputError(f"door {k} is {math.dist(a, b):.2f} m wide, outside 0.5..3 m")
        out.append((a, b))
    return out


def _edges(room: Polygon):
    """Edges of the counter-clockwise exterior: (P, Q, unit direction, length, inward normal)."""
    pts = np.asarray(orient(room, 1.0).exterior.coords)[:-1]
    out = []
    for i in range(len(pts)):
        p, q = pts[i], pts[(i + 1) % len(pts)]
        L = float(np.linalg.norm(q - p))
        if L < 1e-6:
            continue
        e = (q - p) / L
        out.append((p, q, e, L, np.array([-e[1], e[0]])))
    return out


def _door_intervals(edge, doors):
    """Door openings on an edge as sorted (s0, s1) along it."""
    p, _, e, L, n_in = edge
    line = LineString([p, p + e * L])
    iv = []
    for a, b in doors:
        if line.distance(Point(a)) < 0.05 and line.distance(Point(b)) < 0.05:
            s = sorted((float(np.dot(np.asarray(a) - p, e)), float(np.dot(np.asarray(b) - p, e))))
            iv.append((max(0.0, s[0]), min(L, s[1])))
    return sorted(iv)


def make_room_scene(room: Polygon, doors: Sequence = (), height_m: float = 2.7,
                    rng: np.random.Generator | None = None, texture: str = "rich",
                    boxes: Sequence[Box] | None = None, *, wall_thickness_m: float = 0.15,
                    door_height_m: float = 2.0, corridor_m: float = 2.5, clearance_m: float = 0.8,
                    texel_m: float = _TEXEL_M, meta: dict | None = None) -> RoomScene:
    """Build the ray-casting scene of ``room`` (shapely Polygon, world xy, m).

    doors : ``[((x0, y0), (x1, y1)), ...]`` openings on the room boundary (within 5 cm);
    rng : furniture placement and textures (default ``default_rng(0)``); the placement draws
    from ``rng`` first, the textures from a generator spawned from it afterwards, so a seed
    gives the same geometry with either ``texture``; boxes : None (place 2-5 boxes against the
    walls, clear of doors and of the loop), or the boxes to use (``[]``: none); clearance_m :
    the loop's distance to walls and furniture. Raises InputError on a bad room, door, height
    or texture name.
    """
    rng = rng if rng is not None else np.random.default_rng(0)
    doors = _check_room(room, list(doors), float(height_m), texture)
    room = orient(room, 1.0)
    h = float(height_m)
    door_h = min(float(door_height_m), h - 0.1)
    if boxes is None:
        boxes = _place_boxes(rng, room, doors, clearance_m, h)
    boxes = list(boxes)
    tex_rng = np.random.default_rng(rng.integers(2**63))
    rich = texture == "rich"
    pal = _palette(tex_rng, rich)
    b = _Builder()
    edges = _edges(room)
    xmin, ymin, xmax, ymax = room.bounds
    # walls, door reveals, corridors behind the doors
    for k, edge in enumerate(edges):
        p, _, e, L, n_in = edge
        n_out = -n_in
        iv = _door_intervals(edge, doors)
        avoid = [(s0 - 0.1, s1 + 0.1) for s0, s1 in iv]
        tex = (_tex_wall(tex_rng, L, h, texel_m, pal["wall"], avoid, door_h) if rich
               else _uniform(pal["wall"]))
        sid = b.surface([p[0], p[1], 0.0], [e[0], e[1], 0], [0, 0, 1], tex, texel_m if rich else 1.0,
                        f"wall {k}", "wall")
        s = 0.0
        for s0, s1 in iv:
            b.quad(sid, s, s0, 0.0, h)
            b.quad(sid, s0, s1, door_h, h)
            s = s1
        b.quad(sid, s, L, 0.0, h)
        for j, (s0, s1) in enumerate(iv):
            t = float(wall_thickness_m)
            rev_tex = (_tex_plaster(tex_rng, t, door_h, texel_m, pal["wall"]) if rich
                       else _uniform(pal["wall"]))
            for sj in (s0, s1):
                q = p + e * sj
                rid = b.surface([q[0], q[1], 0.0], [n_out[0], n_out[1], 0], [0, 0, 1], rev_tex,
                                texel_m if rich else 1.0, f"wall {k} door {j} jamb", "reveal")
                b.quad(rid, 0.0, t, 0.0, door_h)
            q = p + e * s0
            rid = b.surface([q[0], q[1], door_h], [e[0], e[1], 0], [n_out[0], n_out[1], 0],
                            _tex_plaster(tex_rng, s1 - s0, t, texel_m, pal["wall"]) if rich
                            else _uniform(pal["wall"]), texel_m if rich else 1.0,
                            f"wall {k} door {j} soffit", "reveal")
            b.quad(rid, 0.0, s1 - s0, 0.0, t)
            # the corridor's far wall, parallel to the door wall
            width = s1 - s0 + 8.0
            q = p + e * (s0 - 4.0) + n_out * (t + corridor_m)
            ctex = (_tex_wall(tex_rng, width, h, 0.01, pal["corridor_wall"], [], 2.0) if rich
                    else _uniform(pal["corridor_wall"]))
            cid = b.surface([q[0], q[1], 0.0], [e[0], e[1], 0], [0, 0, 1], ctex,
                            0.01 if rich else 1.0, f"corridor wall {j} (wall {k})", "corridor")
            b.quad(cid, 0.0, width, 0.0, h)
    # floor and ceiling: the room's bounding box, and a frame around it out to 8 m
    lx, ly = xmax - xmin, ymax - ymin
    m = 8.0
    ftex = _tex_floor(tex_rng, lx, ly, texel_m, pal["floor"]) if rich else _uniform(pal["floor"])
    fid = b.surface([xmin, ymin, 0.0], [1, 0, 0], [0, 1, 0], ftex, texel_m if rich else 1.0,
                    "floor", "floor")
    b.quad(fid, 0.0, lx, 0.0, ly)
    ctex = _tex_ceiling(tex_rng, lx, ly, 0.01, pal["ceiling"]) if rich else _uniform(pal["ceiling"])
    cid = b.surface([xmin, ymin, h], [1, 0, 0], [0, 1, 0], ctex, 0.01 if rich else 1.0,
                    "ceiling", "ceiling")
    b.quad(cid, 0.0, lx, 0.0, ly)
    otex = (_tex_tiles(tex_rng, lx + 2 * m, ly + 2 * m, 0.02, pal["corridor_floor"]) if rich
            else _uniform(pal["corridor_floor"]))
    oid = b.surface([xmin - m, ymin - m, 0.0], [1, 0, 0], [0, 1, 0], otex, 0.02 if rich else 1.0,
                    "corridor floor", "corridor")
    uid = b.surface([xmin - m, ymin - m, h], [1, 0, 0], [0, 1, 0], _uniform(pal["ceiling"]), 1.0,
                    "corridor ceiling", "corridor")
    for sid in (oid, uid):
        b.quad(sid, 0.0, lx + 2 * m, 0.0, m)
        b.quad(sid, 0.0, lx + 2 * m, m + ly, ly + 2 * m)
        b.quad(sid, 0.0, m, m, m + ly)
        b.quad(sid, m + lx, lx + 2 * m, m, m + ly)
    # furniture
    for k, bx in enumerate(boxes):
        _add_box(b, tex_rng, bx, k, rich, pal, texel_m)
    # an enclosing box far away: no ray leaves the scene
    cx, cy = room.centroid.x, room.centroid.y
    far = _uniform((0.25, 0.25, 0.27))
    F = _FAR_M
    for name, o, e1, e2 in (("far -x", (cx - F, cy - F, -F), (0, 1, 0), (0, 0, 1)),
                            ("far +x", (cx + F, cy - F, -F), (0, 1, 0), (0, 0, 1)),
                            ("far -y", (cx - F, cy - F, -F), (1, 0, 0), (0, 0, 1)),
                            ("far +y", (cx - F, cy + F, -F), (1, 0, 0), (0, 0, 1)),
                            ("far -z", (cx - F, cy - F, -F), (1, 0, 0), (0, 1, 0)),
                            ("far +z", (cx - F, cy - F, F), (1, 0, 0), (0, 1, 0))):
        sid = b.surface(o, e1, e2, far, 1.0, name, "far")
        b.quad(sid, 0.0, 2 * F, 0.0, 2 * F)
    rc, tri_surface, surf, atlas = b.build()
    lights = _lights(room, h)
    info = dict(meta or {})
    info.update({"wall_thickness_m": float(wall_thickness_m), "door_height_m": door_h,
                 "corridor_m": float(corridor_m), "clearance_m": float(clearance_m),
                 "texel_m": float(texel_m), "surfaces": len(b.info), "triangles": len(tri_surface)})
    log.debug("room %.1f m2, %d doors, %d boxes, %d triangles, atlas %.1f MB", room.area,
              len(doors), len(boxes), len(tri_surface), atlas.nbytes / 1e6)
    return RoomScene(room, doors, h, boxes, texture, lights, info, float(clearance_m), rc,
                     tri_surface, surf, atlas, b.info)


def _lights(room: Polygon, h: float) -> np.ndarray:
    """Two point lights 0.3 m below the ceiling, a third of the way along the room's long axis
    from its centre each way (one light for a small room)."""
    c, (u, lu, _, _) = _principal(room)
    if lu < 3.0:
        return np.array([[c[0], c[1], h - 0.3]])
    pts = [c + u * lu / 6, c - u * lu / 6]
    return np.array([[p[0], p[1], h - 0.3] for p in pts])


def _principal(room: Polygon):
    """Centre of the minimum rotated rectangle, and (long unit axis, long length, short unit
    axis, short length)."""
    r = room.minimum_rotated_rectangle
    pts = np.asarray(r.exterior.coords)[:4]
    e0, e1 = pts[1] - pts[0], pts[2] - pts[1]
    l0, l1 = np.linalg.norm(e0), np.linalg.norm(e1)
    if l1 > l0:
        e0, e1, l0, l1 = e1, e0, l1, l0
    u = e0 / l0
    if u[0] < -1e-9 or (abs(u[0]) <= 1e-9 and u[1] < 0):
        u = -u
    c = pts.mean(axis=0)
    return c, (u, float(l0), np.array([-u[1], u[0]]), float(l1))


# ---------------------------------------------------------------------------- furniture


_BOX_SIZES = {  # width, depth, height ranges (m)
    "table": ((1.0, 1.6), (0.6, 0.7), (0.72, 0.76)),
    "cupboard": ((0.8, 1.2), (0.45, 0.6), (1.8, 2.1)),
    "shelf": ((0.8, 1.2), (0.3, 0.4), (1.1, 2.0)),
    "sideboard": ((1.2, 1.8), (0.4, 0.5), (0.75, 0.9)),
}


def _place_boxes(rng, room: Polygon, doors, clearance: float, h: float) -> list[Box]:
    """2-5 boxes (about one per 6.5 m of wall) standing against walls: inside the room, apart
    from each other, 1 m clear in front of the doors, and leaving a loop rectangle of at least 1.2 m x 1.2 m and half the
    area of the empty room's."""
    perimeter = room.exterior.length
    n = int(np.clip(round(perimeter / 6.5) + int(rng.integers(-1, 2)), 2, 5))
    edges = [e for e in _edges(room) if e[3] >= 1.0]
    if not edges:
        return []
    lengths = np.array([e[3] for e in edges])
    keep_out = unary_union([LineString([a, b]).buffer(1.0) for a, b in doors]) if doors else None
    empty = _loop_rectangle(room, [], clearance, cell=0.1)
    empty_area = 0.0 if empty is None else empty[1] * empty[2]
    inner = room.buffer(-0.005, join_style="mitre")
    placed: list[Box] = []
    for _ in range(60):
        if len(placed) >= n:
            break
        kind = BOX_KINDS[int(rng.integers(len(BOX_KINDS)))]
        (w0, w1), (d0, d1), (h0, h1) = _BOX_SIZES[kind]
        w, d, bh = (float(rng.uniform(w0, w1)), float(rng.uniform(d0, d1)),
                    float(min(rng.uniform(h0, h1), h - 0.3)))
        p, _, e, L, n_in = edges[int(rng.choice(len(edges), p=lengths / lengths.sum()))]
        if L < w + 0.1:
            continue
        s = float(rng.uniform(0.05 + w / 2, L - w / 2 - 0.05))
        c = p + e * s + n_in * (d / 2 + 0.01)
        bx = Box(kind, (round(float(c[0]), 4), round(float(c[1]), 4)), round(w, 3), round(d, 3),
                 round(bh, 3), float(math.atan2(e[1], e[0])))
        fp = bx.footprint()
        if not inner.contains(fp) or (keep_out is not None and fp.intersects(keep_out)):
            continue
        if any(fp.buffer(0.05).intersects(o.footprint()) for o in placed):
            continue
        rect = _loop_rectangle(room, placed + [bx], clearance, cell=0.1)
        if rect is None or min(rect[1], rect[2]) < 1.2 or rect[1] * rect[2] < 0.5 * empty_area:
            continue
        placed.append(bx)
    return placed


def _add_box(b: _Builder, rng, bx: Box, k: int, rich: bool, pal: dict, texel: float) -> None:
    c, s = math.cos(bx.yaw), math.sin(bx.yaw)
    ew, ed = np.array([c, s, 0.0]), np.array([-s, c, 0.0])
    o = np.array([bx.centre[0], bx.centre[1], 0.0]) - ew * bx.width / 2 - ed * bx.depth / 2
    corners = [o, o + ew * bx.width, o + ew * bx.width + ed * bx.depth, o + ed * bx.depth]
    colour = pal["box"][k % len(pal["box"])]
    up = np.array([0.0, 0.0, 1.0])
    # sides, counter-clockwise from the back: back, right, front, left (front faces the room)
    for j, name in enumerate(("back", "right", "front", "left")):
        p, q = corners[j], corners[(j + 1) % 4]
        L = float(np.linalg.norm(q - p))
        if name == "front":  # textured left to right as seen from the room
            p, q = q, p
        if rich:
            tex = _tex_box_face(rng, bx.kind, name, L, bx.height, texel, colour)
        else:
            tex = _uniform(colour)
        sid = b.surface(p, q - p, up, tex, texel if rich else 1.0, f"box {k} {bx.kind} {name}", "box")
        b.quad(sid, 0.0, L, 0.0, bx.height)
    tex = _tex_box_face(rng, bx.kind, "top", bx.width, bx.depth, texel, colour) if rich else _uniform(colour)
    sid = b.surface(o + up * bx.height, ew, ed, tex, texel if rich else 1.0, f"box {k} {bx.kind} top", "box")
    b.quad(sid, 0.0, bx.width, 0.0, bx.depth)


# ---------------------------------------------------------------------------- textures


def _palette(rng, rich: bool) -> dict:
    """Albedos (0..1 RGB) of the room's surfaces; the poor room has one wall colour."""
    walls = [(0.86, 0.84, 0.78), (0.80, 0.84, 0.86), (0.88, 0.82, 0.72), (0.78, 0.84, 0.76),
             (0.90, 0.88, 0.86)]
    boxes = [(0.80, 0.78, 0.74), (0.62, 0.46, 0.30), (0.72, 0.74, 0.78), (0.55, 0.58, 0.52),
             (0.85, 0.85, 0.85)]
    wall = walls[int(rng.integers(len(walls)))]
    order = rng.permutation(len(boxes))
    return {"wall": wall, "floor": (0.58, 0.42, 0.28) if rich else (0.55, 0.50, 0.44),
            "ceiling": (0.92, 0.92, 0.90), "corridor_wall": (0.82, 0.80, 0.74),
            "corridor_floor": (0.60, 0.60, 0.58), "box": [boxes[i] for i in order]}


def _uniform(colour) -> np.ndarray:
    return np.clip(np.round(np.asarray(colour, float) * 255), 0, 255).astype(np.uint8).reshape(1, 1, 3)


def _size(l1: float, l2: float, texel: float) -> tuple[int, int]:
    return max(2, int(math.ceil(l2 / texel))), max(2, int(math.ceil(l1 / texel)))


def _noise(rng, n2: int, n1: int, c2: float, c1: float) -> np.ndarray:
    """Value noise (n2, n1) in about [-1, 1]: random lattice values every c2 x c1 texels,
    interpolated bicubically."""
    c1, c2 = max(1.0, c1), max(1.0, c2)
    g2, g1 = int(math.ceil(n2 / c2)) + 3, int(math.ceil(n1 / c1)) + 3
    grid = rng.uniform(-1.0, 1.0, (g2, g1)).astype(np.float32)
    big = cv2.resize(grid, (int(round(g1 * c1)), int(round(g2 * c2))), interpolation=cv2.INTER_CUBIC)
    o2, o1 = int(c2), int(c1)
    return big[o2:o2 + n2, o1:o1 + n1]


def _fractal(rng, n2: int, n1: int, cell: float, octaves: int, gain: float = 0.55,
             aspect: float = 1.0) -> np.ndarray:
    """Fractal value noise: octaves of :func:`_noise`, cells halving, amplitudes ``gain``^k;
    ``aspect`` stretches the cells along axis 1."""
    out = np.zeros((n2, n1), np.float32)
    amp, total = 1.0, 0.0
    for k in range(octaves):
        cc = cell / 2**k
        out += amp * _noise(rng, n2, n1, cc, cc * aspect)
        total += amp
        amp *= gain
    return out / total


def _to_u8(img: np.ndarray) -> np.ndarray:
    return np.clip(img * 255.0 + 0.5, 0, 255).astype(np.uint8)


def _tex_plaster(rng, l1, l2, texel, colour) -> np.ndarray:
    n2, n1 = _size(l1, l2, texel)
    f = 1.0 + 0.07 * _fractal(rng, n2, n1, 0.3 / texel, 5) + 0.03 * _noise(rng, n2, n1, 2, 2)
    return _to_u8(f[..., None] * np.asarray(colour, np.float32))


def _tex_wall(rng, l1, l2, texel, colour, avoid, door_h) -> np.ndarray:
    """Plaster (fractal noise), a skirting board, and posters between the door openings."""
    img = _tex_plaster(rng, l1, l2, texel, colour)
    n2, n1 = img.shape[:2]
    skirt = int(round(0.08 / texel))
    tone = np.asarray(colour, np.float32) * 0.45
    img[:skirt] = _to_u8(tone * (1 + 0.05 * _noise(rng, skirt, n1, 4, 40)[..., None]))
    img[skirt:skirt + max(1, int(0.006 / texel))] = _to_u8(tone * 0.7)
    # posters / pictures
    n_posters = int(rng.integers(max(1, int(l1 / 1.8)), max(2, int(l1 / 1.2)) + 1)) if l1 > 1.0 else 0
    placed = []
    for _ in range(40):
        if len(placed) >= n_posters:
            break
        w, hh = float(rng.uniform(0.4, 1.0)), float(rng.uniform(0.5, 0.9))
        if l1 < w + 0.3:
            continue
        x0 = float(rng.uniform(0.15, l1 - w - 0.15))
        y0 = float(rng.uniform(0.7, max(0.75, min(1.5, l2 - hh - 0.2))))
        if any(x0 < s1 and x0 + w > s0 for s0, s1 in avoid) and y0 < door_h + 0.05:
            continue
        if any(x0 < a1 + 0.1 and x0 + w > a0 - 0.1 for a0, a1 in placed):
            continue
        placed.append((x0, x0 + w))
        poster = _poster(rng, int(round(hh / texel)), int(round(w / texel)))
        r0, c0 = int(round(y0 / texel)), int(round(x0 / texel))
        r1, c1 = min(n2, r0 + poster.shape[0]), min(n1, c0 + poster.shape[1])
        img[r0:r1, c0:c1] = poster[::-1][:r1 - r0, :c1 - c0]  # drawn y down, rows go up
    # sockets near the floor: small framed plates
    for _ in range(int(rng.integers(1, 4)) if l1 > 1.0 else 0):
        x0 = float(rng.uniform(0.1, l1 - 0.2))
        if any(s0 - 0.1 < x0 < s1 + 0.1 for s0, s1 in avoid):
            continue
        c0, r0, sz = int(x0 / texel), int(0.3 / texel), int(0.08 / texel)
        cv2.rectangle(img, (c0, r0), (c0 + sz, r0 + sz), (235, 235, 230), -1)
        cv2.rectangle(img, (c0, r0), (c0 + sz, r0 + sz), (120, 120, 118), max(1, sz // 16))
        for dx in (0.35, 0.65):
            cv2.circle(img, (c0 + int(dx * sz), r0 + sz // 2), max(1, sz // 10), (40, 40, 40), -1)
    return img


def _poster(rng, h: int, w: int) -> np.ndarray:
    """A framed poster: a light background, random shapes in saturated colours, text-like lines."""
    bg = rng.uniform(0.75, 0.97, 3)
    img = np.empty((h, w, 3), np.uint8)
    img[:] = _to_u8(bg)
    def col():
        c = rng.uniform(0.0, 1.0, 3)
        c[int(rng.integers(3))] = rng.uniform(0.0, 0.25)
        return tuple(int(v) for v in _to_u8(c))
    s = min(h, w)
    for _ in range(int(rng.integers(6, 14))):
        kind = int(rng.integers(5))
        x, y = int(rng.integers(0, w)), int(rng.integers(0, h))
        r = int(rng.uniform(0.05, 0.22) * s)
        if kind == 0:
            cv2.circle(img, (x, y), r, col(), -1, cv2.LINE_AA)
        elif kind == 1:
            cv2.rectangle(img, (x - r, y - r // 2), (x + r, y + r), col(), -1)
        elif kind == 2:
            pts = (np.array([x, y]) + rng.uniform(-r, r, (3, 2))).astype(np.int32)
            cv2.fillPoly(img, [pts], col(), cv2.LINE_AA)
        elif kind == 3:
            q = (x + int(rng.integers(-2 * r, 2 * r + 1)), y + int(rng.integers(-2 * r, 2 * r + 1)))
            cv2.line(img, (x, y), q, col(), max(2, r // 4), cv2.LINE_AA)
        else:
            cv2.circle(img, (x, y), r, col(), max(2, r // 5), cv2.LINE_AA)
    # text-like lines: rows of dark word blocks
    lh = max(3, int(0.018 * s * 4))
    y = int(0.08 * h)
    for _ in range(int(rng.integers(2, 6))):
        x = int(0.08 * w)
        while x < 0.9 * w:
            wl = int(rng.uniform(0.03, 0.12) * w)
            cv2.rectangle(img, (x, y), (min(int(0.92 * w), x + wl), y + lh), (30, 30, 35), -1)
            x += wl + max(3, lh)
        y += 2 * lh
    fw = max(2, s // 40)
    cv2.rectangle(img, (0, 0), (w - 1, h - 1), (25, 22, 20), fw)
    return img


def _tex_floor(rng, l1, l2, texel, colour) -> np.ndarray:
    """Wood planks along x: random width (14-20 cm) and length (1.2-2 m), staggered joints,
    a tone per plank, grain (noise stretched along the plank), dark 3 mm joints."""
    n2, n1 = _size(l1, l2, texel)
    pw, pl = float(rng.uniform(0.14, 0.20)), float(rng.uniform(1.2, 2.0))
    x = (np.arange(n1, dtype=np.float32) + 0.5) * texel
    y = (np.arange(n2, dtype=np.float32) + 0.5) * texel
    row = np.floor(y / pw).astype(np.int64)
    nrows = int(row.max()) + 1
    off = rng.uniform(0.0, pl, nrows).astype(np.float32)[row]
    xx = x[None, :] + off[:, None]
    colidx = np.floor(xx / pl).astype(np.int64)
    tones = rng.uniform(-1.0, 1.0, (nrows, int(colidx.max()) + 1)).astype(np.float32)
    tone = tones[row[:, None], colidx]
    grain = _fractal(rng, n2, n1, 0.006 / texel, 3, aspect=40.0)
    knots = _noise(rng, n2, n1, 0.05 / texel, 0.15 / texel)
    f = 1.0 + 0.16 * tone + 0.10 * grain + 0.06 * knots
    joint = ((y % pw) < 0.003)[:, None] | ((xx % pl) < 0.003)
    f = np.where(joint, 0.35, f)
    return _to_u8(f[..., None] * np.asarray(colour, np.float32))


def _tex_ceiling(rng, l1, l2, texel, colour) -> np.ndarray:
    """Acoustic tiles of 62.5 cm with grid bars and speckle."""
    n2, n1 = _size(l1, l2, texel)
    x = (np.arange(n1) + 0.5) * texel
    y = (np.arange(n2) + 0.5) * texel
    t = 0.625
    tone = rng.uniform(-1, 1, (int(l2 / t) + 2, int(l1 / t) + 2)).astype(np.float32)
    f = 1.0 + 0.02 * tone[(y // t).astype(int)[:, None], (x // t).astype(int)[None, :]]
    f = f + 0.04 * _noise(rng, n2, n1, 1, 1)
    bar = ((y % t) < 0.02)[:, None] | ((x % t) < 0.02)[None, :]
    f = np.where(bar, 0.8, f)
    return _to_u8(f[..., None] * np.asarray(colour, np.float32))


def _tex_tiles(rng, l1, l2, texel, colour) -> np.ndarray:
    """Corridor floor: 40 cm tiles, two tones in a checker, joints, mottling."""
    n2, n1 = _size(l1, l2, texel)
    x = (np.arange(n1) + 0.5) * texel
    y = (np.arange(n2) + 0.5) * texel
    t = 0.4
    checker = ((y // t).astype(int)[:, None] + (x // t).astype(int)[None, :]) % 2
    f = 0.9 + 0.18 * checker + 0.06 * _fractal(rng, n2, n1, 0.2 / texel, 3)
    joint = ((y % t) < 0.004)[:, None] | ((x % t) < 0.004)[None, :]
    f = np.where(joint, 0.5, f).astype(np.float32)
    return _to_u8(f[..., None] * np.asarray(colour, np.float32))


def _tex_box_face(rng, kind, face, l1, l2, texel, colour) -> np.ndarray:
    """Furniture faces: laminate or wood with a pattern; cupboard doors and handles, books on
    shelves, drawers on sideboards, a wood top on tables."""
    n2, n1 = _size(l1, l2, texel)
    wood = kind == "table" or (kind == "shelf" and face != "front")
    base = np.asarray((0.62, 0.45, 0.30) if wood else colour, np.float32)
    if wood:
        f = 1.0 + 0.12 * _fractal(rng, n2, n1, 0.008 / texel, 3, aspect=30.0) \
            + 0.05 * _noise(rng, n2, n1, 0.1 / texel, 0.1 / texel)
    else:
        f = 1.0 + 0.05 * _fractal(rng, n2, n1, 0.2 / texel, 4)
    img = _to_u8(f[..., None] * base)
    dark = tuple(int(v) for v in _to_u8(base * 0.35))
    px = lambda m: int(round(m / texel))  # noqa: E731
    if face == "front" and kind == "cupboard":
        doors = 2 if l1 > 0.6 else 1
        for j in range(doors + 1):
            c = min(n1 - 1, px(j * l1 / doors))
            cv2.line(img, (c, px(0.08)), (c, n2 - 1), dark, max(1, px(0.004)))
        cv2.line(img, (0, px(0.08)), (n1 - 1, px(0.08)), dark, max(1, px(0.004)))
        for j in range(doors):
            cx = px((j + 0.5) * l1 / doors + (0.4 if j == 0 else -0.4) * l1 / doors)
            cv2.rectangle(img, (cx - px(0.01), px(1.0)), (cx + px(0.01), px(1.18)), (40, 40, 45), -1)
        # a sticker / label
        _sticker(rng, img, px, l1, l2)
    elif face == "front" and kind == "shelf":
        img[:] = _to_u8(base * 0.30)  # the dark inside
        board = tuple(int(v) for v in _to_u8(np.array([0.6, 0.44, 0.3])))
        boards = np.arange(0.0, l2, 0.36)
        for y0 in boards:
            r0 = px(y0)
            x = px(0.02)
            while x < n1 - px(0.02):
                bw = px(rng.uniform(0.02, 0.05))
                if rng.random() < 0.12:  # a gap
                    x += px(rng.uniform(0.03, 0.12))
                    continue
                bh = px(rng.uniform(0.18, 0.31))
                cbook = tuple(int(v) for v in _to_u8(rng.uniform(0.1, 0.9, 3)))
                cv2.rectangle(img, (x, r0 + px(0.02)), (min(x + bw, n1 - 1), r0 + px(0.02) + bh),
                              cbook, -1)
                x += bw + 1
            cv2.rectangle(img, (0, r0), (n1 - 1, r0 + px(0.02)), board, -1)
        cv2.rectangle(img, (0, 0), (px(0.02), n2 - 1), board, -1)
        cv2.rectangle(img, (n1 - 1 - px(0.02), 0), (n1 - 1, n2 - 1), board, -1)
    elif face == "front" and kind == "sideboard":
        rows = 3
        for r in range(rows):
            y0, y1 = px(0.1 + r * (l2 - 0.1) / rows), px(0.1 + (r + 1) * (l2 - 0.1) / rows)
            for c0, c1 in ((0, n1 // 2), (n1 // 2, n1 - 1)):
                cv2.rectangle(img, (c0 + px(0.01), y0 + px(0.01)), (c1 - px(0.01), y1 - px(0.01)), dark,
                              max(1, px(0.004)))
                cm, ym = (c0 + c1) // 2, (y0 + y1) // 2
                cv2.rectangle(img, (cm - px(0.06), ym - px(0.008)), (cm + px(0.06), ym + px(0.008)),
                              (50, 50, 55), -1)
    elif face == "front" and kind == "table":
        cv2.rectangle(img, (0, n2 - 1 - px(0.08)), (n1 - 1, n2 - 1), dark, -1)  # the apron
    elif face == "top" and kind in ("sideboard", "table"):
        _sticker(rng, img, px, l1, l2)  # papers / a book lying on top
    elif face in ("left", "right") and kind in ("cupboard", "sideboard"):
        step = float(rng.uniform(0.05, 0.15))
        for j, y0 in enumerate(np.arange(0.1, l2, step)):
            if j % 2 == 0:
                cv2.rectangle(img, (0, px(y0)), (n1 - 1, px(y0 + step / 2)), dark, -1)
    return img


def _sticker(rng, img, px, l1, l2) -> None:
    w, h = min(l1 * 0.4, float(rng.uniform(0.15, 0.3))), min(l2 * 0.4, float(rng.uniform(0.1, 0.25)))
    x0 = float(rng.uniform(0.05, max(0.06, l1 - w - 0.05)))
    y0 = float(rng.uniform(0.05, max(0.06, l2 - h - 0.05)))
    p = _poster(rng, max(8, px(h)), max(8, px(w)))
    r0, c0 = px(y0), px(x0)
    r1, c1 = min(img.shape[0], r0 + p.shape[0]), min(img.shape[1], c0 + p.shape[1])
    img[r0:r1, c0:c1] = p[:r1 - r0, :c1 - c0]


# ================================================================================ rendering


@dataclass
class Hits:
    """Ray-cast results of one image: ``depth`` (H, W) float32 m along the optical axis (0: no
    hit), ``incidence`` (H, W) float32 angle between ray and surface normal in rad (NaN: no hit),
    ``surface`` (H, W) int32 surface id (-1: no hit); the camera and pose they were cast from."""

    depth: np.ndarray
    incidence: np.ndarray
    surface: np.ndarray
    camera: Camera
    T_wc: np.ndarray


@functools.lru_cache(maxsize=8)
def _camera_rays(cam: Camera) -> np.ndarray:
    """(H*W, 3) float32 camera-frame ray directions (x/z, y/z, 1), row-major pixels."""
    v, u = np.mgrid[0:cam.height, 0:cam.width]
    d = cam.backproject(u.ravel(), v.ravel(), np.ones(u.size))
    d = d.astype(np.float32)
    d.setflags(write=False)
    return d


def _quiet(fn, *args):
    """Call a parallel kernel with numba's threading-layer warnings silenced."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", numba.NumbaWarning)
        return fn(*args)


@numba.njit(parallel=True, cache=True)
def _rays_kernel(d_cam, R, c, rays):  # pragma: no cover - compiled
    for i in numba.prange(d_cam.shape[0]):
        for k in range(3):
            rays[i, k] = c[k]
            rays[i, 3 + k] = R[k, 0] * d_cam[i, 0] + R[k, 1] * d_cam[i, 1] + R[k, 2] * d_cam[i, 2]


@numba.njit(parallel=True, cache=True)
def _hits_kernel(t, prim, rays, tri_surface, normal, depth, inc, sid):  # pragma: no cover
    for i in numba.prange(t.shape[0]):
        if np.isfinite(t[i]):
            s = tri_surface[prim[i]]
            sid[i] = s
            depth[i] = t[i]
            dx, dy, dz = rays[i, 3], rays[i, 4], rays[i, 5]
            cosi = abs(normal[s, 0] * dx + normal[s, 1] * dy + normal[s, 2] * dz) / math.sqrt(
                dx * dx + dy * dy + dz * dz)
            inc[i] = math.acos(min(1.0, cosi))
        else:
            sid[i] = -1
            depth[i] = 0.0
            inc[i] = np.nan


@numba.njit(parallel=True, cache=True)
def _shade_kernel(depth, sid, d_cam, R, c, origin, e1, e2, normal, inv_texel, tw, th, off, atlas,
                  lights, ambient, power, falloff, noise, out):  # pragma: no cover - compiled
    for i in numba.prange(depth.shape[0]):
        s = sid[i]
        if s < 0:
            for k in range(3):
                out[i, k] = noise[i, k]
            continue
        t = depth[i]
        p = np.empty(3, np.float32)
        d = np.empty(3, np.float32)
        for k in range(3):
            d[k] = R[k, 0] * d_cam[i, 0] + R[k, 1] * d_cam[i, 1] + R[k, 2] * d_cam[i, 2]
            p[k] = c[k] + t * d[k]
        r0, r1, r2 = p[0] - origin[s, 0], p[1] - origin[s, 1], p[2] - origin[s, 2]
        tx = (r0 * e1[s, 0] + r1 * e1[s, 1] + r2 * e1[s, 2]) * inv_texel[s] - 0.5
        ty = (r0 * e2[s, 0] + r1 * e2[s, 1] + r2 * e2[s, 2]) * inv_texel[s] - 0.5
        x0f, y0f = math.floor(tx), math.floor(ty)
        fx, fy = tx - x0f, ty - y0f
        w, h = tw[s], th[s]
        x0 = min(max(int(x0f), 0), w - 1)
        x1 = min(max(int(x0f) + 1, 0), w - 1)
        y0 = min(max(int(y0f), 0), h - 1) * w + off[s]
        y1 = min(max(int(y0f) + 1, 0), h - 1) * w + off[s]
        nx, ny, nz = normal[s, 0], normal[s, 1], normal[s, 2]
        if nx * d[0] + ny * d[1] + nz * d[2] > 0:
            nx, ny, nz = -nx, -ny, -nz
        shade = ambient
        for j in range(lights.shape[0]):
            vx, vy, vz = lights[j, 0] - p[0], lights[j, 1] - p[1], lights[j, 2] - p[2]
            dist = math.sqrt(vx * vx + vy * vy + vz * vz)
            cosl = (nx * vx + ny * vy + nz * vz) / dist
            if cosl > 0:
                q = dist / falloff
                shade += power * cosl / (1.0 + q * q)
        for k in range(3):
            top = atlas[y0 + x0, k] * (1 - fx) + atlas[y0 + x1, k] * fx
            bot = atlas[y1 + x0, k] * (1 - fx) + atlas[y1 + x1, k] * fx
            out[i, k] = (top * (1 - fy) + bot * fy) * shade + noise[i, k]


def cast(scene: RoomScene, camera: Camera, T_wc) -> Hits:
    """Cast one ray per pixel of ``camera`` at pose ``T_wc`` (camera-to-world 4x4)."""
    import open3d as o3d

    T = np.asarray(T_wc, float)
    d_cam = _camera_rays(camera)
    n = d_cam.shape[0]
    rays = np.empty((n, 6), np.float32)
    _quiet(_rays_kernel, d_cam, T[:3, :3].astype(np.float32), T[:3, 3].astype(np.float32), rays)
    ans = scene._rc.cast_rays(o3d.core.Tensor.from_numpy(rays))
    t = ans["t_hit"].numpy()
    prim = ans["primitive_ids"].numpy().astype(np.int64)
    depth = np.empty(n, np.float32)
    inc = np.empty(n, np.float32)
    sid = np.empty(n, np.int32)
    _quiet(_hits_kernel, t, prim, rays, scene._tri_surface, scene._surf["normal"], depth, inc, sid)
    H, W = camera.height, camera.width
    return Hits(depth.reshape(H, W), inc.reshape(H, W), sid.reshape(H, W), camera, T)


def _shade(scene: RoomScene, hits: Hits, rng: np.random.Generator, color_noise: float) -> np.ndarray:
    """Albedo (bilinear texture lookup) x (ambient + Lambert) + Gaussian noise, as uint8 RGB."""
    S = scene._surf
    H, W = hits.depth.shape
    if color_noise > 0:
        noise = rng.standard_normal((H * W, 3), dtype=np.float32) * np.float32(color_noise)
    else:
        noise = np.zeros((H * W, 3), np.float32)
    out = np.empty((H * W, 3), np.float32)
    T = hits.T_wc
    _quiet(_shade_kernel, hits.depth.ravel(), hits.surface.ravel(), _camera_rays(hits.camera),
                  T[:3, :3].astype(np.float32), T[:3, 3].astype(np.float32), S["origin"], S["e1"],
                  S["e2"], S["normal"], S["inv_texel"], S["tw"], S["th"], S["offset"], scene._atlas,
                  scene.lights.astype(np.float32), np.float32(_AMBIENT), np.float32(_LIGHT_POWER),
                  np.float32(_LIGHT_FALLOFF_M), noise, out)
    np.add(out, 0.5, out=out)
    np.clip(out, 0, 255, out=out)
    return out.astype(np.uint8).reshape(H, W, 3)


def render(scene: RoomScene, camera: Camera | None = None, T_wc=None,
           rng: np.random.Generator | None = None,
           color_noise: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """Render ``scene`` from ``camera`` (default ``kinect-v1``) at ``T_wc`` (camera-to-world
    4x4; default: the identity). Returns ``rgb`` (H, W, 3) uint8 and ``depth_true`` (H, W)
    float32, metres along the optical axis, 0 where no surface is hit; ``rng`` draws the
    colour noise of ``color_noise`` grey levels (default ``default_rng(0)``)."""
    camera = camera or camera_preset("kinect-v1")
    T_wc = np.eye(4) if T_wc is None else T_wc
    rng = rng if rng is not None else np.random.default_rng(0)
    hits = cast(scene, camera, T_wc)
    return _shade(scene, hits, rng, color_noise), hits.depth


# ================================================================================ depth noise


def disparity_levels(z, c0: float = DISPARITY_C0, c1: float = DISPARITY_C1) -> np.ndarray:
    """The (real-valued) disparity ``(1/Z - c0) / c1`` of depths ``z`` (m): an integer for every
    depth :func:`kinect_depth` can return."""
    z = np.asarray(z, float)
    with np.errstate(divide="ignore"):
        return (1.0 / z - c0) / c1


def kinect_depth(depth_true, normals_or_incidence=None, rng: np.random.Generator | None = None, *,
                 camera: Camera | None = None, c0: float = DISPARITY_C0, c1: float = DISPARITY_C1,
                 sigma_d: float = KINECT_V1_SIGMA_D, min_depth_m: float = 0.4,
                 max_depth_m: float = 6.0, max_incidence_deg: float = 75.0,
                 edge_jump_m: float = 0.05, edge_band_px: int = 1,
                 projector_x_m: float | None = PROJECTOR_X_M, dropout: float = 0.005) -> np.ndarray:
    """Kinect v1 depth (H, W) float32 m, 0 = missing, from the true depth (H, W) m (0: no hit).

    normals_or_incidence : (H, W) incidence angles in rad (ray vs surface normal), or (H, W, 3)
    surface normals in the camera frame (either sign; needs ``camera`` for the rays), or None
    (no incidence test). camera : the camera of the depth image (default the Kinect IR camera
    scaled to the image), for the rays and the projector shadow's focal length. The steps (see
    the module docstring): range, incidence, projector shadow (``projector_x_m``, the projector's
    x in this camera's frame; None or 0: none), far-side edge band, disparity noise
    ``N(0, sigma_d)`` and rounding, random ``dropout``. ``rng`` default ``default_rng(0)``; it
    draws one normal and one uniform per pixel, so the noise of a pixel does not depend on the
    masks.
    """
    z = np.asarray(depth_true, dtype=np.float64)
    if z.ndim != 2:
        raise ValueError(f"depth_true must be (H, W), got shape {z.shape}")
    H, W = z.shape
    rng = rng if rng is not None else np.random.default_rng(0)
    cam = camera or (KINECT_IR_CAMERA if (W, H) == (640, 480) else KINECT_IR_CAMERA.scaled(W, H))
    hit = np.isfinite(z) & (z > 0)
    keep = hit & (z >= min_depth_m) & (z <= max_depth_m)
    if normals_or_incidence is not None:
        a = np.asarray(normals_or_incidence, dtype=np.float64)
        if a.ndim == 3:
            if a.shape != (H, W, 3) or (cam.width, cam.height) != (W, H):
                raise ValueError("normals must be (H, W, 3) and the camera H x W")
            d = _camera_rays(cam).reshape(H, W, 3).astype(np.float64)
            with np.errstate(invalid="ignore", divide="ignore"):
                cosi = np.abs((a * d).sum(-1)) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(d, axis=-1))
            inc = np.arccos(np.clip(cosi, 0.0, 1.0))
        elif a.shape == (H, W):
            inc = a
        else:
            raise ValueError(f"normals_or_incidence must be (H, W) or (H, W, 3), got {a.shape}")
        keep &= ~(inc > math.radians(max_incidence_deg))
    if projector_x_m:
        keep &= ~_projector_shadow(z, hit, cam.fx, float(projector_x_m))
    if edge_band_px > 0:
        zz = np.where(hit, z, 1e4).astype(np.float32)
        k = 2 * int(edge_band_px) + 1
        nearest = cv2.erode(zz, np.ones((k, k), np.uint8), borderType=cv2.BORDER_REPLICATE)
        keep &= ~(hit & (zz - nearest > edge_jump_m))
    noise = rng.standard_normal((H, W))
    u01 = rng.random((H, W))
    out = np.zeros((H, W), np.float32)
    zk = z[keep]
    d = np.rint((1.0 / zk - c0) / c1 + sigma_d * noise[keep])
    with np.errstate(divide="ignore"):
        zn = 1.0 / (c0 + c1 * d)
    ok = (d >= 0) & (d < DISPARITY_MAX) & np.isfinite(zn) & (zn > 0)
    out[keep] = np.where(ok, zn, 0.0)
    if dropout > 0:
        out[u01 < dropout] = 0.0
    return out


def _projector_shadow(z, hit, f: float, projector_x: float) -> np.ndarray:
    """Pixels the projector does not light: per row, a point at column u, depth Z has projector
    column ``u + f b / Z`` (b = -projector_x > 0 for a projector on the left); scanning away from
    the projector, a point is shadowed when a point before it had a larger projector column."""
    b = -projector_x
    zz = z if b > 0 else z[:, ::-1]
    hh = hit if b > 0 else hit[:, ::-1]
    W = z.shape[1]
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(hh, np.arange(W)[None, :] + f * abs(b) / zz, -np.inf)
    prev = np.maximum.accumulate(up, axis=1)
    prev = np.concatenate([np.full((z.shape[0], 1), -np.inf), prev[:, :-1]], axis=1)
    shadow = hh & (up < prev - 0.05)
    return shadow if b > 0 else shadow[:, ::-1]


# ================================================================================ trajectory


def _loop_rectangle(room: Polygon, boxes: Sequence[Box], clearance: float, cell: float = 0.05):
    """The largest rectangle, aligned with the room's long axis, inside the room shrunk by
    ``clearance`` minus the box footprints grown by it: (centre (2,), a, b, long axis (2,))
    with full side lengths a (along the axis) and b; None when no free cell is left."""
    region = room.buffer(-clearance, join_style="mitre")
    if boxes:
        region = region.difference(unary_union([b.footprint().buffer(clearance) for b in boxes]))
    if region.is_empty:
        return None
    c, (u, _, v, _) = _principal(room)
    pts = np.asarray(room.exterior.coords) - c
    lu, lv = pts @ u, pts @ v
    xs = np.arange(lu.min() + cell / 2, lu.max(), cell)
    ys = np.arange(lv.min() + cell / 2, lv.max(), cell)
    if len(xs) == 0 or len(ys) == 0:
        return None
    X, Y = np.meshgrid(xs, ys)
    wx = c[0] + X * u[0] + Y * v[0]
    wy = c[1] + X * u[1] + Y * v[1]
    inside = contains_xy(region, wx, wy)
    best = _max_rectangle(inside)
    if best is None:
        return None
    r0, r1, c0, c1 = best  # inclusive cell ranges
    a, bb = xs[c1] - xs[c0], ys[r1] - ys[r0]
    if a <= 0 or bb <= 0:
        return None
    mid = c + u * (xs[c0] + xs[c1]) / 2 + v * (ys[r0] + ys[r1]) / 2
    return mid, float(a), float(bb), u


def _max_rectangle(mask: np.ndarray):
    """Largest all-true axis-aligned rectangle of a boolean grid (histogram-stack method):
    (row0, row1, col0, col1) inclusive, or None."""
    H, W = mask.shape
    heights = np.zeros(W, int)
    best, best_area = None, 0
    for r in range(H):
        heights = np.where(mask[r], heights + 1, 0)
        stack: list[int] = []
        for cidx in range(W + 1):
            hcur = heights[cidx] if cidx < W else 0
            while stack and heights[stack[-1]] >= hcur:
                hgt = heights[stack.pop()]
                left = stack[-1] + 1 if stack else 0
                area = hgt * (cidx - left)
                if area > best_area and hgt > 0:
                    best_area, best = area, (r - hgt + 1, r, left, cidx - 1)
            stack.append(cidx)
    return best


def _superellipse(a: float, b: float, n: int = 4096, p: float = 4.0) -> np.ndarray:
    th = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    c, s = np.cos(th), np.sin(th)
    return np.column_stack([a * np.sign(c) * np.abs(c) ** (2 / p), b * np.sign(s) * np.abs(s) ** (2 / p)])


def _harmonics(rng, period: float, kmin: int, kmax: int, rms: float, channels: int):
    """(channels, K) amplitudes and phases of sinusoids at k / period, k = kmin..kmax, scaled to
    ``rms`` per channel."""
    k = np.arange(kmin, kmax + 1)
    if len(k) == 0 or rms <= 0:
        return np.zeros(0), np.zeros((channels, 0)), np.zeros((channels, 0))
    amp = rng.standard_normal((channels, len(k)))
    amp *= rms / np.sqrt((amp ** 2).sum(axis=1, keepdims=True) / 2.0)
    phase = rng.uniform(0, 2 * np.pi, (channels, len(k)))
    return k / period, amp, phase


def _eval_harmonics(freqs, amp, phase, t) -> np.ndarray:
    """(channels, N) values at times t (N,)."""
    if len(freqs) == 0:
        return np.zeros((amp.shape[0], len(t)))
    arg = 2 * np.pi * freqs[None, :, None] * t[None, None, :] + phase[:, :, None]
    return (amp[:, :, None] * np.cos(arg)).sum(axis=1)


@dataclass
class HandheldLoop:
    """A closed handheld loop: a superellipse (semi-axes ``a``, ``b`` m along ``axis`` and its
    normal, about ``centre``), walked counter-clockwise in ``period_s`` (``length_m`` long),
    the camera ``height_m`` above the floor. :meth:`poses` gives ``T_wc`` at any time; every
    term repeats with the period."""

    centre: np.ndarray
    axis: np.ndarray
    a: float
    b: float
    height_m: float
    length_m: float
    period_s: float
    pitch_rad: float
    _curve: np.ndarray = field(repr=False)
    _arc: np.ndarray = field(repr=False)
    _yaw: tuple = field(repr=False)
    _att: tuple = field(repr=False)
    _shake_p: tuple = field(repr=False)
    _shake_r: tuple = field(repr=False)

    def positions_xy(self, t) -> np.ndarray:
        """Loop positions (N, 2) without hand shake at times ``t`` (N,) s."""
        s = np.mod(np.asarray(t, float) / self.period_s, 1.0) * self.length_m
        x = np.interp(s, self._arc, self._curve[:, 0])
        y = np.interp(s, self._arc, self._curve[:, 1])
        return np.column_stack([x, y])

    def poses(self, t) -> np.ndarray:
        """Camera-to-world poses (N, 4, 4) at times ``t`` (N,) s since the loop's start."""
        from scipy.spatial.transform import Rotation

        t = np.atleast_1d(np.asarray(t, float))
        ds = 0.01 * self.period_s / self.length_m  # 1 cm along the loop
        p = self.positions_xy(t)
        tang = self.positions_xy(t + ds) - self.positions_xy(t - ds)
        tang /= np.linalg.norm(tang, axis=1, keepdims=True)
        yaw = np.arctan2(-tang[:, 0], tang[:, 1])  # outward normal of a counter-clockwise loop
        yaw = yaw + _eval_harmonics(*self._yaw, t)[0]
        att = _eval_harmonics(*self._att, t)
        pitch = self.pitch_rad + att[0]
        roll = att[1]
        f = np.column_stack([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), np.sin(pitch)])
        x = np.cross(f, [0.0, 0.0, 1.0])
        x /= np.linalg.norm(x, axis=1, keepdims=True)
        y = np.cross(f, x)
        R = np.stack([x, y, f], axis=2)  # columns: camera x, y, z in the world
        rot = Rotation.from_rotvec(np.column_stack([np.zeros_like(roll), np.zeros_like(roll), roll])
                                   + _eval_harmonics(*self._shake_r, t).T)
        R = R @ rot.as_matrix()
        T = np.tile(np.eye(4), (len(t), 1, 1))
        T[:, :3, :3] = R
        T[:, :2, 3] = p
        T[:, 2, 3] = self.height_m
        T[:, :3, 3] += _eval_harmonics(*self._shake_p, t).T
        return T

    def to_json(self) -> dict:
        return {"shape": "superellipse |x/a|^4 + |y/b|^4 = 1, counter-clockwise",
                "centre": self.centre.tolist(), "axis": self.axis.tolist(), "a_m": self.a,
                "b_m": self.b, "height_m": self.height_m, "length_m": self.length_m,
                "period_s": self.period_s, "pitch_deg": math.degrees(self.pitch_rad)}


def make_loop(scene: RoomScene, rng: np.random.Generator, speed_mps: float = 0.5,
              rate_hz: float = 30.0, camera_height_m: float = 1.4, *, pitch_deg: float = -10.0,
              yaw_offset_deg: float = 30.0, shake_m: float = 0.003, shake_deg: float = 0.3,
              shake_band_hz: tuple[float, float] = (1.0, 3.0),
              loop_fraction: float = 0.5) -> HandheldLoop:
    """The loop of :func:`handheld_loop` as a :class:`HandheldLoop` (its period is a whole
    number of frames at ``rate_hz``). The loop's extent is at most ``loop_fraction`` of the
    room's along each axis (so that the camera, looking outward, sees the walls from far enough
    to take in the floor, corners and furniture) and it keeps ``scene.clearance_m`` from walls
    and furniture. Raises InputError when the room leaves no loop of at
    least 0.6 m x 0.6 m at ``scene.clearance_m`` from walls and furniture."""
    if not (math.isfinite(speed_mps) and 0.05 <= speed_mps <= 3.0):
        raise InputError(f"walking speed {speed_mps} m/s is outside 0.05..3 m/s")
    if not (math.isfinite(rate_hz) and 1.0 <= rate_hz <= 120.0):
        raise InputError(f"frame rate {rate_hz} Hz is outside 1..120 Hz")
    if not (0.3 <= camera_height_m <= scene.height_m - 0.2):
        raise InputError(f"camera height {camera_height_m} m is outside 0.3 m..ceiling - 0.2 m")
    rect = _loop_rectangle(scene.room, scene.boxes, scene.clearance_m)
    if rect is None or min(rect[1], rect[2]) < 0.6:
        raise InputError(f"the room ({scene.room.area:.1f} m2) leaves no walking loop "
                         f"{scene.clearance_m:g} m from the walls and furniture")
    centre, A, B, u = rect
    v = np.array([-u[1], u[0]])
    # no bigger than loop_fraction of the room, as near its centre as the free rectangle allows
    c_room, (_, lu, _, lv) = _principal(scene.room)
    a, b = min(A / 2, loop_fraction * lu / 2), min(B / 2, loop_fraction * lv / 2)
    du, dv = float(np.dot(c_room - centre, u)), float(np.dot(c_room - centre, v))
    centre = (centre + u * float(np.clip(du, -(A / 2 - a), A / 2 - a))
              + v * float(np.clip(dv, -(B / 2 - b), B / 2 - b)))
    local = _superellipse(a, b)
    # keep the curve inside the free region (the raster rectangle is exact to a cell)
    region = scene.room.buffer(-scene.clearance_m, join_style="mitre")
    if scene.boxes:
        region = region.difference(unary_union([bx.footprint().buffer(scene.clearance_m)
                                                for bx in scene.boxes]))
    for _ in range(40):
        curve = centre + local[:, :1] * u + local[:, 1:] * v
        if region.buffer(1e-9).contains(LineString(np.vstack([curve, curve[:1]]))):
            break
        local *= 0.98
        a, b = a * 0.98, b * 0.98
    closed = np.vstack([curve, curve[:1]])
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
    length = float(arc[-1])
    M = max(8, int(round(length / speed_mps * rate_hz)))
    period = M / rate_hz
    yaw = _harmonics(rng, period, 1, 3, 1.0, 1)
    peak = np.abs(_eval_harmonics(*yaw, np.linspace(0, period, 2000))).max()
    yaw = (yaw[0], yaw[1] * math.radians(yaw_offset_deg) / max(peak, 1e-12), yaw[2])
    att = _harmonics(rng, period, 1, 4, 1.0, 2)
    peaks = np.abs(_eval_harmonics(*att, np.linspace(0, period, 2000))).max(axis=1)
    att = (att[0], att[1] * (np.radians([3.0, 2.0]) / np.maximum(peaks, 1e-12))[:, None], att[2])
    kmin = int(math.ceil(shake_band_hz[0] * period))
    kmax = int(math.floor(shake_band_hz[1] * period))
    shake_p = _harmonics(rng, period, kmin, kmax, shake_m, 3)
    shake_r = _harmonics(rng, period, kmin, kmax, math.radians(shake_deg), 3)
    return HandheldLoop(np.asarray(centre, float), u, float(a), float(b), float(camera_height_m),
                        length, period, math.radians(pitch_deg), closed, arc, yaw, att, shake_p,
                        shake_r)


def _frame_indices(M: int, frames: int | None, step: int) -> np.ndarray:
    if int(step) != step or step < 1:
        raise InputError(f"frame step {step!r} must be a positive integer")
    idx = np.arange(0, M + 1, int(step))
    if idx[-1] != M:
        idx = np.append(idx, M)
    if frames is not None:
        if int(frames) != frames or frames < 2:
            raise InputError(f"frames {frames!r} must be an integer >= 2")
        idx = idx[: int(frames)]
    return idx


def handheld_loop(scene: RoomScene, rng: np.random.Generator, speed_mps: float = 0.5,
                  rate_hz: float = 30.0, camera_height_m: float = 1.4, *, frames: int | None = None,
                  step: int = 1, t0: float = 0.0, **loop_options) -> tuple[np.ndarray, np.ndarray]:
    """A handheld loop around the room: stamps (N,) s and camera-to-world poses (N, 4, 4).

    The full loop has frames k = 0..M at ``t0 + k / rate_hz`` with the last pose equal to the
    first; ``step`` keeps every step-th frame (and the last, so the loop stays closed);
    ``frames`` keeps the first ``frames`` of those (a shortened, open piece). ``loop_options``
    go to :func:`make_loop` (pitch_deg, yaw_offset_deg, shake_m, shake_deg, shake_band_hz).
    """
    loop = make_loop(scene, rng, speed_mps, rate_hz, camera_height_m, **loop_options)
    M = int(round(loop.period_s * rate_hz))
    idx = _frame_indices(M, frames, step)
    tau = idx / rate_hz
    poses = loop.poses(tau)
    poses[idx == M] = poses[0] if idx[0] == 0 else loop.poses(np.zeros(1))[0]  # closing: exact
    return np.round(t0 + tau, 6), poses


# ================================================================================ rooms of a floor


@dataclass
class FloorRoom:
    """A room of a generated floor in world coordinates (plan y flipped up): ``room`` polygon,
    ``doors`` on its boundary, ``info`` (seed, label, plan_to_world, fallback flag ...)."""

    room: Polygon
    doors: list[tuple[tuple[float, float], tuple[float, float]]]
    info: dict


def _plan_floor(seed: int):
    """The floor ``make_plan(seed)`` (default sizes and render settings) generates, without
    rendering it: the same random draws in the same order."""
    from .floorplan import generate_floor
    from .plan_render import RenderConfig, choose_scale, wall_thicknesses

    rng = np.random.default_rng([int(seed), 23601])
    L = float(rng.uniform(40.0, 80.0))
    D = float(rng.uniform(12.0, 22.0))
    rng.uniform(0.0, 360.0)
    rng.uniform(-200.0, 200.0, 2)
    cfg = RenderConfig()
    t_ext, t_int = wall_thicknesses(choose_scale(round(L, 1), round(D, 1), cfg), cfg)
    return generate_floor(rng, t_ext, t_int, L, D)


def room_from_floor(seed: int = 0, floor=None, min_area_m2: float = 12.0,
                    min_width_m: float = 3.4) -> FloorRoom:
    """A room (a ``Space`` of kind ``room``) and its doors from a generated floor.

    floor : a :class:`~indoormap.sim.floorplan.Floor`; default the floor of ``indoormap simulate
    plan --seed SEED`` (default sizes). Among the rooms of at least ``min_area_m2`` and
    ``min_width_m`` (the short side of the minimum rotated rectangle), one is drawn from the
    seed; when there is none, a 5 m x 4 m rectangle with one door is used (``info["fallback"]``).
    World coordinates are the plan's with y flipped up: (x, y) -> (x, -y).
    """
    if int(seed) != seed or seed < 0:
        raise InputError(f"seed {seed!r} must be a non-negative integer")
    fl = floor if floor is not None else _plan_floor(int(seed))
    rng = np.random.default_rng([int(seed), 4203])
    cands = []
    for k, sp in enumerate(fl.spaces):
        if sp.space != "room" or sp.polygon is None:
            continue
        _, (_, _, _, short) = _principal(sp.polygon)
        if sp.polygon.area >= min_area_m2 and short >= min_width_m:
            cands.append(k)
    flip = lambda xy: (float(xy[0]), -float(xy[1]))  # noqa: E731
    if not cands:
        room = shapely_box(0.0, 0.0, 5.0, 4.0)
        return FloorRoom(room, [((0.6, 0.0), (1.5, 0.0))],
                         {"seed": int(seed), "fallback": True, "label": "5 x 4 m room"})
    k = cands[int(rng.integers(len(cands)))]
    sp = fl.spaces[k]
    ring = sp.polygon.exterior
    doors = []
    for d in fl.doors:
        seg = LineString([d.a, d.b])
        t = fl.walls[d.wall].thickness_m
        if seg.distance(sp.polygon) <= t / 2 + 0.01:
            pa = ring.interpolate(ring.project(Point(d.a))).coords[0]
            pb = ring.interpolate(ring.project(Point(d.b))).coords[0]
            doors.append((flip(pa), flip(pb)))
    room = orient(Polygon([flip(p) for p in ring.coords]), 1.0)
    info = {"seed": int(seed), "fallback": False, "label": sp.label, "space_index": k,
            "plan_to_world": [[1, 0, 0], [0, -1, 0], [0, 0, 1]],
            "floor_size_m": [fl.length_m, fl.depth_m],
            "note": "the floor of 'indoormap simulate plan --seed SEED' (default sizes), "
                    "plan y (down) flipped up"}
    return FloorRoom(room, doors, info)


# ================================================================================ sequences


@dataclass
class SimulatedRgbd:
    """An in-memory sequence: ``scene``, colour ``camera``, ``stamps`` (N,) s, ``poses`` (N, 4, 4)
    colour camera-to-world; ``depth_camera``, ``depth_stamps``, ``depth_poses`` (the IR camera's
    poses; the colour camera's when registered), ``T_color_depth`` (X_color = R X_depth + t);
    ``index`` (N,) frame numbers within the full loop (they seed the per-frame noise);
    ``loop``; ``seed``; ``depth_options`` for :func:`kinect_depth`."""

    scene: RoomScene
    camera: Camera
    stamps: np.ndarray
    poses: np.ndarray
    depth_camera: Camera
    depth_stamps: np.ndarray
    depth_poses: np.ndarray
    T_color_depth: np.ndarray
    registered: bool
    index: np.ndarray
    loop: HandheldLoop
    seed: int
    depth_options: dict = field(default_factory=dict)
    color_noise: float = 2.0

    def __len__(self) -> int:
        return len(self.stamps)

    def frame(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Frame ``i``: ``rgb`` (H, W, 3) uint8 and Kinect ``depth`` (H', W') float32 m (0 =
        missing; in the depth camera's pixels). Deterministic per (seed, frame number)."""
        rgb, depth, _ = self.frame_with_truth(i)
        return rgb, depth

    def frame_with_truth(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Frame ``i`` as (rgb, noisy depth, true depth)."""
        k = int(self.index[i])
        hc = cast(self.scene, self.camera, self.poses[i])
        rgb = _shade(self.scene, hc, np.random.default_rng([self.seed, 11, k]), self.color_noise)
        hd = hc if self.registered and self.depth_stamps[i] == self.stamps[i] else \
            cast(self.scene, self.depth_camera, self.depth_poses[i])
        depth = kinect_depth(hd.depth, hd.incidence, np.random.default_rng([self.seed, 12, k]),
                             camera=self.depth_camera, **self.depth_options)
        return rgb, depth, hd.depth


def make_sequence(seed: int = 0, texture: str = "rich", frames: int | None = None, *,
                  speed_mps: float = 0.5, rate_hz: float = 30.0, registered: bool = True,
                  camera: Camera | None = None, depth_camera: Camera | None = None, step: int = 1,
                  t0: float = 0.0, depth_offset_s: float = 0.0, camera_height_m: float = 1.4,
                  room: FloorRoom | None = None, boxes: Sequence[Box] | None = None,
                  height_m: float = 2.7, depth_options: dict | None = None,
                  loop_options: dict | None = None) -> SimulatedRgbd:
    """A simulated sequence in memory (nothing rendered yet: :meth:`SimulatedRgbd.frame`).

    The room is :func:`room_from_floor` ``(seed)`` unless ``room`` is given; a seed gives the
    same room, furniture and loop with either ``texture``. camera : the colour camera (default
    ``kinect-v1``); depth_camera (unregistered only): default the Kinect IR camera (f = 580)
    scaled to the colour camera's size. frames, step : see :func:`handheld_loop`;
    depth_offset_s : depth stamps = rgb stamps + this (|offset| < 0.02 s), the depth rendered
    at its own stamp's pose. depth_options go to :func:`kinect_depth`.
    """
    if int(seed) != seed or seed < 0:
        raise InputError(f"seed {seed!r} must be a non-negative integer")
    if texture not in TEXTURES:
        raise InputError(f"texture {texture!r} must be one of {', '.join(TEXTURES)}")
    if not (math.isfinite(depth_offset_s) and abs(depth_offset_s) < 0.02):
        raise InputError(f"depth stamp offset {depth_offset_s} s must be within +-0.02 s")
    seed = int(seed)
    camera = camera or camera_preset("kinect-v1")
    fr = room or room_from_floor(seed)
    scene = make_room_scene(fr.room, fr.doors, height_m, np.random.default_rng([seed, 4201]),
                            texture, boxes, meta={"seed": seed, "floor_room": fr.info})
    loop = make_loop(scene, np.random.default_rng([seed, 4202]), speed_mps, rate_hz,
                     camera_height_m, **(loop_options or {}))
    M = int(round(loop.period_s * rate_hz))
    idx = _frame_indices(M, frames, step)
    tau = idx / rate_hz
    poses = loop.poses(tau)
    poses[idx == M] = poses[0] if idx[0] == 0 else loop.poses(np.zeros(1))[0]  # closing: exact
    if registered:
        dcam, T_cd = camera, np.eye(4)
        dproj = PROJECTOR_X_M + COLOR_FROM_DEPTH_T[0]  # the projector in the colour frame (R = I)
    else:
        dcam = depth_camera or (KINECT_IR_CAMERA if (camera.width, camera.height) == (640, 480)
                                else KINECT_IR_CAMERA.scaled(camera.width, camera.height))
        T_cd = np.eye(4)
        T_cd[:3, 3] = COLOR_FROM_DEPTH_T
        dproj = PROJECTOR_X_M
    dposes_c = poses if depth_offset_s == 0 else loop.poses(tau + depth_offset_s)
    depth_poses = dposes_c @ T_cd
    opts = {"projector_x_m": dproj}
    opts.update(depth_options or {})
    stamps = np.round(t0 + tau, 6)
    return SimulatedRgbd(scene, camera, stamps, poses, dcam, np.round(stamps + depth_offset_s, 6),
                         depth_poses, T_cd, bool(registered), idx, loop, seed, opts)


def write_frame_pair(folder: Path, t_rgb: float, t_depth: float, rgb: np.ndarray,
                     depth: np.ndarray) -> tuple[str, str]:
    """Write one frame in TUM layout into ``folder`` (which has ``rgb/`` and ``depth/``):
    ``rgb/<t>.png`` (RGB given, written as PNG) and ``depth/<t>.png`` (metres x DEPTH_SCALE,
    uint16, 0 = missing); returns the ``rgb.txt`` and ``depth.txt`` lines."""
    name_c, name_d = f"rgb/{t_rgb:.6f}.png", f"depth/{t_depth:.6f}.png"
    ok1, buf1 = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 1])
    d16 = np.clip(np.rint(np.asarray(depth, np.float64) * DEPTH_SCALE), 0, 65535).astype(np.uint16)
    ok2, buf2 = cv2.imencode(".png", d16, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not (ok1 and ok2):
        raise RuntimeError("PNG encoding failed")
    (folder / name_c).write_bytes(buf1.tobytes())
    (folder / name_d).write_bytes(buf2.tobytes())
    return f"{t_rgb:.6f} {name_c}", f"{t_depth:.6f} {name_d}"


def _tum_line(t: float, T: np.ndarray) -> str:
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(T[:3, :3]).as_quat()  # x, y, z, w
    if q[3] < 0:
        q = -q
    p = T[:3, 3]
    return (f"{t:.6f} {p[0]:.6f} {p[1]:.6f} {p[2]:.6f} "
            f"{q[0]:.9f} {q[1]:.9f} {q[2]:.9f} {q[3]:.9f}")


def _camera_json(c: Camera) -> dict:
    d = {"width": c.width, "height": c.height, "fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy}
    if c.has_distortion:
        d["distortion"] = list(c.distortion)
    return d


def simulate_rgbd(out_dir: str | Path, seed: int = 0, texture: str = "rich",
                  frames: int | None = None, speed_mps: float = 0.5, registered: bool = True,
                  overwrite: bool = False, *, step: int = 1, rate_hz: float = 30.0,
                  t0: float = 0.0, depth_offset_s: float = 0.0, camera: Camera | None = None,
                  progress: Callable[[str], None] | None = None, **options) -> dict:
    """Simulate a sequence (:func:`make_sequence`) and write it to ``out_dir`` atomically in
    TUM layout (see the module docstring); return the summary body.

    Raises InputError on bad arguments and OutputExistsError when ``out_dir`` exists without
    ``overwrite``. ``progress(message)`` is called every 30 frames.
    """
    from ..output import jsonable, output_folder, write_summary

    out_dir = Path(out_dir)
    if out_dir.exists() and not overwrite:
        raise OutputExistsError("output folder exists (use --overwrite to replace it)", path=str(out_dir))
    t_start = time.perf_counter()
    sim = make_sequence(seed, texture, frames, speed_mps=speed_mps, rate_hz=rate_hz,
                        registered=registered, camera=camera, step=step, t0=t0,
                        depth_offset_s=depth_offset_s, **options)
    n = len(sim)
    valid = []
    render_s = 0.0
    with output_folder(out_dir, overwrite=overwrite) as tmp:
        for sub in ("rgb", "depth", "truth"):
            (tmp / sub).mkdir()
        rgb_lines = ["# color images", "# file: 'indoormap simulate rgbd'", "# timestamp filename"]
        depth_lines = ["# depth maps", "# file: 'indoormap simulate rgbd'", "# timestamp filename"]
        for i in range(n):
            t1 = time.perf_counter()
            rgb, depth = sim.frame(i)
            render_s += time.perf_counter() - t1
            valid.append(float(np.count_nonzero(depth)) / depth.size)
            line_c, line_d = write_frame_pair(tmp, sim.stamps[i], sim.depth_stamps[i], rgb, depth)
            rgb_lines.append(line_c)
            depth_lines.append(line_d)
            if progress is not None and (i % 30 == 0 or i == n - 1):
                progress(f"frame {i + 1}/{n}")
        (tmp / "rgb.txt").write_text("\n".join(rgb_lines) + "\n", encoding="utf-8")
        (tmp / "depth.txt").write_text("\n".join(depth_lines) + "\n", encoding="utf-8")
        cam = _camera_json(sim.camera)
        if not sim.registered:
            cam["depth"] = {**_camera_json(sim.depth_camera),
                            "rotation": sim.T_color_depth[:3, :3].ravel().tolist(),
                            "translation": sim.T_color_depth[:3, 3].tolist(),
                            "note": "X_color = R X_depth + t (metres)"}
        _dump(tmp / "camera.json", cam)
        traj = ["# ground truth trajectory", "# file: 'indoormap simulate rgbd'",
                "# timestamp tx ty tz qx qy qz qw (colour camera to world: x, y horizontal, z up)"]
        traj += [_tum_line(t, T) for t, T in zip(sim.stamps, sim.poses)]
        (tmp / "truth" / "trajectory.tum").write_text("\n".join(traj) + "\n", encoding="utf-8")
        steps = np.linalg.norm(np.diff(sim.poses[:, :3, 3], axis=0), axis=1)
        closed = bool(sim.index[0] == 0 and sim.index[-1] == round(sim.loop.period_s * rate_hz))
        truth = sim.scene.to_json()
        truth.update({"seed": int(seed), "loop": sim.loop.to_json(), "closed_loop": closed,
                      "registered": sim.registered,
                      "camera": _camera_json(sim.camera), "depth_camera": _camera_json(sim.depth_camera),
                      "T_color_depth": sim.T_color_depth,
                      "depth_noise": {"model": "Kinect v1, disparity domain (Khoshelham & Elberink 2012)",
                                      "c0": DISPARITY_C0, "c1": DISPARITY_C1,
                                      "sigma_d": KINECT_V1_SIGMA_D, **sim.depth_options}})
        _dump(tmp / "truth" / "scene.json", truth)
        elapsed = time.perf_counter() - t_start
        body = {
            "frames": n, "duration_s": float(sim.stamps[-1] - sim.stamps[0]),
            "path_length_m": float(steps.sum()), "texture": texture, "registered": sim.registered,
            "closed_loop": closed, "seed": int(seed), "rate_hz": float(rate_hz),
            "speed_mps": float(speed_mps), "step": int(step),
            "room": {"area_m2": sim.scene.room.area, **{k: v for k, v in sim.scene.meta.get(
                "floor_room", {}).items() if k in ("label", "fallback", "space_index")}},
            "boxes": len(sim.scene.boxes), "doors": len(sim.scene.doors),
            "loop_length_m": sim.loop.length_m, "valid_depth_fraction": float(np.mean(valid)),
            "depth_offset_s": float(depth_offset_s), "camera": sim.camera.name,
            "generation_s": round(elapsed, 3), "render_s_per_frame": round(render_s / n, 4),
            "files": ["rgb/", "depth/", "rgb.txt", "depth.txt", "camera.json",
                      "truth/trajectory.tum", "truth/scene.json"],
            "warnings": [],
        }
        config = {"simulate": {"rgbd": {"seed": int(seed), "texture": texture, "frames": frames,
                                        "speed_mps": float(speed_mps), "registered": bool(registered),
                                        "step": int(step), "rate_hz": float(rate_hz), "t0": float(t0),
                                        "depth_offset_s": float(depth_offset_s)}}}
        write_summary(tmp, jsonable(body), config, inputs=[])
    log.info("wrote %s: %d frames in %.1f s", out_dir, n, elapsed)
    return body


def _dump(path: Path, doc) -> None:
    from ..output import jsonable

    path.write_text(json.dumps(jsonable(doc), indent=1, allow_nan=False) + "\n", encoding="utf-8")
