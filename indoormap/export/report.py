"""``report.html``: the one page a field user opens first after ``indoormap run``.

:func:`write_report` turns a :class:`~indoormap.model.results.SessionResult` into one
self-contained HTML file: no network access, no external script, font or style sheet; the plan
photos are inline JPEG data URIs (downscaled to :attr:`ReportConfig.max_photo_px` wide, quality
:attr:`ReportConfig.jpeg_quality`) and every drawing is inline SVG. The page holds no script at
all: the layer toggles above each plan are checkboxes driven by CSS sibling selectors, so the page
works the same with JavaScript off and cannot raise a console error of its own.

Sections, top to bottom:

* Header: session name, date, tool version, CRS and local origin (with its WGS 84 lon/lat when
  pyproj can transform it), a one-line verdict and the headline figures of ``result.figures``
  (known keys first: ``distance_m``, ``steps``, ``floors``, ``matched_rms_m``, ``captures``,
  ``stage_seconds``; the first four are computed from the result when the figures lack them; any
  other key follows, formatted by its unit suffix ``_m``, ``_s``, ``_deg`` ...).
* Warnings: ``result.warnings`` and the flagged captures, in a red box when not empty.
* Per floor: the plan photo with the model drawn over it in the photo's pixels (the inverse of
  ``PlanSheet.pixel_to_local``): rooms filled by space, walls, doors, symbols (coloured circles
  with their ISO 7010 code as title), "you are here", the raw (grey, dashed) and matched (red)
  track of that floor, the capture positions as camera markers with their names. A floor with no
  readable photo or no ``pixel_to_local`` is drawn in local metres (y up) instead.
* Floors over time: the matched footfall height and the floor level against time, stair
  footfalls shaded.
* Captures: one row per capture (frames, registered, breaks, ICP fitness, RMSE in cm, flagged and
  note) with a top view of its cloud in the floor's walls and outline.

Verdict: "with failures" when ``figures["failures"]`` (a string, list or dict) is not empty or
there is no matched track; "with warnings" when there are warnings or flagged captures; "OK"
otherwise. Optional figures keys read by the header and not listed as figures: ``session`` /
``session_name`` (the title), ``date``, ``failures``.

Every string from the result is escaped (:func:`html.escape`); the file is written atomically.
"""

from __future__ import annotations

import base64
import datetime as _dt
import functools
import html
import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from ..model.indoor import Floor, IndoorModel
from ..model.results import Capture, PlanSheet, SessionResult

log = logging.getLogger(__name__)

__all__ = ["ReportConfig", "render_report", "write_report"]

SVG_NS = "http://www.w3.org/2000/svg"
#: Fill colours of the rooms by space (drawn with ``ReportConfig.room_opacity``).
SPACE_COLORS = {"room": "#f4b942", "corridor": "#5fa8d3", "stair": "#9b5de5", "unknown": "#9e9e9e"}
#: Symbol colours by category (ISO 7010 colours: safe condition green, fire equipment red).
SYMBOL_COLORS = {"safe_condition": "#1a9850", "fire_equipment": "#d73027", "you_are_here": "#1f6feb",
                 "other": "#7f7f7f"}
WALL_COLOR, DOOR_COLOR = "#1b1b1b", "#2ca02c"
RAW_COLOR, MATCHED_COLOR, YAH_COLOR, CAMERA_COLOR = "#6e6e6e", "#e3120b", "#1f6feb", "#0b5394"
#: Headline figures shown first, with their labels.
KNOWN_FIGURES = (("distance_m", "Distance walked"), ("steps", "Footfalls"), ("floors", "Floors"),
                 ("matched_rms_m", "Matched RMS"), ("captures", "Captures"), ("stage_seconds", "Stage times"))
#: Figures keys the header reads itself (not listed as figures).
HEADER_KEYS = ("session", "session_name", "date", "failures")
#: Layers of a floor drawing, in drawing order: (key, label).
LAYERS = (("photo", "plan photo"), ("rooms", "rooms"), ("walls", "walls"), ("doors", "doors"),
          ("symbols", "symbols"), ("raw", "raw track"), ("matched", "matched track"),
          ("captures", "captures"))


@dataclass(frozen=True)
class ReportConfig:
    """Settings of the report (not in :mod:`indoormap.config`; defaults are the contract's).

    max_photo_px : width the plan photo is downscaled to (never upscaled); jpeg_quality : of the
    embedded photo; display_px : nominal display width of a drawing (sizes of text and markers
    are given in screen pixels at that width); local_px_per_m_max : cap of the scale of a
    drawing in metres; max_track_points : points per drawn track polyline (simplified beyond);
    thumb_points : cloud points drawn per capture thumbnail; thumb_px : its size; thumb_margin_m :
    floor shown around the cloud; room_opacity : fill opacity of the rooms.
    """

    max_photo_px: int = 1600
    jpeg_quality: int = 80
    display_px: float = 1100.0
    local_px_per_m_max: float = 60.0
    max_track_points: int = 3000
    thumb_points: int = 1500
    thumb_px: int = 220
    thumb_margin_m: float = 1.0
    room_opacity: float = 0.35


# --------------------------------------------------------------------------- small helpers

def _e(s) -> str:
    """Escape any value for HTML text and attribute values."""
    return html.escape(str(s), quote=True)


def _n(v: float) -> str:
    """A coordinate in an SVG attribute (1 decimal, no '-0.0')."""
    s = f"{float(v):.1f}"
    return "0" if s in ("-0.0", "0.0") else (s[:-2] if s.endswith(".0") else s)


def _pts(xy: np.ndarray) -> str:
    return " ".join(f"{_n(x)},{_n(y)}" for x, y in xy)


def _hex(rgb) -> str:
    c = np.clip(np.rint(np.asarray(rgb, dtype=np.float64) * 255.0), 0, 255).astype(int)
    return f"#{c[0]:02x}{c[1]:02x}{c[2]:02x}"


def _finite(v) -> bool:
    try:
        return math.isfinite(float(v))
    except (TypeError, ValueError):
        return False


def _fmt_float(v: float, unit: str = "") -> str:
    if not math.isfinite(v):
        return "–"
    a = abs(v)
    if a >= 1000:
        s = f"{v:,.0f}"
    elif a >= 100:
        s = f"{v:.1f}"
    elif a >= 1 or a == 0:
        s = f"{v:.2f}"
    else:
        s = f"{v:.3g}"
    return f"{s} {unit}".strip()


