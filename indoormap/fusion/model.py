"""The coarse indoor model from the plan stages: floors stacked by level, in the local frame.

Each plan stage folder holds ``model.gpkg`` (layers walls, rooms, doors, symbols, outline in the
building CRS, written by ``indoormap plan``). :func:`build_model` reads them, puts the local
origin at the "you are here" of the start plan (the contract's local frame has its origin at the
start of the walk) and stacks the floors: floor ``L`` has its surface at ``L * floor_height_m``
and is ``floor_height_m`` high (walls are extruded to that height by the exporters and by
:mod:`indoormap.model.sample`).

:func:`principal_azimuth_deg` gives the building's principal direction from a plan outline: the
long side of its minimum rotated rectangle, clockwise from north, in [0, 180). It feeds the IMU's
``--building-azimuth``; the 4-fold ambiguity that remains is the map matching's to resolve.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from shapely.affinity import translate
from shapely.geometry import LineString, Point, Polygon

from ..errors import InputError
from ..model.indoor import Door, Floor, IndoorModel, Room, Symbol, Wall

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PlanStage:
    """A finished plan stage: ``floor`` level, ``folder`` (its output), ``image`` (the photo),
    ``pixel_to_crs`` (3, 3) from its summary.json."""

    floor: int
    folder: Path
    image: Path
    pixel_to_crs: np.ndarray


def _layers(folder: Path) -> dict:
    from ..export.gpkg import read_layers

    path = folder / "model.gpkg"
    if not path.is_file():
        raise InputError("the plan stage wrote no model.gpkg (was it georeferenced?)", path=str(folder))
    return read_layers(path)


def _floor(stage: PlanStage, level_z: float, height: float, shift) -> tuple[Floor, Point | None]:
    """One Floor in the local frame (``shift`` = -origin) and its "you are here" in the CRS."""
    layers = _layers(stage.folder)

    def get(name):
        geoms, props, _crs = layers.get(name, ([], [], None))
        return list(zip(geoms, props))

    def loc(g):
        return translate(g, xoff=shift[0], yoff=shift[1])

    walls = tuple(Wall(loc(g), float(p.get("width_m") or 0.15), bool(p.get("exterior", False)))
                  for g, p in get("walls") if isinstance(g, LineString) and g.length > 0)
    doors = []
    for g, p in get("doors"):
        if isinstance(g, LineString):
            doors.append(Door(loc(g), float(p.get("width_m") or g.length)))
    rooms = []
    for g, p in get("rooms"):
        if isinstance(g, Polygon) and g.area > 0:
            space = str(p.get("space") or "unknown")
            # plans carry no room names the interpreter reads: number them per floor
            rooms.append(Room(loc(g), space, str(p.get("name") or f"F{stage.floor} {space} {len(rooms) + 1}")))
    rooms = tuple(rooms)
    symbols, yah_crs = [], None
    for g, p in get("symbols"):
        if not isinstance(g, Point):
            continue
        cat = str(p.get("category") or "other")
        if cat == "you_are_here":
            yah_crs = g
        symbols.append(Symbol(loc(g), cat, p.get("code") or None, float(p.get("score") or 0.0)))
    outlines = [g for g, _ in get("outline") if isinstance(g, Polygon)]
    outline = loc(max(outlines, key=lambda g: g.area)) if outlines else None
    yah_local = loc(yah_crs) if yah_crs is not None else None
    fl = Floor(level=stage.floor, z_m=level_z, height_m=height, walls=walls, doors=tuple(doors),
               rooms=rooms, symbols=tuple(symbols), outline=outline, you_are_here=yah_local,
               source=str(stage.image))
    return fl, yah_crs


def build_model(stages: list[PlanStage], crs: str, floor_height_m: float, start_level: int = 0,
                height_m: float = 0.0) -> tuple[IndoorModel, list[str]]:
    """The IndoorModel of the plan stages -> (model, warnings). The origin is the start plan's
    "you are here" (the plan of ``start_level``, else the lowest); without one, the centre of
    its outline (a warning: the track then cannot be placed)."""
    if not stages:
        raise InputError("no plan stage finished: there is no model")
    warnings: list[str] = []
    start = next((s for s in stages if s.floor == start_level), min(stages, key=lambda s: s.floor))
    # the origin first (from the start plan, in the CRS)
    fl0, yah = _floor(start, 0.0, floor_height_m, (0.0, 0.0))
    if yah is not None:
        origin = (float(yah.x), float(yah.y), float(height_m))
    else:
        if fl0.outline is None:
            raise InputError("the start plan has neither a 'you are here' nor an outline", path=str(start.folder))
        c = fl0.outline.centroid
        origin = (float(c.x), float(c.y), float(height_m))
        warnings.append(f"the start plan (floor {start.floor}) has no 'you are here': the origin is the "
                        "centre of its outline and the track cannot be placed in the plan")
    shift = (-origin[0], -origin[1])
    floors = [_floor(s, (s.floor - start.floor) * floor_height_m, floor_height_m, shift)[0]
              for s in sorted(stages, key=lambda s: s.floor)]
    if len(floors) > 1:
        floors = _stack_stairs(floors, warnings)
    return IndoorModel(crs=crs, origin=origin, floors=tuple(floors)), warnings


def _stack_stairs(floors: list[Floor], warnings: list[str], min_overlap: float = 0.5) -> list[Floor]:
    """Stairwells are stacked: a floor whose plan shows no stair space takes the room that covers
    (``min_overlap`` of its area) a stair space of the nearest floor that has one, relabelled as a
    stair (said in a warning); without such a room it stays as it is (a warning too)."""
    from dataclasses import replace

    out = list(floors)
    for i, f in enumerate(floors):
        if f.stairs:
            continue
        donors = sorted((g for g in floors if g.stairs), key=lambda g: abs(g.level - f.level))
        if not donors:
            warnings.append(f"floor {f.level}: no plan shows a stair space; floor changes cannot be placed")
            continue
        rooms, taken = list(f.rooms), []
        for st in donors[0].stairs:
            for k, r in enumerate(rooms):
                inter = r.polygon.intersection(st.polygon).area
                if inter >= min_overlap * min(st.polygon.area, r.polygon.area) and r.space != "stair":
                    rooms[k] = replace(r, space="stair", name=r.name.replace(r.space, "stair"))
                    taken.append(rooms[k].name)
        if taken:
            warnings.append(f"floor {f.level}: the plan shows no stair space; {', '.join(taken)} lies where "
                            f"floor {donors[0].level} has its stairs and is taken as the stairwell")
            out[i] = replace(f, rooms=tuple(rooms))
        else:
            warnings.append(f"floor {f.level}: the plan shows no stair space, and no room lies where floor "
                            f"{donors[0].level} has its stairs; floor changes cannot be placed there")
    return out


def principal_azimuth_deg(outline: Polygon) -> float:
    """The outline's principal direction (long side of its minimum rotated rectangle), degrees
    clockwise from north in [0, 180)."""
    rect = outline.minimum_rotated_rectangle
    xy = np.asarray(rect.exterior.coords)[:4]
    e = np.diff(np.vstack([xy, xy[:1]]), axis=0)
    k = int(np.argmax(np.hypot(e[:, 0], e[:, 1])))
    ccw_from_east = math.degrees(math.atan2(e[k, 1], e[k, 0]))
    return float((90.0 - ccw_from_east) % 180.0)
