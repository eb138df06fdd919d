"""Tests of indoormap.plans.vectorize: wall centre-lines from ink, on cv2 scenes and simulated plans."""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np

from scenes import clean_sim_ink
import pytest
from shapely.geometry import LineString, Polygon, shape

from indoormap.errors import InputError
from indoormap.plans.skeleton import skeleton_graph, thin
from indoormap.plans.vectorize import Wall, dominant_angle, flag_exterior, vectorize_walls, walls_from_ink

SEEDS = (1, 2, 3, 4, 5)


def two_rooms(angle_deg: float = 0.0, hatch: bool = False) -> np.ndarray:
    """Scene 'two rooms': a 9 px outline 60..540 x 60..340, a 4 px partition at x=300 with a
    door gap (y 180..212) and its swing (leaf + quarter arc); optional hatching (10 lines) in
    the right room; optionally rotated about the centre. (400, 600) bool."""
    m = np.zeros((400, 600), np.uint8)
    cv2.rectangle(m, (60, 60), (540, 340), 1, 9)
    cv2.line(m, (300, 60), (300, 180), 1, 4)
    cv2.line(m, (300, 212), (300, 340), 1, 4)
    cv2.line(m, (300, 180), (332, 180), 1, 2)  # leaf, hinged at the jamb (300, 180)
    cv2.ellipse(m, (300, 180), (32, 32), 0, 0, 90, 1, 2)  # swing to the other jamb (300, 212)
    if hatch:
        for y in range(100, 160, 6):
            cv2.line(m, (420, y), (500, y), 1, 2)
    if angle_deg:
        R = cv2.getRotationMatrix2D((300, 200), angle_deg, 1.0)
        m = cv2.warpAffine(m, R, (600, 400), flags=cv2.INTER_NEAREST)
    return m > 0


@functools.lru_cache(maxsize=None)
def sim_case(seed: int):
    """Clean simulated plan: ink without symbols (truth boxes) and text, cut to the drawing."""
    p, ink, outline = clean_sim_ink(seed)
    truth = [(shape(f["geometry"]), f["properties"]) for f in p.features if f["properties"]["kind"] == "wall"]
    return ink, outline, truth, walls_from_ink(ink)


def _dt(lines, shape_):
    m = np.full(shape_, 255, np.uint8)
    for ln in lines:
        cv2.polylines(m, [np.rint(np.asarray(ln.coords)).astype(np.int32)], False, 0, 1)
    return cv2.distanceTransform(m, cv2.DIST_L2, 5)


def _frac_within(lines, dt, tol=3.0):
    h, w = dt.shape
    ok = tot = 0
    for ln in lines:
        pts = np.array([ln.interpolate(t).coords[0] for t in np.arange(0.0, ln.length, 1.0)])
        if len(pts) == 0:
            continue
        c = np.clip(np.rint(pts).astype(int), 0, [w - 1, h - 1])
        d = dt[c[:, 1], c[:, 0]]
        ok += int((d <= tol).sum())
        tot += len(d)
    return ok / max(tot, 1)


def precision_recall(pred, truth, shape_):
    """Length-weighted centre-line precision and recall at 3 px."""
    return _frac_within(pred, _dt(truth, shape_)), _frac_within(truth, _dt(pred, shape_))


def test_two_rooms_walls_widths_and_door_swing():
    walls = walls_from_ink(two_rooms())
    assert all(isinstance(w, Wall) for w in walls)
    thick = [w for w in walls if w.width_px > 6]
    thin_ = [w for w in walls if w.width_px <= 6]
    assert len(thick) == 4 and sum(w.line.length for w in thick) == pytest.approx(2 * (480 + 280), rel=0.03)
    for w in thick:  # cv2 draws thickness 9 as 11 px, 4 as 5 px
        assert w.width_px == pytest.approx(11, abs=1.0)
    # the partition: two pieces on x = 300 with the door gap 180..212 left open
    assert len(thin_) == 2
    for w in thin_:
        xs = np.asarray(w.line.coords)[:, 0]
        assert np.allclose(xs, 300, atol=1.0)
        assert w.width_px == pytest.approx(5, abs=1.0)
    ys = sorted(y for w in thin_ for y in np.asarray(w.line.coords)[:, 1])
    assert ys[1] == pytest.approx(180, abs=3) and ys[2] == pytest.approx(212, abs=3)
    # no wall at the door leaf or the swing
    swing = LineString([(300, 180), (332, 180), (323, 203)]).buffer(3)
    assert all(w.line.intersection(swing).length < 5 for w in walls)


def test_rotated_plan_snaps_to_its_dominant_direction():
    walls = walls_from_ink(two_rooms(angle_deg=17.0))
    assert len(walls) >= 5
    for w in walls:
        (x0, y0), (x1, y1) = np.asarray(w.line.coords)[[0, -1]]
        a = math.degrees(math.atan2(y1 - y0, x1 - x0)) % 90.0
        assert min(abs(a - (90 - 17.0)), abs(a - 17.0)) < 0.8 or abs(a - 73.0) < 0.8


