"""Map matching of the foot track in the plan: a particle filter over the footfalls.

The plan gives the track its start ("you are here"), its principal direction and its
constraints, "constraints at stairs or building walls, which restrict potential movement of the
user" (Haala et al., sections 2-3). The IMU footfalls arrive aligned to the building's principal
directions up to a rotation of k * 90 deg and a residual of a few degrees; each candidate
rotation is tried by one particle filter and the one with the best evidence is kept.

Filter. A particle is ``(x, y, level, heading offset, stride scale)``. Each stride of the IMU
(``xyz[i] - xyz[i-1]``, horizontal) is rotated by the candidate rotation plus the particle's
offset, scaled, and perturbed (offset: a random walk of ``heading_sd`` per stride; position:
isotropic noise of ``stride_sd`` m, by default ``MatchConfig.stride_sd`` times the stride
length). A particle dies (weight 0) when its
stride segment touches a wall body of its floor (centre-line buffered by ``thickness/2 -
wall_margin_m``, flat caps, so the door gaps between the wall pieces stay open), when it ends
outside the outline, or when the floor index changes while it is not inside a stair space (on
both floors, within ``stair_tol_m``); a footfall flagged ``stair`` outside a stair space keeps
``stair_miss_weight`` of its weight (a stair flag without a floor change may be a ramp or a
threshold). The evidence of a candidate is the sum over strides of log(mean weight after the
stride), the mean weight floored at ``1e-6``. Resampling: filterpy's ``systematic_resample``
when the effective sample size falls below ``resample_ess * particles``.

Recovery. When every particle dies, the stride is retried from the same cloud with the noise
inflated ``recovery_inflate`` times (then the heading noise by its square); when that fails too
the cloud stays where it is (the stride is skipped: a spurious stride, e.g. a mis-detected
footfall, is then undone by its counterpart). Both count as a recovery and are warned about. Since a
retried stride is tested like any other, every particle's ancestry stays wall-respecting.

Walls. They are tested on a raster per floor (``cell_m`` cells, bit 0 wall, bit 1 inside the
outline, bit 2 stair space), sampled every half cell along each stride in a numba kernel. A
raster was chosen over a shapely ``STRtree.query(..., predicate="intersects")`` per stride and
candidate because that costs ~10 us per segment (600 strides x 1500 particles x 4 candidates =
3.6 M segments = ~40 s) against ~0.1 us per segment for the raster. It is made conservative
(wall bodies dilated by 1.2 cells before rasterizing, so any segment touching the exact body
hits a marked cell); the door gaps lose 2 x 1.2 cells of their width (6 cm at 2.5 cm cells).
The returned path is checked exactly with shapely (:func:`wall_crossings`, STRtree).

Smoothed track. The filter keeps each particle's genealogy (its ancestor at every resampling);
the result is the final-weight mean of the final particles' ancestral paths (a fixed-interval
smoother over the surviving lineages). A stride of that mean touching a wall (the exact test) is
replaced, with the fewest neighbouring footfalls that work, by the same footfalls of one of the
32 heaviest single lineages (each wall-free by construction: every stride of a lineage passed
the raster test); when that fails, the heaviest lineage is returned whole if it crosses fewer.
The mean is used rather than one lineage because a single lineage carries its own random walk:
on the simulated scenes one lineage is 0.3-0.8 m RMS off the truth, the mean 0.1-0.3 m.
``crossings`` reports the strides of the returned path that still touch a wall (0 unless every
lineage failed the exact check).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import cv2
import numpy as np
import shapely
from filterpy.monte_carlo import systematic_resample
from numba import njit
from shapely.geometry import Point

from ..config import MatchConfig
from ..errors import InputError
from ..model.indoor import IndoorModel
from ..model.results import MatchedSteps, Track

log = logging.getLogger(__name__)

WALL, INSIDE, STAIR = 1, 2, 4


@dataclass(frozen=True)
class MatchResult:
    """The matched footfalls and the figures of the match.

    steps : xyz matched (local), xyz_raw the IMU footfalls rotated by the chosen candidate
        rotation (k * 90 deg, without the residual) about the first footfall and put at
        ``start_xy`` (z: the start floor's z plus the IMU height above footfall 0)
    rotation_rad : the chosen candidate plus the residual: the rotation that takes the raw
        strides onto the matched ones (length-weighted mean over the track)
    candidates : per candidate rotation ``{"rotation_rad", "score", "deaths", "recoveries",
        "abandoned", "seconds"}``
    crossings : strides of the returned path touching a wall (exact test; 0 expected)
    recoveries : of the chosen candidate
    frame : what :func:`matched_track` needs (IMU origin, start, rotation, floor heights)
    """

    steps: MatchedSteps
    rotation_rad: float
    candidates: list
    crossings: int
    recoveries: int
    warnings: tuple = ()
    figures: dict = field(default_factory=dict)
    frame: dict = field(default_factory=dict)


# --------------------------------------------------------------------------------------------
# raster of the walls, outline and stair spaces


@dataclass(frozen=True)
class _Raster:
    masks: np.ndarray  # (L, H, W) uint8 bits WALL | INSIDE | STAIR
    x0: float
    y0: float
    cell: float
    index: dict  # level -> index into masks


def _wall_bodies(floor, margin: float, extra: float = 0.0) -> list:
    out = []
    for w in floor.walls:
        r = max(float(w.thickness_m) / 2 - margin, 0.005) + extra
        if w.line.length > 0:
            out.append(w.line.buffer(r, cap_style="flat", join_style="mitre"))
    return out


def _fill(shape: tuple, polys, x0: float, y0: float, cell: float) -> np.ndarray:
    """Binary mask of the polygons (cells whose centre is inside), cv2 with 8-bit subpixels."""
    m = np.zeros(shape, np.uint8)

    def ring(coords):
        a = np.asarray(coords, dtype=np.float64)[:, :2]
        u = ((a[:, 0] - x0) / cell - 0.5) * 256.0
        v = ((a[:, 1] - y0) / cell - 0.5) * 256.0
        return np.round(np.stack([u, v], axis=1)).astype(np.int32).reshape(-1, 1, 2)

    for g in polys:
        for p in getattr(g, "geoms", [g]):
            if p.is_empty or p.geom_type != "Polygon":
                continue
            cv2.fillPoly(m, [ring(p.exterior.coords)], 1, lineType=cv2.LINE_8, shift=8)
            holes = [ring(h.coords) for h in p.interiors]
            if holes:
                cv2.fillPoly(m, holes, 0, lineType=cv2.LINE_8, shift=8)
    return m


def _rasterize(model: IndoorModel, cfg: MatchConfig) -> _Raster:
    cell = float(cfg.cell_m)
    geoms = []
    for f in model.floors:
        if f.outline is not None:
            geoms.append(f.outline)
        geoms += [w.line for w in f.walls] + [r.polygon for r in f.rooms]
    if not geoms:
        raise InputError("the model has no outline, walls or rooms to match the track to")
    b = np.array([g.bounds for g in geoms])
    x0, y0 = float(b[:, 0].min()) - 1.0, float(b[:, 1].min()) - 1.0
    W = int(math.ceil((float(b[:, 2].max()) + 1.0 - x0) / cell))
    H = int(math.ceil((float(b[:, 3].max()) + 1.0 - y0) / cell))
    masks = np.zeros((len(model.floors), H, W), np.uint8)
    for k, f in enumerate(model.floors):
        walls = _fill((H, W), _wall_bodies(f, cfg.wall_margin_m, 1.2 * cell), x0, y0, cell)
        if f.outline is not None:
            inside = _fill((H, W), [f.outline], x0, y0, cell)
        else:
            inside = np.ones((H, W), np.uint8)
        if f.stairs:
            stairs = _fill((H, W), [r.polygon.buffer(cfg.stair_tol_m) for r in f.stairs], x0, y0, cell)
        else:  # the plan shows no stairwell: floor changes cannot be constrained on this floor
            stairs = inside
        masks[k] = walls * WALL | inside * INSIDE | stairs * STAIR
    return _Raster(masks, x0, y0, cell, {int(f.level): k for k, f in enumerate(model.floors)})


@njit(cache=True, nogil=True)
def _test_strides(xa, ya, xb, yb, la, lb, masks, x0, y0, inv_cell):
    """Per segment: bit 0 a wall cell on the way (floor ``lb``), bit 1 end inside the outline,
    bit 2 end in a stair space (floor ``lb``), bit 3 start in a stair space (floor ``la``)."""
    n = xa.shape[0]
    H = masks.shape[1]
    W = masks.shape[2]
    out = np.zeros(n, np.uint8)
    for k in range(n):
        L = lb[k]
        if L < 0:
            continue
        ua = (xa[k] - x0) * inv_cell
        va = (ya[k] - y0) * inv_cell
        ub = (xb[k] - x0) * inv_cell
        vb = (yb[k] - y0) * inv_cell
        ns = int(max(abs(ub - ua), abs(vb - va)) * 2.0) + 1
        flag = 0
        for s in range(ns + 1):
            t = s / ns
            j = int(math.floor(ua + t * (ub - ua)))
            i = int(math.floor(va + t * (vb - va)))
            if i < 0 or j < 0 or i >= H or j >= W:
                flag = 1
                break
            if masks[L, i, j] & 1:
                flag = 1
                break
        j = int(math.floor(ub))
        i = int(math.floor(vb))
        if 0 <= i < H and 0 <= j < W:
            c = masks[L, i, j]
            if c & 2:
                flag |= 2
            if c & 4:
                flag |= 4
        La = la[k]
        j = int(math.floor(ua))
        i = int(math.floor(va))
        if La >= 0 and 0 <= i < H and 0 <= j < W and masks[La, i, j] & 4:
            flag |= 8
        out[k] = flag
    return out


# --------------------------------------------------------------------------------------------
# the filter


def _resample(w: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """filterpy's systematic resampling, its offset drawn from ``rng`` (filterpy draws from the
    global numpy state: seeded here and restored, so runs are reproducible)."""
    state = np.random.get_state()
    try:
        np.random.seed(int(rng.integers(2**32 - 1)))
        idx = systematic_resample(w / w.sum() * (1.0 + 1e-9))
    finally:
        np.random.set_state(state)
    return np.minimum(np.asarray(idx, dtype=np.int64), len(w) - 1)


@dataclass
class _Run:
    rotation: float
    score: float = 0.0
    deaths: int = 0
    recoveries: int = 0
    abandoned: bool = False
    seconds: float = 0.0
    hx: np.ndarray | None = None  # (M, P) float32 positions
    hy: np.ndarray | None = None
    hl: np.ndarray | None = None  # (M, P) int16 level index
    anc: np.ndarray | None = None  # (M, P) int32 ancestor at the previous footfall
    w: np.ndarray | None = None  # final weights
    off: np.ndarray | None = None  # final heading offsets
    scale: np.ndarray | None = None
    est: np.ndarray | None = None  # (M, 2) filtered mean
    spread: np.ndarray | None = None
    notes: list = field(default_factory=list)


def _run_filter(d: np.ndarray, dlevel: np.ndarray, stair: np.ndarray, rot: float, start_xy, li0: int,
                ras: _Raster, level_of_index: np.ndarray, cfg: MatchConfig, rng: np.random.Generator,
                hsd: np.ndarray, ssd: np.ndarray, max_rec: int) -> _Run:
    t0 = time.perf_counter()
    M, P = len(d), int(cfg.particles)
    run = _Run(rot)
    inv = 1.0 / ras.cell
    where = {int(lv): k for k, lv in enumerate(level_of_index)}
    # initial cloud: around the start, outside the walls, inside the outline
    x = np.empty(P)
    y = np.empty(P)
    todo = np.arange(P)
    for _ in range(20):
        x[todo] = start_xy[0] + rng.normal(0.0, cfg.start_sd_m, len(todo))
        y[todo] = start_xy[1] + rng.normal(0.0, cfg.start_sd_m, len(todo))
        lv = np.full(len(todo), li0, np.int64)
        f = _test_strides(x[todo], y[todo], x[todo], y[todo], lv, lv, ras.masks, ras.x0, ras.y0, inv)
        todo = todo[(f & WALL) | ((f & INSIDE) == 0) > 0]
        if len(todo) == 0:
            break
    if len(todo):
        x[todo], y[todo] = start_xy[0], start_xy[1]
    lev = np.full(P, li0, np.int64)
    off = rng.normal(0.0, math.radians(cfg.rotation_sd_deg), P)
    scale = 1.0 + rng.normal(0.0, cfg.scale_sd, P)
    w = np.full(P, 1.0 / P)
    hx = np.empty((M, P), np.float32)
    hy = np.empty((M, P), np.float32)
    hl = np.empty((M, P), np.int16)
    anc = np.empty((M, P), np.int32)
    est = np.empty((M, 2))
    spread = np.zeros(M)
    hx[0], hy[0], hl[0], anc[0] = x, y, lev, np.arange(P)
    est[0] = (w @ x, w @ y)
    spread[0] = math.sqrt(w @ ((x - est[0, 0]) ** 2 + (y - est[0, 1]) ** 2))
    for i in range(1, M):
        if 1.0 / float(w @ w) < cfg.resample_ess * P:
            idx = _resample(w, rng)
            x, y, lev, off, scale = x[idx], y[idx], lev[idx], off[idx], scale[idx]
            w = np.full(P, 1.0 / P)
            anc[i] = idx
        else:
            anc[i] = np.arange(P)
        dx, dy = d[i]
        # the level after this stride (-1: no such floor)
        if dlevel[i]:
            lut = np.array([where.get(int(v), -1) for v in level_of_index + dlevel[i]], np.int64)
            lev_n = lut[lev]
        else:
            lev_n = lev
        ok_any = False
        for attempt in range(3):
            inflate = cfg.recovery_inflate ** attempt  # the heading's; position: at most once
            off_n = off + rng.normal(0.0, hsd[i] * inflate, P)
            sc_n = scale + rng.normal(0.0, cfg.scale_walk_sd * min(inflate, cfg.recovery_inflate), P)
            a = rot + off_n
            ca, sa = np.cos(a), np.sin(a)
            sd = ssd[i] * min(inflate, cfg.recovery_inflate) + (0.05 * attempt)
            nx = x + sc_n * (ca * dx - sa * dy) + rng.normal(0.0, sd, P)
            ny = y + sc_n * (sa * dx + ca * dy) + rng.normal(0.0, sd, P)
            f = _test_strides(x, y, nx, ny, lev, lev_n, ras.masks, ras.x0, ras.y0, inv)
            lik = (((f & WALL) == 0) & ((f & INSIDE) > 0) & (lev_n >= 0)).astype(np.float64)
            if dlevel[i]:
                lik *= ((f & STAIR) > 0) & ((f & 8) > 0)
            if stair[i]:
                lik = np.where((f & STAIR) > 0, lik, lik * cfg.stair_miss_weight)
            wn = w * lik
            tot = float(wn.sum())
            if attempt == 0:
                run.deaths += int(np.count_nonzero((lik == 0) & (w > 0)))
                run.score += math.log(max(tot / float(w.sum()), 1e-6))
            if tot > 0:
                ok_any = True
                break
        if attempt > 0:
            run.recoveries += 1
            run.notes.append(i)
        if ok_any:
            x, y, lev, off, scale = nx, ny, lev_n, off_n, sc_n
            w = wn / tot
        else:  # stay: the stride is skipped (the floor change is kept where the floor exists)
            lev = np.where(lev_n >= 0, lev_n, lev)
        hx[i], hy[i], hl[i] = x, y, lev
        ex, ey = float(w @ x), float(w @ y)
        est[i] = (ex, ey)
        spread[i] = math.sqrt(float(w @ ((x - ex) ** 2 + (y - ey) ** 2)))
        if run.recoveries > max_rec:
            run.abandoned = True
            run.score += math.log(1e-6) * (M - 1 - i)
            break
    run.hx, run.hy, run.hl, run.anc = hx, hy, hl, anc
    run.w, run.off, run.scale, run.est, run.spread = w, off, scale, est, spread
    run.seconds = time.perf_counter() - t0
    return run


def _lineages(run: _Run, order: np.ndarray):
    """The final-weight mean of all ancestral paths, and the paths of the particles ``order``."""
    M, P = run.hx.shape
    idx = np.arange(P)
    mean = np.empty((M, 2))
    paths = np.empty((len(order), M, 2))
    plev = np.empty((len(order), M), np.int64)
    for i in range(M - 1, -1, -1):
        px, py = run.hx[i][idx], run.hy[i][idx]
        mean[i] = (run.w @ px, run.w @ py)
        paths[:, i, 0], paths[:, i, 1] = px[order], py[order]
        plev[:, i] = run.hl[i][idx][order]
        idx = run.anc[i][idx]
    return mean, paths, plev


def _splice(xy: np.ndarray, levels: np.ndarray, paths: np.ndarray, plevels: np.ndarray,
            model: IndoorModel, margin: float, widths=(1, 2, 4, 8, 16, 32)):
    """``xy`` with each stride that touches a wall replaced, with its neighbours (``w`` footfalls
    either side, the narrowest that works), by the same footfalls of one of the ``paths`` (single
    lineages, wall-free by construction), when the joins do not touch a wall either."""
    xy, levels = xy.copy(), levels.copy()
    M = len(xy)
    for _ in range(M):
        cross = wall_crossings(xy, levels, model, margin)
        if not len(cross):
            break
        i = int(cross[0])
        done = False
        for w in widths:
            a, b = max(i - w, 0), min(i + w - 1, M - 1)  # footfalls a..b replaced
            lo, hi = max(a - 1, 0), min(b + 1, M - 1)  # the strides lo+1..hi are affected
            for k in range(len(paths)):
                piece = xy[lo:hi + 1].copy()
                lp = levels[lo:hi + 1].copy()
                piece[a - lo:b - lo + 1] = paths[k, a:b + 1]
                lp[a - lo:b - lo + 1] = plevels[k, a:b + 1]
                if not len(wall_crossings(piece, lp, model, margin)):
                    xy[a:b + 1], levels[a:b + 1] = paths[k, a:b + 1], plevels[k, a:b + 1]
                    done = True
                    break
            if done:
                break
        if not done:
            break
    return xy, levels


# --------------------------------------------------------------------------------------------
# public functions


def wall_crossings(xy, levels, model: IndoorModel, margin_m: float = 0.02) -> np.ndarray:
    """Indices ``i`` of the strides ``xy[i-1] -> xy[i]`` touching a wall body of the floor of
    ``levels[i]`` (or of ``levels[i-1]`` when it differs): the exact test (shapely STRtree over
    the centre-lines buffered by ``thickness / 2 - margin_m``, flat caps). Sorted, unique."""
    xy = np.asarray(xy, dtype=np.float64)[:, :2]
    levels = np.asarray(levels).astype(np.int64)
    if len(xy) < 2:
        return np.zeros(0, np.int64)
    hits = []
    seg = shapely.linestrings(np.stack([xy[:-1], xy[1:]], axis=1))
    for f in model.floors:
        sel = np.flatnonzero((levels[1:] == f.level) | (levels[:-1] == f.level))
        bodies = _wall_bodies(f, margin_m)
        if len(sel) == 0 or not bodies:
            continue
        tree = shapely.STRtree(bodies)
        q = tree.query(seg[sel], predicate="intersects")
        hits.append(sel[np.unique(q[0])] + 1)
    if not hits:
        return np.zeros(0, np.int64)
    return np.unique(np.concatenate(hits)).astype(np.int64)


def _imu_floor_base(z: np.ndarray, floor: np.ndarray, stair: np.ndarray) -> dict:
    """IMU height of each IMU floor index: the median footfall height off the stairs."""
    base = {}
    for k in np.unique(floor):
        sel = (floor == k) & ~stair
        if not sel.any():
            sel = floor == k
        base[int(k)] = float(np.median(z[sel]))
    return base


def match_track(t_start, t_end, xyz, floor, stair, model: IndoorModel, start_xy, start_level: int,
                rotations_rad, cfg: MatchConfig = MatchConfig(), rng: np.random.Generator | None = None,
                heading_sd=None, stride_sd=None) -> MatchResult:
    """Match the IMU footfalls to the model's floors (see the module docstring).

    t_start, t_end : (M,) s; xyz : (M, 3) footfalls in the IMU frame (origin at the first);
    floor : (M,) int IMU floor index; stair : (M,) bool; start_xy : (2,) local position of the
    first footfall; start_level : its floor level; rotations_rad : candidate rotations of the
    IMU track about its first footfall; heading_sd : optional per-step (M,) or scalar heading
    random-walk increment per stride (rad; default ``cfg.heading_sd_deg``); stride_sd : optional
    per-step (M,) or scalar position noise of the stride (m; default ``cfg.stride_sd`` times the
    stride length); rng : defaults to ``np.random.default_rng(0)`` (runs are reproducible).
    Raises InputError on inconsistent arrays, an unknown start level, a start outside the start
    floor's outline, no candidate rotation, or bad standard deviations.
    """
    t0 = time.perf_counter()
    rng = np.random.default_rng(0) if rng is None else rng
    t_start = np.asarray(t_start, dtype=np.float64).ravel()
    t_end = np.asarray(t_end, dtype=np.float64).ravel()
    xyz = np.asarray(xyz, dtype=np.float64)
    floor = np.asarray(floor).astype(np.int64).ravel()
    stair = np.asarray(stair).astype(bool).ravel()
    M = len(t_start)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise InputError(f"footfall positions must be (M, 3), got {xyz.shape}", where="map matching")
    if not (len(t_end) == len(xyz) == len(floor) == len(stair) == M):
        raise InputError(f"footfall arrays differ in length: t_start {M}, t_end {len(t_end)}, xyz "
                         f"{len(xyz)}, floor {len(floor)}, stair {len(stair)}", where="map matching")
    if M < 1:
        raise InputError("no footfalls to match", where="map matching")
    if not (np.isfinite(xyz).all() and np.isfinite(t_start).all() and np.isfinite(t_end).all()):
        raise InputError("footfalls with non-finite times or positions", where="map matching")
    rots = [float(r) for r in np.atleast_1d(np.asarray(rotations_rad, dtype=np.float64))]
    if not rots or not all(math.isfinite(r) for r in rots):
        raise InputError("no (finite) candidate rotations given", where="map matching")
    fl0 = model.floor(int(start_level))
    if fl0 is None:
        raise InputError(f"start level {start_level} is not a floor of the model (levels "
                         f"{', '.join(map(str, model.levels)) or 'none'})", where="map matching")
    sx, sy = (float(v) for v in np.asarray(start_xy, dtype=np.float64).ravel()[:2])
    if not (math.isfinite(sx) and math.isfinite(sy)):
        raise InputError("start position is not finite", where="map matching")
    if fl0.outline is not None and not fl0.outline.covers(Point(sx, sy)):
        raise InputError(f"start ({sx:.2f}, {sy:.2f}) m is outside the outline of floor "
                         f"{start_level}", where="map matching")
    if not 0 < int(cfg.particles) <= 10**6:
        raise InputError(f"particles must be 1..1e6, got {cfg.particles}", where="map matching")

    def per_step(v, default):
        if v is None:
            return np.full(M, float(default))
        a = np.broadcast_to(np.asarray(v, dtype=np.float64), (M,)).copy()
        if not np.isfinite(a).all() or (a < 0).any():
            raise InputError("per-step standard deviations must be finite and >= 0", where="map matching")
        return a

    d = np.zeros((M, 2))
    d[1:] = np.diff(xyz[:, :2], axis=0)
    hsd = per_step(heading_sd, math.radians(cfg.heading_sd_deg))
    ssd = per_step(stride_sd, 0.0)
    if stride_sd is None:
        ssd = cfg.stride_sd * np.hypot(d[:, 0], d[:, 1])
    ras = _rasterize(model, cfg)
    li0 = ras.index[int(start_level)]
    level_of_index = np.array([f.level for f in model.floors], np.int64)
    dlevel = np.zeros(M, np.int64)
    dlevel[1:] = np.diff(floor)
    warnings: list[str] = []
    if np.any(floor != floor[0]):
        bare = [f.level for f in model.floors if not f.stairs]
        if bare:
            warnings.append("map matching: no stair space on floor(s) " + ", ".join(map(str, bare))
                            + ": floor changes are accepted anywhere there")
    max_rec = max(10, int(cfg.abandon_fraction * M))
    runs = []
    best = None
    for r in rots:
        run = _run_filter(d, dlevel, stair, r, (sx, sy), li0, ras, level_of_index, cfg, rng, hsd,
                          ssd, max_rec)
        runs.append(run)
        log.info("candidate %.1f deg: score %.1f, %d deaths, %d recoveries%s (%.2f s)", math.degrees(r),
                 run.score, run.deaths, run.recoveries, ", abandoned" if run.abandoned else "", run.seconds)
        if best is None or (run.score, -run.recoveries) > (best.score, -best.recoveries):
            best = run
    if best.abandoned:  # every candidate lost the track: the best one run to the end
        warnings.append(f"map matching: every candidate rotation lost the track (best "
                        f"{math.degrees(best.rotation):.1f} deg); the match is unreliable")
        best = _run_filter(d, dlevel, stair, best.rotation, (sx, sy), li0, ras, level_of_index, cfg,
                           rng, hsd, ssd, M + 1)
    if best.recoveries:
        warnings.append(f"map matching: every particle died at {best.recoveries} stride(s) "
                        f"(first at footfall {best.notes[0]}); the track was recovered there")
    # smoothed path: mean of the final lineages, crossing strides spliced from single lineages
    order = np.argsort(-best.w, kind="stable")[: min(32, len(best.w))]
    mean, paths, plev = _lineages(best, order)
    plevels = level_of_index[plev]
    xy, levels, how = mean, plevels[0], "lineage mean"
    cross = wall_crossings(xy, levels, model, cfg.wall_margin_m)
    if len(cross):
        n0 = len(cross)
        xy, levels = _splice(mean, levels, paths, plevels, model, cfg.wall_margin_m)
        cross = wall_crossings(xy, levels, model, cfg.wall_margin_m)
        how = f"lineage mean, {n0} crossing stride(s) spliced from single lineages"
        c1 = wall_crossings(paths[0], plevels[0], model, cfg.wall_margin_m)
        if len(cross) and len(c1) < len(cross):
            xy, levels, cross, how = paths[0], plevels[0], c1, "the lineage of the highest final weight"
    if len(cross):
        warnings.append(f"map matching: {len(cross)} stride(s) of the matched path touch a wall "
                        f"(first at footfall {int(cross[0])})")
    # heights: the floor's z plus the IMU height above its IMU floor level
    base = _imu_floor_base(xyz[:, 2], floor, stair)
    fz = {int(f.level): float(f.z_m) for f in model.floors}
    above = xyz[:, 2] - np.array([base[int(k)] for k in floor])
    z = np.array([fz[int(lv)] for lv in levels]) + above
    matched = np.column_stack([xy, z])
    r0 = best.rotation
    c0, s0 = math.cos(r0), math.sin(r0)
    rel = xyz - xyz[0]
    raw = np.column_stack([sx + c0 * rel[:, 0] - s0 * rel[:, 1], sy + s0 * rel[:, 0] + c0 * rel[:, 1],
                           fz[int(start_level)] + rel[:, 2]])
    dxy = np.diff(xy, axis=0)
    heading = np.r_[np.nan, np.arctan2(dxy[:, 1], dxy[:, 0])]
    stride = np.r_[0.0, np.hypot(dxy[:, 0], dxy[:, 1])]
    rooms = np.empty(M, dtype=object)
    for i in range(M):
        room = model.floor(int(levels[i])).room_at(xy[i, 0], xy[i, 1])
        rooms[i] = "" if room is None else (room.name or room.space)
    steps = MatchedSteps(t_start=t_start, t_end=t_end, xyz=matched, xyz_raw=raw, heading=heading,
                         stride=stride, floor=levels.astype(np.int64), stair=stair, room=rooms,
                         spread=best.spread.copy())
    # the residual: the rotation taking the raw strides onto the matched ones, over the track
    draw = np.diff(raw[:, :2], axis=0)
    zr = (dxy[:, 0] + 1j * dxy[:, 1]) * np.conj(draw[:, 0] + 1j * draw[:, 1])
    resid = float(np.angle(zr.sum())) if len(zr) and abs(zr.sum()) > 0 else 0.0
    cands = [{"rotation_rad": float(r.rotation), "score": float(r.score), "deaths": int(r.deaths),
              "recoveries": int(r.recoveries), "abandoned": bool(r.abandoned), "seconds": round(r.seconds, 3)}
             for r in runs]
    for wmsg in warnings:
        log.warning("%s", wmsg)
    figures = {"footfalls": M, "particles": int(cfg.particles), "path": how, "deaths": int(best.deaths),
               "residual_rotation_deg": math.degrees(resid),
               "stride_scale": float(best.w @ best.scale),
               "spread_median_m": float(np.median(best.spread)),
               "raw_to_matched_rms_m": float(np.sqrt(np.mean(np.sum((raw[:, :2] - xy) ** 2, axis=1)))),
               "seconds": round(time.perf_counter() - t0, 3)}
    frame = {"imu_origin": xyz[0].copy(), "start_xy": (sx, sy), "rotation_rad": r0,
             "start_z": fz[int(start_level)], "floor_z": fz, "imu_floor_base": base,
             "imu_floor": floor.copy()}
    return MatchResult(steps=steps, rotation_rad=r0 + resid, candidates=cands, crossings=int(len(cross)),
                       recoveries=int(best.recoveries), warnings=tuple(warnings), figures=figures,
                       frame=frame)


def _placed(xyz: np.ndarray, fr: dict) -> tuple[np.ndarray, np.ndarray]:
    """IMU-frame positions rotated by the chosen candidate about the first footfall and put at
    the start: (x, y)."""
    c0, s0 = math.cos(fr["rotation_rad"]), math.sin(fr["rotation_rad"])
    rel = xyz - np.asarray(fr["imu_origin"])
    sx, sy = fr["start_xy"]
    return sx + c0 * rel[:, 0] - s0 * rel[:, 1], sy + s0 * rel[:, 0] + c0 * rel[:, 1]


def aligned_track(t, xyz, result: MatchResult) -> Track:
    """The full-rate IMU track (``t`` (N,), ``xyz`` (N, 3), IMU frame) after the initial alignment
    only, consistent with ``steps.xyz_raw``: rotated by the chosen candidate about the first
    footfall, put at the start, z the start floor's z plus the IMU height above footfall 0."""
    t = np.asarray(t, dtype=np.float64).ravel()
    xyz = np.asarray(xyz, dtype=np.float64)
    if xyz.shape != (len(t), 3):
        raise InputError(f"track: t {t.shape} and xyz {xyz.shape} do not match", where="map matching")
    fr = result.frame
    x, y = _placed(xyz, fr)
    return Track(t=t, xyz=np.column_stack([x, y, fr["start_z"] + xyz[:, 2] - fr["imu_origin"][2]]))


