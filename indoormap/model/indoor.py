"""The indoor model: floors with rooms, walls, doors, stairs and symbols, in one local frame.

Frame. Every geometry is in the model's **local frame**: metres, x along the CRS easting, y along
the CRS northing, z up, with the origin at ``IndoorModel.origin`` (the CRS coordinates and
height of local ``(0, 0, 0)``; the pipeline puts it at the start of the walk, as the contract's
local navigation frame has it). Local and CRS differ by a translation only, so the grid
convergence of the projection is part of the heading the map matching resolves. Floats of a UTM
northing (5.4e6 m) would cost float32 users their centimetres; the local frame keeps numbers
small.

Floors. ``Floor.level`` is the integer floor index (0 = the floor the walk starts on, as in
``steps.csv``); ``Floor.z_m`` the elevation of its floor surface in the local frame and
``Floor.height_m`` the storey height (floor to floor), so the ceiling of the extruded model is at
``z_m + height_m``.

Records are frozen dataclasses holding shapely geometries (2-D; the floor's z comes from the
floor). :meth:`IndoorModel.features` turns a layer into GeoJSON Feature dicts in the CRS for the
GeoJSON and GeoPackage writers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from shapely.affinity import translate
from shapely.geometry import LineString, Point, Polygon, mapping

SPACES = ("room", "corridor", "stair", "unknown")
LAYERS = ("rooms", "walls", "doors", "stairs", "symbols", "outline")


@dataclass(frozen=True)
class Wall:
    """A wall centre-line piece (between door gaps), ``thickness_m``, ``exterior``."""

    line: LineString
    thickness_m: float
    exterior: bool = False


@dataclass(frozen=True)
class Door:
    """An opening: ``line`` across it, jamb to jamb on the wall centre-line; ``width_m``."""

    line: LineString
    width_m: float


@dataclass(frozen=True)
class Room:
    """A free floor area bounded by the wall faces; ``space`` one of :data:`SPACES`; ``name``
    a label ("" when unknown); ``area_m2``."""

    polygon: Polygon
    space: str = "room"
    name: str = ""

    @property
    def area_m2(self) -> float:
        return float(self.polygon.area)


@dataclass(frozen=True)
class Symbol:
    """A safety sign: ``point``, ``category`` (safe_condition, fire_equipment, you_are_here,
    other), ISO 7010 ``code`` or None, detection ``score`` 0..1."""

    point: Point
    category: str
    code: str | None = None
    score: float = 1.0


@dataclass(frozen=True)
class Floor:
    """One storey. ``source`` the plan file it was read from ("" for a generated one)."""

    level: int
    z_m: float
    height_m: float
    walls: tuple[Wall, ...] = ()
    doors: tuple[Door, ...] = ()
    rooms: tuple[Room, ...] = ()
    symbols: tuple[Symbol, ...] = ()
    outline: Polygon | None = None
    you_are_here: Point | None = None
    source: str = ""

    @property
    def stairs(self) -> tuple[Room, ...]:
        """The rooms whose space is ``stair``."""
        return tuple(r for r in self.rooms if r.space == "stair")

    def room_at(self, x: float, y: float) -> Room | None:
        """The room containing the point (the nearest within 0.3 m when on a wall), or None."""
        p = Point(float(x), float(y))
        best, dbest = None, 0.3
        for r in self.rooms:
            d = r.polygon.distance(p)
            if d == 0.0:
                return r
            if d < dbest:
                best, dbest = r, d
        return best


@dataclass(frozen=True)
class IndoorModel:
    """The building: ``floors`` sorted by level; ``crs`` the projected CRS text (e.g.
    "EPSG:25832"); ``origin`` (E, N, H): CRS easting, northing (m) and height (m, of floor 0's
    surface; 0 when unknown) of the local origin."""

    crs: str
    origin: tuple[float, float, float]
    floors: tuple[Floor, ...] = field(default_factory=tuple)

    def floor(self, level: int) -> Floor | None:
        for f in self.floors:
            if f.level == int(level):
                return f
        return None

    @property
    def levels(self) -> tuple[int, ...]:
        return tuple(f.level for f in self.floors)

    def to_crs(self, xy) -> np.ndarray:
        """Local (N, 2) -> CRS (N, 2) float64."""
        p = np.asarray(xy, dtype=np.float64)
        return p[..., :2] + np.asarray(self.origin[:2])

    def from_crs(self, xy) -> np.ndarray:
        """CRS (N, 2) -> local (N, 2) float64."""
        p = np.asarray(xy, dtype=np.float64)
        return p[..., :2] - np.asarray(self.origin[:2])

    def geometry_to_crs(self, geom):
        """A shapely geometry in the local frame -> the same in the CRS (a translation)."""
        return translate(geom, xoff=float(self.origin[0]), yoff=float(self.origin[1]))

    def features(self, layer: str) -> list[dict]:
        """GeoJSON Feature dicts of one layer of every floor, coordinates in the CRS, each with
        ``floor`` (level) and ``z_m`` (floor elevation, local) properties. ``layer`` one of
        :data:`LAYERS` (``stairs``: the stair rooms)."""
        if layer not in LAYERS:
            raise ValueError(f"unknown layer {layer!r}; use one of {', '.join(LAYERS)}")
        out = []
        for f in self.floors:
            base = {"floor": int(f.level), "z_m": float(f.z_m)}
            if layer == "rooms":
                items = [(r.polygon, {"space": r.space, "name": r.name, "area_m2": round(r.area_m2, 3)})
                         for r in f.rooms]
            elif layer == "stairs":
                items = [(r.polygon, {"space": r.space, "name": r.name, "area_m2": round(r.area_m2, 3)})
                         for r in f.stairs]
            elif layer == "walls":
                items = [(w.line, {"thickness_m": round(float(w.thickness_m), 3), "exterior": bool(w.exterior)})
                         for w in f.walls]
            elif layer == "doors":
                items = [(d.line, {"width_m": round(float(d.width_m), 3)}) for d in f.doors]
            elif layer == "symbols":
                items = [(s.point, {"category": s.category, "code": s.code, "score": round(float(s.score), 3)})
                         for s in f.symbols]
            else:
                items = [(f.outline, {})] if f.outline is not None else []
            for geom, props in items:
                out.append({"type": "Feature", "geometry": mapping(self.geometry_to_crs(geom)),
                            "properties": {"kind": layer.rstrip("s") if layer != "stairs" else "stair",
                                           **base, **props}})
        return out
