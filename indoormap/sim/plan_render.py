"""Rendering a generated floor as an ISO 23601-style evacuation plan, and photographing it.

Sheet: A3 landscape (420 x 297 mm) at ``px_per_mm``; a green title band, the plan drawing on
the left, a legend and instruction panels on the right, a title block at the bottom. The plan
is drawn true to scale (1:200, 1:250 or 1:300, the largest that fits): the renderer picks the
wall thicknesses so that the strokes are the ISO 23601:2020 (sec. 6.2) widths, exterior walls
``exterior_mm`` >= 1.6 mm and partitions ``partition_mm`` >= 0.6 mm on the sheet. Escape routes
are filled green with white direction arrows; safety signs are ISO 7010-like pictograms drawn
here (E001/E002 emergency exit, E003 first aid, E007 assembly point on green; F001 fire
extinguisher, F002 fire hose, F005 fire alarm call point on red); the "you are here" marker is
a blue box with a leader line ending in a dot.

Pixel convention (the one of cv2 drawing and ``cv2.warpPerspective``): the centre of pixel
(column i, row j) is at (x, y) = (i, j); x right, y down, origin top-left.

:func:`photograph` puts the sheet in a frame on a wall and takes a simulated photo: a
homography (perspective + rotation), uneven light and a glare spot, blur, noise; the caller
encodes JPEG. :func:`warp_features` maps the truth with the same homography.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import cv2
import numpy as np
import shapely
from shapely.affinity import affine_transform
from shapely.geometry import LineString, Point, Polygon, box, mapping, shape
from shapely.ops import unary_union

from .floorplan import Floor

log = logging.getLogger(__name__)

# colours, BGR (ISO 3864-4 safety colours, approximately)
SAFETY_GREEN = (81, 135, 0)
ROUTE_GREEN = (110, 182, 96)
SAFETY_RED = (40, 30, 205)
YAH_BLUE = (170, 70, 20)
INK = (25, 25, 25)
STAIR_GREY = (222, 222, 222)
WHITE = (255, 255, 255)

CODES = {  # code -> (category, legend text)
    "E001": ("safe_condition", "Emergency exit (left)"),
    "E002": ("safe_condition", "Emergency exit (right)"),
    "E003": ("safe_condition", "First aid"),
    "E007": ("safe_condition", "Assembly point"),
    "F001": ("fire_equipment", "Fire extinguisher"),
    "F002": ("fire_equipment", "Fire hose reel"),
    "F005": ("fire_equipment", "Fire alarm call point"),
}
SCALES = (150, 200, 250, 300)


@dataclass
class RenderConfig:
    """Sheet rendering. Lengths on the sheet in mm."""

    px_per_mm: float = 5.0  # sheet resolution (5 px/mm: 2100 x 1485 px, ~127 dpi)
    exterior_mm: float = 1.8  # exterior wall stroke (ISO 23601: >= 1.6 mm)
    partition_mm: float = 0.7  # partition stroke (ISO 23601: >= 0.6 mm)
    symbol_mm: float = 6.0  # side of a safety sign on the plan (and in the legend)
    door_line_mm: float = 0.3  # door leaves and arcs
    plan_area_mm: tuple[float, float, float, float] = (10.0, 30.0, 310.0, 246.0)  # x0, y0, x1, y1
    building_margin_mm: float = 14.0  # free space kept around the building inside the plan area


@dataclass
class PhotoConfig:
    """Simulated photo of the framed sheet on a wall."""

    width: int = 4000  # output size in pixels (12 MP)
    height: int = 3000
    fill: tuple[float, float] = (0.72, 0.86)  # sheet width / image width, range
    rotation_deg: float = 6.0  # max in-plane rotation
    perspective: float = 0.035  # max corner displacement, fraction of the image width
    blur_sigma_px: tuple[float, float] = (0.6, 1.4)
    noise_sigma: tuple[float, float] = (2.0, 5.0)  # grey levels
    light_min: tuple[float, float] = (0.65, 0.85)  # darkest corner of the uneven light
    glare: tuple[float, float] = (40.0, 110.0)  # glare spot peak, grey levels
    jpeg_quality: tuple[int, int] = (72, 90)


@dataclass
class Rendered:
    """A clean render: ``image`` (H, W, 3) uint8 BGR; ``features`` GeoJSON Features in pixels;
    ``px_per_m`` sheet pixels per metre of the building; ``origin_px`` the pixel of the plan
    frame's origin (top-left outer corner); ``layout`` named regions [x0, y0, x1, y1] px."""

    image: np.ndarray
    features: list[dict]
    px_per_m: float
    origin_px: tuple[float, float]
    scale_denominator: int
    layout: dict = field(default_factory=dict)


def choose_scale(length_m: float, depth_m: float, cfg: RenderConfig) -> int:
    """The largest standard scale (smallest denominator) at which the floor fits the plan area."""
    x0, y0, x1, y1 = cfg.plan_area_mm
    w, h = x1 - x0 - 2 * cfg.building_margin_mm, y1 - y0 - 2 * cfg.building_margin_mm
    for s in SCALES:
        if length_m * 1000.0 / s <= w and depth_m * 1000.0 / s <= h:
            return s
    raise ValueError(f"a {length_m:.0f} x {depth_m:.0f} m floor does not fit at 1:{SCALES[-1]}")


def wall_thicknesses(scale_den: int, cfg: RenderConfig) -> tuple[float, float]:
    """(exterior, partition) thickness in metres that draw at the configured stroke widths."""
    return cfg.exterior_mm * scale_den / 1000.0, cfg.partition_mm * scale_den / 1000.0


# ------------------------------------------------------------------------------------------
# drawing helpers
# ------------------------------------------------------------------------------------------