def matched_track(t, xyz, result: MatchResult) -> Track:
    """The full-rate IMU track (``t`` (N,), ``xyz`` (N, 3), IMU frame) on the matched footfalls.

    Rotated and placed like ``steps.xyz_raw``; then the per-footfall correction (matched - raw,
    horizontal) is added, constant during a stance and linear in time between stances; z is the
    matched floor's z plus the IMU height above its IMU floor level (both of the last footfall
    at or before the sample; the first footfall's before it).
    """
    t = np.asarray(t, dtype=np.float64).ravel()
    xyz = np.asarray(xyz, dtype=np.float64)
    if xyz.shape != (len(t), 3):
        raise InputError(f"track: t {t.shape} and xyz {xyz.shape} do not match", where="map matching")
    st, fr = result.steps, result.frame
    x, y = _placed(xyz, fr)
    corr = st.xyz[:, :2] - st.xyz_raw[:, :2]
    tk = np.column_stack([st.t_start, np.maximum(st.t_end, st.t_start)]).ravel()
    ck = np.repeat(corr, 2, axis=0)
    x = x + np.interp(t, tk, ck[:, 0])
    y = y + np.interp(t, tk, ck[:, 1])
    k = np.clip(np.searchsorted(st.t_start, t, side="right") - 1, 0, st.n - 1)
    fz, base, ifl = fr["floor_z"], fr["imu_floor_base"], fr["imu_floor"]
    lz = np.array([fz[int(v)] for v in st.floor])[k]
    bz = np.array([base[int(v)] for v in ifl])[k]
    z = lz + xyz[:, 2] - bz
    return Track(t=t, xyz=np.column_stack([x, y, z]))
