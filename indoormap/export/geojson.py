"""GeoJSON writers.

:func:`write_geojson` writes RFC 7946 (IETF 2016): coordinates WGS 84 longitude, latitude
(section 4; transformed from the model CRS with pyproj, ``always_xy=True``), exterior rings
counter-clockwise and holes clockwise (section 3.1.6), no ``crs`` member (removed from the
2008 specification), a ``bbox`` (section 5). :func:`write_frame_geojson` writes the
same schema in a non-geographic frame (``image_pixels`` or ``local`` metres) with the
top-level foreign member ``"frame"`` (docs/formats.md); its rings are CCW in the coordinates as
written (x, y taken as a right-handed plane, as shapely's ``orient`` sees them).

Files are written atomically (a temporary file in the same folder, then ``os.replace``).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Callable, Iterable

import numpy as np
from shapely.geometry import mapping, shape
from shapely.geometry.polygon import orient

from ..errors import FormatError, InputError
from ..geo import transform_points

log = logging.getLogger(__name__)

FRAMES = ("image_pixels", "local_enu")
WGS84 = "EPSG:4326"


def _map_xy(p: np.ndarray, fn) -> list:
    """``fn`` over the (x, y) of positions (N, 2 or 3); a height (third value) is kept as it is."""
    xy = fn(p[:, :2])
    return (np.column_stack([xy, p[:, 2:]]) if p.shape[1] > 2 else xy).tolist()


def _map_coords(c, fn):
    """``fn`` over a position, a list of positions, or nested lists of them (rings of a polygon
    with holes differ in length, so the nesting is read from the first element, not by numpy);
    heights are kept."""
    if len(c) and not isinstance(c[0], (list, tuple, np.ndarray)):
        return _map_xy(np.asarray(c, dtype=np.float64)[None, :], fn)[0]
    if len(c) and not isinstance(c[0][0], (list, tuple, np.ndarray)):
        return _map_xy(np.asarray(c, dtype=np.float64), fn)
    return [_map_coords(x, fn) for x in c]


def map_geometry(geom: dict | None, fn: Callable[[np.ndarray], np.ndarray]) -> dict | None:
    """Apply ``fn`` ((N, 2) float64 -> (N, 2)) to every coordinate of a GeoJSON geometry dict."""
    if geom is None:
        return None
    if geom["type"] == "GeometryCollection":
        return {"type": "GeometryCollection", "geometries": [map_geometry(g, fn) for g in geom["geometries"]]}
    return {"type": geom["type"], "coordinates": _map_coords(geom["coordinates"], fn)}


def map_features(features: Iterable[dict], fn: Callable[[np.ndarray], np.ndarray]) -> list[dict]:
    """Copies of ``features`` with ``fn`` applied to their geometries (e.g. a pixel -> CRS matrix:
    ``map_features(fs, lambda p: indoormap.geo.apply(M, p))``)."""
    return [{"type": "Feature", "geometry": map_geometry(f.get("geometry"), fn),
             "properties": dict(f.get("properties") or {})} for f in features]


def _oriented(geom: dict | None) -> dict | None:
    """CCW exterior rings, CW holes (RFC 7946 section 3.1.6)."""
    if geom is None or geom["type"] not in ("Polygon", "MultiPolygon"):
        return geom
    g = shape(geom)
    if g.geom_type == "Polygon":
        g = orient(g, sign=1.0)
    else:
        g = type(g)([orient(p, sign=1.0) for p in g.geoms])
    out = mapping(g)
    return json.loads(json.dumps(out))  # tuples -> lists


def _bbox(features: list[dict]) -> list[float] | None:
    pts = []
    for f in features:
        g = f.get("geometry")
        if g is not None:
            b = shape(g).bounds
            if all(np.isfinite(b)):
                pts.append(b)
    if not pts:
        return None
    a = np.asarray(pts)
    return [float(a[:, 0].min()), float(a[:, 1].min()), float(a[:, 2].max()), float(a[:, 3].max())]


def _dump_atomic(path: Path, doc: dict) -> None:
    from ..output import atomic_path, jsonable

    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(jsonable(doc), allow_nan=False) + "\n", encoding="utf-8")


def write_geojson(path, features: Iterable[dict], crs, name: str | None = None, precision: int = 9) -> dict:
    """Write an RFC 7946 FeatureCollection. features : GeoJSON Feature dicts whose coordinates
    are in ``crs`` (e.g. "EPSG:25832"); they are transformed to WGS 84 lon/lat and rounded to
    ``precision`` decimals (9: 0.1 mm). Returns the written document."""
    def to_ll(p):
        return np.round(transform_points(p, crs, WGS84), precision)

    feats = map_features(features, to_ll)
    for f in feats:
        f["geometry"] = _oriented(f["geometry"])
    doc = {"type": "FeatureCollection"}
    if name:
        doc["name"] = name
    bb = _bbox(feats)
    if bb:
        doc["bbox"] = bb
    doc["features"] = feats
    _dump_atomic(Path(path), doc)
    return doc


def write_frame_geojson(path, features: Iterable[dict], frame: str, name: str | None = None, **members) -> dict:
    """Write a FeatureCollection in a non-geographic ``frame`` ("image_pixels": x right, y down,
    pixels; "local_enu": metres, x east, y north) with the top-level ``"frame"`` member and any extra ``members``
    (e.g. ``image_size_px``). Polygons get CCW exterior rings in the coordinates as written."""
    if frame not in FRAMES:
        raise InputError(f"unknown frame {frame!r}; use one of {', '.join(FRAMES)}")
    feats = map_features(features, lambda p: p)
    for f in feats:
        f["geometry"] = _oriented(f["geometry"])
    doc = {"type": "FeatureCollection", "frame": frame}
    if name:
        doc["name"] = name
    doc.update(members)
    doc["features"] = feats
    _dump_atomic(Path(path), doc)
    return doc


def read_geojson(path) -> dict:
    """Read a GeoJSON FeatureCollection (any frame) -> the document dict; FormatError naming the
    file for bad JSON or a document that is not a FeatureCollection."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError("file not found", path=path) from None
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        where = f"line {e.lineno}" if isinstance(e, json.JSONDecodeError) else None
        raise FormatError("bad JSON", path=path, where=where) from None
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection" or not isinstance(doc.get("features"), list):
        raise FormatError("not a GeoJSON FeatureCollection", path=path)
    return doc