_SHIFT = 4
_ONE = 1 << _SHIFT


def _pts(coords) -> np.ndarray:
    return np.round(np.asarray(coords, dtype=np.float64)[:, :2] * _ONE).astype(np.int32)


def fill_geom(img: np.ndarray, geom, color, aa: bool = True, ss: int = 8) -> None:
    """Fill a (Multi)Polygon given in pixel coordinates, holes respected (even-odd rings).

    ``aa``: anti-aliased by exact-ish area coverage (rasterised ``ss`` x ``ss`` supersampled,
    averaged with INTER_AREA), so an edge at x = 10.3 really shades pixel 10 by 20 % (cv2's own
    LINE_AA fill snaps edges to whole pixels). Without ``aa``: the pixels whose centres are
    inside. ``img`` (H, W) or (H, W, 3) uint8, modified in place.
    """
    if geom.is_empty:
        return
    polys = list(getattr(geom, "geoms", [geom]))
    if not aa:
        for g in polys:
            rings = [_pts(g.exterior.coords)] + [_pts(r.coords) for r in g.interiors]
            cv2.fillPoly(img, rings, color, cv2.LINE_8, _SHIFT)
        return
    H, W = img.shape[:2]
    x0, y0, x1, y1 = geom.bounds
    ix0, iy0 = max(0, int(math.floor(x0)) - 1), max(0, int(math.floor(y0)) - 1)
    ix1, iy1 = min(W - 1, int(math.ceil(x1)) + 1), min(H - 1, int(math.ceil(y1)) + 1)
    if ix1 < ix0 or iy1 < iy0:
        return
    w, h = ix1 - ix0 + 1, iy1 - iy0 + 1
    mask = np.zeros((h * ss, w * ss), np.uint8)
    # cv2's fill also sets the cells its edges pass through: shrink by half a cell to balance
    gb = geom.buffer(-0.5 / ss, join_style="mitre")
    polys = [g for g in getattr(gb, "geoms", [gb]) if not g.is_empty]
    for g in polys:  # sub-pixel centre of mask cell (a, b) is x = ix0 - 0.5 + (a + 0.5) / ss
        rings = [np.asarray(g.exterior.coords)] + [np.asarray(r.coords) for r in g.interiors]
        cv2.fillPoly(mask, [_pts((r[:, :2] - (ix0, iy0) + 0.5) * ss - 0.5) for r in rings], 255,
                     cv2.LINE_8, _SHIFT)
    alpha = cv2.resize(mask, (w, h), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
    roi = img[iy0:iy1 + 1, ix0:ix1 + 1]
    col = np.asarray(color, np.float32).reshape((1, 1, -1)) if roi.ndim == 3 else float(np.asarray(color).ravel()[0])
    a = alpha[..., None] if roi.ndim == 3 else alpha
    roi[...] = np.clip(roi.astype(np.float32) * (1 - a) + col * a + 0.5, 0, 255).astype(np.uint8)


def _line(img, p, q, color, thick, aa=True):
    cv2.line(img, tuple(int(round(v * _ONE)) for v in p), tuple(int(round(v * _ONE)) for v in q),
             color, max(1, int(round(thick))), cv2.LINE_AA if aa else cv2.LINE_8, _SHIFT)


def _polyline(img, pts, color, thick, closed=False):
    cv2.polylines(img, [_pts(pts)], closed, color, max(1, int(round(thick))), cv2.LINE_AA, _SHIFT)


def _text(img, s, org, height_px, color, thick=1, font=cv2.FONT_HERSHEY_SIMPLEX, center=False):
    """Put text with cap height ``height_px``; ``org`` bottom-left (or centre with center)."""
    scale = height_px / 22.0  # Hershey simplex cap height is ~22 px at scale 1
    (tw, th), _ = cv2.getTextSize(s, font, scale, thick)
    x, y = org
    if center:
        x, y = x - tw / 2, y + th / 2
    cv2.putText(img, s, (int(round(x)), int(round(y))), font, scale, color, thick, cv2.LINE_AA)
    return tw, th


def text_size(s, height_px, thick=1, font=cv2.FONT_HERSHEY_SIMPLEX):
    (tw, th), _ = cv2.getTextSize(s, font, height_px / 22.0, thick)
    return tw, th


# ------------------------------------------------------------------------------------------
# ISO 7010-like pictograms (simplified, drawn in unit coordinates of the sign square)
# ------------------------------------------------------------------------------------------


def _figure(img, P, s, cx, cy, h, color, run=True):
    """A stick figure of height h (unit coords) centred at (cx, cy)."""
    t = max(1.0, 0.07 * s)
    head = P(cx + (0.05 * h if run else 0), cy - 0.38 * h)
    cv2.circle(img, tuple(int(round(v * _ONE)) for v in head), int(round(0.1 * h * s * _ONE)), color,
               -1, cv2.LINE_AA, _SHIFT)
    hip = (cx - (0.05 * h if run else 0), cy + 0.08 * h)
    neck = (cx + (0.03 * h if run else 0), cy - 0.24 * h)
    _line(img, P(*neck), P(*hip), color, t * 1.4)
    if run:
        _line(img, P(*hip), P(hip[0] + 0.22 * h, hip[1] + 0.18 * h), color, t)
        _line(img, P(hip[0] + 0.22 * h, hip[1] + 0.18 * h), P(hip[0] + 0.2 * h, hip[1] + 0.42 * h), color, t)
        _line(img, P(*hip), P(hip[0] - 0.2 * h, hip[1] + 0.36 * h), color, t)
        _line(img, P(*neck), P(neck[0] + 0.22 * h, neck[1] + 0.12 * h), color, t)
        _line(img, P(*neck), P(neck[0] - 0.2 * h, neck[1] + 0.14 * h), color, t)
    else:
        _line(img, P(*hip), P(hip[0] - 0.1 * h, hip[1] + 0.42 * h), color, t)
        _line(img, P(*hip), P(hip[0] + 0.1 * h, hip[1] + 0.42 * h), color, t)
        _line(img, P(*neck), P(neck[0] - 0.16 * h, neck[1] + 0.26 * h), color, t)
        _line(img, P(*neck), P(neck[0] + 0.16 * h, neck[1] + 0.26 * h), color, t)


def _arrow(img, P, s, p, q, color, t, head=0.35):
    """A solid arrow from p to q (unit coords)."""
    p, q = np.asarray(p, float), np.asarray(q, float)
    d = q - p
    n = np.linalg.norm(d)
    u = d / n
    v = np.array([-u[1], u[0]])
    hl = head * n
    base = q - u * hl
    _line(img, P(*p), P(*base), color, t)
    tri = np.array([P(*q), P(*(base + v * hl * 0.6)), P(*(base - v * hl * 0.6))])
    cv2.fillPoly(img, [_pts(tri)], color, cv2.LINE_AA, _SHIFT)


def draw_sign(img: np.ndarray, code: str, x0: float, y0: float, size: float) -> None:
    """Draw the sign ``code`` on a square of side ``size`` px with top-left (x0, y0)."""
    def P(u, v):
        return (x0 + u * size, y0 + v * size)

    s = size
    green = code.startswith("E")
    bg = SAFETY_GREEN if green else SAFETY_RED
    fill_geom(img, box(x0, y0, x0 + s, y0 + s), bg)
    w = WHITE
    t = max(1.0, 0.07 * s)
    if code in ("E001", "E002"):
        # door frame, running man, arrow (E002 is E001 mirrored)
        m = (lambda u: 1.0 - u) if code == "E002" else (lambda u: u)

        def Q(u, v):
            return P(m(u), v)

        door = [Q(0.58, 0.14), Q(0.88, 0.14), Q(0.88, 0.86), Q(0.58, 0.86)]
        _polyline(img, door, w, t, closed=True)
        _figure(img, Q, s, 0.42, 0.52, 0.6, w, run=True)
        _arrow(img, Q, s, (0.34, 0.2), (0.08, 0.2), w, t * 0.9)
    elif code == "E003":
        fill_geom(img, unary_union([box(*P(0.4, 0.16), *P(0.6, 0.84)), box(*P(0.16, 0.4), *P(0.84, 0.6))]), w)
    elif code == "E007":
        for (a, b) in (((0.13, 0.13), (0.32, 0.32)), ((0.87, 0.13), (0.68, 0.32)),
                       ((0.13, 0.87), (0.32, 0.68)), ((0.87, 0.87), (0.68, 0.68))):
            _arrow(img, P, s, a, b, w, t * 0.9, head=0.45)
        for cx, h in ((0.36, 0.34), (0.5, 0.42), (0.64, 0.34)):
            _figure(img, P, s, cx, 0.56, h, w, run=False)
    elif code == "F001":
        body = box(*P(0.38, 0.34), *P(0.62, 0.88))
        fill_geom(img, body.buffer(0.04 * s, join_style="round"), w)
        fill_geom(img, box(*P(0.45, 0.2), *P(0.55, 0.34)), w)
        _polyline(img, [P(0.55, 0.24), P(0.72, 0.22), P(0.8, 0.34)], w, t)
        fill_geom(img, Polygon([P(0.14, 0.88), P(0.3, 0.88), P(0.3, 0.62), P(0.24, 0.7), P(0.2, 0.56),
                                P(0.15, 0.72)]), w)
    elif code == "F002":
        c = P(0.46, 0.52)
        for r in (0.32, 0.16):
            cv2.circle(img, tuple(int(round(v * _ONE)) for v in c), int(round(r * s * _ONE)), w,
                       max(1, int(round(0.06 * s))), cv2.LINE_AA, _SHIFT)
        cv2.circle(img, tuple(int(round(v * _ONE)) for v in c), int(round(0.05 * s * _ONE)), w, -1,
                   cv2.LINE_AA, _SHIFT)
        _polyline(img, [P(0.46, 0.84), P(0.86, 0.84), P(0.86, 0.6)], w, t)
        fill_geom(img, Polygon([P(0.8, 0.6), P(0.92, 0.6), P(0.88, 0.46), P(0.84, 0.46)]), w)
    elif code == "F005":
        _polyline(img, [P(0.5, 0.14), P(0.86, 0.14), P(0.86, 0.86), P(0.5, 0.86)], w, t)
        cv2.circle(img, tuple(int(round(v * _ONE)) for v in P(0.68, 0.5)), int(round(0.1 * s * _ONE)), w,
                   -1, cv2.LINE_AA, _SHIFT)
        hand = Polygon([P(0.08, 0.62), P(0.46, 0.46), P(0.6, 0.48), P(0.6, 0.56), P(0.44, 0.6),
                        P(0.46, 0.78), P(0.14, 0.84)])
        fill_geom(img, hand, w)
        for a in (-0.5, 0.0, 0.5):
            _line(img, P(0.68 + 0.16 * math.cos(a - 1.57), 0.5 + 0.16 * math.sin(a - 1.57)),
                  P(0.68 + 0.28 * math.cos(a - 1.57), 0.5 + 0.28 * math.sin(a - 1.57)), w, t * 0.8)
    else:
        raise ValueError(f"no pictogram for {code}")


def sign_template(code: str, size_px: int) -> np.ndarray:
    """The project's template of sign ``code``: (size_px, size_px, 3) uint8 BGR."""
    img = np.full((size_px, size_px, 3), 255, np.uint8)
    draw_sign(img, code, -0.5, -0.5, float(size_px))
    return img


# ------------------------------------------------------------------------------------------
# the sheet
# ------------------------------------------------------------------------------------------


def _feature(geom, **props) -> dict:
    return {"type": "Feature", "geometry": mapping(geom), "properties": props}


def _door_swing(d, k, ox, oy) -> tuple[list[LineString], Polygon]:
    """Door leaves and arcs (px polylines) and the swept area (px polygon) of door ``d``."""
    a, b = np.array(d.a) * k + (ox, oy), np.array(d.b) * k + (ox, oy)
    n = np.array(d.swing)
    lines, areas = [], []
    hinges = [(a, b)] if d.leaves == 1 else [(a, (a + b) / 2), (b, (a + b) / 2)]
    for h, e in hinges:
        r = np.linalg.norm(e - h)
        u = (e - h) / r
        tip = h + n * r
        ang = np.linspace(0, math.pi / 2, 16)
        arc = [h + r * (math.cos(t) * u + math.sin(t) * n) for t in ang]
        lines.append(LineString([h, tip]))
        lines.append(LineString(arc))
        areas.append(Polygon([h] + arc))
    return lines, unary_union(areas)


def render_plan(floor: Floor, scale_den: int, rng: np.random.Generator, cfg: RenderConfig,
                title: str = "Building A", floor_name: str = "1st floor",
                yah_tip_m: tuple[float, float] | None = None) -> Rendered:
    """Draw the evacuation plan of ``floor`` at 1:``scale_den``; return image and truth.

    yah_tip_m : where the tip of the "you are here" leader goes, plan frame metres (default: a
    random point on the corridor's centre-line in the middle 40 % of the floor)."""
    mm = cfg.px_per_mm
    W, H = int(round(420 * mm)), int(round(297 * mm))
    img = np.full((H, W, 3), 255, np.uint8)
    k = mm * 1000.0 / scale_den  # px per metre
    ax0, ay0, ax1, ay1 = (v * mm for v in cfg.plan_area_mm)
    bw, bh = floor.length_m * k, floor.depth_m * k
    slack_x = max(0.0, ax1 - ax0 - bw - 2 * cfg.building_margin_mm * mm)
    slack_y = max(0.0, ay1 - ay0 - bh - 2 * cfg.building_margin_mm * mm)
    ox = (ax0 + ax1) / 2 - bw / 2 + float(rng.uniform(-0.25, 0.25)) * slack_x
    oy = (ay0 + ay1) / 2 - bh / 2 + float(rng.uniform(-0.25, 0.25)) * slack_y

    def T(g):  # metres (plan frame) -> pixels
        return affine_transform(g, [k, 0, 0, k, ox, oy])

    feats: list[dict] = []
    outline = T(floor.outline)
    spaces = [(sp, T(sp.polygon)) for sp in floor.spaces]
    # fills: corridor (escape route) green, stair grey with treads
    for sp, g in spaces:
        if sp.space == "corridor":
            fill_geom(img, g, ROUTE_GREEN)
        elif sp.space == "stair":
            fill_geom(img, g, STAIR_GREY)
            x0, y0, x1, y1 = g.bounds
            tread = 0.29 * k
            long_x = (x1 - x0) >= (y1 - y0)
            n = int(((x1 - x0) if long_x else (y1 - y0)) // tread)
            e = 2.0  # treads stop short of the wall faces, so the hatching never thickens a wall
            for i in range(1, n + 1):
                if i * tread > ((x1 - x0) if long_x else (y1 - y0)) - 3.0:  # clear of the far wall
                    break
                if long_x:
                    _line(img, (x0 + i * tread, y0 + e), (x0 + i * tread, (y0 + y1) / 2 - 2), INK, max(1, 0.25 * mm))
                    _line(img, (x1 - i * tread, (y0 + y1) / 2 + 2), (x1 - i * tread, y1 - e), INK, max(1, 0.25 * mm))
                else:
                    _line(img, (x0 + e, y0 + i * tread), (x1 - e, y0 + i * tread), INK, max(1, 0.25 * mm))
            if long_x:  # the dog-leg's middle wall line
                _line(img, (x0 + e, (y0 + y1) / 2), (x1 - 2 * tread, (y0 + y1) / 2), INK, max(1, 0.35 * mm))
    # walls
    walls_px = T(floor.wall_mask_polygon(with_doors=True))
    fill_geom(img, walls_px, INK)
    for i, piece in floor.wall_pieces():
        w = floor.walls[i]
        feats.append(_feature(T(piece), kind="wall", width_px=w.thickness_m * k, exterior=w.exterior))
    # doors
    swept = []
    for d in floor.doors:
        lines, area = _door_swing(d, k, ox, oy)
        for ln in lines:
            _polyline(img, np.asarray(ln.coords), INK, max(1, cfg.door_line_mm * mm))
        swept.append(area)
        feats.append(_feature(T(LineString([d.a, d.b])), kind="door", width_px=d.width_m * k, exit=d.exit))
    swept_u = unary_union(swept)
    # where signs may go: free floor inside, the plan area outside the building
    S = cfg.symbol_mm * mm
    inside = np.zeros((H, W), np.uint8)
    for sp, g in spaces:
        if sp.space != "stair":
            fill_geom(inside, g.buffer(-2.0), 255, aa=False)
    fill_geom(inside, swept_u.buffer(2.0), 0, aa=False)
    outside = np.zeros((H, W), np.uint8)
    fill_geom(outside, box(ax0, ay0, ax1, ay1), 255, aa=False)
    fill_geom(outside, outline.buffer(4 * mm), 0, aa=False)

    placed: list[tuple[str, Polygon]] = []

    def place(code: str, want: tuple[float, float], where: np.ndarray) -> Polygon | None:
        ker = np.ones((int(S) + 3, int(S) + 3), np.uint8)
        ok = cv2.erode(where, ker, borderValue=0)
        ys, xs = np.nonzero(ok)
        if len(xs) == 0:
            log.debug("no room for %s", code)
            return None
        j = int(np.argmin((xs - want[0]) ** 2 + (ys - want[1]) ** 2))
        cx, cy = float(xs[j]), float(ys[j])
        sq = box(cx - S / 2, cy - S / 2, cx + S / 2, cy + S / 2)
        for m in (inside, outside):
            fill_geom(m, sq.buffer(1.5 * mm), 0, aa=False)
        placed.append((code, sq))
        return sq

    yc = (floor.corridor[0] + floor.corridor[1]) / 2 * k + oy
    xl, xr = ox + floor.t_ext_m * k, ox + bw - floor.t_ext_m * k
    # you-are-here: a tip in the corridor, its box outside the building above or below
    tip = (float(rng.uniform(xl + 0.3 * (xr - xl), xl + 0.7 * (xr - xl))), yc)
    if yah_tip_m is not None:  # the draw above is kept, so the other draws stay the same
        tip = (float(yah_tip_m[0]) * k + ox, float(yah_tip_m[1]) * k + oy)
    r_tip = 1.2 * mm
    fill_geom(inside, Point(tip).buffer(r_tip + 2.5 * mm), 0, aa=False)
    above = oy - ay0 > ay1 - (oy + bh)
    yah_w, yah_h = 26 * mm, 11 * mm
    # the box sits 15..35 mm to one side, so that the leader runs obliquely, never along a wall
    side = 1.0 if rng.random() < 0.5 else -1.0
    far = tip[0] + side * 35 * mm
    if not (ax0 + 2 * mm <= far - yah_w / 2 and far + yah_w / 2 <= ax1 - 2 * mm):
        side = -side
    bx = tip[0] + side * float(rng.uniform(15, 35)) * mm - yah_w / 2
    bx = float(np.clip(bx, ax0 + 1 * mm, ax1 - 1 * mm - yah_w))
    space = (oy - ay0) if above else (ay1 - oy - bh)
    gap = float(np.clip(space - yah_h - 1 * mm, 1 * mm, 6 * mm))
    by = (oy - gap - yah_h) if above else (oy + bh + gap)
    yah_box = box(bx, by, bx + yah_w, by + yah_h)
    fill_geom(outside, yah_box.buffer(3 * mm), 0, aa=False)
    start = (bx + yah_w / 2, by + (yah_h if above else 0))
    leader = LineString([start, tip])
    for m in (inside, outside):  # signs keep clear of the leader line
        fill_geom(m, leader.buffer(1.5 * mm), 0, aa=False)
    # signs
    exits = [d for d in floor.doors if d.exit]
    for d in exits:
        ex = (d.a[0] * k + ox)
        inward = 1 if ex < ox + bw / 2 else -1
        place("E001" if inward > 0 else "E002", (ex + inward * 2.2 * S, yc), inside)
        place("F005", (ex + inward * 4.5 * S, yc), inside)
    n_ext = max(2, int(round(floor.length_m / 18.0)))
    for i in range(n_ext):
        x = xl + (i + 0.5) / n_ext * (xr - xl)
        place("F001", (x, yc + rng.uniform(-1, 1) * 4 * mm), inside)
    for _ in range(int(rng.integers(1, 3))):
        place("F002", (float(rng.uniform(xl, xr)), yc), inside)
    rooms = [g for sp, g in spaces if sp.space == "room"]
    g = rooms[int(rng.integers(len(rooms)))]
    place("E003", (g.centroid.x, g.centroid.y), inside)
    d = exits[int(rng.integers(len(exits)))]
    ex = d.a[0] * k + ox
    ap = place("E007", (ex + (-1 if ex < ox + bw / 2 else 1) * 16 * mm, yc), outside)
    if ap is not None:  # the route to the assembly point, green dashes
        q = (ap.centroid.x + (S / 2 + 1.5 * mm) * (1 if ex < ap.centroid.x else -1), ap.centroid.y)
        p0 = np.array([ex + (-1 if ex < ox + bw / 2 else 1) * (floor.t_ext_m * k / 2 + 1.5 * mm), yc])
        seg = np.array(q) - p0
        n = max(1, int(np.linalg.norm(seg) // (3 * mm)))
        for i in range(0, n, 2):
            _line(img, p0 + seg * i / n, p0 + seg * min(i + 1, n) / n, ROUTE_GREEN, 1.0 * mm)
    for code, sq in placed:
        x0, y0, x1, y1 = sq.bounds
        draw_sign(img, code, x0, y0, S)
        cat = CODES[code][0]
        feats.append(_feature(sq.centroid, kind="symbol", category=cat, code=code, score=1.0,
                              bbox=[x0, y0, x1, y1]))
    # room labels (cv2.putText), after the signs: at the free spot nearest the room's centre
    th = 2.0 * mm
    taken = unary_union([swept_u, leader.buffer(1.0 * mm)] + [sq.buffer(1.0 * mm) for _, sq in placed])
    for sp, g in spaces:
        if sp.space == "corridor":
            continue
        x0, y0, x1, y1 = (int(v) for v in g.bounds)
        free = np.zeros((y1 - y0 + 1, x1 - x0 + 1), np.uint8)
        fill_geom(free, affine_transform(g.buffer(-1.5), [1, 0, 0, 1, -x0, -y0]), 255, aa=False)
        fill_geom(free, affine_transform(taken, [1, 0, 0, 1, -x0, -y0]), 0, aa=False)
        c = g.centroid if g.centroid.within(g) else g.representative_point()
        for text in (sp.label, sp.label.split()[0]):
            tw, tth = text_size(text, th)
            ok = cv2.erode(free, np.ones((tth + 6, tw + 4), np.uint8), borderValue=0)
            ys, xs = np.nonzero(ok)
            if len(xs):
                k_ = int(np.argmin((xs + x0 - c.x) ** 2 + (ys + y0 - c.y) ** 2))
                _text(img, text, (xs[k_] + x0, ys[k_] + y0), th, INK, center=True)
                break
        else:
            log.debug("no room for the label of %s", sp.label)
    # escape arrows along the corridor, towards the nearer exit
    blocked = unary_union([sq.buffer(2 * mm) for _, sq in placed] + [Point(tip).buffer(r_tip + 2 * mm),
                                                                   leader.buffer(1.0 * mm)])
    cw = (floor.corridor[1] - floor.corridor[0]) * k
    al = min(9 * mm, 1.6 * cw)
    x = xl + 0.08 * (xr - xl)
    while x < xr - 0.05 * (xr - xl):
        sgn = -1 if x < (xl + xr) / 2 else 1
        a_geom = box(x - al / 2, yc - cw * 0.3, x + al / 2, yc + cw * 0.3)
        if not a_geom.intersects(blocked) and abs(x - (xl + xr) / 2) > al:
            p, q = (x - sgn * al / 2, yc), (x + sgn * al / 2, yc)
            _arrow(img, lambda u, v: (u, v), 1.0, p, q, WHITE, max(1.0, min(0.3 * cw, 0.22 * al)), head=0.45)
            x += 22 * mm
        else:
            x += 2 * mm
    # you-are-here marker (drawn last, on top)
    fill_geom(img, yah_box, YAH_BLUE)
    _text(img, "YOU ARE", (bx + yah_w / 2, by + yah_h * 0.3), 2.4 * mm, WHITE, 2, center=True)
    _text(img, "HERE", (bx + yah_w / 2, by + yah_h * 0.72), 2.4 * mm, WHITE, 2, center=True)
    _line(img, start, tip, YAH_BLUE, max(1, 0.5 * mm))
    cv2.circle(img, tuple(int(round(v * _ONE)) for v in tip), int(round(r_tip * _ONE)), YAH_BLUE, -1,
               cv2.LINE_AA, _SHIFT)
    feats.append(_feature(Point(tip), kind="symbol", category="you_are_here", code=None, score=1.0,
                          bbox=list(yah_box.bounds)))
    for sp, g in spaces:
        feats.append(_feature(g, kind="room", space=sp.space, area_px=g.area, label=sp.label))
    feats.append(_feature(outline, kind="outline"))
    layout = {"sheet": [0, 0, W - 1, H - 1], "plan_area": [ax0, ay0, ax1, ay1]}
    layout.update(_furniture(img, mm, sorted({c for c, _ in placed}), title, floor_name, scale_den, k, rng))
    return Rendered(img, feats, k, (ox, oy), scale_den, layout)


def _furniture(img, mm, codes, title, floor_name, scale_den, k, rng) -> dict:
    """Frame, title band, legend, instruction panels, title block. Returns their boxes (px)."""
    H, W = img.shape[:2]
    out = {}
    _polyline(img, [(4 * mm, 4 * mm), (W - 4 * mm, 4 * mm), (W - 4 * mm, H - 4 * mm), (4 * mm, H - 4 * mm)],
              INK, 0.5 * mm, closed=True)
    fill_geom(img, box(6 * mm, 6 * mm, W - 6 * mm, 24 * mm), SAFETY_GREEN)
    _text(img, "ESCAPE AND RESCUE PLAN", (W / 2, 15 * mm), 7 * mm, WHITE, 4, cv2.FONT_HERSHEY_DUPLEX, center=True)
    out["title"] = [6 * mm, 6 * mm, W - 6 * mm, 24 * mm]
    # legend
    x0, y0, x1 = 316 * mm, 30 * mm, 414 * mm
    S = 6.0 * mm
    rows = [("sign", c, f"{c}  {CODES[c][1]}") for c in codes] + [("route", None, "Escape route"),
                                                                  ("yah", None, "You are here")]
    y1 = y0 + 10 * mm + len(rows) * (S + 2.5 * mm) + 2 * mm
    _polyline(img, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)], INK, 0.35 * mm, closed=True)
    fill_geom(img, box(x0, y0, x1, y0 + 8 * mm), (90, 90, 90))
    _text(img, "LEGEND", ((x0 + x1) / 2, y0 + 4 * mm), 3.5 * mm, WHITE, 2, center=True)
    y = y0 + 10 * mm
    for kind, code, label in rows:
        if kind == "sign":
            draw_sign(img, code, x0 + 4 * mm, y, S)
        elif kind == "route":
            fill_geom(img, box(x0 + 4 * mm, y + S * 0.25, x0 + 4 * mm + S, y + S * 0.75), ROUTE_GREEN)
        else:
            fill_geom(img, box(x0 + 4 * mm, y + S * 0.15, x0 + 4 * mm + S, y + S * 0.85), YAH_BLUE)
        _text(img, label, (x0 + 6 * mm + S, y + S * 0.7), 2.4 * mm, INK, 1)
        y += S + 2.5 * mm
    out["legend"] = [x0, y0, x1, y1]
    # instruction panels
    py = y1 + 5 * mm
    for head, colour, lines in (
            ("IN CASE OF FIRE", SAFETY_RED, ["Keep calm", "Raise the alarm: call 112",
                                             "Use the fire alarm call point", "Fight the fire if safe"]),
            ("EVACUATION", SAFETY_GREEN, ["Leave by the marked routes", "Do not use the lifts",
                                          "Help others", "Go to the assembly point"])):
        ph = 8 * mm + len(lines) * 5.5 * mm + 2 * mm
        if py + ph > 246 * mm:
            break
        _polyline(img, [(x0, py), (x1, py), (x1, py + ph), (x0, py + ph)], colour, 0.5 * mm, closed=True)
        fill_geom(img, box(x0, py, x1, py + 7 * mm), colour)
        _text(img, head, ((x0 + x1) / 2, py + 3.5 * mm), 3.2 * mm, WHITE, 2, center=True)
        for i, s in enumerate(lines):
            _text(img, s, (x0 + 4 * mm, py + 12.5 * mm + i * 5.5 * mm), 2.4 * mm, INK, 1)
        out["instructions_" + head.split()[0].lower()] = [x0, py, x1, py + ph]
        py += ph + 4 * mm
    # title block with scale bar
    tx0, ty0, tx1, ty1 = 12 * mm, 252 * mm, 414 * mm, 290 * mm
    _polyline(img, [(tx0, ty0), (tx1, ty0), (tx1, ty1), (tx0, ty1)], INK, 0.35 * mm, closed=True)
    _text(img, title, (tx0 + 4 * mm, ty0 + 11 * mm), 5 * mm, INK, 3, cv2.FONT_HERSHEY_DUPLEX)
    _text(img, f"{int(rng.integers(1, 99))} Example Street, {int(rng.integers(10000, 99999))} Stuttgart",
          (tx0 + 4 * mm, ty0 + 20 * mm), 2.6 * mm, INK, 1)
    _text(img, floor_name, (tx0 + 4 * mm, ty0 + 31 * mm), 4 * mm, INK, 2, cv2.FONT_HERSHEY_DUPLEX)
    _text(img, f"Scale 1:{scale_den}", (tx0 + 160 * mm, ty0 + 11 * mm), 3 * mm, INK, 2)
    bar_m = 10
    bl = bar_m * k
    bx, byy = tx0 + 160 * mm, ty0 + 22 * mm
    for i in range(5):
        r = box(bx + i * bl / 5, byy, bx + (i + 1) * bl / 5, byy + 2 * mm)
        fill_geom(img, r, INK if i % 2 == 0 else WHITE)
    _polyline(img, [(bx, byy), (bx + bl, byy), (bx + bl, byy + 2 * mm), (bx, byy + 2 * mm)], INK, 1, closed=True)
    _text(img, "0", (bx - 1 * mm, byy + 7 * mm), 2 * mm, INK)
    _text(img, f"{bar_m} m", (bx + bl - 2 * mm, byy + 7 * mm), 2 * mm, INK)
    _text(img, f"Plan no. {int(rng.integers(1000, 9999))}-{int(rng.integers(10, 99))}   ISO 23601",
          (tx0 + 290 * mm, ty0 + 31 * mm), 2.4 * mm, INK, 1)
    out["title_block"] = [tx0, ty0, tx1, ty1]
    return out


# ------------------------------------------------------------------------------------------
# the photo
# ------------------------------------------------------------------------------------------


def photo_homography(sheet_wh: tuple[int, int], rng: np.random.Generator, cfg: PhotoConfig) -> np.ndarray:
    """Homography (3, 3) float64 from sheet pixels to photo pixels: the sheet scaled to fill
    ``cfg.fill`` of the width, rotated, its corners displaced for the perspective."""
    w, h = sheet_wh
    f = float(rng.uniform(*cfg.fill)) * cfg.width / w
    f = min(f, 0.92 * cfg.height / h)
    a = math.radians(float(rng.uniform(-cfg.rotation_deg, cfg.rotation_deg)))
    R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    src = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]], np.float64)
    c = np.array([w / 2, h / 2])
    centre = np.array([cfg.width / 2, cfg.height / 2]) + rng.uniform(-0.03, 0.03, 2) * cfg.width
    dst = (src - c) @ R.T * f + centre
    # a keystone (the camera below/above and beside the sheet) plus random corner jitter
    kx, ky = rng.uniform(-1, 1, 2) * cfg.perspective * cfg.width
    dst[0, 0] += kx
    dst[1, 0] -= kx
    dst[0, 1] += ky
    dst[3, 1] -= ky
    dst += rng.uniform(-0.4, 0.4, (4, 2)) * cfg.perspective * cfg.width
    # keep the whole sheet (and its frame) in the picture: shrink about the centre if needed
    m = 0.04 * min(cfg.width, cfg.height)
    lo, hi = dst.min(axis=0), dst.max(axis=0)
    need = max((hi[0] - lo[0]) / (cfg.width - 2 * m), (hi[1] - lo[1]) / (cfg.height - 2 * m), 1.0)
    dst = (dst - (lo + hi) / 2) / need + np.array([cfg.width / 2, cfg.height / 2]) \
        + np.clip(centre - np.array([cfg.width / 2, cfg.height / 2]), -m / 2, m / 2)
    return cv2.getPerspectiveTransform(src.astype(np.float32), dst.astype(np.float32)).astype(np.float64)


