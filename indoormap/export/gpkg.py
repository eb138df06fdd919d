"""GeoPackage layers through pyogrio (GDAL), without geopandas.

:func:`write_gpkg` writes one layer per entry of ``layers`` (e.g. ``walls``, ``rooms``,
``doors``, ``symbols``, ``outline``: docs/formats.md) in the model CRS; numbers become REAL
fields, booleans INTEGER 0/1, everything else TEXT (lists and dicts as JSON). The file is
built under a temporary name in the same folder and renamed when complete.
:func:`read_layers` reads every layer back as shapely geometries, property dicts and the CRS.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import shape

from ..errors import FormatError, InputError
from ..geo import check_crs

log = logging.getLogger(__name__)


def _columns(props: list[dict]) -> tuple[list[str], list[np.ndarray]]:
    names: list[str] = []
    for p in props:
        for k in p:
            if k not in names:
                names.append(k)
    cols = []
    for k in names:
        vals = [p.get(k) for p in props]
        present = [v for v in vals if v is not None]
        if present and all(isinstance(v, bool) for v in present):
            cols.append(np.array([-1 if v is None else int(v) for v in vals], dtype=np.int32))
        elif present and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
            cols.append(np.array([np.nan if v is None else float(v) for v in vals], dtype=np.float64))
        else:
            cols.append(np.array([None if v is None else (v if isinstance(v, str) else json.dumps(v))
                                  for v in vals], dtype=object))
    return names, cols


def write_gpkg(path, layers: dict[str, list[dict]], crs, empty_types: dict[str, str] | None = None) -> Path:
    """Write ``layers`` {name: [GeoJSON Feature dicts with coordinates in ``crs``]} to a
    GeoPackage at ``path``. An empty layer is written (without fields) when ``empty_types``
    gives its geometry type (e.g. ``{"doors": "LineString"}``: a reader finds every layer the
    contract names), else skipped. Returns the path."""
    import pyogrio
    import pyogrio.raw  # lazy: importing the module stays light
    crs_obj = check_crs(crs)
    auth = crs_obj.to_authority()
    crs_text = f"{auth[0]}:{auth[1]}" if auth else crs_obj.to_wkt()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name("." + path.stem + ".tmp.gpkg")
    if tmp.exists():
        tmp.unlink()
    written = 0
    try:
        for name, feats in layers.items():
            feats = [f for f in feats if f.get("geometry") is not None]
            if not feats:
                if (empty_types or {}).get(name):
                    pyogrio.raw.write(str(tmp), np.array([], dtype=object), [], [], layer=name, driver="GPKG",
                                      geometry_type=empty_types[name], crs=crs_text, append=written > 0)
                    written += 1
                else:
                    log.info("gpkg: layer %s is empty, skipped", name)
                continue
            geoms = [shape(f["geometry"]) for f in feats]
            types = {g.geom_type for g in geoms}
            gtype = types.pop() if len(types) == 1 else "Unknown"
            if gtype != "Unknown" and any(g.has_z for g in geoms):
                gtype += " Z"  # e.g. the 3-D foot tracks
            wkb = np.array(shapely.to_wkb(geoms), dtype=object)
            names, cols = _columns([dict(f.get("properties") or {}) for f in feats])
            pyogrio.raw.write(str(tmp), wkb, cols, names, layer=name, driver="GPKG", geometry_type=gtype,
                              crs=crs_text, append=written > 0, promote_to_multi=False)
            written += 1
        if not written:
            raise InputError("nothing to write: every GeoPackage layer is empty", path=path)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def read_layers(path) -> dict[str, tuple[list, list[dict], object]]:
    """Read every layer of a GeoPackage -> {layer: (shapely geometries, property dicts,
    pyproj.CRS or None)}. InputError / FormatError naming the file."""
    import pyogrio
    import pyogrio.raw  # lazy: importing the module stays light
    path = Path(path)
    if not path.is_file():
        raise InputError("GeoPackage not found", path=path)
    try:
        names = [str(r[0]) for r in pyogrio.list_layers(str(path))]
    except Exception as e:  # pyogrio.errors.DataSourceError and GDAL errors
        raise FormatError(f"not a readable GeoPackage ({str(e).splitlines()[0]})", path=path) from None
    out = {}
    for layer in names:
        meta, _fids, geom, data = pyogrio.raw.read(str(path), layer=layer)
        geoms = [None if g is None else shapely.from_wkb(g) for g in geom] if geom is not None else []
        fields = list(meta["fields"])
        props = [{k: (v.item() if hasattr(v, "item") else v) for k, v in zip(fields, row)}
                 for row in zip(*data)] if fields else [{} for _ in geoms]
        crs = check_crs(meta["crs"]) if meta.get("crs") else None
        out[layer] = (geoms, props, crs)
    return out
