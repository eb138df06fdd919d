"""Points sampled on the faces of the extruded model, with their normals: the target of the
cloud-to-model ICP (:mod:`indoormap.fusion.align`).

A room of the plan is its free floor area bounded by the wall faces, so the faces a camera
standing in the room sees are the room polygon's boundary extruded from the floor surface
(``Floor.z_m``) to the ceiling (``z_m + height_m - slab_m``), the floor polygon and the ceiling
polygon. Door openings (the doors of the floor within a wall's half thickness of the boundary)
are left out of the wall faces up to ``door_height_m``. Normals point into the room.
"""

from __future__ import annotations

import numpy as np
from shapely import contains_xy
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from .indoor import Floor, Room


def _boundary(poly: Polygon, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points (K, 2) every ``spacing`` along the rings of ``poly`` and their inward normals."""
    poly = orient(poly, 1.0)  # exterior CCW: the inside is on the left of each edge
    pts, nrm = [], []
    rings = [np.asarray(poly.exterior.coords)] + [np.asarray(r.coords) for r in poly.interiors]
    for ring in rings:
        for a, b in zip(ring[:-1], ring[1:]):
            d = b - a
            L = float(np.hypot(*d))
            if L < 1e-6:
                continue
            n = max(int(np.ceil(L / spacing)), 1)
            s = (np.arange(n) + 0.5) / n
            pts.append(a + s[:, None] * d)
            left = np.array([-d[1], d[0]]) / L
            nrm.append(np.repeat(left[None], n, axis=0))
    # the holes are CW after orient(): their left is also the room's inside
    return np.vstack(pts), np.vstack(nrm)


def _area(poly: Polygon, spacing: float, rng: np.random.Generator) -> np.ndarray:
    """Points (K, 2) on a jittered grid of ``spacing`` inside ``poly``."""
    x0, y0, x1, y1 = poly.bounds
    gx = np.arange(x0 + spacing / 2, x1, spacing)
    gy = np.arange(y0 + spacing / 2, y1, spacing)
    X, Y = np.meshgrid(gx, gy)
    p = np.column_stack([X.ravel(), Y.ravel()])
    p = p + rng.uniform(-0.3, 0.3, p.shape) * spacing
    return p[contains_xy(poly, p[:, 0], p[:, 1])]


def snap_to_walls(floor: Floor, xy: np.ndarray, normals: np.ndarray, reach_m: float = 0.3
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Room-boundary points moved onto the face of their nearest wall: the wall's centre-line
    point plus half its thickness towards the room (the plan's centre-lines and widths are more
    precise than the faces of its room polygons, which a blurred photo draws a few centimetres
    inside). Points with no wall within ``reach_m`` + half a thickness (door gaps, open sides)
    stay. Returns the points, normals (pointing into the room) and a mask of the snapped ones."""
    import shapely
    from shapely import STRtree

    if not floor.walls or len(xy) == 0:
        return xy, normals, np.zeros(len(xy), bool)
    lines = [w.line for w in floor.walls]
    half = np.array([w.thickness_m / 2 for w in floor.walls])
    tree = STRtree(lines)
    pts = shapely.points(xy)
    j = tree.nearest(pts)
    near = shapely.line_locate_point(np.asarray(lines, dtype=object)[j], pts)
    c = shapely.get_coordinates(shapely.line_interpolate_point(np.asarray(lines, dtype=object)[j], near))
    d = xy - c
    dist = np.hypot(d[:, 0], d[:, 1])
    ok = (dist > 1e-6) & (dist < half[j] + reach_m)
    u = np.zeros_like(d)
    u[ok] = d[ok] / dist[ok, None]
    # the side of the wall the room is on: the boundary point's side, checked against the
    # polygon's own inward normal (a point on the wrong side of a thin wall keeps its place)
    ok &= np.einsum("ij,ij->i", u, normals) > 0.5
    out, nout = xy.copy(), normals.copy()
    out[ok] = c[ok] + u[ok] * half[j][ok, None]
    nout[ok] = u[ok]
    return out, nout, ok


def room_faces(floor: Floor, room: Room, spacing: float = 0.05, slab_m: float = 0.3,
               door_height_m: float = 2.0, ceiling: bool = True,
               rng: np.random.Generator | None = None, snap: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 3) and unit normals (N, 3) on the faces of ``room`` (local frame); with
    ``snap`` the wall faces are moved onto the walls' centre-lines plus half their thickness
    (:func:`snap_to_walls`)."""
    rng = rng if rng is not None else np.random.default_rng(0)
    z0 = float(floor.z_m)
    z1 = z0 + max(float(floor.height_m) - float(slab_m), 1.8)
    bxy, bn = _boundary(room.polygon, spacing)
    if snap:
        bxy, bn, _ = snap_to_walls(floor, bxy, bn)
    zs = np.arange(z0 + spacing / 2, z1, spacing)
    P = np.repeat(bxy, len(zs), axis=0)
    N = np.repeat(bn, len(zs), axis=0)
    Z = np.tile(zs, len(bxy))
    keep = np.ones(len(P), bool)
    if floor.doors:
        for d in floor.doors:
            if d.line.distance(room.polygon.exterior) > 0.5:
                continue
            gap = d.line.buffer(0.35, cap_style="flat")
            inside = contains_xy(gap, P[:, 0], P[:, 1]) & (Z < z0 + door_height_m)
            keep &= ~inside
    walls = np.column_stack([P[keep], Z[keep]])
    wn = np.column_stack([N[keep], np.zeros(int(keep.sum()))])
    parts, normals = [walls], [wn]
    fxy = _area(room.polygon, spacing, rng)
    parts.append(np.column_stack([fxy, np.full(len(fxy), z0)]))
    normals.append(np.tile([0.0, 0.0, 1.0], (len(fxy), 1)))
    if ceiling:
        cxy = _area(room.polygon, spacing, rng)
        parts.append(np.column_stack([cxy, np.full(len(cxy), z1)]))
        normals.append(np.tile([0.0, 0.0, -1.0], (len(cxy), 1)))
    return np.vstack(parts), np.vstack(normals)
