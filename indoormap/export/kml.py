"""The fused session as KMZ (Google Earth) through simplekml.

:func:`write_kmz` writes ``doc.kml`` zipped: one Folder per floor ("Floor 0", "Floor 1" ...)
with sub-folders ``Rooms`` (Polygons named after the rooms, filled by space: room, corridor,
stair, unknown), ``Walls`` and ``Doors`` (LineStrings), ``Symbols`` (placemarks named
"category code", the score in the description; "you are here", ``Floor.you_are_here`` or a
symbol of category ``you_are_here``, has its own style); then a ``Track`` folder (the matched
track as one LineString per floor piece, red; the raw track in blue) and a ``Captures`` folder
(a placemark at each capture's first camera position; flagged ones in their own style).

Heights. Everything is ``relativeToGround`` (:data:`KmlConfig`.altitude_mode) and not extruded.
A floor's geometry sits at ``origin height + Floor.z_m + lift_m`` (``lift_m`` a few cm so the
rooms do not z-fight with the terrain), track points at ``origin height + z + lift_m`` with
``z`` the track's local height, capture placemarks at their camera height. With
``KmlConfig(add_origin_height=False)`` the origin height is left out (then floor 0 lies on the
terrain, as ``relativeToGround`` expects when ``model.origin[2]`` is an absolute height); with
``altitude_mode="absolute"`` the heights are taken as above sea level.

Longitude, latitude: the CRS coordinates (local + ``model.origin``) through pyproj
(:func:`indoormap.geo.transform_points`, ``always_xy=True``). The file is written under a
temporary name in the same folder and renamed when complete.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from shapely.geometry.polygon import orient

from ..errors import InputError
from ..geo import transform_points
from ..model.results import SessionResult
from ..output import atomic_path
from .vector import floor_at_height, track_floors

log = logging.getLogger(__name__)

WGS84 = "EPSG:4326"
# fill colours (r, g, b) per space; alpha from KmlConfig.fill_alpha
SPACE_RGB = {"room": (250, 220, 140), "corridor": (200, 200, 200), "stair": (120, 180, 250),
             "unknown": (230, 160, 230)}


@dataclass(frozen=True)
class KmlConfig:
    """``altitude_mode`` "relativeToGround" | "absolute"; ``add_origin_height``: add
    ``model.origin[2]`` to every height; ``lift_m`` above the floor surface; ``fill_alpha``
    0..255 of the room fills; ``wall_width_px`` / ``track_width_px`` line widths."""

    altitude_mode: str = "relativeToGround"
    add_origin_height: bool = True
    lift_m: float = 0.05
    fill_alpha: int = 170
    wall_width_px: float = 3.0
    track_width_px: float = 3.0


def floor_altitude(result: SessionResult, level: int, cfg: KmlConfig = KmlConfig()) -> float:
    """The KML altitude of floor ``level``'s geometry (m)."""
    f = result.model.floor(level)
    base = float(result.model.origin[2]) if cfg.add_origin_height else 0.0
    return base + (float(f.z_m) if f is not None else 0.0) + cfg.lift_m