def photograph(sheet: np.ndarray, rng: np.random.Generator, cfg: PhotoConfig) -> tuple[np.ndarray, np.ndarray, dict]:
    """A simulated phone photo of ``sheet`` (H, W, 3) uint8 in an aluminium frame on a wall.

    Returns (photo (cfg.height, cfg.width, 3) uint8 BGR before JPEG, H (3, 3) float64 sheet ->
    photo pixels, the drawn effect parameters)."""
    h, w = sheet.shape[:2]
    fr = int(round(0.018 * w))  # frame width
    board = cv2.copyMakeBorder(sheet, fr, fr, fr, fr, cv2.BORDER_CONSTANT, value=(200, 200, 198))
    cv2.rectangle(board, (0, 0), (board.shape[1] - 1, board.shape[0] - 1), (150, 150, 150), max(2, fr // 6))
    cv2.rectangle(board, (fr - 2, fr - 2), (fr + w + 1, fr + h + 1), (120, 120, 120), 2)
    Hs = photo_homography((w, h), rng, cfg)
    Tb = np.array([[1, 0, -fr], [0, 1, -fr], [0, 0, 1]], np.float64)  # board px -> sheet px
    Hb = Hs @ Tb
    W, Hh = cfg.width, cfg.height
    # wall: a beige-grey with a soft gradient and mottling, built small and enlarged
    grey = float(rng.uniform(150.0, 205.0))
    warm = float(rng.uniform(0.0, 12.0))
    base = np.array([grey - warm, grey - warm / 3, grey + warm / 2])  # BGR: neutral to warm
    small = np.empty((30, 40, 3), np.float32)
    yy, xx = np.mgrid[0:30, 0:40] / 40.0
    g = (1 + 0.15 * (xx - 0.5) * rng.uniform(-1, 1) + 0.15 * (yy - 0.5) * rng.uniform(-1, 1))
    mottle = rng.normal(0, 3, (30, 40))
    for c in range(3):
        small[..., c] = base[c] * g + mottle
    wall = cv2.resize(np.clip(small, 0, 255).astype(np.uint8), (W, Hh), interpolation=cv2.INTER_CUBIC)
    photo = cv2.warpPerspective(board, Hb, (W, Hh), dst=wall, flags=cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_TRANSPARENT)
    # uneven light: a planar ramp times a vignette, plus a glare spot (built at 1/16 size)
    sw, sh = W // 16, Hh // 16
    yy, xx = np.mgrid[0:sh, 0:sw].astype(np.float32)
    xx, yy = xx / sw - 0.5, yy / sh - 0.5
    lo = float(rng.uniform(*cfg.light_min))
    ang = rng.uniform(0, 2 * math.pi)
    ramp = (xx * math.cos(ang) + yy * math.sin(ang)) / 0.71  # -1..1
    light = 1.0 - (1.0 - lo) * (0.5 - 0.5 * ramp) - 0.12 * (xx ** 2 + yy ** 2)
    gx, gy = rng.uniform(-0.3, 0.3, 2)
    gs = float(rng.uniform(0.05, 0.12))
    glare_amp = float(rng.uniform(*cfg.glare))
    glare = glare_amp * np.exp(-((xx - gx) ** 2 + (yy - gy) ** 2 * (Hh / W) ** 2) / (2 * gs ** 2))
    light = cv2.resize(light.astype(np.float32), (W, Hh), interpolation=cv2.INTER_LINEAR)
    glare = cv2.resize(glare.astype(np.float32), (W, Hh), interpolation=cv2.INTER_LINEAR)
    sigma = float(rng.uniform(*cfg.blur_sigma_px))
    photo = cv2.GaussianBlur(photo, (0, 0), sigma)
    ns = float(rng.uniform(*cfg.noise_sigma))
    offset = rng.standard_normal((Hh, W), dtype=np.float32)  # luminance noise, plus the glare
    offset *= ns
    offset += glare
    out = photo.astype(np.float32)
    out *= light[..., None]
    out += offset[..., None]
    np.clip(out, 0, 255, out=out)
    params = {"fill_frame_px": fr, "blur_sigma_px": sigma, "noise_sigma": ns, "light_min": lo,
              "glare_peak": glare_amp, "glare_centre_px": [(gx + 0.5) * W, (gy + 0.5) * Hh],
              "jpeg_quality": int(rng.integers(cfg.jpeg_quality[0], cfg.jpeg_quality[1] + 1))}
    return out.astype(np.uint8), Hs, params


def apply_h(Hm: np.ndarray, xy) -> np.ndarray:
    """Map points (N, 2) through the homography ``Hm`` (3, 3)."""
    p = np.asarray(xy, np.float64).reshape(-1, 2)
    q = np.c_[p, np.ones(len(p))] @ Hm.T
    return q[:, :2] / q[:, 2:3]


def local_scale(Hm: np.ndarray, xy) -> float:
    """sqrt(|det J|) of the homography at point ``xy``: the local linear magnification."""
    x, y = float(xy[0]), float(xy[1])
    e = 0.5
    p = apply_h(Hm, [(x - e, y), (x + e, y), (x, y - e), (x, y + e)])
    J = np.c_[(p[1] - p[0]) / (2 * e), (p[3] - p[2]) / (2 * e)]
    return math.sqrt(abs(np.linalg.det(J)))


def warp_features(features: list[dict], Hm: np.ndarray) -> list[dict]:
    """Map truth features through ``Hm``: geometry, bbox (bounds of the warped box), width_px
    (times the local scale at the element's centre) and area_px (recomputed)."""
    out = []
    for f in features:
        g = shape(f["geometry"])
        g2 = shapely.transform(g, lambda c: apply_h(Hm, c))
        p = dict(f["properties"])
        if "bbox" in p:
            x0, y0, x1, y1 = p["bbox"]
            q = apply_h(Hm, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
            p["bbox"] = [float(q[:, 0].min()), float(q[:, 1].min()), float(q[:, 0].max()), float(q[:, 1].max())]
        if "width_px" in p:
            c = g.centroid
            p["width_px"] = float(p["width_px"] * local_scale(Hm, (c.x, c.y)))
        if "area_px" in p:
            p["area_px"] = float(g2.area)
        out.append({"type": "Feature", "geometry": mapping(g2), "properties": p})
    return out
