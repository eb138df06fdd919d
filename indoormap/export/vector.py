"""The fused session as vector layers: GeoJSON (RFC 7946) and GeoPackage.

:func:`layers` turns a :class:`~indoormap.model.results.SessionResult` into GeoJSON Feature
dicts in the model CRS (``result.model.crs``; local coordinates + ``model.origin``), one list per
layer of :data:`LAYERS`:

* ``rooms``, ``walls``, ``doors``, ``stairs``, ``symbols``, ``outline``: the model
  (:meth:`IndoorModel.features <indoormap.model.indoor.IndoorModel.features>`);
* ``track``: the matched track, one 3-D LineString (x, y in the CRS, z the local height in
  metres) per floor-contiguous piece, properties ``floor``, ``t_start``, ``t_end``, ``kind``
  "track", ``matched`` true; consecutive pieces share their boundary sample, so the line has no
  gap where the floor changes (half-way up a stair);
* ``track_raw``: the same for the raw track (after the initial alignment, before map
  matching), ``matched`` false;
* ``steps``: one Point per matched footfall with ``step``, ``t_start``, ``t_end``, ``z``,
  ``heading`` (rad CCW from east; null for step 0), ``stride``, ``floor``, ``stair``, ``room``,
  ``spread`` and ``raw_x``, ``raw_y`` (the raw footfall in the CRS);
* ``captures``: one Point per RGB-D capture at its first camera position with ``name``, ``t0``,
  ``t1``, ``frames``, ``registered``, ``breaks``, ``fitness``, ``rmse_m``, ``flagged``, ``note``,
  ``points`` and ``z`` (local camera height).

Every feature carries ``floor`` (the level). The floor of a track sample is that of the matched
footfall it walks towards (``steps.floor`` by time), or, without steps, the floor whose surface
is nearest below the sample's height; the floor of a capture is read from its first camera
height the same way.

:func:`write_model_geojson` writes every layer into one FeatureCollection (each feature with a
``layer`` property) through :func:`indoormap.export.geojson.write_geojson` (WGS 84 lon/lat, CCW
rings, bbox, no ``crs`` member); 3-D positions keep their third coordinate, the local height in
metres (not an ellipsoidal height: add ``model.origin[2]`` for the height of the origin).
:func:`write_model_gpkg` writes one GeoPackage layer per entry, empty layers included (with
their geometry type), in the model CRS.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
from shapely.geometry import LineString

from ..errors import InputError
from ..model.indoor import IndoorModel
from ..model.results import SessionResult, Track
from .geojson import write_geojson
from .gpkg import write_gpkg

log = logging.getLogger(__name__)

MODEL_LAYERS = ("rooms", "walls", "doors", "stairs", "symbols", "outline")
LAYERS = MODEL_LAYERS + ("track", "track_raw", "steps", "captures")
GEOMETRY_TYPES = {"rooms": "Polygon", "walls": "LineString", "doors": "LineString", "stairs": "Polygon",
                  "symbols": "Point", "outline": "Polygon", "track": "LineString", "track_raw": "LineString",
                  "steps": "Point", "captures": "Point"}


def _num(v) -> float | None:
    """A float, or None when not finite (JSON null, GeoPackage NULL)."""
    v = float(v)
    return v if math.isfinite(v) else None


def floor_at_height(model: IndoorModel, z) -> np.ndarray:
    """Levels for heights ``z`` (local, m): the floor whose surface is the highest at or below
    ``z + 0.25`` m (the lowest floor below all of them)."""
    z = np.atleast_1d(np.asarray(z, dtype=np.float64))
    if not model.floors:
        return np.zeros(len(z), dtype=int)
    zs = np.array([f.z_m for f in model.floors])
    lv = np.array([f.level for f in model.floors])
    order = np.argsort(zs)
    zs, lv = zs[order], lv[order]
    i = np.clip(np.searchsorted(zs, z + 0.25, side="right") - 1, 0, len(zs) - 1)
    return lv[i]


def track_floors(result: SessionResult, track: Track) -> np.ndarray:
    """The level of every sample of ``track``: that of the matched footfall it walks towards
    (the first step whose ``t_end`` is not before the sample), else from its height."""
    steps = result.steps
    t = np.asarray(track.t, dtype=np.float64)
    if steps is not None and steps.n:
        te = np.asarray(steps.t_end, dtype=np.float64)
        i = np.clip(np.searchsorted(te, t, side="left"), 0, steps.n - 1)
        return np.asarray(steps.floor, dtype=int)[i]
    return floor_at_height(result.model, np.asarray(track.xyz)[:, 2])


#: tolerance of the thinning of the track lines (m)
TRACK_TOLERANCE_M = 0.01


def _track_features(result: SessionResult, track: Track | None, matched: bool) -> list[dict]:
    if track is None or len(track.t) < 2:
        return []
    xyz = np.asarray(track.xyz, dtype=np.float64)
    t = np.asarray(track.t, dtype=np.float64)
    ok = np.isfinite(xyz).all(axis=1) & np.isfinite(t)
    xyz, t = xyz[ok], t[ok]
    if len(t) < 2:
        return []
    fl = track_floors(result, Track(t=t, xyz=xyz))
    e = result.model.to_crs(xyz[:, :2])
    cuts = np.flatnonzero(np.diff(fl) != 0) + 1
    starts = np.concatenate([[0], cuts])
    ends = np.concatenate([cuts, [len(t)]])
    out = []
    for a, b in zip(starts, ends):
        b_incl = min(b + 1, len(t))  # share the first sample of the next piece
        if b_incl - a < 2:
            continue
        # the full-rate track thinned to the vertices a 1 cm Douglas-Peucker keeps (the foot
        # track is sampled at 100-200 Hz: most samples lie on straight lines or stand still)
        piece = LineString(np.column_stack([e[a:b_incl], xyz[a:b_incl, 2]]))
        coords = [list(map(float, c)) for c in piece.simplify(TRACK_TOLERANCE_M).coords]
        out.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": coords},
                    "properties": {"kind": "track", "matched": matched, "floor": int(fl[a]),
                                   "t_start": float(t[a]), "t_end": float(t[b_incl - 1]),
                                   "samples": int(b_incl - a)}})
    return out


def _step_features(result: SessionResult) -> list[dict]:
    s = result.steps
    if s is None or not s.n:
        return []
    m = result.model
    xy = m.to_crs(np.asarray(s.xyz)[:, :2])
    raw = m.to_crs(np.asarray(s.xyz_raw)[:, :2])
    out = []
    for i in range(s.n):
        if not np.isfinite(xy[i]).all():
            continue
        out.append({"type": "Feature",
                    "geometry": {"type": "Point", "coordinates": [float(xy[i, 0]), float(xy[i, 1])]},
                    "properties": {"kind": "step", "step": i, "floor": int(s.floor[i]),
                                   "t_start": _num(s.t_start[i]), "t_end": _num(s.t_end[i]),
                                   "z": _num(s.xyz[i][2]), "heading": _num(s.heading[i]),
                                   "stride": _num(s.stride[i]), "stair": bool(s.stair[i]),
                                   "room": str(s.room[i] if s.room[i] is not None else ""),
                                   "spread": _num(s.spread[i]),
                                   "raw_x": _num(raw[i, 0]), "raw_y": _num(raw[i, 1])}})
    return out


def _capture_features(result: SessionResult) -> list[dict]:
    m = result.model
    out = []
    for c in result.captures:
        p = np.asarray(c.position, dtype=np.float64)
        e = m.to_crs(p[None, :2])[0]
        reg = dict(c.registration or {})
        t = np.asarray(c.t, dtype=np.float64)
        out.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": [float(e[0]), float(e[1])]},
                    "properties": {"kind": "capture", "name": c.name,
                                   "floor": int(floor_at_height(m, p[2])[0]), "z": _num(p[2]),
                                   "t0": _num(t[0]) if len(t) else None, "t1": _num(t[-1]) if len(t) else None,
                                   "frames": int(reg.get("frames", len(t))),
                                   "registered": int(reg["registered"]) if "registered" in reg else None,
                                   "breaks": int(reg["breaks"]) if "breaks" in reg else None,
                                   "fitness": _num(c.fitness), "rmse_m": _num(c.rmse_m),
                                   "flagged": bool(c.flagged), "note": c.note or "",
                                   "points": int(len(c.points))}})
    return out


def layers(result: SessionResult) -> dict[str, list[dict]]:
    """The session's layers {name: [GeoJSON Feature dicts, coordinates in ``result.model.crs``]},
    keys in the order of :data:`LAYERS` (see the module docstring); empty lists for what the
    session lacks."""
    m = result.model
    out: dict[str, list[dict]] = {name: m.features(name) for name in MODEL_LAYERS}
    out["track"] = _track_features(result, result.track, True)
    out["track_raw"] = _track_features(result, result.raw_track, False)
    out["steps"] = _step_features(result)
    out["captures"] = _capture_features(result)
    return out


def write_model_geojson(path, result: SessionResult, name: str | None = "indoormap") -> dict:
    """Write every layer of :func:`layers` into one RFC 7946 FeatureCollection at ``path``
    (WGS 84 lon/lat, 9 decimals; each feature's properties get ``layer``). Returns the
    document as written. InputError when the model has no CRS."""
    lay = layers(result)
    feats = []
    for lname, fs in lay.items():
        for f in fs:
            feats.append({"type": "Feature", "geometry": f["geometry"],
                          "properties": {"layer": lname, **f["properties"]}})
    if not result.model.crs:
        raise InputError("the model has no CRS: cannot write RFC 7946 GeoJSON", path=path)
    doc = write_geojson(path, feats, result.model.crs, name=name)  # heights kept
    log.info("geojson: %d features in %d layers -> %s", len(feats), sum(1 for v in lay.values() if v), path)
    return doc


def write_model_gpkg(path, result: SessionResult) -> Path:
    """Write every layer of :func:`layers` as a GeoPackage layer of the same name at ``path``
    in ``result.model.crs``; empty layers are written empty with their geometry type
    (:data:`GEOMETRY_TYPES`). Returns the path."""
    lay = layers(result)
    out = write_gpkg(path, lay, result.model.crs, empty_types=GEOMETRY_TYPES)
    log.info("gpkg: %s", ", ".join(f"{k} {len(v)}" for k, v in lay.items()))
    return out