def write_kmz(path, result: SessionResult, cfg: KmlConfig = KmlConfig()) -> Path:
    """Write the session as a KMZ at ``path`` (see the module docstring). Returns the path.
    InputError when the model has no CRS."""
    import simplekml as sk  # lazy: importing the module stays light
    m = result.model
    path = Path(path)
    if not m.crs:
        raise InputError("the model has no CRS: cannot place it on the globe", path=path)
    if cfg.altitude_mode not in ("relativeToGround", "absolute"):
        raise InputError(f"unknown KML altitude mode {cfg.altitude_mode!r}; use relativeToGround or absolute")
    mode = sk.AltitudeMode.relativetoground if cfg.altitude_mode == "relativeToGround" else sk.AltitudeMode.absolute
    base = float(m.origin[2]) if cfg.add_origin_height else 0.0

    def ll(xy) -> np.ndarray:
        return transform_points(m.to_crs(np.asarray(xy, dtype=np.float64)[:, :2]), m.crs, WGS84)

    def coords(xy, alt) -> list[tuple[float, float, float]]:
        p = ll(xy)
        a = np.broadcast_to(np.asarray(alt, dtype=np.float64), (len(p),))
        return [(float(x), float(y), float(z)) for (x, y), z in zip(p, a)]

    def style(line_rgb=None, width=1.0, fill_rgb=None, alpha=255, icon=None, scale=1.0):
        s = sk.Style()
        if line_rgb is not None:
            s.linestyle.color = sk.Color.rgb(*line_rgb)
            s.linestyle.width = width
        if fill_rgb is not None:
            s.polystyle.color = sk.Color.rgb(*fill_rgb, a=alpha)
            s.polystyle.outline = 1
        if icon is not None:
            s.iconstyle.icon.href = icon
            s.iconstyle.scale = scale
        return s

    icons = "http://maps.google.com/mapfiles/kml/"
    st_space = {k: style((90, 90, 90), 1.0, rgb, cfg.fill_alpha) for k, rgb in SPACE_RGB.items()}
    st_wall = style((60, 60, 60), cfg.wall_width_px)
    st_door = style((30, 160, 60), cfg.wall_width_px)
    st_symbol = style(icon=icons + "shapes/caution.png")
    st_yah = style(icon=icons + "paddle/red-stars.png", scale=1.4)
    st_track = style((220, 30, 30), cfg.track_width_px)
    st_raw = style((40, 90, 230), cfg.track_width_px * 0.7)
    st_cap = style(icon=icons + "shapes/camera.png")
    st_cap_bad = style(icon=icons + "shapes/forbidden.png")

    kml = sk.Kml(name=path.stem)
    kml.document.description = f"indoormap session; CRS {m.crs}; origin {tuple(float(v) for v in m.origin)}"

    n_poly = 0
    for f in m.floors:
        alt = floor_altitude(result, f.level, cfg)
        fol = kml.newfolder(name=f"Floor {f.level}")
        fol.description = f"level {f.level}, z {f.z_m:.2f} m, storey {f.height_m:.2f} m" + \
            (f", from {f.source}" if f.source else "")
        rooms = fol.newfolder(name="Rooms")
        for r in f.rooms:
            polys = [r.polygon] if r.polygon.geom_type == "Polygon" else list(r.polygon.geoms)
            for poly in polys:
                poly = orient(poly, sign=1.0)  # CCW outer boundary, CW holes
                pg = rooms.newpolygon(name=r.name or r.space,
                                      outerboundaryis=coords(np.asarray(poly.exterior.coords), alt),
                                      innerboundaryis=[coords(np.asarray(h.coords), alt) for h in poly.interiors])
                pg.description = f"{r.space}, {r.area_m2:.1f} m2"
                pg.altitudemode = mode
                pg.extrude = 0
                pg.style = st_space.get(r.space, st_space["unknown"])
                n_poly += 1
        walls = fol.newfolder(name="Walls")
        for w in f.walls:
            ls = walls.newlinestring(name="exterior wall" if w.exterior else "wall",
                                     coords=coords(np.asarray(w.line.coords), alt))
            ls.description = f"thickness {w.thickness_m:.2f} m"
            ls.altitudemode, ls.extrude, ls.style = mode, 0, st_wall
        doors = fol.newfolder(name="Doors")
        for d in f.doors:
            ls = doors.newlinestring(name="door", coords=coords(np.asarray(d.line.coords), alt))
            ls.description = f"width {d.width_m:.2f} m"
            ls.altitudemode, ls.extrude, ls.style = mode, 0, st_door
        syms = fol.newfolder(name="Symbols")
        for s in f.symbols:
            label = s.category + (f" {s.code}" if s.code else "")
            pt = syms.newpoint(name=label, coords=coords(np.array([[s.point.x, s.point.y]]), alt))
            pt.description = f"{label}, score {s.score:.2f}"
            pt.altitudemode = mode
            pt.style = st_yah if s.category == "you_are_here" else st_symbol
        if f.you_are_here is not None:
            pt = syms.newpoint(name="you are here",
                               coords=coords(np.array([[f.you_are_here.x, f.you_are_here.y]]), alt))
            pt.description = f"you are here (floor {f.level})"
            pt.altitudemode, pt.style = mode, st_yah

    if result.track is not None or result.raw_track is not None:
        tf = kml.newfolder(name="Track")
        for tr, name, st in ((result.track, "matched track", st_track), (result.raw_track, "raw track", st_raw)):
            if tr is None or len(tr.t) < 2:
                continue
            xyz = np.asarray(tr.xyz, dtype=np.float64)
            ok = np.isfinite(xyz).all(axis=1)
            t, xyz = np.asarray(tr.t)[ok], xyz[ok]
            fl = track_floors(result, type(tr)(t=t, xyz=xyz))
            cuts = np.flatnonzero(np.diff(fl) != 0) + 1
            for a, b in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [len(t)]])):
                b = min(b + 1, len(t))
                if b - a < 2:
                    continue
                ls = tf.newlinestring(name=f"{name}, floor {int(fl[a])}",
                                      coords=coords(xyz[a:b, :2], base + xyz[a:b, 2] + cfg.lift_m))
                ls.description = f"t {t[a]:.2f} .. {t[b - 1]:.2f} s"
                ls.altitudemode, ls.extrude, ls.tessellate, ls.style = mode, 0, 0, st

    if result.captures:
        cf = kml.newfolder(name="Captures")
        for c in result.captures:
            p = np.asarray(c.position, dtype=np.float64)
            pt = cf.newpoint(name=c.name, coords=coords(p[None, :2], base + p[2]))
            reg = dict(c.registration or {})
            pt.description = (f"floor {int(floor_at_height(m, p[2])[0])}, {len(c.points)} points, "
                              f"{reg.get('frames', len(c.t))} frames, fitness {c.fitness:.2f}, "
                              f"rmse {c.rmse_m:.3f} m" + (f"; flagged: {c.note}" if c.flagged else ""))
            pt.altitudemode = mode
            pt.style = st_cap_bad if c.flagged else st_cap

    with atomic_path(path) as tmp:
        kml.savekmz(str(tmp), format=False)
    log.info("kmz: %d floors, %d room polygons -> %s", len(m.floors), n_poly, path)
    return path

