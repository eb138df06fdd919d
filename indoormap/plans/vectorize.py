"""Wall vectorization (issue 3, step 8): skeleton graph -> straight wall centre-lines with width.

Pipeline, after Haala et al. (pedestrian navigation and indoor modeling, section 3: the plan's
line work is thinned and its skeleton turned into straight line segments):

1. Douglas-Peucker (Douglas & Peucker 1973, ``cv2.approxPolyDP``) splits every skeleton-graph
   edge (a pixel chain between junctions/endpoints) into straight pieces, tolerance
   ``dp_tol_per_width`` x the local stroke width;
2. the pieces are snapped to the plan's two principal directions when within ``snap_deg``
   (dominant direction: the length-weighted circular mean of ``4 theta``, i.e. angles modulo
   90 degrees, or the outline's ``dominant_angle_rad``);
3. door symbols go: a door swing (quarter arc) becomes a run of short oblique pieces, which are
   dropped, and the straight piece next to it is the leaf when hinge-to-swing-end equals the
   leaf length at a right angle (a quarter circle about the hinge);
4. collinear pieces (same axis, offset within ``collinear_tol_px``) that overlap or are closer
   than ``merge_gap_per_width`` x the width are merged (door gaps, wider, stay open);
5. ends are extended/trimmed to meet a perpendicular wall within ``extend_per_width`` x the width
   (T and L junctions);
6. stair hatching (``hatch_min_lines`` or more parallel, overlapping, closely spaced thin pieces)
   and tiny pieces are dropped.

Widths: 2 x the median of the distance transform of the ink sampled along the final centre-line,
minus 1 px (pixel-centre distances: a stroke n px wide peaks at (n + 1) / 2).
Coordinates: pixels, x right, y down.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import cv2
import numpy as np
from shapely.geometry import LineString

from ..config import VectorizeConfig
from ..errors import InputError

log = logging.getLogger(__name__)


@dataclass
class Wall:
    """A wall: ``line`` centre-line (pixels), ``width_px`` stroke width, ``exterior`` flag."""

    line: LineString
    width_px: float
    exterior: bool = False


@dataclass
class _Seg:
    p: np.ndarray  # (2,) float64 xy
    q: np.ndarray
    width: float
    axis: int = -1  # 0: along the dominant direction, 1: perpendicular, -1: oblique
    pts: np.ndarray | None = None  # (M, 2) skeleton pixels of the piece away from its ends

    @property
    def length(self) -> float:
        return float(np.hypot(*(self.q - self.p)))


def _check_inputs(ink, dist):
    ink = np.asarray(ink)
    dist = np.asarray(dist)
    if ink.ndim != 2:
        raise InputError(f"expected an ink mask (H, W), got shape {ink.shape}")
    if dist.shape != ink.shape:
        raise InputError(f"distance transform shape {dist.shape} differs from the ink mask {ink.shape}")
    return ink > 0, dist.astype(np.float32, copy=False)


def _median_width(dist: np.ndarray, pts: np.ndarray) -> float:
    """2 x median distance-transform value at the pixels of ``pts`` (N, 2) xy, minus 1 px."""
    h, w = dist.shape
    c = np.clip(np.rint(pts[:, 0]).astype(int), 0, w - 1)
    r = np.clip(np.rint(pts[:, 1]).astype(int), 0, h - 1)
    v = dist[r, c]
    v = v[v > 0]
    # the centre pixel of a stroke n px wide is (n + 1) / 2 from the nearest background pixel
    return float(max(1.0, 2.0 * np.median(v) - 1.0)) if v.size else 1.0


def _sample(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    n = max(2, int(math.ceil(np.hypot(*(q - p)))) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    return p[None, :] * (1 - t) + q[None, :] * t


def dominant_angle(segments: list[tuple[np.ndarray, np.ndarray]]) -> float:
    """Principal direction (radians in [0, pi/2)) of segments [(p, q)] or [(p, q, unit_dir)]
    (p, q (2,) float xy), length-weighted circular mean of 4 theta (directions modulo 90
    degrees)."""
    z = 0j
    for seg in segments:
        p, q = seg[0], seg[1]
        d = q - p
        L = math.hypot(d[0], d[1])
        if len(seg) > 2 and seg[2] is not None:
            d = seg[2]  # a better unit direction (pixel fit)
        if L > 0:
            a = 4 * math.atan2(d[1], d[0])
            z += L * complex(math.cos(a), math.sin(a))
    if abs(z) == 0:
        return 0.0
    return (math.atan2(z.imag, z.real) / 4.0) % (math.pi / 2)


def _deviation(p, q, theta) -> float:
    """Angle (radians) between p->q and the nearest principal direction theta + k pi/2."""
    d = q - p
    rel = (math.atan2(d[1], d[0]) - theta) % (math.pi / 2)
    return min(rel, math.pi / 2 - rel)


def _pieces(nodes, edges, dist, cfg):
    """Douglas-Peucker pieces of every edge, as chains (one list of _Seg per edge, in order)."""
    chains: list[list[_Seg]] = []
    for i, j, poly in edges:
        poly = np.asarray(poly, dtype=np.float64)
        if len(poly) < 2:
            continue
        width = _median_width(dist, poly)
        chord = float(np.hypot(*(poly[-1] - poly[0])))
        closed = i == j and chord < 1.0
        eps = max(cfg.dp_tol_min_px, cfg.dp_tol_per_width * width)
        ap = cv2.approxPolyDP(poly.astype(np.float32).reshape(-1, 1, 2), eps, closed).reshape(-1, 2)
        ap = ap.astype(np.float64)
        if closed:
            ap = np.vstack([ap, ap[:1]])
        # pixel runs of each piece (approxPolyDP returns a subset of the chain's points);
        # the ends (junction blobs, where the skeleton bends) are trimmed by one width
        key = {(float(x), float(y)): k for k, (x, y) in enumerate(poly)}
        idx = [key.get((float(x), float(y))) for x, y in ap]
        chain = []
        for n_, (a, b) in enumerate(zip(ap[:-1], ap[1:])):
            if np.hypot(*(b - a)) == 0:
                continue
            i0, i1 = idx[n_], idx[n_ + 1]
            run = None
            if i0 is not None and i1 is not None and i1 > i0:
                trim = int(math.ceil(width))
                if i1 - i0 > 2 * trim + 3:
                    run = poly[i0 + trim:i1 - trim + 1]
            chain.append(_Seg(a.copy(), b.copy(), width, -1, run))
        if chain:
            chains.append(chain)
    return chains


def _direction(s: _Seg) -> np.ndarray:
    """Unit direction of a piece: principal axis of its inner pixels when it has enough,
    else its chord (junction nodes sit off the centre-line by a pixel or two)."""
    d = s.q - s.p
    if s.pts is not None and len(s.pts) >= 5:
        c = s.pts - s.pts.mean(axis=0)
        _, _, vt = np.linalg.svd(c, full_matrices=False)
        v = vt[0]
        return v if float(v @ d) >= 0 else -v
    return d / max(float(np.hypot(*d)), 1e-12)


def _snap_one(s, theta, tol, axes):
    d = _direction(s)
    ang = math.atan2(d[1], d[0])
    rel = (ang - theta) % (math.pi / 2)
    if min(rel, math.pi / 2 - rel) > tol:
        return _Seg(s.p, s.q, s.width, -1)
    k = int(round(((ang - theta) % math.pi) / (math.pi / 2))) % 2
    a, n = axes[k], axes[1 - k]
    m = 0.5 * (s.p + s.q)
    if s.pts is not None and len(s.pts) >= 5:  # offset across from the pixels, not the ends
        m = m + (float(s.pts.mean(axis=0) @ n) - float(m @ n)) * n
    proj = abs(float((s.q - s.p) @ a))
    return _Seg(m - 0.5 * proj * a, m + 0.5 * proj * a, s.width, k)


def _is_leaf(a, b, c, cfg) -> bool:
    """Piece a-b ending at b where a curved run b..c starts: a door leaf hinged at a when
    |a-c| ~ |a-b| (both the door radius) and a-c is perpendicular to a-b (the quarter swing)."""
    r1 = float(np.hypot(*(b - a)))
    r2 = float(np.hypot(*(c - a)))
    if r1 <= 0 or r2 <= 0 or abs(r1 - r2) > cfg.leaf_radius_tol * r1:
        return False
    cosang = float((b - a) @ (c - a)) / (r1 * r2)
    return abs(cosang) <= math.sin(math.radians(cfg.leaf_angle_tol_deg))


def _snap(chains, theta, cfg):
    """Snap pieces within snap_deg of an axis onto it (about their midpoint); drop short oblique
    pieces (curves: door swings) and the door leaf next to a swing (:func:`_is_leaf`)."""
    tol = math.radians(cfg.snap_deg)
    axes = [np.array([math.cos(theta), math.sin(theta)]),
            np.array([-math.sin(theta), math.cos(theta)])]
    out, n_leaf = [], 0
    for chain in chains:
        sn = [_snap_one(s, theta, tol, axes) for s in chain]
        curved = [s.axis < 0 and s.length < cfg.keep_oblique_min_px for s in sn]
        drop = list(curved)
        # runs of curved pieces; test the straight neighbours at both ends of each run
        k = 0
        while k < len(sn):
            if not curved[k]:
                k += 1
                continue
            e = k
            while e + 1 < len(sn) and curved[e + 1]:
                e += 1
            run_start, run_end = chain[k].p, chain[e].q
            if k - 1 >= 0 and not curved[k - 1] and _is_leaf(chain[k - 1].p, run_start, run_end, cfg):
                drop[k - 1] = True
                n_leaf += 1
            if e + 1 < len(sn) and not curved[e + 1] and _is_leaf(chain[e + 1].q, run_end, run_start, cfg):
                drop[e + 1] = True
                n_leaf += 1
            k = e + 1
        out.extend(s for s, d in zip(sn, drop) if not d)
    log.debug("snap: %d door leaves dropped", n_leaf)
    return out, axes


def _merge(segs, axes, cfg):
    """Merge collinear, overlapping or nearly touching pieces of each axis."""
    out = [s for s in segs if s.axis < 0]
    for k in (0, 1):
        a, n = axes[k], axes[1 - k]
        rows = []
        for s in segs:
            if s.axis != k:
                continue
            u0, u1 = sorted((float(s.p @ a), float(s.q @ a)))
            rows.append([u0, u1, float(0.5 * (s.p + s.q) @ n), s.width])
        if not rows:
            continue
        rows.sort(key=lambda r: r[2])
        # cluster by offset across (sorted sweep), then sweep along within each cluster
        clusters, cur = [], [rows[0]]
        for r in rows[1:]:
            tol = max(cfg.collinear_tol_px, 0.5 * max(r[3], cur[-1][3]))
            if r[2] - cur[-1][2] <= tol:
                cur.append(r)
            else:
                clusters.append(cur)
                cur = [r]
        clusters.append(cur)
        for cl in clusters:
            cl.sort(key=lambda r: r[0])
            groups, g = [], [cl[0]]
            end = cl[0][1]
            for r in cl[1:]:
                gap = max(cfg.merge_gap_min_px, cfg.merge_gap_per_width * max(r[3], g[-1][3]))
                if r[0] - end <= gap:
                    g.append(r)
                    end = max(end, r[1])
                else:
                    groups.append(g)
                    g, end = [r], r[1]
            groups.append(g)
            for g in groups:
                u0 = min(r[0] for r in g)
                u1 = max(r[1] for r in g)
                wts = np.array([r[1] - r[0] + 1e-6 for r in g])
                v = float(np.average([r[2] for r in g], weights=wts))
                w = float(np.average([r[3] for r in g], weights=wts))
                out.append(_Seg(u0 * a + v * n, u1 * a + v * n, w, k))
    return out


def _extend(segs, cfg):
    """Extend or trim each end of a snapped piece to the centre-line of a perpendicular piece
    whose line passes within reach (T and L junctions). Vectorized over the other pieces."""
    snapped = [s for s in segs if s.axis >= 0 and s.length > 0]
    if len(snapped) < 2:
        return segs
    P = np.array([s.p for s in snapped])
    Q = np.array([s.q for s in snapped])
    L = np.hypot(*(Q - P).T)
    D = (Q - P) / L[:, None]
    Wd = np.array([s.width for s in snapped])
    AX = np.array([s.axis for s in snapped])
    NRM = np.column_stack([-D[:, 1], D[:, 0]])
    R2 = np.maximum(cfg.extend_min_px, cfg.extend_per_width * Wd)
    for k, s in enumerate(snapped):
        d = D[k]
        reach = max(cfg.extend_min_px, cfg.extend_per_width * s.width)
        cand = np.nonzero(AX != s.axis)[0]
        if cand.size == 0:
            continue
        for end, sign in (("p", -1.0), ("q", 1.0)):
            e = getattr(s, end)
            den = NRM[cand] @ d
            ok = np.abs(den) > 1e-9
            c = cand[ok]
            if c.size == 0:
                continue
            t = np.einsum("ij,ij->i", P[c] - e, NRM[c]) / den[ok]
            x = e[None, :] + t[:, None] * d[None, :]
            along = np.einsum("ij,ij->i", x - P[c], D[c])
            good = ((np.abs(t) <= np.maximum(reach, 0.5 * Wd[c] + 1)) & (along >= -R2[c])
                    & (along <= L[c] + R2[c])
                    # only move outward, or inward by at most half the other wall's width
                    & (t * sign >= -(0.5 * Wd[c] + 1.0)))
            if not good.any():
                continue
            g = np.nonzero(good)[0]
            j = g[np.argmin(np.abs(t[g]))]
            setattr(s, end, x[j].copy())
    return segs


def _extend_on_ink(segs, ink: np.ndarray, cfg):
    """Extend a free end of a snapped piece to a perpendicular piece ahead of it, further than
    :func:`_extend` reaches (up to ``extend_ink_per_width`` widths), when the ink runs on along
    the whole way (at least ``extend_ink_fraction`` of the pixels): the skeleton of a wall end
    at a door jamb bends into the junction of the leaf and the arc and stops short."""
    snapped = [s for s in segs if s.axis >= 0 and s.length > 0]
    h, w = ink.shape
    for axis in (0, 1):  # the pieces of one axis against those of the other (not moved meanwhile)
        others = [o for o in snapped if o.axis == 1 - axis]
        if not others:
            continue
        P = np.array([o.p for o in others])
        L = np.array([o.length for o in others])
        D = np.array([o.q - o.p for o in others]) / L[:, None]
        N = np.column_stack([-D[:, 1], D[:, 0]])
        Wd = np.array([o.width for o in others])
        for s in (s for s in snapped if s.axis == axis):
            d = (s.q - s.p) / s.length
            reach = max(cfg.extend_min_px, cfg.extend_ink_per_width * s.width)
            for end, sign in (("p", -1.0), ("q", 1.0)):
                e = getattr(s, end)
                den = N @ (sign * d)
                ok = np.abs(den) > 1e-9
                t = np.full(len(others), np.inf)
                t[ok] = np.einsum("ij,ij->i", P[ok] - e, N[ok]) / den[ok]  # distance ahead, outward
                x = e[None, :] + t[:, None] * (sign * d)[None, :]
                along = np.einsum("ij,ij->i", x - P, D)
                good = (ok & (t >= -0.5 * Wd - 1.0) & (t <= reach) & (along >= -0.5 * s.width)
                        & (along <= L + 0.5 * s.width))
                if not good.any():
                    continue
                j = np.flatnonzero(good)[np.argmin(np.abs(t[good]))]
                if t[j] <= max(cfg.extend_min_px, cfg.extend_per_width * s.width):
                    continue  # within _extend's reach (done there)
                pts = _sample(e, x[j])
                c = np.clip(np.rint(pts).astype(int), 0, [w - 1, h - 1])
                if ink[c[:, 1], c[:, 0]].mean() >= cfg.extend_ink_fraction:
                    setattr(s, end, x[j].copy())
    return segs


def _tread_lines(segs, idx, a, n, gap: float):
    """Pieces of one axis joined into lines: same offset across (within 1.5 px) and gaps along
    of at most ``gap`` (a tread line cut by a label, a leader or an arrow crossing the stair).
    Returns [(u0, u1, v, width, member indices)], sorted by v."""
    pieces = []
    for i in idx:
        s = segs[i]
        u0, u1 = sorted((float(s.p @ a), float(s.q @ a)))
        pieces.append((float(0.5 * (s.p + s.q) @ n), u0, u1, i))
    pieces.sort()
    lines: list[list] = []
    for v, u0, u1, i in pieces:
        for ln in lines[-8:]:  # the lines just before in v
            if abs(ln[2] - v) <= 1.5 and (u0 - ln[1] <= gap and ln[0] - u1 <= gap):
                ln[0], ln[1] = min(ln[0], u0), max(ln[1], u1)
                ln[4].append(i)
                break
        else:
            lines.append([u0, u1, v, 0.0, [i]])
    for ln in lines:
        ln[3] = float(np.median([segs[i].width for i in ln[4]]))
    return sorted((tuple(ln) for ln in lines), key=lambda ln: ln[2])


#: how far (in tread spacings, about a door's width) a wall may pause and run on, collinear
RUN_ON_SPACINGS = 4.0


def _runs_on(lines, j: int, block, spacing: float, w_tread: float) -> bool:
    """Whether line ``j`` continues, collinear (its offset within max(3 px, 1.5 widths)), into a
    line outside ``block`` that starts on ``j`` or within :data:`RUN_ON_SPACINGS` tread
    spacings of one of its ends (a door opening beside the stair) and reaches on beyond it: then
    it is part of a longer wall (the corridor wall at the foot of the stair), not a tread. Both
    must be clearly thicker than the treads (``w_tread``, 1.5 times)."""
    u0, u1, v, w = lines[j][:4]
    if w < 1.5 * w_tread:  # as thin as the treads: a tread (a dog-leg's treads may line up)
        return False
    tol = max(3.0, 1.5 * w)
    reach = RUN_ON_SPACINGS * spacing
    length = u1 - u0
    for i, ln in enumerate(lines):
        if (i == j or i in block or abs(ln[2] - v) > tol or ln[1] - ln[0] < 0.25 * length
                or ln[3] < 1.5 * w_tread):
            continue
        right = ln[1] > u1 + 2.0 and u0 <= ln[0] <= u1 + reach
        left = ln[0] < u0 - 2.0 and u0 - reach <= ln[1] <= u1
        if right or left:
            return True
    return False


def _drop_hatching(segs, axes, cfg):
    """Drop runs of >= hatch_min_lines parallel overlapping lines with small regular spacing
    (stair treads); a line may be in pieces (:func:`_tread_lines`)."""
    if not segs:
        return segs
    wmed = float(np.median([s.width for s in segs]))
    spacing = max(cfg.hatch_min_spacing_px, cfg.hatch_max_spacing_per_width * wmed)

    def similar(wc, wj):
        return abs(wc - wj) <= max(cfg.hatch_width_tol * max(wc, wj), cfg.hatch_width_slack_px)

    drop = set()
    for k in (0, 1):
        a, n = axes[k], axes[1 - k]
        lines = _tread_lines(segs, [i for i, s in enumerate(segs) if s.axis == k], a, n, spacing)
        # chains of lines overlapping along by >= 60 % with spacing across <= spacing
        used: set[int] = set()
        for i, li in enumerate(lines):
            if i in used or li[3] > 1.5 * wmed:
                continue
            chain = [i]
            for j in range(i + 1, len(lines)):
                lj, lc = lines[j], lines[chain[-1]]
                if j in used or lj[2] <= lc[2]:
                    continue
                if lj[2] - lc[2] > spacing:
                    if lj[2] - lc[2] > 2 * spacing:
                        break
                    continue
                ov = min(lc[1], lj[1]) - max(lc[0], lj[0])
                # hatching: similar lengths, mostly overlapping, not thicker than usual
                if ov >= 0.6 * max(lc[1] - lc[0], lj[1] - lj[0]) and lj[3] <= 1.5 * wmed and similar(lc[3], lj[3]):
                    chain.append(j)
            # a line that runs on, collinear, beyond the run is a wall the treads end at (the
            # corridor wall at the foot of the stair), not a tread
            w_tread = float(np.median([lines[c][3] for c in chain]))
            chain = [c for c in chain if not _runs_on(lines, c, chain, spacing, w_tread)]
            if len(chain) < cfg.hatch_min_lines:
                continue
            used.update(chain)
            # lines inside the hatched block go as well, and those up to hatch_label_gap
            # spacings beyond its first and last line (a label across the treads, "UP" or the
            # stair's name, cuts the run in two)
            u0 = min(lines[c][0] for c in chain) - 0.5 * spacing
            u1 = max(lines[c][1] for c in chain) + 0.5 * spacing
            reach = cfg.hatch_label_gap * spacing
            wch = float(np.median([lines[c][3] for c in chain]))
            block = set(chain)
            grown = True
            while grown:  # the block grows line by line, up and down the stair
                v0 = min(lines[c][2] for c in block) - reach
                v1 = max(lines[c][2] for c in block) + reach
                grown = False
                for j, lj in enumerate(lines):
                    if (j not in used and j not in block and v0 < lj[2] < v1 and lj[0] >= u0 and lj[1] <= u1
                            and lj[3] <= max((1.0 + cfg.hatch_width_tol) * wch, wch + cfg.hatch_width_slack_px)
                            and not _runs_on(lines, j, block, spacing, wch)):
                        block.add(j)
                        grown = True
            used.update(block)
            for c in used:
                drop.update(lines[c][4])
    return [s for i, s in enumerate(segs) if i not in drop]


def vectorize_walls(ink_clean, skeleton_graph_result, dist, cfg: VectorizeConfig | None = None,
                    dominant_angle_rad: float | None = None) -> list[Wall]:
    """Straight wall centre-lines from a skeleton graph.

    ``ink_clean`` (H, W) bool ink without symbols and text; ``skeleton_graph_result`` the
    ``(nodes (K, 2) float64, edges [(i, j, (M, 2) float64 xy)])`` of
    :func:`~.skeleton.skeleton_graph`; ``dist`` (H, W) float distance transform of the ink
    (distance of an ink pixel to the background, ``cv2.distanceTransform``). ``dominant_angle_rad``
    e.g. ``Outline.dominant_angle_rad``; None estimates it from the pieces. Returns the walls
    (``exterior`` False: see :func:`flag_exterior`). Raises :class:`InputError` on bad shapes.
    """
    cfg = cfg or VectorizeConfig()
    ink, dist = _check_inputs(ink_clean, dist)
    try:
        nodes, edges = skeleton_graph_result
    except (TypeError, ValueError):
        raise InputError("skeleton_graph_result must be (nodes, edges) from skeleton_graph") from None
    chains = _pieces(nodes, edges, dist, cfg)
    if not chains:
        return []
    if dominant_angle_rad is None:
        allp = [(s.p, s.q, _direction(s)) for c in chains for s in c]
        theta = dominant_angle(allp)
        # second pass on the pieces near the principal directions only (curves, oblique bits out)
        near = [t for t in allp if _deviation(np.zeros(2), t[2], theta) <= math.radians(cfg.snap_deg)]
        if near:
            theta = dominant_angle(near)
    else:
        theta = float(dominant_angle_rad) % (math.pi / 2)
    segs, axes = _snap(chains, theta, cfg)
    segs = _merge(segs, axes, cfg)
    segs = _drop_hatching(segs, axes, cfg)
    segs = _extend(segs, cfg)
    segs = _extend_on_ink(segs, ink, cfg)
    segs = _merge(segs, axes, cfg)
    walls = []
    for s in segs:
        minlen = max(cfg.min_len_px, cfg.min_len_per_width * s.width)
        if s.length < minlen:
            continue
        pts = _sample(s.p, s.q)
        w = _median_width(dist, pts[1:-1] if len(pts) > 2 else pts)
        walls.append(Wall(LineString([tuple(s.p), tuple(s.q)]), w))
    log.debug("vectorize_walls: %d edges, %d walls, dominant %.2f deg",
              len(edges), len(walls), math.degrees(theta))
    return walls


def flag_exterior(walls: list[Wall], outline_polygon, tol_px: float) -> list[Wall]:
    """Set ``exterior`` on walls lying, for at least 70 % of their length, within ``tol_px`` of
    the boundary of ``outline_polygon`` (shapely Polygon, centre line of the bold outline).
    Changes the walls in place and returns them."""
    if not (math.isfinite(tol_px) and tol_px > 0):
        raise InputError(f"tol_px must be > 0, got {tol_px}")
    if outline_polygon is None or outline_polygon.is_empty:
        raise InputError("outline polygon is empty")
    band = outline_polygon.boundary.buffer(tol_px)
    for w in walls:
        L = w.line.length
        w.exterior = bool(L > 0 and w.line.intersection(band).length >= 0.7 * L)
    return walls


def walls_from_ink(ink, cfg: VectorizeConfig | None = None,
                   dominant_angle_rad: float | None = None) -> list[Wall]:
    """Convenience: distance transform, Zhang-Suen thinning, spur pruning, skeleton graph and
    :func:`vectorize_walls` on an ink mask (H, W) bool."""
    from .binarize import stroke_widths
    from .skeleton import prune_spurs, skeleton_graph, thin

    cfg = cfg or VectorizeConfig()
    ink = np.asarray(ink)
    if ink.ndim != 2:
        raise InputError(f"expected an ink mask (H, W), got shape {ink.shape}")
    m = ink > 0
    if not m.any():
        return []
    dist = cv2.distanceTransform(m.astype(np.uint8), cv2.DIST_L2, 5)
    sw = np.atleast_1d(stroke_widths(m))
    bold = float(np.max(sw)) if sw.size else 3.0
    skel = prune_spurs(thin(m), max_len_px=max(3.0, cfg.spur_per_width * bold))
    return vectorize_walls(m, skeleton_graph(skel), dist, cfg, dominant_angle_rad)