_UNITS = (("_m2", "m²"), ("_cm", "cm"), ("_mm", "mm"), ("_m", "m"), ("_seconds", "s"), ("_s", "s"),
          ("_deg", "°"), ("_rad", "rad"), ("_hz", "Hz"), ("_pct", "%"))


def _unit(key: str) -> str:
    k = str(key).lower()
    for suffix, unit in _UNITS:
        if k.endswith(suffix):
            return unit
    return ""


def format_value(key: str, v, unit: str | None = None) -> str:
    """A figure as text: numbers with the unit of the key's suffix, dicts as ``k v, ...``."""
    unit = _unit(key) if unit is None else unit
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return f"{int(v):,} {unit}".strip()
    if isinstance(v, (float, np.floating)):
        return _fmt_float(float(v), unit)
    if isinstance(v, dict):
        return ", ".join(f"{k} {format_value(str(k), x, unit or None)}" for k, x in v.items())
    if isinstance(v, (list, tuple, np.ndarray)):
        return ", ".join(format_value(key, x, unit) for x in list(v))
    return str(v)


def _label(key: str) -> str:
    k = str(key)
    for suffix, _ in _UNITS:
        if k.lower().endswith(suffix) and len(k) > len(suffix):
            k = k[: -len(suffix)]
            break
    k = k.replace("_", " ").strip()
    return k[:1].upper() + k[1:]


# --------------------------------------------------------------------------- the data