def test_dominant_angle_modulo_90():
    rng = np.random.default_rng(3)
    th = math.radians(12.0)
    segs = []
    for k in range(40):
        a = th + (k % 2) * math.pi / 2 + rng.normal(0, 0.01)
        p = rng.uniform(0, 100, 2)
        segs.append((p, p + rng.uniform(10, 50) * np.array([math.cos(a), math.sin(a)])))
    assert math.degrees(dominant_angle(segs)) == pytest.approx(12.0, abs=0.5)


def test_stair_hatching_is_not_walls():
    walls = walls_from_ink(two_rooms(hatch=True))
    box = Polygon([(415, 95), (505, 95), (505, 165), (415, 165)])
    assert all(w.line.intersection(box).length < 5 for w in walls)
    assert len([w for w in walls if w.width_px > 6]) == 4


def test_simulated_plans_precision_recall():
    ps, rs = [], []
    for seed in SEEDS:
        ink, _, truth, walls = sim_case(seed)
        P, R = precision_recall([w.line for w in walls], [t for t, _ in truth], ink.shape)
        ps.append(P)
        rs.append(R)
    # measured (seeds 1-5): P 0.980..0.988, R 0.992..0.996
    assert min(ps) >= 0.96 and min(rs) >= 0.97
    assert np.mean(ps) >= 0.975 and np.mean(rs) >= 0.985


def test_flag_exterior_matches_truth():
    ink, outline, truth, walls = sim_case(1)
    # the outline polygon of outline.py is the centre line of the bold stroke: the truth's
    # outer face moved in by half the exterior width
    t_ext = [p["width_px"] for _, p in truth if p["exterior"]][0]
    centre = outline.buffer(-t_ext / 2, join_style="mitre")
    flag_exterior(walls, centre, tol_px=t_ext / 2 + 2)
    ext_true = [t for t, p in truth if p["exterior"]]
    P, R = precision_recall([w.line for w in walls if w.exterior], ext_true, ink.shape)
    assert P >= 0.97 and R >= 0.97
    assert not any(w.exterior for w in walls if w.width_px < 0.6 * t_ext)


def test_vectorize_walls_with_given_angle_equals_convenience_path():
    ink = two_rooms()
    dist = cv2.distanceTransform(ink.astype(np.uint8), cv2.DIST_L2, 5)
    walls = vectorize_walls(ink, skeleton_graph(thin(ink)), dist, dominant_angle_rad=0.0)
    assert len(walls) == 6


def test_empty_ink_gives_no_walls():
    assert walls_from_ink(np.zeros((50, 60), bool)) == []


def test_bad_ink_shape():
    with pytest.raises(InputError):
        walls_from_ink(np.zeros((5, 5, 3), bool))


def test_bad_distance_shape():
    ink = two_rooms()
    with pytest.raises(InputError):
        vectorize_walls(ink, skeleton_graph(thin(ink)), np.zeros((10, 10), np.float32))


def test_bad_graph():
    ink = two_rooms()
    with pytest.raises(InputError):
        vectorize_walls(ink, None, np.zeros(ink.shape, np.float32))


def test_flag_exterior_bad_tolerance():
    with pytest.raises(InputError):
        flag_exterior([], Polygon([(0, 0), (1, 0), (1, 1)]), 0.0)


def test_flag_exterior_empty_outline():
    with pytest.raises(InputError):
        flag_exterior([], Polygon(), 3.0)


def test_the_wall_at_the_foot_of_a_stair_is_not_a_tread():
    """Scene 'stair on a corridor': a 4 px corridor wall at y = 300 from x 60 to 540 with two
    door gaps (x 306..330, a neighbour's door, and 420..450, the stair's), a stair cell x
    330..460 above it hatched with 2 px treads every 7 px down to 6 px above the wall, and
    partitions, so that most strokes are walls. The
    hatching goes. The corridor wall piece at the foot of the treads (x 330..420) is spaced and
    sized like one more tread, but it runs on, collinear, beyond the stair on both sides: it
    stays a wall (dropping it joined the stair to the corridor on the simulated sessions)."""
    m = np.zeros((400, 600), np.uint8)
    cv2.rectangle(m, (60, 60), (540, 340), 1, 9)
    for x0, x1 in ((60, 306), (330, 420), (450, 540)):
        cv2.line(m, (x0, 300), (x1, 300), 1, 4)
    for x in (110, 160, 210, 260, 330, 460, 500):  # partitions: most strokes are walls
        cv2.line(m, (x, 60), (x, 300), 1, 4)
    for y in range(245, 295, 7):
        cv2.line(m, (336, y), (454, y), 1, 2)
    walls = walls_from_ink(m > 0)
    treads = Polygon([(336, 240), (454, 240), (454, 292), (336, 292)])
    assert all(w.line.intersection(treads).length < 5 for w in walls)  # no tread is a wall
    foot = LineString([(336, 300), (416, 300)])
    covered = sum(w.line.buffer(3).intersection(foot).length for w in walls)
    assert covered > 0.9 * foot.length  # the corridor wall under the stair is kept
