"""The fused session as binary glTF 2.0 (``.glb``) through pygltflib.

Axes. glTF is y-up, right-handed, metres (glTF 2.0 section 3.4): a local point (x east, y north,
z up) is written as glTF ``(x, z, -y)`` (x east, y up, z south), relative to the local origin,
float32. ``asset.extras`` tells a reader how to put it back on the map: ``{"crs":
model.crs, "origin": [E, N, H], "axes": "glTF x = east, y = up, z = south; metres from origin",
"generator": "indoormap"}``.

Scene. One root node ``indoormap`` with one child node per floor (``Floor 0`` ...), whose mesh
holds a primitive per room space (the room polygons triangulated at ``Floor.z_m``, constrained
Delaunay from shapely, normals up; materials by space) and one primitive of walls (every wall
piece its centre-line buffered by half its thickness with flat caps, extruded from ``z_m`` to
``z_m + height_m``; flat-shaded, light grey); then one node per RGB-D capture (``capture
NAME``) holding its cloud as a POINTS primitive (mode 0) with ``COLOR_0`` (normalized unsigned
bytes, RGBA) and an unlit material (``KHR_materials_unlit``). Every POSITION accessor has
``min``/``max``. Clouds larger than :data:`GltfConfig`.max_points_per_capture are thinned
evenly (seeded, logged).

The file is written under a temporary name in the same folder and renamed when complete.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from ..errors import InputError
from ..model.results import SessionResult
from ..output import atomic_path

log = logging.getLogger(__name__)

AXES = "glTF x = east, y = up, z = south; metres from origin"
# base colours (linear RGBA) by room space, and for walls
SPACE_RGBA = {"room": (0.95, 0.85, 0.55, 1.0), "corridor": (0.75, 0.75, 0.75, 1.0),
              "stair": (0.45, 0.65, 0.95, 1.0), "unknown": (0.85, 0.6, 0.85, 1.0)}
WALL_RGBA = (0.85, 0.85, 0.85, 1.0)

ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
FLOAT, UNSIGNED_BYTE, UNSIGNED_INT = 5126, 5121, 5125


@dataclass(frozen=True)
class GltfConfig:
    """``max_points_per_capture``: clouds above it are thinned evenly (0: keep all);
    ``floor_lift_m``: the floor polygons sit this much above ``z_m`` (0: on it)."""

    max_points_per_capture: int = 2_000_000
    floor_lift_m: float = 0.0


def to_gltf(xyz) -> np.ndarray:
    """Local (N, 3) (x east, y north, z up) -> glTF (N, 3) (x, z, -y)."""
    p = np.asarray(xyz, dtype=np.float64)
    return np.stack([p[:, 0], p[:, 2], -p[:, 1]], axis=1)


def _polygons(geom) -> list[Polygon]:
    if geom is None or geom.is_empty:
        return []
    if geom.geom_type == "Polygon":
        return [geom]
    return [g for g in getattr(geom, "geoms", []) if g.geom_type == "Polygon" and not g.is_empty]


def _triangles(poly: Polygon) -> np.ndarray:
    """(T, 3, 2) CCW triangles covering ``poly`` (constrained Delaunay, holes respected)."""
    tris = shapely.constrained_delaunay_triangles(poly)
    out = []
    for t in getattr(tris, "geoms", []):
        if t.area <= 1e-12:
            continue
        out.append(np.asarray(orient(t, sign=1.0).exterior.coords)[:3])
    return np.asarray(out, dtype=np.float64).reshape(-1, 3, 2)


def _flat(poly: Polygon, z: float, up: bool = True):
    """Triangles of ``poly`` at height ``z`` -> (positions (V, 3) local, normals (V, 3), indices)."""
    tri = _triangles(poly)
    if not len(tri):
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=np.uint32)
    if not up:
        tri = tri[:, ::-1]
    pos = np.concatenate([tri.reshape(-1, 2), np.full((tri.shape[0] * 3, 1), z)], axis=1)
    nrm = np.tile([0.0, 0.0, 1.0 if up else -1.0], (len(pos), 1))
    return pos, nrm, np.arange(len(pos), dtype=np.uint32)


def _prism(poly: Polygon, z0: float, z1: float):
    """A closed, flat-shaded prism over ``poly`` from ``z0`` to ``z1`` (local frame)."""
    parts = [_flat(poly, z1, True), _flat(poly, z0, False)]
    p = orient(poly, sign=1.0)
    for ring in [p.exterior, *p.interiors]:
        c = np.asarray(ring.coords)[:, :2]
        for a, b in zip(c[:-1], c[1:]):
            d = b - a
            ln = float(np.hypot(*d))
            if ln <= 1e-9:
                continue
            n = np.array([d[1] / ln, -d[0] / ln, 0.0])  # outward of a CCW exterior / CW hole
            pos = np.array([[a[0], a[1], z0], [b[0], b[1], z0], [b[0], b[1], z1], [a[0], a[1], z1]])
            parts.append((pos, np.tile(n, (4, 1)), np.array([0, 1, 2, 0, 2, 3], dtype=np.uint32)))
    return _merge(parts)


def _merge(parts):
    pos, nrm, idx, off = [], [], [], 0
    for p, n, i in parts:
        if not len(p):
            continue
        pos.append(p)
        nrm.append(n)
        idx.append(i + off)
        off += len(p)
    if not pos:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=np.uint32)
    return np.concatenate(pos), np.concatenate(nrm), np.concatenate(idx).astype(np.uint32)


class _Builder:
    """Accumulates the binary buffer, buffer views and accessors of one GLB."""

    def __init__(self, lib):
        self.lib = lib
        self.blob = bytearray()
        self.views: list = []
        self.accessors: list = []

    def _view(self, data: bytes, target: int) -> int:
        pad = (-len(self.blob)) % 4
        self.blob += b"\0" * pad
        self.views.append(self.lib.BufferView(buffer=0, byteOffset=len(self.blob), byteLength=len(data),
                                              target=target))
        self.blob += data
        return len(self.views) - 1

    def vec3(self, a: np.ndarray, minmax: bool = False) -> int:
        a = np.ascontiguousarray(a, dtype=np.float32)
        v = self._view(a.tobytes(), ARRAY_BUFFER)
        kw = {"min": a.min(axis=0).tolist(), "max": a.max(axis=0).tolist()} if minmax else {}
        self.accessors.append(self.lib.Accessor(bufferView=v, componentType=FLOAT, count=len(a), type="VEC3", **kw))
        return len(self.accessors) - 1

    def rgba8(self, a: np.ndarray) -> int:
        a = np.ascontiguousarray(a, dtype=np.uint8)
        v = self._view(a.tobytes(), ARRAY_BUFFER)
        self.accessors.append(self.lib.Accessor(bufferView=v, componentType=UNSIGNED_BYTE, normalized=True,
                                                count=len(a), type="VEC4"))
        return len(self.accessors) - 1

    def indices(self, i: np.ndarray) -> int:
        i = np.ascontiguousarray(i, dtype=np.uint32)
        v = self._view(i.tobytes(), ELEMENT_ARRAY_BUFFER)
        self.accessors.append(self.lib.Accessor(bufferView=v, componentType=UNSIGNED_INT, count=len(i),
                                                type="SCALAR", min=[int(i.min())], max=[int(i.max())]))
        return len(self.accessors) - 1


def write_glb(path, result: SessionResult, cfg: GltfConfig = GltfConfig()) -> Path:
    """Write the session as a binary glTF 2.0 at ``path`` (see the module docstring). Returns
    the path. InputError when there is nothing to draw (no rooms, walls or clouds)."""
    import pygltflib as g  # lazy: importing the module stays light
    m = result.model
    path = Path(path)
    b = _Builder(g)
    materials: list = []
    mat_index: dict[str, int] = {}

    def material(key: str, rgba, unlit: bool = False) -> int:
        if key not in mat_index:
            kw = {"extensions": {"KHR_materials_unlit": {}}} if unlit else {}
            materials.append(g.Material(name=key, doubleSided=False, **kw,
                                        pbrMetallicRoughness=g.PbrMetallicRoughness(
                                            baseColorFactor=list(rgba), metallicFactor=0.0, roughnessFactor=0.9)))
            mat_index[key] = len(materials) - 1
        return mat_index[key]

    meshes, nodes, children = [], [], []
    n_vertices = 0
    for f in m.floors:
        prims = []
        by_space: dict[str, list] = {}
        for r in f.rooms:
            for poly in _polygons(r.polygon):
                by_space.setdefault(r.space, []).append(_flat(poly, f.z_m + cfg.floor_lift_m, True))
        for space, parts in by_space.items():
            pos, nrm, idx = _merge(parts)
            if not len(pos):
                continue
            prims.append(g.Primitive(attributes=g.Attributes(POSITION=b.vec3(to_gltf(pos), True),
                                                             NORMAL=b.vec3(to_gltf(nrm))),
                                     indices=b.indices(idx), mode=4,
                                     material=material(f"floor_{space}", SPACE_RGBA.get(space, SPACE_RGBA["unknown"]))))
            n_vertices += len(pos)
        walls = []
        for w in f.walls:
            if w.line is None or w.line.is_empty or w.line.length <= 1e-6 or w.thickness_m <= 0:
                continue
            fp = w.line.buffer(float(w.thickness_m) / 2.0, cap_style="flat", join_style="mitre")
            for poly in _polygons(fp):
                walls.append(_prism(poly, f.z_m, f.z_m + f.height_m))
        pos, nrm, idx = _merge(walls)
        if len(pos):
            prims.append(g.Primitive(attributes=g.Attributes(POSITION=b.vec3(to_gltf(pos), True),
                                                             NORMAL=b.vec3(to_gltf(nrm))),
                                     indices=b.indices(idx), mode=4, material=material("wall", WALL_RGBA)))
            n_vertices += len(pos)
        if not prims:
            continue
        meshes.append(g.Mesh(name=f"floor {f.level}", primitives=prims))
        nodes.append(g.Node(name=f"Floor {f.level}", mesh=len(meshes) - 1,
                            extras={"level": int(f.level), "z_m": float(f.z_m), "height_m": float(f.height_m)}))
        children.append(len(nodes) - 1)

    rng = np.random.default_rng(0)
    for c in result.captures:
        pts = np.asarray(c.points, dtype=np.float64)
        col = np.asarray(c.colors, dtype=np.float64)
        ok = np.isfinite(pts).all(axis=1)
        pts, col = pts[ok], (col[ok] if len(col) == len(ok) else np.full((int(ok.sum()), 3), 0.8))
        if not len(pts):
            log.info("glb: capture %s has no points, skipped", c.name)
            continue
        if cfg.max_points_per_capture and len(pts) > cfg.max_points_per_capture:
            keep = np.sort(rng.choice(len(pts), cfg.max_points_per_capture, replace=False))
            log.info("glb: capture %s thinned from %d to %d points", c.name, len(pts), len(keep))
            pts, col = pts[keep], col[keep]
        scale = 255.0 if col.size and float(np.nanmax(col)) <= 1.0 + 1e-6 else 1.0
        rgba = np.concatenate([np.clip(np.rint(np.nan_to_num(col) * scale), 0, 255),
                               np.full((len(col), 1), 255.0)], axis=1)
        prim = g.Primitive(attributes=g.Attributes(POSITION=b.vec3(to_gltf(pts), True), COLOR_0=b.rgba8(rgba)),
                           mode=0, material=material("cloud", (1.0, 1.0, 1.0, 1.0), unlit=True))
        meshes.append(g.Mesh(name=f"cloud {c.name}", primitives=[prim]))
        nodes.append(g.Node(name=f"capture {c.name}", mesh=len(meshes) - 1,
                            extras={"name": c.name, "points": int(len(pts)), "flagged": bool(c.flagged)}))
        children.append(len(nodes) - 1)
        n_vertices += len(pts)

    if not meshes:
        raise InputError("nothing to write: the session has no rooms, walls or clouds", path=path)
    nodes.append(g.Node(name="indoormap", children=children))
    extras = {"crs": m.crs, "origin": [float(v) for v in m.origin], "axes": AXES, "generator": "indoormap"}
    gl = g.GLTF2(asset=g.Asset(version="2.0", generator="indoormap", extras=extras),
                 scene=0, scenes=[g.Scene(name="indoormap", nodes=[len(nodes) - 1])], nodes=nodes, meshes=meshes,
                 materials=materials, accessors=b.accessors, bufferViews=b.views,
                 buffers=[g.Buffer(byteLength=len(b.blob))])
    if any(getattr(mt, "extensions", None) for mt in materials):
        gl.extensionsUsed = ["KHR_materials_unlit"]
    gl.set_binary_blob(bytes(b.blob))

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        tmp.write_bytes(b"".join(gl.save_to_bytes()))
    log.info("glb: %d floors, %d clouds, %d vertices -> %s", len(m.floors), len(result.captures), n_vertices, path)
    return path
