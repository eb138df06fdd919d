"""A footfall route through a generated floor (:mod:`indoormap.sim.floorplan`), over two storeys.

The building is one generated :class:`~indoormap.sim.floorplan.Floor` stacked twice (the same
walls, doors and stair cell on every storey). The route of the instrumented (right) foot:

* starts standing on the corridor's centre-line of floor 0 (the "you are here" spot);
* walks the corridor and visits rooms: a rounded right-angle corner into the door (the walking
  line crosses the door gap perpendicularly, through its middle), a small round inside the room
  (a rectangle kept >= 0.5 m from the wall faces), out through the same door and on along the
  corridor, either way; three of the rounds (two rooms on floor 0, one on floor 1, all different
  cells) pass the room's centre (>= 1.2 m from the walls) and stop there for ``capture_s``;
* enters the stair cell and climbs a dog-leg ("U") staircase laid out in it: a short flight
  (40 % of the risers, from the door side inwards), a landing against the far wall with a half
  turn, and the long flight back towards the corridor beside the first one; risers divide the
  storey evenly (~0.17 m), treads 0.29 m (:meth:`indoormap.sim.building._Builder.flight`);
* on floor 1 it leaves the stair cell with an S-bend (kept clear of the stairwell over the first
  flight), visits rooms, comes back and descends the same stairs, and ends on floor 0 with a
  straight corridor leg.

Corners are rounded (radius 0.5..0.8 m); footfalls are spaced along the walking line at the
stride, shorter in turns (:meth:`indoormap.sim.building._Builder.walk`). Frames: the plan frame
of the floor (m, x right, y down) is mapped to ENU (x east, y north, z up, origin at the first
footfall's heel) with the plan's x axis at ``building_azimuth_deg`` clockwise from grid north,
as :func:`indoormap.sim.plan.plan_to_crs_matrix` does (a reflection, since y is down): with
``plan_to_local`` (3, 3), ``local = plan_to_local @ (x, y, 1)``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
from shapely.affinity import affine_transform
from shapely.geometry import LineString, Point

from ..errors import InputError
from .building import Route, RouteParams, _arc, _Builder, _line, _sample, _Turtle, _with_stride
from .floorplan import Floor, generate_floor
from .gait import stride_for_speed

log = logging.getLogger(__name__)

MIN_LENGTH_M = 60.0  # shortest walk accepted (tests); the session's default is 420 m
STAIR_FLIGHT_GAP_M = 1.2  # walking lines of the dog-leg's two flights (building.py's flight width)
LANDING_DEPTH_M = 1.35  # landing edge to the far wall face
S_BEND_R_M = 0.5


@dataclass(frozen=True)
class IndoorRouteParams:
    """What the indoor route is asked for. Lengths in metres, durations in seconds."""

    length_m: float = 420.0  # total horizontal length (sum of the footfall-to-footfall strides), at least
    floor_height_m: float = 3.0
    stride_m: float = stride_for_speed(1.3)
    corner_radius_m: tuple[float, float] = (0.5, 0.8)  # corridor corners (room rounds: 0.5..0.8 as fits)
    captures: int = 3  # capture stops (2 rooms on floor 0, 1 on floor 1)
    capture_s: float = 5.0  # standing time at each capture stop
    start_still_s: tuple[float, float] = (2.5, 4.0)
    end_still_s: tuple[float, float] = (3.0, 4.0)
    toe_out_deg: tuple[float, float] = (2.0, 7.0)
    stride_jitter: float = 0.03
    wall_clearance_m: float = 0.5  # room rounds: walking line to the wall faces
    capture_clearance_m: float = 1.2  # capture stops: stand point to the wall faces

    def check(self) -> None:
        if not (math.isfinite(self.length_m) and MIN_LENGTH_M <= self.length_m <= 5000.0):
            raise InputError(f"walk length {self.length_m} m is outside {MIN_LENGTH_M:g}..5000 m")
        if not (math.isfinite(self.floor_height_m) and 2.5 <= self.floor_height_m <= 4.5):
            raise InputError(f"floor height {self.floor_height_m} m is outside 2.5..4.5 m")
        if not (0 <= int(self.captures) <= 3) or int(self.captures) != self.captures:
            raise InputError(f"captures {self.captures!r} must be an integer in 0..3")
        if not (math.isfinite(self.capture_s) and 2.0 <= self.capture_s <= 600.0):
            raise InputError(f"capture pause {self.capture_s} s is outside 2..600 s")
        if not (0.8 <= self.stride_m <= 2.0):
            raise InputError(f"stride {self.stride_m} m is outside 0.8..2 m")


@dataclass(frozen=True)
class IndoorRoute:
    """The route and how it sits in the building.

    route : the footfalls (ENU = the session's local frame, heel[0] = 0)
    plan_to_local : (3, 3) plan metres -> local xy
    start_plan_m : the first heel in the plan frame (the "you are here" spot)
    captures : dicts ``footfall, space_index, level, label, stand_xy (local), heading_rad,
        pause_s, stand_plan_m``
    stair_index : index of the stair space in ``floor.spaces``
    walking_line : tuple of (K, 3) arrays, the rounded walking line (local xy, z of the level)
        of each level piece (the stair flights are footfalls only)
    visits : (level, space index) of every room round, in order
    """

    route: Route
    plan_to_local: np.ndarray
    start_plan_m: tuple[float, float]
    captures: tuple
    stair_index: int
    walking_line: tuple
    visits: tuple = field(default=())


# --------------------------------------------------------------------------------------------
# the floor's cells
# --------------------------------------------------------------------------------------------


@dataclass
class _Cell:
    index: int  # space index
    space: str
    label: str
    fx0: float
    fy0: float
    fx1: float
    fy1: float
    xd: float  # door centre x
    door_w: float
    vy: float  # inward direction (plan y): -1 for the band above the corridor, +1 below
    e: float  # lateral direction (plan x) away from the cross wall the door is near

    @property
    def face(self) -> float:  # corridor-side wall face (plan y)
        return self.fy1 if self.vy < 0 else self.fy0

    @property
    def depth(self) -> float:
        return self.fy1 - self.fy0

    @property
    def width(self) -> float:
        return self.fx1 - self.fx0

    def P(self, x: float, d: float) -> tuple[float, float]:
        """Plan point at lateral x and depth d (from the corridor-side wall face, inwards)."""
        return (float(x), float(self.face + self.vy * d))

    def far_x(self, margin: float) -> float:
        return self.fx1 - margin if self.e > 0 else self.fx0 + margin

    @property
    def xc(self) -> float:
        return 0.5 * (self.fx0 + self.fx1)


def _cells(floor: Floor) -> list[_Cell]:
    cy0, cy1 = floor.corridor
    out = []
    for i, sp in enumerate(floor.spaces):
        if sp.space not in ("room", "stair") or sp.polygon is None:
            continue
        x0, y0, x1, y1 = sp.polygon.bounds
        vy = -1.0 if y1 <= cy0 + 1e-6 else 1.0
        doors = [d for d in floor.doors if not d.exit and x0 - 1e-6 <= 0.5 * (d.a[0] + d.b[0]) <= x1 + 1e-6
                 and abs(d.a[1] - (cy0 if vy < 0 else cy1)) < floor.t_int_m]
        if len(doors) != 1:
            continue
        d = doors[0]
        xd = 0.5 * (d.a[0] + d.b[0])
        e = 1.0 if xd - x0 < x1 - xd else -1.0
        out.append(_Cell(i, sp.space, sp.label, x0, y0, x1, y1, xd, d.width_m, vy, e))
    return out


def _round_plan(c: _Cell, r: float, capture: bool, p: IndoorRouteParams):
    """Waypoints (plan) of a room round, after the corridor corner: C1, C2, [S], C3, C4; the
    index of the stand point S in that list (or None); the round's radius. None if it does not fit."""
    m = p.wall_clearance_m
    d1 = max(1.0, r + 0.3)
    d2 = c.depth - m - 0.1
    xa = c.xd
    if capture:
        q = p.capture_clearance_m + 0.05
        xb, dm = c.xc, 0.5 * c.depth
        if min(c.xc - c.fx0, c.fx1 - c.xc, dm, c.depth - dm) < q:
            return None
        if abs(xb - xa) < 2 * r + 0.1 or dm - d1 < r + 0.05 or d2 - dm < r + 0.05:
            return None
        return [c.P(xa, d1), c.P(xb, d1), c.P(xb, dm), c.P(xb, d2), c.P(xa, d2)], 2, r
    xb = c.far_x(m + 0.1)
    if (xb - xa) * c.e < 2 * r + 0.1 or d2 - d1 < 2 * r + 0.1:
        return None
    if min(xa - c.fx0, c.fx1 - xa) < m:
        return None
    return [c.P(xa, d1), c.P(xb, d1), c.P(xb, d2), c.P(xa, d2)], None, r


def _half_riser_footfall(n: int, n1: int) -> bool:
    """Whether a footfall lands on riser n/2 going up or down a dog-leg of ``n1`` + ``n - n1``
    risers climbed two per stride (the last stride of an odd flight climbs one)."""
    if n % 2:
        return False
    up = set(range(2, n1, 2)) | {n1} | set(range(n1 + 2, n, 2)) | {n}
    down = set(range(n - 2, n1, -2)) | {n1} | set(range(n1 - 2, 0, -2)) | {0}
    return n // 2 in up | down


def _stair_layout(c: _Cell, n: int, tread: float) -> dict | None:
    """The dog-leg in stair cell ``c``: depths of its parts, or None when it does not fit.

    The first flight has about 40 % of the risers, the count chosen so that no footfall of the
    instrumented foot (two risers per stride) lands on the half-storey riser: there the floor
    index ``floor(z / H + 1/2)`` would be a coin flip between the two floors."""
    n1 = int(min(max(round(0.4 * n), 2), n - 2))
    for cand in (n1, n1 + 1, n1 - 1):
        if 2 <= cand <= n - 2 and not _half_riser_footfall(n, cand):
            n1 = cand
            break
    n2 = n - n1
    edge = c.depth - LANDING_DEPTH_M
    d0 = edge - (n1 - 1) * tread  # first riser of the lower flight
    top2 = edge - (n2 - 1) * tread  # top nosing of the upper flight (floor 1)
    d_s = top2 - 0.3 - S_BEND_R_M - 0.05  # the S-bend on floor 1, clear of both flights
    xa, xb = c.xd, c.xd + c.e * STAIR_FLIGHT_GAP_M
    ok = (d_s >= S_BEND_R_M + 0.3 and d0 - 0.45 >= 0.6 and c.door_w >= 0.8
          and min(xa - c.fx0, c.fx1 - xa) >= 0.6 and min(xb - c.fx0, c.fx1 - xb) >= 0.55)
    if not ok:
        return None
    return {"n1": n1, "n2": n2, "edge": edge, "d0": d0, "top2": top2, "d_s": d_s, "xa": xa, "xb": xb}


def _analyse(floor: Floor, p: IndoorRouteParams) -> dict | None:
    cells = _cells(floor)
    stairs = [c for c in cells if c.space == "stair"]
    if len(stairs) != 1:
        return None
    n = max(2, int(round(p.floor_height_m / 0.17)))
    lay = _stair_layout(stairs[0], n, 0.29)
    if lay is None:
        return None
    rooms = [c for c in cells if c.space == "room"]
    visitable = [c for c in rooms if _round_plan(c, 0.5, False, p) is not None]
    capt = [c for c in rooms if _round_plan(c, 0.5, True, p) is not None]
    if len(capt) < 3 or len(visitable) < 6:
        return None
    return {"stair": stairs[0], "layout": lay, "rooms": visitable, "capture_rooms": capt, "n_risers": n}


def generate_session_floor(rng: np.random.Generator, t_ext_m: float, t_int_m: float, length_m: float,
                           depth_m: float, params: IndoorRouteParams | None = None,
                           attempts: int = 60) -> Floor:
    """A floor on which the session route fits: a dog-leg in the stair cell, three rooms for
    the capture stops, six rooms for rounds. Floors are drawn (each from ``rng``) until one
    fits; RuntimeError after ``attempts``."""
    p = params or IndoorRouteParams()
    for _ in range(attempts):
        fl = generate_floor(rng, t_ext_m, t_int_m, length_m, depth_m)
        if _analyse(fl, p) is not None:
            return fl
    raise RuntimeError(f"no floor of {length_m} x {depth_m} m fits the session route in {attempts} draws")


# --------------------------------------------------------------------------------------------
# walking lines
# --------------------------------------------------------------------------------------------


def _B(pt) -> np.ndarray:
    """Plan (x, y down) -> building frame (x, y up): a proper frame for the turtle primitives."""
    return np.array([float(pt[0]), -float(pt[1])])


def _chain(points, radii) -> list[tuple[dict, str]]:
    """Line and arc primitives (building frame) of the polyline ``points`` (plan) with the
    interior vertices rounded by ``radii`` (one per vertex; collinear vertices get none)."""
    P = [_B(q) for q in points]
    keep = [P[0]]
    rk = [0.0]
    for q, r in zip(P[1:], list(radii[1:]) + [0.0]):
        if np.hypot(*(q - keep[-1])) > 1e-9:
            keep.append(q)
            rk.append(r)
    P = keep
    if len(P) < 2:
        return []
    dirs = [(P[i + 1] - P[i]) / np.hypot(*(P[i + 1] - P[i])) for i in range(len(P) - 1)]
    out: list[tuple[dict, str]] = []
    cur = P[0]
    for i in range(1, len(P) - 1):
        u0, u1 = dirs[i - 1], dirs[i]
        th = math.atan2(u0[0] * u1[1] - u0[1] * u1[0], float(np.dot(u0, u1)))
        if abs(th) < 1e-9:
            continue
        if abs(th) > math.radians(170):
            raise RuntimeError(f"route: a {math.degrees(th):.0f} deg turn cannot be rounded")
        r = rk[i]
        tl = r * math.tan(abs(th) / 2)
        p_in = P[i] - u0 * tl
        L = float(np.dot(p_in - cur, u0))
        if L < -1e-6:
            raise RuntimeError(f"route: corner at {P[i]} overlaps the previous one by {-L:.3f} m")
        h0 = math.atan2(u0[1], u0[0])
        if L > 1e-6:
            out.append((_line(_Turtle(float(cur[0]), float(cur[1]), h0), L), "corridor"))
        out.append((_arc(_Turtle(float(p_in[0]), float(p_in[1]), h0), r, th), "corner"))
        cur = P[i] + u1 * tl
    L = float(np.dot(P[-1] - cur, dirs[-1]))
    if L < -1e-6:
        raise RuntimeError(f"route: the last corner overlaps the end by {-L:.3f} m")
    if L > 1e-6:
        h = math.atan2(dirs[-1][1], dirs[-1][0])
        out.append((_line(_Turtle(float(cur[0]), float(cur[1]), h), L), "corridor"))
    return out


def _length(pts) -> float:
    a = np.asarray(pts, float)
    return float(np.sum(np.hypot(*np.diff(a, axis=0).T)))


# --------------------------------------------------------------------------------------------
# the generator
# --------------------------------------------------------------------------------------------


def indoor_route(floor: Floor, rng: np.random.Generator, building_azimuth_deg: float,
                 params: IndoorRouteParams | None = None, labels: dict | None = None) -> IndoorRoute:
    """The session route through ``floor`` (stacked twice), deterministic for ``rng``.

    building_azimuth_deg : the plan's x axis, clockwise from grid north; labels : optional
    ``{level: [label per space]}`` for the capture records (default: the floor's labels).
    The length is steered to ``params.length_m`` .. ~1.08 x that (at least the length asked
    for). Raises InputError for bad parameters, RuntimeError if the floor does not fit
    (use :func:`generate_session_floor`).
    """
    p = params or IndoorRouteParams()
    p.check()
    info = _analyse(floor, p)
    if info is None:
        raise RuntimeError("the floor does not fit the session route (use generate_session_floor)")
    base = int(rng.integers(0, 2 ** 62))
    scale = 1.0
    best = None
    for attempt in range(10):
        sub = np.random.default_rng([base, attempt])
        ir = _build(floor, info, sub, float(building_azimuth_deg), p, scale, labels)
        got = ir.route.horizontal_length_m
        if got >= p.length_m and (best is None or got < best.route.horizontal_length_m):
            best = ir
        if p.length_m <= got <= 1.08 * p.length_m:
            break
        scale *= (1.03 * p.length_m / got) ** (0.9 if got < p.length_m else 1.0)
    if best is None:
        raise RuntimeError(f"route: could not reach {p.length_m} m")
    r = best.route
    log.info("indoor route: %d footfalls, %.1f m horizontal, %d flights, %d room rounds", r.n,
             r.horizontal_length_m, len(r.flights), len(best.visits))
    return best


def _build(floor: Floor, info: dict, rng: np.random.Generator, az: float, p: IndoorRouteParams,
           scale: float, labels: dict | None) -> IndoorRoute:
    st: _Cell = info["stair"]
    lay = info["layout"]
    rooms: list[_Cell] = info["rooms"]
    cy0, cy1 = floor.corridor
    yc = 0.5 * (cy0 + cy1)
    wc = cy1 - cy0
    r_hi = min(p.corner_radius_m[1], wc / 2 - 0.15)
    r_lo = min(p.corner_radius_m[0], r_hi)
    xmin, xmax = floor.t_ext_m + 1.2, floor.length_m - floor.t_ext_m - 1.2

    def rc() -> float:
        return float(rng.uniform(r_lo, r_hi))

    # capture rooms: three different cells (two for floor 0, one for floor 1)
    capt = list(info["capture_rooms"])
    order = list(rng.permutation(len(capt)))
    if p.length_m < 300.0:  # a short walk: the capture rooms nearest the stairs
        order.sort(key=lambda i: abs(capt[i].xd - st.xd))
    cap_cells = [capt[i] for i in order[:3]]
    # level length to distribute over the three level sections
    stairs_len = 2 * ((lay["n1"] - 1) * 0.29 + (lay["n2"] - 1) * 0.29 + 2.0)
    level_total = max(p.length_m * scale - stairs_len, 30.0)
    budgets = level_total * np.array([0.4, 0.35, 0.25])
    visits: list[tuple[int, int]] = []

    # start: corridor centre-line, the middle 40 % of the floor, facing the longer side
    L = floor.length_m
    x_s = float(rng.uniform(0.3 * L, 0.7 * L))
    start = (x_s, yc)
    gap = 2 * r_hi + 0.4

    def round_len(c: _Cell, capture: bool) -> float:
        wp, _, _ = _round_plan(c, 0.5, capture, p)
        d = abs(yc - c.face)
        return 2 * d + _length(wp + [wp[0]])

    def section(sec: int, x: float, sigma: float, budget: float, caps: list[_Cell], target_x: float | None,
                level: int, pts: list, radii: list) -> float:
        """Room rounds along the corridor from the corner/point at x; appends waypoints (the
        corridor corners and the rounds) to pts/radii; ends at a corridor corner from which
        target_x is at least ``gap`` away (or, for None, anywhere). Returns the x reached."""
        used = 0.0
        caps = list(caps)
        last = None
        n_caps0 = len(caps)
        guard = 0
        while guard < 200:
            guard += 1
            done = used >= budget and not caps
            if done and (target_x is None or abs(target_x - x) >= gap):
                break
            want_cap = caps and (used + round_len(caps[0], True) + abs(caps[0].xd - x)
                                 >= budget * (n_caps0 - len(caps) + 1.0) / (n_caps0 + 0.5))
            if want_cap and abs(caps[0].xd - x) >= gap and caps[0] is not last:
                c, capture = caps.pop(0), True
            else:
                ahead = [c for c in rooms if (c.xd - x) * sigma >= gap and c is not last
                         and c not in caps]
                if done:  # only the target left: step to a room far enough from it
                    ahead = [c for c in ahead if abs(target_x - c.xd) >= gap] or ahead
                if not ahead:
                    sigma = -sigma
                    if last is None:  # nothing either way from a fixed heading: should not happen
                        raise RuntimeError("route: no room to walk to")
                    continue
                ahead.sort(key=lambda c: abs(c.xd - x))
                k = min(len(ahead) - 1, int(rng.integers(0, 3)))
                c, capture = ahead[k], False
            got = None if capture else _round_plan(c, float(rng.uniform(0.5, 0.8)), False, p)
            wp, stop, r = got or _round_plan(c, 0.5, capture, p)
            corner = (c.xd, yc)
            r_c = rc()
            base = len(pts)
            pts.append(corner)
            radii.append(r_c)
            for q in wp:
                pts.append(q)
                radii.append(r)
            pts.append(corner)
            radii.append(rc())
            if capture:
                stops.append((sec, base + 1 + stop, c))
            visits.append((level, c.index))
            used += abs(c.xd - x) + round_len(c, capture)
            if (c.xd - x) * sigma < 0:
                sigma = -sigma
            x = c.xd
            last = c
        return x

    stops: list[tuple[int, int, _Cell]] = []
    # ---- section 0: floor 0, start -> rounds -> stair cell (up)
    sigma0 = 1.0 if x_s < L / 2 else -1.0
    pts, radii = [start], [0.0]
    ncap = int(p.captures)
    x = section(0, x_s, sigma0, budgets[0], cap_cells[:min(ncap, 1)], st.xd, 0, pts, radii)
    pts += [(st.xd, yc), st.P(lay["xa"], lay["d0"] - float(rng.uniform(0.28, 0.40)))]
    radii += [rc(), 0.0]
    # the approach footfall sits exactly at the end of the chain; the lower flight starts at d0
    # ---- section 1: floor 1, arrival -> S-bend -> rounds -> S-bend -> upper flight (down)
    pts1 = [None, st.P(lay["xb"], lay["d_s"]), st.P(lay["xa"], lay["d_s"]), (st.xd, yc)]
    radii1 = [0.0, S_BEND_R_M, S_BEND_R_M, rc()]
    sigma1 = 1.0 if st.xd < L / 2 else -1.0
    x = section(1, st.xd, sigma1, budgets[1], cap_cells[2:ncap], st.xd, 1, pts1, radii1)
    pts1 += [(st.xd, yc), st.P(lay["xa"], lay["d_s"]), st.P(lay["xb"], lay["d_s"]),
             st.P(lay["xb"], lay["top2"] - 0.3)]
    radii1 += [rc(), S_BEND_R_M, S_BEND_R_M, 0.0]
    # ---- section 2: floor 0, arrival -> rounds -> final corridor leg
    pts2 = [None, (st.xd, yc)]
    radii2 = [0.0, rc()]
    sigma2 = 1.0 if st.xd < L / 2 else -1.0
    x = section(2, st.xd, sigma2, budgets[2], cap_cells[1:min(ncap, 2)], None, 0, pts2, radii2)
    room_e, room_w = xmax - x, x - xmin
    sgn = 1.0 if room_e >= room_w else -1.0
    leg = float(min(max(room_e, room_w) - 0.3, rng.uniform(8.0, 14.0)))
    pts2.append((x + sgn * max(leg, gap), yc))
    radii2.append(0.0)

    # ---- footfalls (building frame), then ENU
    rp = RouteParams(length_m=max(p.length_m, 20.0), floors=2, floor_height_m=p.floor_height_m,
                     building_azimuth_deg=az, stride_m=p.stride_m, start_still_s=p.start_still_s,
                     end_still_s=p.end_still_s, toe_out_deg=p.toe_out_deg, stride_jitter=p.stride_jitter)
    b = _Builder(rp, rng)
    n = b.n_risers
    H = p.floor_height_m
    s0 = _B(start)
    u_in = _B((0.0, st.vy))  # inwards, building frame (a direction: the translation drops out)
    u_in = u_in / np.hypot(*u_in)
    b.add(s0, 0.0, math.atan2(*(_B(pts[1]) - s0)[::-1]) - b.toe_out, "start")
    lines: list[np.ndarray] = []
    stop_footfalls: list[tuple[int, _Cell, int]] = []
    cap_by_pt = {(sec, i): c for sec, i, c in stops}

    def walk_level(sec: int, level: int, pts_: list, radii_: list, z: float):
        # split at the capture stops: the stop footfall ends a chain exactly there
        cuts = sorted(i for (sc, i) in cap_by_pt if sc == sec)
        a = 0
        for i in cuts + [len(pts_) - 1]:
            seg_pts = pts_[a:i + 1]
            seg_r = [0.0] + radii_[a + 1:i] + [0.0]
            prims = _chain(seg_pts, seg_r)
            b.walk(prims, z, level)
            for pr, _ in prims:
                q = _sample(pr, 0.05)[0]
                lines.append(np.column_stack([q, np.full(len(q), z)]))
            if i in cuts:
                stop_footfalls.append((len(b.xy) - 1, cap_by_pt[(sec, i)], level))
            a = i

    walk_level(0, 0, pts, radii, 0.0)
    start_up = _B(st.P(lay["xa"], lay["d0"]))
    lat = _B(st.P(lay["xb"], 0.0)) - _B(st.P(lay["xa"], 0.0))
    lat = lat / np.hypot(*lat)
    arrive2 = _dogleg(b, start_up, u_in, lat, 0.0, +1, lay["n1"], lay["n2"], 0)
    # section 1 starts at the arrival footfall
    pts1[0] = (float(arrive2[0]), -float(arrive2[1]))
    walk_level(1, 1, pts1, radii1, H)
    top2 = _B(st.P(lay["xb"], lay["top2"]))
    arrive0 = _dogleg(b, top2, u_in, -lat, H, -1, lay["n2"], lay["n1"], 1)
    pts2[0] = (float(arrive0[0]), -float(arrive0[1]))
    walk_level(2, 0, pts2, radii2, 0.0)

    heel_b = np.column_stack([np.array(b.xy), np.array(b.z)])
    m = len(heel_b)
    pause = np.zeros(m)
    pause[0] = rng.uniform(*p.start_still_s)
    pause[-1] = rng.uniform(*p.end_still_s)
    for i, _, _ in stop_footfalls:
        pause[i] = p.capture_s
    alpha = math.radians(90.0 - az)
    ca, sa = math.cos(alpha), math.sin(alpha)
    Rm = np.array([[ca, -sa], [sa, ca]])
    origin = heel_b[0, :2].copy()
    xy = (heel_b[:, :2] - origin) @ Rm.T
    heel = np.column_stack([xy, heel_b[:, 2]])
    yaw = _wrap(np.array(b.yaw) + alpha)
    # plan -> local: local = Rm (F plan - origin), F = diag(1, -1)
    A = Rm @ np.diag([1.0, -1.0])
    plan_to_local = np.eye(3)
    plan_to_local[:2, :2] = A
    plan_to_local[:2, 2] = -Rm @ origin
    corners = np.asarray(floor.outline.exterior.coords)[:-1]
    footprint = corners @ A.T + plan_to_local[:2, 2]
    floor_idx = np.floor(heel[:, 2] / H + 0.5 + 1e-9).astype(np.int64)

    def _enu(pc: dict) -> dict:
        if "heading_deg" not in pc:
            return dict(pc)
        return {**pc, "heading_deg": round(math.degrees(float(_wrap(math.radians(pc["heading_deg"]) + alpha))), 3)}

    route = Route(heel=heel, yaw=yaw, pause_s=pause, kind=np.array(b.kind), stair=np.array(b.stair),
                  floor=floor_idx, flights=tuple(b.flights), pieces=tuple(_enu(pc) for pc in b.pieces),
                  footprint=footprint, building_azimuth_deg=az, building_x_rad=float(_wrap(alpha)),
                  floor_height_m=H, riser_m=b.riser, tread_m=b.tread, risers_per_floor=n,
                  toe_out_rad=b.toe_out, size_m=(floor.length_m, floor.depth_m))
    caps = []
    for i, c, level in sorted(stop_footfalls, key=lambda t: t[0]):
        d = heel[i + 1, :2] - heel[i, :2] if i + 1 < m else heel[i, :2] - heel[i - 1, :2]
        lab = labels[level][c.index] if labels else floor.spaces[c.index].label
        caps.append({"footfall": int(i), "space_index": int(c.index), "level": int(level), "label": lab,
                     "stand_xy": [float(heel[i, 0]), float(heel[i, 1])],
                     "stand_plan_m": [float(heel_b[i, 0]), float(-heel_b[i, 1])],
                     "heading_rad": float(math.atan2(d[1], d[0])), "pause_s": float(pause[i])})
    wl = tuple(np.column_stack([(q[:, :2] - origin) @ Rm.T, q[:, 2]]) for q in lines)
    return IndoorRoute(route=route, plan_to_local=plan_to_local, start_plan_m=(float(start[0]), float(start[1])),
                       captures=tuple(caps), stair_index=st.index, walking_line=wl, visits=tuple(visits))


def _dogleg(b: _Builder, start: np.ndarray, u: np.ndarray, lat: np.ndarray, z: float, direction: int,
            n1: int, n2: int, staircase: int) -> np.ndarray:
    """Footfalls of a dog-leg from the approach footfall (building frame): the first flight of
    ``n1`` risers from ``start`` (its first riser going up, its first nosing going down) along
    ``u``, the landing's half turn towards ``lat``, the second flight of ``n2`` risers back along
    ``-u``, ``STAIR_FLIGHT_GAP_M`` beside the first (as :func:`indoormap.sim.building._staircase`
    lays it out). Returns the arrival heel point."""
    w = STAIR_FLIGHT_GAP_M
    arrive1 = b.flight(start, u, z, n1, direction, staircase, "u")
    z_land = z + direction * n1 * b.riser
    edge = start + u * ((n1 - 1) * b.tread)
    side = 1.0 if (u[0] * lat[1] - u[1] * lat[0]) > 0 else -1.0
    xc = 0.40
    d_in = float(np.dot(arrive1 - edge, u))
    h = math.atan2(u[1], u[0])
    tt = _Turtle(float(arrive1[0]), float(arrive1[1]), h)
    prims = []
    if xc - d_in > 0.02:
        pr = _line(tt, xc - d_in)
        prims.append((pr, "landing"))
        tt = _Turtle(*_end_pose(pr))
    pr = _arc(tt, w / 2, side * math.pi)
    prims.append((pr, "landing"))
    tt = _Turtle(*_end_pose(pr))
    gap2 = float(b.rng.uniform(0.28, 0.36))
    pr = _line(tt, max(xc - gap2, 0.03))
    prims.append((pr, "landing"))
    saved = b.p
    b.p = _with_stride(b.p, 0.62)
    b.walk(prims, z_land, int(np.floor(z_land / b.p.floor_height_m + 0.5)))
    b.p = saved
    return b.flight(edge + lat * w, -u, z_land, n2, direction, staircase, "u")


def _end_pose(pr: dict):
    from .building import _end

    return _end(pr)


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


# --------------------------------------------------------------------------------------------
# checks
# --------------------------------------------------------------------------------------------


def plan_geometry_local(geom, plan_to_local: np.ndarray):
    """A shapely geometry in the plan frame -> the local frame."""
    A = plan_to_local
    return affine_transform(geom, [A[0, 0], A[0, 1], A[1, 0], A[1, 1], A[0, 2], A[1, 2]])


def route_violations(ir: IndoorRoute, floor: Floor, erode_m: float = 0.02) -> list[str]:
    """What the route does wrong, as one-line messages (empty: none): a stride or a piece of the
    walking line through a wall body (``floor.wall_mask_polygon(with_doors=True)`` eroded by
    ``erode_m``), a footfall outside the outline, a floor change outside the stair space."""
    from shapely import STRtree

    walls = plan_geometry_local(floor.wall_mask_polygon(with_doors=True).buffer(-erode_m, join_style="mitre"),
                                ir.plan_to_local)
    parts = list(getattr(walls, "geoms", [walls]))
    tree = STRtree(parts)
    outline = plan_geometry_local(floor.outline, ir.plan_to_local)
    stair = plan_geometry_local(floor.spaces[ir.stair_index].polygon, ir.plan_to_local)
    stair_in = stair.buffer(1e-6)
    r = ir.route
    out = []
    H = r.floor_height_m
    for i in range(r.n - 1):
        a, b_ = r.heel[i], r.heel[i + 1]
        seg = LineString([a[:2], b_[:2]])
        if any(parts[j].intersects(seg) for j in tree.query(seg)):
            out.append(f"stride {i}->{i + 1} crosses a wall")
        on_level = all(abs(z / H - round(z / H)) < 1e-6 for z in (a[2], b_[2]))
        if (abs(a[2] - b_[2]) > 1e-6 or not on_level) and not stair_in.contains(seg):
            out.append(f"stride {i}->{i + 1} changes height outside the stair space")
    for k, q in enumerate(ir.walking_line):
        ln = LineString(q[:, :2])
        if any(parts[j].intersects(ln) for j in tree.query(ln)):
            out.append(f"walking line piece {k} crosses a wall")
    inside = outline.buffer(-1e-6)
    for i in range(r.n):
        if not inside.contains(Point(r.heel[i, :2])):
            out.append(f"footfall {i} outside the outline")
    return out