def _floor_levels_at(result: SessionResult, t: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Floor level of each sample: from the matched footfalls by time when there are steps,
    else the floor whose surface is the highest at most 0.3 m above ``z``."""
    st = result.steps
    if st is not None and st.n:
        i = np.clip(np.searchsorted(np.asarray(st.t_end), t, side="right") - 1, 0, st.n - 1)
        return np.asarray(st.floor)[i].astype(int)
    floors = result.model.floors
    if not floors:
        return np.zeros(len(t), dtype=int)
    zs = np.array([f.z_m for f in floors])
    lv = np.array([f.level for f in floors])
    order = np.argsort(zs)
    zs, lv = zs[order], lv[order]
    k = np.clip(np.searchsorted(zs, np.asarray(z) + 0.3, side="right") - 1, 0, len(zs) - 1)
    return lv[k]


def _capture_level(result: SessionResult, c: Capture) -> int | None:
    if len(c.poses) == 0:
        return None
    t0 = np.asarray(c.t[:1], dtype=np.float64) if len(c.t) else np.array([np.nan])
    z = np.array([float(c.position[2]) - 1.0])  # the camera is held above the floor
    if result.steps is None or not np.isfinite(t0).all():
        res = SessionResult(model=result.model)
        return int(_floor_levels_at(res, t0, z)[0])
    return int(_floor_levels_at(result, t0, z)[0])


def _runs(level: np.ndarray, want: int) -> list[tuple[int, int]]:
    """Index ranges [a, b) where ``level == want``."""
    m = np.asarray(level) == want
    if not m.any():
        return []
    d = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _verdict(result: SessionResult) -> tuple[str, str, list[str], list[str]]:
    """(css class, text, failures, warnings)."""
    failures = []
    f = result.figures.get("failures") if isinstance(result.figures, dict) else None
    if isinstance(f, dict):
        failures += [f"{k}: {v}" for k, v in f.items()]
    elif isinstance(f, (list, tuple)):
        failures += [str(x) for x in f]
    elif f:
        failures.append(str(f))
    if result.track is None:
        failures.append("map matching failed: no matched track")
    warnings = [str(w) for w in result.warnings]
    for c in result.captures:
        if c.flagged and not any(c.name in w for w in warnings):
            warnings.append(f"capture {c.name} flagged" + (f": {c.note}" if c.note else ""))
    if failures:
        return "fail", f"with failures ({len(failures)})", failures, warnings
    if warnings:
        return "warn", f"with warnings ({len(warnings)})", failures, warnings
    return "ok", "OK", failures, warnings


def _headline(result: SessionResult) -> list[tuple[str, str]]:
    fig = dict(result.figures) if isinstance(result.figures, dict) else {}
    st = result.steps
    if "distance_m" not in fig:
        if st is not None and st.n > 1:
            fig["distance_m"] = float(np.linalg.norm(np.diff(np.asarray(st.xyz), axis=0), axis=1).sum())
        elif result.track is not None and len(result.track.t) > 1:
            fig["distance_m"] = float(np.linalg.norm(np.diff(np.asarray(result.track.xyz), axis=0), axis=1).sum())
    if "steps" not in fig and st is not None:
        fig["steps"] = int(st.n)
    if "floors" not in fig:
        fig["floors"] = len(result.model.floors)
    if "captures" not in fig:
        fig["captures"] = len(result.captures)
    out = []
    for key, label in KNOWN_FIGURES:
        if key in fig:
            out.append((label, format_value(key, fig[key], "s" if key == "stage_seconds" else None)))
    known = {k for k, _ in KNOWN_FIGURES}
    for key, v in fig.items():
        if key in known or key in HEADER_KEYS:
            continue
        out.append((_label(key), format_value(key, v)))
    return out


# --------------------------------------------------------------------------- views

class _View:
    """Local metres (x, y) -> drawing units: through the inverse plan homography (photo pixels)
    or a y-flipped scale (metres). ``u`` is drawing units per screen pixel at display width."""

    def __init__(self, fn, ppm: float, box: tuple[float, float, float, float], display_px: float):
        self.fn = fn
        self.ppm = ppm
        self.box = box  # x0, y0, w, h in drawing units
        self.u = max(box[2], 1e-9) / display_px

    def __call__(self, xy) -> np.ndarray:
        p = np.atleast_2d(np.asarray(xy, dtype=np.float64))[:, :2]
        return self.fn(p)

    @property
    def viewbox(self) -> str:
        return " ".join(_n(v) for v in self.box)


def _floor_bounds(floor: Floor) -> tuple[float, float, float, float] | None:
    geoms = [w.line for w in floor.walls] + [r.polygon for r in floor.rooms]
    if floor.outline is not None:
        geoms.append(floor.outline)
    b = [g.bounds for g in geoms if not g.is_empty]
    if not b:
        return None
    a = np.asarray(b)
    return float(a[:, 0].min()), float(a[:, 1].min()), float(a[:, 2].max()), float(a[:, 3].max())


def _metres_view(bounds, cfg: ReportConfig, margin_m: float = 1.0) -> _View:
    x0, y0, x1, y1 = bounds
    x0, y0, x1, y1 = x0 - margin_m, y0 - margin_m, x1 + margin_m, y1 + margin_m
    w, h = max(x1 - x0, 1.0), max(y1 - y0, 1.0)
    k = min(cfg.display_px / w, cfg.local_px_per_m_max)

    def fn(p):
        return np.column_stack([(p[:, 0] - x0) * k, (y1 - p[:, 1]) * k])

    return _View(fn, k, (0.0, 0.0, w * k, h * k), cfg.display_px)


def _photo_view(H: np.ndarray, size_wh: tuple[int, int], content_local: np.ndarray | None,
                cfg: ReportConfig) -> _View:
    from ..geo import apply, invert

    Hinv = invert(np.asarray(H, dtype=np.float64))
    W, Hh = size_wh
    c = apply(H, np.array([W / 2.0, Hh / 2.0]))
    d = apply(H, np.array([[W / 2.0 + 1, Hh / 2.0], [W / 2.0, Hh / 2.0 + 1]])) - c
    m_per_px = math.sqrt(abs(float(np.linalg.det(d)))) or 1.0
    x0, y0, x1, y1 = photo_crop(H, size_wh, content_local)
    return _View(lambda p: apply(Hinv, p), 1.0 / m_per_px, (x0, y0, x1 - x0, y1 - y0), cfg.display_px)


def photo_crop(H: np.ndarray, size_wh: tuple[int, int], content_local: np.ndarray | None,
               pad_frac: float = 0.06) -> tuple[float, float, float, float]:
    """The part of the photo (pixels x0, y0, x1, y1) the page shows: the content (model, tracks,
    captures; local points mapped through the inverse of ``H``) with a margin of ``pad_frac``
    of its size, within the photo; the whole photo when there is no content."""
    from ..geo import apply, invert

    W, Hh = size_wh
    if content_local is None or not len(content_local):
        return 0.0, 0.0, float(W), float(Hh)
    q = apply(invert(np.asarray(H, dtype=np.float64)), content_local)
    q = q[np.isfinite(q).all(axis=1)]
    if not len(q):
        return 0.0, 0.0, float(W), float(Hh)
    pad = pad_frac * max(float(np.ptp(q[:, 0])), float(np.ptp(q[:, 1])), 1.0)
    x0, y0 = max(float(q[:, 0].min()) - pad, 0.0), max(float(q[:, 1].min()) - pad, 0.0)
    x1, y1 = min(float(q[:, 0].max()) + pad, float(W)), min(float(q[:, 1].max()) + pad, float(Hh))
    if x1 - x0 < 2 or y1 - y0 < 2:
        return 0.0, 0.0, float(W), float(Hh)
    return x0, y0, x1, y1


@functools.lru_cache(maxsize=2)
def _read_photo(path: str):
    """The photo (BGR) or None; cached: each floor's photo is looked at twice."""
    import cv2

    p = Path(path)
    return cv2.imread(str(p), cv2.IMREAD_COLOR) if p.is_file() else None


def _photo(path: str, cfg: ReportConfig, crop=None) -> tuple[str, tuple[int, int]] | None:
    """(data URI of the downscaled JPEG of the photo's ``crop`` (x0, y0, x1, y1 pixels), original
    (width, height)) or None when unreadable; without ``crop`` the URI is "" (size only)."""
    import cv2

    img = _read_photo(str(path))
    if img is None:
        log.warning("report: plan photo %s cannot be read; the floor is drawn in metres", path)
        return None
    h, w = img.shape[:2]
    if crop is None:
        return "", (w, h)
    if crop is not None:
        a, b = int(math.floor(crop[0])), int(math.floor(crop[1]))
        img = img[b:int(math.ceil(crop[3])), a:int(math.ceil(crop[2]))]
    full = (w, h)
    h, w = img.shape[:2]
    if w > cfg.max_photo_px:
        s = cfg.max_photo_px / w
        img = cv2.resize(img, (cfg.max_photo_px, max(1, int(round(h * s)))), interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".jpg", img, [int(cv2.IMWRITE_JPEG_QUALITY), int(cfg.jpeg_quality)])
    if not ok:
        return None
    return "data:image/jpeg;base64," + base64.b64encode(buf.tobytes()).decode("ascii"), full


# --------------------------------------------------------------------------- SVG pieces

def _path_d(view: _View, geom) -> str:
    """SVG path data of a (multi)polygon or (multi)line in drawing units."""
    parts = []
    gtype = geom.geom_type
    if gtype in ("MultiPolygon", "MultiLineString", "GeometryCollection"):
        return " ".join(_path_d(view, g) for g in geom.geoms)
    if gtype == "Polygon":
        rings = [geom.exterior] + list(geom.interiors)
        for r in rings:
            q = view(np.asarray(r.coords))
            if len(q) >= 3 and np.isfinite(q).all():
                parts.append("M" + " L".join(f"{_n(x)} {_n(y)}" for x, y in q) + " Z")
    elif gtype in ("LineString", "LinearRing"):
        q = view(np.asarray(geom.coords))
        if len(q) >= 2 and np.isfinite(q).all():
            parts.append("M" + " L".join(f"{_n(x)} {_n(y)}" for x, y in q))
    return " ".join(parts)


def _polyline(view: _View, xy: np.ndarray, max_points: int) -> np.ndarray:
    q = view(xy)
    q = q[np.isfinite(q).all(axis=1)]
    if len(q) > 2:
        from shapely.geometry import LineString

        tol = 0.6 * view.u
        ls = LineString(q).simplify(tol, preserve_topology=False)
        q = np.asarray(ls.coords)
        while len(q) > max_points:
            tol *= 2.0
            q = np.asarray(LineString(q).simplify(tol, preserve_topology=False).coords)
    return q


def _layer(key: str, body: list[str]) -> str:
    return f'<g data-layer="{key}">' + "".join(body) + "</g>"


def _label_point(poly):
    """Where a room's name goes: near the top of the room (capture markers sit at its centre),
    else shapely's representative point."""
    from shapely.geometry import Point

    x0, y0, x1, y1 = poly.bounds
    p = Point((x0 + x1) / 2.0, y1 - min(0.7, 0.25 * (y1 - y0)))
    return p if poly.contains(p) else poly.representative_point()


def _model_layers(view: _View, floor: Floor, cfg: ReportConfig) -> list[str]:
    u = view.u
    out = []
    rooms = []
    for r in floor.rooms:
        d = _path_d(view, r.polygon)
        if not d:
            continue
        col = SPACE_COLORS.get(r.space, SPACE_COLORS["unknown"])
        name = r.name or r.space
        rooms.append(f'<path d="{d}" fill="{col}" fill-opacity="{cfg.room_opacity}" fill-rule="evenodd" '
                     f'stroke="{col}" stroke-width="{_n(u)}"><title>{_e(name)} ({_e(r.space)}, '
                     f'{r.area_m2:.1f} m²)</title></path>')
        if r.name:
            p = view(np.asarray(_label_point(r.polygon).coords))[0]
            if np.isfinite(p).all():
                rooms.append(f'<text x="{_n(p[0])}" y="{_n(p[1])}" font-size="{_n(12 * u)}" '
                             f'text-anchor="middle" class="lbl">{_e(r.name)}</text>')
    out.append(_layer("rooms", rooms))
    walls = []
    for w in floor.walls:
        d = _path_d(view, w.line)
        if d:
            sw = (3.5 if w.exterior else 2.2) * u
            walls.append(f'<path d="{d}" fill="none" stroke="{WALL_COLOR}" stroke-width="{_n(sw)}" '
                         f'stroke-linecap="square"/>')
    out.append(_layer("walls", walls))
    doors = []
    for dr in floor.doors:
        d = _path_d(view, dr.line)
        if d:
            doors.append(f'<path d="{d}" fill="none" stroke="{DOOR_COLOR}" stroke-width="{_n(4 * u)}" '
                         f'stroke-linecap="round"><title>door {dr.width_m:.2f} m</title></path>')
    out.append(_layer("doors", doors))
    sym = []
    for s in floor.symbols:
        p = view(np.asarray(s.point.coords))[0]
        if not np.isfinite(p).all():
            continue
        col = SYMBOL_COLORS.get(s.category, SYMBOL_COLORS["other"])
        title = f"{s.code or 'no code'} {s.category} (score {s.score:.2f})"
        sym.append(f'<circle cx="{_n(p[0])}" cy="{_n(p[1])}" r="{_n(6 * u)}" fill="{col}" stroke="#fff" '
                   f'stroke-width="{_n(1.5 * u)}"><title>{_e(title)}</title></circle>')
    if floor.you_are_here is not None:
        p = view(np.asarray(floor.you_are_here.coords))[0]
        if np.isfinite(p).all():
            r = 9 * u
            sym.append(f'<g class="yah"><title>you are here</title>'
                       f'<circle cx="{_n(p[0])}" cy="{_n(p[1])}" r="{_n(r * 1.9)}" fill="{YAH_COLOR}" '
                       f'fill-opacity="0.25"/>'
                       f'<circle cx="{_n(p[0])}" cy="{_n(p[1])}" r="{_n(r)}" fill="{YAH_COLOR}" stroke="#fff" '
                       f'stroke-width="{_n(2.5 * u)}"/>'
                       f'<text x="{_n(p[0] + 2.2 * r)}" y="{_n(p[1] + 0.4 * r)}" font-size="{_n(12 * u)}" '
                       f'class="lbl yahl">you are here</text></g>')
    out.append(_layer("symbols", sym))
    return out


def _track_layers(view: _View, floor: Floor, result: SessionResult, cfg: ReportConfig) -> list[str]:
    u = view.u
    out = []
    for key, tr, col, extra in (("raw", result.raw_track, RAW_COLOR, f' stroke-dasharray="{_n(6 * u)} {_n(4 * u)}"'),
                                ("matched", result.track, MATCHED_COLOR, "")):
        body = []
        if tr is not None and len(tr.t):
            xyz = np.asarray(tr.xyz, dtype=np.float64)
            lv = _floor_levels_at(result, np.asarray(tr.t, dtype=np.float64), xyz[:, 2])
            for a, b in _runs(lv, floor.level):
                q = _polyline(view, xyz[a:b, :2], cfg.max_track_points)
                if len(q) >= 2:
                    body.append(f'<polyline points="{_pts(q)}" fill="none" stroke="{col}" '
                                f'stroke-width="{_n((2 if key == "raw" else 2.6) * u)}" stroke-linejoin="round"'
                                f'{extra}><title>{key} track, floor {floor.level}</title></polyline>')
        out.append(_layer(key, body))
    return out


def _camera_marker(view: _View, c: Capture, u: float, label: bool = True) -> str:
    p3 = np.asarray(c.position, dtype=np.float64)
    p = view(p3[:2])[0]
    if not np.isfinite(p).all():
        return ""
    fwd = np.asarray(c.poses[0, :3, 2], dtype=np.float64)  # camera +z, the viewing direction
    tip = view(p3[:2] + 1.0 * (fwd[:2] / (np.linalg.norm(fwd[:2]) or 1.0)))[0] - p
    ang = math.degrees(math.atan2(tip[1], tip[0])) if np.isfinite(tip).all() and np.hypot(*tip) > 0 else 0.0
    s = 7 * u
    col = "#b45309" if c.flagged else CAMERA_COLOR
    title = f"capture {c.name}" + (" (flagged)" if c.flagged else "")
    return (f'<g class="cam"><title>{_e(title)}</title>'
            f'<g transform="translate({_n(p[0])} {_n(p[1])}) rotate({ang:.1f})">'
            f'<path d="M{_n(s)} 0 L{_n(3.2 * s)} {_n(-1.4 * s)} L{_n(3.2 * s)} {_n(1.4 * s)} Z" fill="{col}" '
            f'fill-opacity="0.35"/>'
            f'<rect x="{_n(-1.3 * s)}" y="{_n(-0.9 * s)}" width="{_n(2.3 * s)}" height="{_n(1.8 * s)}" '
            f'rx="{_n(0.3 * s)}" fill="{col}" stroke="#fff" stroke-width="{_n(1.2 * u)}"/>'
            f'<circle cx="{_n(0.6 * s)}" cy="0" r="{_n(0.45 * s)}" fill="#fff"/></g>'
            + (f'<text x="{_n(p[0])}" y="{_n(p[1] - 1.8 * s)}" font-size="{_n(12 * u)}" text-anchor="middle" '
               f'class="lbl caml">{_e(c.name)}</text>' if label else "") + "</g>")


def _floor_svg(floor: Floor, result: SessionResult, sheet: PlanSheet | None, cfg: ReportConfig) -> tuple[str, str]:
    """(svg, note) of one floor."""
    photo = None
    note = ""
    caps = [c for c in result.captures if _capture_level(result, c) == floor.level]
    if sheet is not None and sheet.pixel_to_local is not None:
        photo = _photo(sheet.path, cfg, crop=None)
        if photo is None:
            note = f"The plan photo {sheet.path} could not be read; the model is drawn in local metres."
    elif sheet is not None:
        note = "The plan photo is not georeferenced; the model is drawn in local metres."
    else:
        note = "No plan photo for this floor; the model is drawn in local metres."
    content = []
    b = _floor_bounds(floor)
    if b is not None:  # all four corners: the photo may be turned against the local axes
        content += [(b[0], b[1]), (b[2], b[1]), (b[2], b[3]), (b[0], b[3])]
    for tr in (result.raw_track, result.track):
        if tr is not None and len(tr.t):
            xyz = np.asarray(tr.xyz, dtype=np.float64)
            lv = _floor_levels_at(result, np.asarray(tr.t, dtype=np.float64), xyz[:, 2])
            sel = xyz[lv == floor.level, :2]
            if len(sel):
                (x0, y0), (x1, y1) = sel.min(axis=0), sel.max(axis=0)
                content += [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    content += [tuple(np.asarray(c.position)[:2]) for c in caps]
    content_arr = np.asarray(content, dtype=np.float64) if content else None
    if photo is not None:
        size = photo[1]
        crop = photo_crop(sheet.pixel_to_local, size, content_arr)
        # the photo again, cropped to what the page shows (more of its pixels where they matter)
        uri, _ = _photo(sheet.path, cfg, crop=crop)
        view = _photo_view(sheet.pixel_to_local, size, content_arr, cfg)
        cx0, cy0 = int(math.floor(crop[0])), int(math.floor(crop[1]))
        cw, ch = int(math.ceil(crop[2])) - cx0, int(math.ceil(crop[3])) - cy0
        head = (f'<g data-layer="photo"><image href="{uri}" x="{cx0}" y="{cy0}" width="{cw}" height="{ch}" '
                f'preserveAspectRatio="none"/></g>')
    else:
        if content_arr is None:
            content_arr = np.array([[0.0, 0.0], [10.0, 10.0]])
        bb = (*content_arr.min(axis=0), *content_arr.max(axis=0))
        view = _metres_view(bb, cfg)
        head = (f'<rect x="0" y="0" width="{_n(view.box[2])}" height="{_n(view.box[3])}" fill="#fbfbf8"/>'
                + _grid(view, bb))
        if floor.outline is not None:
            head += (f'<path d="{_path_d(view, floor.outline)}" fill="#ffffff" stroke="#999" '
                     f'stroke-width="{_n(view.u)}"/>')
    body = _model_layers(view, floor, cfg) + _track_layers(view, floor, result, cfg)
    body.append(_layer("captures", [_camera_marker(view, c, view.u) for c in caps]))
    vb = view.box
    svg = (f'<svg xmlns="{SVG_NS}" class="plan" viewBox="{view.viewbox}" '
           f'width="{_n(cfg.display_px)}" height="{_n(cfg.display_px * vb[3] / max(vb[2], 1e-9))}" '
           f'role="img" aria-label="floor {floor.level}">' + head + "".join(body) + "</svg>")
    return svg, note


def _grid(view: _View, bb) -> str:
    """A 1 m / 5 m grid for drawings in metres, with a scale bar."""
    x0, y0, x1, y1 = bb
    step = 5.0 if max(x1 - x0, y1 - y0) > 15 else 1.0
    lines = []
    for x in np.arange(math.floor(x0 - 1), math.ceil(x1 + 1) + 1e-9, step):
        a, b = view(np.array([[x, y0 - 1], [x, y1 + 1]]))
        lines.append(f'<line x1="{_n(a[0])}" y1="{_n(a[1])}" x2="{_n(b[0])}" y2="{_n(b[1])}"/>')
    for y in np.arange(math.floor(y0 - 1), math.ceil(y1 + 1) + 1e-9, step):
        a, b = view(np.array([[x0 - 1, y], [x1 + 1, y]]))
        lines.append(f'<line x1="{_n(a[0])}" y1="{_n(a[1])}" x2="{_n(b[0])}" y2="{_n(b[1])}"/>')
    u = view.u
    bar = step * view.ppm
    ys = view.box[3] - 10 * u
    return (f'<g stroke="#e3e3de" stroke-width="{_n(u)}">' + "".join(lines) + "</g>"
            f'<g class="scale"><line x1="{_n(10 * u)}" y1="{_n(ys)}" x2="{_n(10 * u + bar)}" y2="{_n(ys)}" '
            f'stroke="#333" stroke-width="{_n(3 * u)}"/><text x="{_n(10 * u)}" y="{_n(ys - 5 * u)}" '
            f'font-size="{_n(11 * u)}" class="lbl">{step:g} m</text></g>')


def _nice_ticks(lo: float, hi: float, n: int = 6) -> np.ndarray:
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        hi = lo + 1.0
    raw = (hi - lo) / max(n, 1)
    mag = 10 ** math.floor(math.log10(raw))
    step = min((m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw), default=10 * mag)
    return np.arange(math.ceil(lo / step) * step, hi + 1e-9 * step, step)


def _time_chart(result: SessionResult, cfg: ReportConfig) -> str:
    """Matched footfall height and floor level against time, stairs shaded."""
    st = result.steps
    if st is not None and st.n:
        t = np.asarray(st.t_end, dtype=np.float64)
        z = np.asarray(st.xyz, dtype=np.float64)[:, 2]
        lv = np.asarray(st.floor).astype(int)
        stair = np.asarray(st.stair).astype(bool)
        src = "matched footfalls"
    elif result.track is not None and len(result.track.t):
        t = np.asarray(result.track.t, dtype=np.float64)
        z = np.asarray(result.track.xyz, dtype=np.float64)[:, 2]
        lv = _floor_levels_at(result, t, z)
        stair = np.zeros(len(t), dtype=bool)
        src = "matched track"
    else:
        return '<p class="muted">No matched track: nothing to chart.</p>'
    ok = np.isfinite(t) & np.isfinite(z)
    t, z, lv, stair = t[ok], z[ok], lv[ok], stair[ok]
    if not len(t):
        return '<p class="muted">No finite footfalls: nothing to chart.</p>'
    W, H = cfg.display_px, 280.0
    ml, mr, mt, mb = 56.0, 56.0, 14.0, 36.0
    t0, t1 = float(t.min()), float(t.max())
    if t1 <= t0:
        t1 = t0 + 1.0
    zf = {f.level: f.z_m for f in result.model.floors}
    zl = [zf.get(int(v), np.nan) for v in np.unique(lv)]
    zall = np.concatenate([z, np.asarray(zl, dtype=np.float64)[np.isfinite(zl)]])
    z0, z1 = float(zall.min()), float(zall.max())
    pad = max(0.5, 0.08 * (z1 - z0))
    z0, z1 = z0 - pad, z1 + pad

    def X(v):
        return ml + (np.asarray(v) - t0) / (t1 - t0) * (W - ml - mr)

    def Y(v):
        return mt + (z1 - np.asarray(v)) / (z1 - z0) * (H - mt - mb)

    parts = [f'<rect x="{_n(ml)}" y="{_n(mt)}" width="{_n(W - ml - mr)}" height="{_n(H - mt - mb)}" '
             f'fill="#fff" stroke="#bbb"/>']
    # stairs
    tt_s = np.asarray(st.t_start, dtype=np.float64)[ok] if st is not None and st.n else t
    for a, b in _runs(stair.astype(int), 1):
        xa, xb = float(X(tt_s[a])), float(X(t[b - 1]))
        parts.append(f'<rect class="stair" x="{_n(xa)}" y="{_n(mt)}" width="{_n(max(xb - xa, 1.5))}" '
                     f'height="{_n(H - mt - mb)}" fill="{SPACE_COLORS["stair"]}" fill-opacity="0.22">'
                     f'<title>stairs {t[a] - t0:.0f}–{t[b - 1] - t0:.0f} s</title></rect>')
    # axes
    for v in _nice_ticks(0.0, t1 - t0, 8):
        x = float(X(t0 + v))
        parts.append(f'<line x1="{_n(x)}" y1="{_n(H - mb)}" x2="{_n(x)}" y2="{_n(H - mb + 4)}" stroke="#555"/>'
                     f'<text x="{_n(x)}" y="{_n(H - mb + 16)}" font-size="11" text-anchor="middle">{v:g}</text>')
    parts.append(f'<text x="{_n((ml + W - mr) / 2)}" y="{_n(H - 4)}" font-size="11" text-anchor="middle">'
                 f'time since the start (s)</text>')
    for v in _nice_ticks(z0, z1, 5):
        y = float(Y(v))
        parts.append(f'<line x1="{_n(ml - 4)}" y1="{_n(y)}" x2="{_n(ml)}" y2="{_n(y)}" stroke="#555"/>'
                     f'<text x="{_n(ml - 7)}" y="{_n(y + 4)}" font-size="11" text-anchor="end">{v:g}</text>')
    parts.append(f'<text x="14" y="{_n((mt + H - mb) / 2)}" font-size="11" text-anchor="middle" '
                 f'transform="rotate(-90 14 {_n((mt + H - mb) / 2)})">z (m)</text>')
    # floor surfaces, labelled on the right
    for f in result.model.floors:
        if z0 <= f.z_m <= z1:
            y = float(Y(f.z_m))
            parts.append(f'<line x1="{_n(ml)}" y1="{_n(y)}" x2="{_n(W - mr)}" y2="{_n(y)}" stroke="#999" '
                         f'stroke-dasharray="4 4"/><text x="{_n(W - mr + 6)}" y="{_n(y + 4)}" font-size="11">'
                         f'floor {f.level}</text>')
    # floor level as a step line at its floor's z
    zlv = np.array([zf.get(int(v), np.nan) for v in lv])
    if np.isfinite(zlv).any():
        xs, ys = [], []
        for i in range(len(t)):
            if i:
                xs.append(X(t[i]))
                ys.append(Y(zlv[i - 1]))
            xs.append(X(t[i]))
            ys.append(Y(zlv[i]))
        q = np.column_stack([xs, ys])
        q = q[np.isfinite(q).all(axis=1)]
        parts.append(f'<polyline class="level" points="{_pts(q)}" fill="none" stroke="#1f6feb" '
                     f'stroke-width="2" stroke-opacity="0.8"><title>floor level</title></polyline>')
    q = np.column_stack([X(t), Y(z)])
    if len(q) > cfg.max_track_points:
        q = q[np.linspace(0, len(q) - 1, cfg.max_track_points).astype(int)]
    parts.append(f'<polyline class="zline" points="{_pts(q)}" fill="none" stroke="{MATCHED_COLOR}" '
                 f'stroke-width="1.6"><title>z of the {src}</title></polyline>')
    return (f'<svg xmlns="{SVG_NS}" class="chart" viewBox="0 0 {_n(W)} {_n(H)}" width="{_n(W)}" '
            f'height="{_n(H)}" role="img" aria-label="floors over time">' + "".join(parts) + "</svg>"
            f'<p class="legend"><span class="sw" style="background:{MATCHED_COLOR}"></span> z of the {_e(src)} '
            f'<span class="sw" style="background:#1f6feb"></span> floor level '
            f'<span class="sw" style="background:{SPACE_COLORS["stair"]};opacity:.4"></span> on stairs</p>')


def _thumb(result: SessionResult, c: Capture, cfg: ReportConfig, index: int = 0) -> str:
    """Top view of a capture's cloud within its floor's outline and walls."""
    pts = np.asarray(c.points, dtype=np.float64)
    ok = np.isfinite(pts).all(axis=1) if len(pts) else np.zeros(0, dtype=bool)
    pts = pts[ok] if len(pts) else pts
    if not len(pts):
        return '<span class="muted">no points</span>'
    cols = np.asarray(c.colors, dtype=np.float64)
    cols = cols[ok] if len(cols) == len(ok) else np.full((len(pts), 3), 0.3)
    m = cfg.thumb_margin_m
    lo, hi = pts[:, :2].min(axis=0) - m, pts[:, :2].max(axis=0) + m
    w, h = float(hi[0] - lo[0]), float(hi[1] - lo[1])
    h = max(h, w / 2.0)  # at most 2:1
    w = max(w, h / 1.5)
    ctr = (lo + hi) / 2.0
    bb = (ctr[0] - w / 2, ctr[1] - h / 2, ctr[0] + w / 2, ctr[1] + h / 2)
    k = cfg.thumb_px / w
    S, SH = float(cfg.thumb_px), float(cfg.thumb_px) * h / w

    def fn(p):
        return np.column_stack([(p[:, 0] - bb[0]) * k, (bb[3] - p[:, 1]) * k])

    view = _View(fn, k, (0.0, 0.0, S, SH), S)
    parts = [f'<rect width="{_n(S)}" height="{_n(SH)}" fill="#eef0f2"/>']
    lv = _capture_level(result, c)
    floor = result.model.floor(lv) if lv is not None else None
    if floor is not None:
        if floor.outline is not None:
            parts.append(f'<path d="{_path_d(view, floor.outline)}" fill="#fff" stroke="#888" stroke-width="1"/>')
        for w in floor.walls:
            d = _path_d(view, w.line)
            if d:
                parts.append(f'<path d="{d}" fill="none" stroke="{WALL_COLOR}" stroke-width="1.6"/>')
    idx = np.linspace(0, len(pts) - 1, min(len(pts), cfg.thumb_points)).astype(int)
    order = idx[np.argsort(pts[idx, 2])]  # low points first: walls over floors
    q = fn(pts[order, :2])
    for (x, y), col in zip(q, cols[order]):
        parts.append(f'<circle cx="{_n(x)}" cy="{_n(y)}" r="1.3" fill="{_hex(col)}"/>')
    parts.append(_camera_marker(view, c, 0.8, label=False))
    return (f'<svg xmlns="{SVG_NS}" class="thumb" viewBox="0 0 {_n(S)} {_n(SH)}" width="{_n(S)}" '
            f'height="{_n(SH)}" role="img" aria-label="cloud of {_e(c.name)}"><clipPath id="thumb-clip-{index}">'
            f'<rect width="{_n(S)}" height="{_n(SH)}"/></clipPath><g clip-path="url(#thumb-clip-{index})">'
            + "".join(parts) + "</g></svg>")




def _reg(c: Capture, key: str) -> str:
    v = c.registration.get(key) if isinstance(c.registration, dict) else None
    return "–" if v is None else format_value(key, v, "")


def _captures_table(result: SessionResult, cfg: ReportConfig) -> str:
    if not result.captures:
        return '<p class="muted">No RGB-D captures in this session.</p>'
    rows = []
    for i, c in enumerate(result.captures):
        fit = f"{c.fitness:.3f}" if _finite(c.fitness) else "–"
        rmse = f"{100.0 * c.rmse_m:.1f}" if _finite(c.rmse_m) else "–"
        lv = _capture_level(result, c)
        flag = ('<span class="badge warn">flagged</span>' if c.flagged else '<span class="badge ok">ok</span>')
        note = f'<div class="note">{_e(c.note)}</div>' if c.note else ""
        rows.append(f'<tr class="{"flagged" if c.flagged else ""}"><td class="name">{_e(c.name)}'
                    f'<div class="muted">floor {_e(lv if lv is not None else "?")}, {len(c.points):,} points</div></td>'
                    f"<td>{_reg(c, 'frames')}</td><td>{_reg(c, 'registered')}</td><td>{_reg(c, 'breaks')}</td>"
                    f"<td>{fit}</td><td>{rmse}</td><td>{flag}{note}</td><td>{_thumb(result, c, cfg, i)}</td></tr>")
    return ('<table class="caps"><thead><tr><th>capture</th><th>frames</th><th>registered</th><th>breaks</th>'
            '<th>ICP fitness</th><th>RMSE (cm)</th><th>fit</th><th>top view</th></tr></thead><tbody>'
            + "".join(rows) + "</tbody></table>")


# --------------------------------------------------------------------------- page

_CSS = """
:root{font-family:system-ui,-apple-system,"Segoe UI",Roboto,Helvetica,Arial,sans-serif;color:#1d1d1f}
body{margin:0;background:#f3f4f6}
main{max-width:1180px;margin:0 auto;padding:16px 20px 40px}
header{background:#fff;border-radius:10px;padding:16px 20px;box-shadow:0 1px 3px rgba(0,0,0,.12)}
h1{margin:0 0 4px;font-size:24px} h2{font-size:19px;margin:28px 0 10px}
.meta{color:#555;font-size:14px;line-height:1.5}
.verdict{display:inline-block;margin:10px 0 6px;padding:6px 14px;border-radius:6px;font-weight:600;font-size:16px}
.verdict.ok{background:#dcfce7;color:#14532d}.verdict.warn{background:#fef3c7;color:#78350f}
.verdict.fail{background:#fee2e2;color:#7f1d1d}
dl.figs{display:flex;flex-wrap:wrap;gap:8px;margin:8px 0 0}
dl.figs div{background:#f8fafc;border:1px solid #e5e7eb;border-radius:6px;padding:6px 10px;min-width:110px}
dl.figs dt{font-size:12px;color:#666} dl.figs dd{margin:0;font-weight:600;font-size:15px}
section.box{background:#fff;border-radius:10px;padding:6px 20px 16px;margin-top:16px;box-shadow:0 1px 3px rgba(0,0,0,.12)}
.warnings{border-left:6px solid #dc2626;background:#fff5f5}
.warnings h2{color:#991b1b} .warnings li{margin:4px 0}
.nowarn{border-left:6px solid #16a34a}
figure{margin:0} figure svg.plan{width:100%;height:auto;border:1px solid #ddd;background:#fff}
.toggles{font-size:13px;color:#333}
.toggles label{margin-right:12px;white-space:nowrap;cursor:pointer}
.lbl{font-family:system-ui,sans-serif;fill:#111;paint-order:stroke;stroke:#fff;stroke-width:3px;stroke-linejoin:round}
.caml{fill:#0b3d91;font-weight:600} .yahl{fill:#1f4fb0;font-weight:600}
svg.chart{width:100%;height:auto} svg.chart text{font-family:system-ui,sans-serif;fill:#333}
table.caps{border-collapse:collapse;width:100%;font-size:14px}
table.caps th,table.caps td{border-bottom:1px solid #e5e7eb;padding:6px 8px;text-align:left;vertical-align:top}
table.caps tr.flagged td{background:#fffbeb}
.badge{display:inline-block;padding:1px 8px;border-radius:10px;font-size:12px;font-weight:600}
.badge.ok{background:#dcfce7;color:#14532d}.badge.warn{background:#fde68a;color:#78350f}
.note{font-size:12px;color:#78350f;margin-top:4px;max-width:220px}
.muted{color:#777;font-size:13px} .name{font-weight:600}
.legend{font-size:13px;color:#444} .sw{display:inline-block;width:14px;height:10px;margin:0 4px 0 12px;vertical-align:middle}
.photo-plain{max-width:100%;height:auto;border:1px solid #ddd;margin-top:8px}
footer{color:#888;font-size:12px;margin-top:24px}
"""


def _toggle_css() -> str:
    return "".join(f'input.t-{k}:not(:checked)~svg [data-layer="{k}"]{{display:none}}' for k, _ in LAYERS)


def _legend() -> str:
    items = [(MATCHED_COLOR, "matched track"), (RAW_COLOR, "raw track (dashed)"), (WALL_COLOR, "walls"),
             (DOOR_COLOR, "doors"), (YAH_COLOR, "you are here"), (CAMERA_COLOR, "capture")]
    items += [(c, s) for s, c in SPACE_COLORS.items()]
    return '<p class="legend">' + "".join(f'<span class="sw" style="background:{c}"></span>{_e(t)}'
                                          for c, t in items) + "</p>"


def _origin_text(model: IndoorModel) -> str:
    e, n, h = (float(v) for v in model.origin)
    s = f"E {e:,.3f} m, N {n:,.3f} m, H {h:.2f} m"
    try:
        from ..geo import transform_points

        lon, lat = transform_points(np.array([[e, n]]), model.crs, "EPSG:4326")[0]
        s += f" ({abs(lat):.6f}° {'N' if lat >= 0 else 'S'}, {abs(lon):.6f}° {'E' if lon >= 0 else 'W'})"
    except Exception:  # noqa: BLE001 - the lon/lat is a convenience; a CRS pyproj lacks must not stop the page
        log.debug("report: origin not transformed to WGS 84", exc_info=True)
    return s


def render_report(result: SessionResult, title: str | None = None, date=None,
                  cfg: ReportConfig | None = None) -> str:
    """The report page as a string (see the module docstring). ``title``: the session name
    (default ``figures["session"]`` / ``["session_name"]``, else "indoormap session"); ``date``: a
    ``datetime``/``date`` or text (default ``figures["date"]``, else now)."""
    cfg = cfg or ReportConfig()
    fig = result.figures if isinstance(result.figures, dict) else {}
    title = title or fig.get("session") or fig.get("session_name") or "indoormap session"
    date = date if date is not None else fig.get("date")
    if date is None:
        date = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z").strip()
    elif isinstance(date, (_dt.datetime, _dt.date)):
        date = date.isoformat(sep=" ", timespec="minutes") if isinstance(date, _dt.datetime) else date.isoformat()
    vclass, vtext, failures, warnings = _verdict(result)
    m = result.model
    figs = "".join(f"<div><dt>{_e(k)}</dt><dd>{_e(v)}</dd></div>" for k, v in _headline(result))
    parts = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; img-src data:; "
        "style-src 'unsafe-inline'\">",
        f"<title>{_e(title)} · indoormap report</title>",
        f"<style>{_CSS}{_toggle_css()}</style></head><body><main>",
        f'<header><h1>{_e(title)}</h1><div class="meta">{_e(date)} · indoormap {_e(__version__)}<br>'
        f'CRS {_e(m.crs)} · local origin {_e(_origin_text(m))}</div>'
        f'<div class="verdict {vclass}" id="verdict">Session {_e(vtext)}</div>'
        f'<dl class="figs">{figs}</dl></header>',
    ]
    if failures or warnings:
        items = "".join(f'<li class="failure"><strong>failure:</strong> {_e(x)}</li>' for x in failures)
        items += "".join(f'<li class="warning">{_e(x)}</li>' for x in warnings)
        parts.append(f'<section class="box warnings" id="warnings"><h2>Warnings ({len(failures) + len(warnings)})'
                     f'</h2><ul>{items}</ul></section>')
    else:
        parts.append('<section class="box nowarn" id="warnings"><h2>Warnings</h2><p>None.</p></section>')
    for floor in m.floors:
        sheets = [p for p in result.plans if int(p.floor) == floor.level]
        sheet = next((p for p in sheets if p.pixel_to_local is not None), sheets[0] if sheets else None)
        svg, note = _floor_svg(floor, result, sheet, cfg)
        fid = f"f{floor.level}".replace("-", "m")
        keys = [k for k, _ in LAYERS if f'data-layer="{k}"' in svg]
        toggles = "".join(f'<input type="checkbox" class="t-{k}" id="{fid}-{k}" checked>'
                          f'<label for="{fid}-{k}">{_e(lbl)}</label>' for k, lbl in LAYERS if k in keys)
        extra = ""
        if sheet is not None and sheet.pixel_to_local is None:
            ph = _photo(sheet.path, cfg)
            if ph is not None:
                extra = f'<img class="photo-plain" alt="plan photo of floor {floor.level}" src="{ph[0]}">'
        nrooms = len(floor.rooms)
        parts.append(f'<section class="box floor" id="floor-{fid}"><h2>Floor {floor.level} '
                     f'<span class="muted">z {floor.z_m:.2f} m, storey {floor.height_m:.2f} m, {nrooms} rooms, '
                     f'{len(floor.walls)} walls, {len(floor.doors)} doors, {len(floor.symbols)} symbols'
                     f'{", read from " + _e(Path(floor.source).name) if floor.source else ""}</span></h2>'
                     + (f'<p class="muted">{_e(note)}</p>' if note else "")
                     + f'<figure class="toggles"><span>show:</span> {toggles}{svg}</figure>{extra}</section>')
    parts.append(f'<section class="box">{_legend()}</section>')
    parts.append(f'<section class="box" id="time"><h2>Floors over time</h2>{_time_chart(result, cfg)}</section>')
    parts.append(f'<section class="box" id="captures"><h2>Captures</h2>{_captures_table(result, cfg)}</section>')
    parts.append(f'<footer>Written by indoormap {_e(__version__)}. Local frame: metres, x east, y north, '
                 f'z up, origin as above. Self-contained page: no network access.</footer></main></body></html>')
    return "\n".join(parts) + "\n"


def write_report(path, result: SessionResult, title: str | None = None, date=None,
                 cfg: ReportConfig | None = None) -> Path:
    """Write ``report.html`` (see the module docstring; arguments as :func:`render_report`)
    atomically; returns the path."""
    from ..output import atomic_path

    path = Path(path)
    text = render_report(result, title=title, date=date, cfg=cfg)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    log.info("report written: %s (%.0f kB)", path, len(text) / 1024.0)
    return path
