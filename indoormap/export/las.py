"""Point clouds as LAZ (LAS 1.4, point format 7) through laspy with the lazrs backend.

:func:`write_laz` writes any (N, 3) local cloud: coordinates in the CRS (local + ``origin``,
heights local z + origin height), scales 0.001 m, offsets the whole metres just below the
data's minimum, RGB as 16-bit (0..1 floats times 65535, or 0..255 bytes times 257), the CRS as
an OGC WKT VLR (``header.add_crs``; LAS 1.4 sets the WKT global-encoding bit).
:func:`write_session_laz` writes every RGB-D capture of a session into one file, each capture's
points with ``point_source_id`` = its index + 1 (in ``result.captures`` order) and
``gps_time`` = its first frame stamp; a VLR (user id ``indoormap``, record 1) holds the
JSON list ``[{"point_source_id", "name", "points", "flagged"}]``. A session without capture
points is an InputError (nothing is written).

Files are written under a temporary name in the same folder and renamed when complete.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..geo import check_crs
from ..model.results import SessionResult
from ..output import atomic_path

log = logging.getLogger(__name__)

SCALE_M = 0.001
POINT_FORMAT = 7
VERSION = "1.4"
VLR_USER_ID = "indoormap"


def _rgb16(colors, n: int) -> np.ndarray:
    """(N, 3) uint16 from floats 0..1, bytes 0..255 or 16-bit values (by their maximum)."""
    if colors is None:
        return np.zeros((n, 3), dtype=np.uint16)
    c = np.nan_to_num(np.asarray(colors, dtype=np.float64)[:, :3])
    if len(c) != n:
        raise InputError(f"{len(c)} colours for {n} points")
    top = float(c.max()) if c.size else 0.0
    k = 65535.0 if top <= 1.0 + 1e-6 else (257.0 if top <= 255.0 else 1.0)
    return np.clip(np.rint(c * k), 0, 65535).astype(np.uint16)


def write_laz(path, points, colors, crs, origin, classification=None, point_source_id=None,
              gps_time=None, vlrs=()) -> Path:
    """Write a compressed LAS 1.4 (format 7) at ``path``. points : (N, 3) local metres;
    colors : (N, 3) 0..1 (or 0..255) or None (black); crs : the CRS of ``origin`` (text or
    ``pyproj.CRS``); origin : (E, N, H) of local (0, 0, 0); classification, point_source_id,
    gps_time : per point (N,) or one value, optional; vlrs : extra ``laspy.VLR`` records.
    Compressed (LAZ) unless ``path`` ends in ``.las``. Returns the path. InputError for no or
    non-finite points."""
    import laspy  # lazy: importing the module stays light
    path = Path(path)
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] < 3 or not len(p):
        raise InputError("no points to write (need an (N, 3) array)", path=path)
    if not np.isfinite(p[:, :3]).all():
        raise InputError(f"{int((~np.isfinite(p[:, :3]).all(axis=1)).sum())} points are not finite", path=path)
    o = np.asarray(origin, dtype=np.float64).reshape(-1)
    o = np.concatenate([o, np.zeros(3 - len(o))]) if len(o) < 3 else o[:3]
    xyz = p[:, :3] + o  # float64: mm on a UTM northing
    crs_obj = check_crs(crs)

    header = laspy.LasHeader(point_format=POINT_FORMAT, version=VERSION)
    header.scales = np.full(3, SCALE_M)
    header.offsets = np.floor(xyz.min(axis=0))
    header.add_crs(crs_obj)
    header.generating_software = "indoormap"
    for v in vlrs:
        header.vlrs.append(v)
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    rgb = _rgb16(colors, len(p))
    las.red, las.green, las.blue = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    n = len(p)
    if classification is not None:
        las.classification = np.broadcast_to(np.asarray(classification, dtype=np.uint8), (n,))
    if point_source_id is not None:
        las.point_source_id = np.broadcast_to(np.asarray(point_source_id, dtype=np.uint16), (n,))
    if gps_time is not None:
        las.gps_time = np.broadcast_to(np.asarray(gps_time, dtype=np.float64), (n,))

    compress = path.suffix.lower() != ".las"
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:  # a stream: laspy would read the
        las.write(fh, do_compress=compress,  # compression off a file name
                  laz_backend=laspy.LazBackend.Lazrs if compress else None)
    log.info("laz: %d points -> %s", n, path)
    return path


def write_session_laz(path, result: SessionResult) -> Path:
    """Write every capture cloud of ``result`` into one LAZ at ``path`` in
    ``result.model.crs`` (see the module docstring). Returns the path; InputError (nothing
    written) when the session has no capture with points."""
    import laspy  # lazy: importing the module stays light
    caps = [(i + 1, c) for i, c in enumerate(result.captures) if len(c.points)]
    if not caps:
        raise InputError("no RGB-D capture points in this session: no LAZ written", path=path)
    pts, cols, src, tim, index = [], [], [], [], []
    for sid, c in caps:
        p = np.asarray(c.points, dtype=np.float64)
        col = c.colors if c.colors is not None and len(c.colors) == len(p) else np.zeros((len(p), 3))
        ok = np.isfinite(p).all(axis=1)
        pts.append(p[ok])
        cols.append(_rgb16(col, len(p))[ok])
        src.append(np.full(int(ok.sum()), sid, dtype=np.uint16))
        t0 = float(c.t[0]) if len(c.t) and np.isfinite(c.t[0]) else 0.0
        tim.append(np.full(int(ok.sum()), t0))
        index.append({"point_source_id": sid, "name": c.name, "points": int(ok.sum()), "flagged": bool(c.flagged)})
    vlr = laspy.VLR(user_id=VLR_USER_ID, record_id=1, description="captures (JSON)",
                    record_data=json.dumps(index).encode("utf-8"))
    return write_laz(path, np.concatenate(pts), np.concatenate(cols), result.model.crs, result.model.origin,
                     point_source_id=np.concatenate(src), gps_time=np.concatenate(tim), vlrs=(vlr,))
