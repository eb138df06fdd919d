"""Map matching of simulated foot tracks in generated two-storey buildings.

Scene ``two_storey(floor_seed)``: a floor from ``indoormap.sim.floorplan.generate_floor`` (plan
y down) turned into the local frame ((x, y) -> (x, -y), then the building rotated by 23 deg),
stacked twice (z 0 and 3 m). The true walk (``true_walk``): along the corridor, into two rooms
through their doors and out, into the stair room, up a flight to floor 1, out into floor 1's
corridor to its east end and back. Its IMU version (``imu_version``): rotated by -(90 + 2.5) deg
about the first footfall, strides scaled 1.03 with 1 % noise, a heading random walk of 0.3 deg
per stride plus a drift of 0.01 deg per stride, 1 cm height noise.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from shapely import linestrings
from shapely.affinity import affine_transform
from shapely.geometry import LineString
from shapely.ops import unary_union

from indoormap.errors import InputError
from indoormap.fusion.mapmatch import (MatchConfig, aligned_track, match_track, matched_track,
                                       wall_crossings)
from indoormap.model.indoor import Door, Floor, IndoorModel, Room, Wall
from indoormap.sim.floorplan import generate_floor

ANGLE = math.radians(23.0)
CANDIDATES = [0.0, math.pi / 2, math.pi, 3 * math.pi / 2]
TRUE_ROT = math.pi / 2 + math.radians(2.5)


def _to_local(p):
    """Plan (x, y down) -> local: mirror y, rotate by ANGLE. (N, 2)."""
    p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
    c, s = math.cos(ANGLE), math.sin(ANGLE)
    return np.column_stack([c * p[:, 0] + s * p[:, 1], s * p[:, 0] - c * p[:, 1]])


def _geom(g):
    c, s = math.cos(ANGLE), math.sin(ANGLE)
    return affine_transform(g, [c, s, s, -c, 0.0, 0.0])


def two_storey(floor_seed: int):
    """(model, plan floor) of the named scene."""
    fl = generate_floor(np.random.default_rng(floor_seed), 0.3, 0.12)
    walls = tuple(Wall(_geom(line), fl.walls[i].thickness_m, fl.walls[i].exterior)
                  for i, line in fl.wall_pieces())
    doors = tuple(Door(_geom(LineString([d.a, d.b])), d.width_m) for d in fl.doors)
    rooms = tuple(Room(_geom(sp.polygon), sp.space, sp.label) for sp in fl.spaces)
    floors = tuple(Floor(level=k, z_m=3.0 * k, height_m=3.0, walls=walls, doors=doors, rooms=rooms,
                         outline=_geom(fl.outline)) for k in (0, 1))
    return IndoorModel(crs="EPSG:25832", origin=(500000.0, 5400000.0, 250.0), floors=floors), fl


def _sample(way, spacing, rng):
    """Footfalls along the polyline ``way`` (plan frame) every ``spacing`` m (2 cm jitter)."""
    way = np.asarray(way, dtype=np.float64)
    seg = np.diff(way, axis=0)
    cum = np.r_[0.0, np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))]
    n = max(int(round(cum[-1] / spacing)), 1)
    s = np.linspace(0.0, cum[-1], n + 1)
    s[1:-1] += rng.uniform(-0.02, 0.02, n - 1)
    return np.column_stack([np.interp(s, cum, way[:, 0]), np.interp(s, cum, way[:, 1])])


def true_walk(fl, rng):
    """(xy local (M, 2), z (M,), level (M,), stair (M,)) of the true footfalls."""
    yc = sum(fl.corridor) / 2
    n_cells = sum(1 for sp in fl.spaces if sp.space != "corridor")
    cells = [(j, fl.spaces[j], fl.doors[j]) for j in range(n_cells)]
    stair = next(c for c in cells if c[1].space == "stair")
    rooms = sorted((c for c in cells if c[1].space == "room"), key=lambda c: (c[2].a[0] + c[2].b[0]) / 2)
    visit = [rooms[0], rooms[len(rooms) // 2]]
    x_start = 1.5
    way = [(x_start, yc)]
    for _, sp, d in visit:
        xd, yw, ny = (d.a[0] + d.b[0]) / 2, d.a[1], d.swing[1]
        way += [(xd, yc), (xd, yw + 0.9 * ny), sp.seed, (xd, yw + 0.9 * ny), (xd, yc)]
    _, sp, d = stair
    xd, yw, ny = (d.a[0] + d.b[0]) / 2, d.a[1], d.swing[1]
    way += [(xd, yc), (xd, yw + 0.9 * ny)]
    b = sp.polygon.bounds
    y_far = (b[3] if ny > 0 else b[1]) - 0.7 * ny
    level0 = _sample(way, 0.7, rng)
    flight = _sample([(xd, yw + 0.9 * ny), (xd, y_far)], 0.3, rng)[1:]
    way1 = [(xd, y_far), (xd, yw + 0.9 * ny), (xd, yc), (fl.length_m - 1.5, yc), (fl.length_m / 2, yc)]
    level1 = _sample(way1, 0.7, rng)[1:]
    xy = np.vstack([level0, flight, level1])
    z = np.r_[np.zeros(len(level0)), np.linspace(0, 3.0, len(flight) + 1)[1:], np.full(len(level1), 3.0)]
    st = np.r_[np.zeros(len(level0), bool), np.ones(len(flight), bool), np.zeros(len(level1), bool)]
    level = np.floor(z / 3.0 + 0.5).astype(int)
    return _to_local(xy), z, level, st


def imu_version(xy, z, rng, rot=TRUE_ROT, scale=1.03, walk_deg=0.3, drift_deg=0.01):
    """(t_start, t_end, xyz, floor) as the IMU would report the true footfalls."""
    d = np.diff(xy, axis=0)
    m = len(d)
    e = np.cumsum(rng.normal(0, math.radians(walk_deg), m)) + math.radians(drift_deg) * np.arange(1, m + 1)
    a = e - rot
    k = scale * (1 + rng.normal(0, 0.01, m))
    ca, sa = np.cos(a), np.sin(a)
    dd = np.column_stack([ca * d[:, 0] - sa * d[:, 1], sa * d[:, 0] + ca * d[:, 1]])
    p = np.vstack([[0.0, 0.0], np.cumsum(dd * k[:, None], axis=0)])
    zz = z + rng.normal(0, 0.01, len(z))
    zz -= zz[0]
    t0 = 0.55 * np.arange(len(z))
    floor = np.floor(z / 3.0 + 0.5).astype(int)  # the IMU's floor index is right here
    return t0, t0 + 0.25, np.column_stack([p, zz]), floor, e


def _rms(a, b):
    return float(np.sqrt(np.mean(np.sum((a[:, :2] - b[:, :2]) ** 2, axis=1))))


def _room(model, level, x, y):
    r = model.floor(int(level)).room_at(x, y)
    return "" if r is None else (r.name or r.space)


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


FIGURES = {}


@pytest.mark.parametrize("floor_seed", [1, 2, 3])
@pytest.mark.parametrize("noise_seed", [10, 11])
def test_matched_track_follows_truth(floor_seed, noise_seed):
    model, fl = two_storey(floor_seed)
    rng = np.random.default_rng(noise_seed)
    xy, z, level, st = true_walk(fl, rng)
    assert len(wall_crossings(xy, level, model)) == 0  # the scene itself is sound
    t0, t1, xyz, floor, e = imu_version(xy, z, rng)
    start = xy[0] + rng.normal(0, 0.1, 2)
    tic = time.perf_counter()
    res = match_track(t0, t1, xyz, floor, st, model, start, 0, CANDIDATES, rng=np.random.default_rng(5))
    sec = time.perf_counter() - tic
    m = res.steps
    rms, rms_raw = _rms(m.xyz, xy), _rms(m.xyz_raw, xy)
    FIGURES[(floor_seed, noise_seed)] = (len(xy), rms_raw, rms, sec)
    print(f"floor {floor_seed} noise {noise_seed}: {len(xy)} footfalls, raw {rms_raw:.2f} m, "
          f"matched {rms:.3f} m, {sec:.2f} s, {res.candidates}")
    assert rms < 0.3
    assert rms_raw > 2 * rms
    chosen = min(range(4), key=lambda k: abs(_wrap(CANDIDATES[k] - res.frame["rotation_rad"])))
    assert chosen == 1
    # the track-mean rotation: the true one less the mean heading error of the IMU
    assert abs(_wrap(res.rotation_rad - (TRUE_ROT - e.mean()))) < math.radians(1.5)
    assert np.array_equal(m.floor, level)
    assert res.crossings == 0 and len(wall_crossings(m.xyz, m.floor, model)) == 0
    truth_rooms = np.array([_room(model, lv, x, y) for (x, y), lv in zip(xy, level)], dtype=object)
    assert np.mean(truth_rooms == m.room) >= 0.95
    assert np.all(m.spread >= 0) and m.spread[-1] < 1.5
    # the full-rate track passes through the matched footfalls
    tt = np.sort(np.r_[t0, t1, (t1[:-1] + t0[1:]) / 2])
    raw_full = np.column_stack([np.interp(tt, t0, xyz[:, k]) for k in range(3)])
    tr = matched_track(tt, raw_full, res)
    i = np.searchsorted(tt, t0)
    assert np.allclose(tr.xyz[i, :2], m.xyz[:, :2], atol=1e-6)
    assert np.allclose(tr.xyz[i, 2], 3.0 * level + (xyz[:, 2] - np.where(floor == 0, 0, 3.0)), atol=0.05)
    raw = aligned_track(tt, raw_full, res)
    assert np.allclose(raw.xyz[i], m.xyz_raw, atol=1e-9)


def test_deterministic_with_seed():
    model, fl = two_storey(4)
    rng = np.random.default_rng(1)
    xy, z, level, st = true_walk(fl, rng)
    t0, t1, xyz, floor, e = imu_version(xy, z, rng)
    cfg = MatchConfig(particles=600)
    a = match_track(t0, t1, xyz, floor, st, model, xy[0], 0, CANDIDATES, cfg, rng=np.random.default_rng(3))
    b = match_track(t0, t1, xyz, floor, st, model, xy[0], 0, CANDIDATES, cfg, rng=np.random.default_rng(3))
    c = match_track(t0, t1, xyz, floor, st, model, xy[0], 0, CANDIDATES, cfg, rng=np.random.default_rng(4))
    def figures(r):
        return [{k: v for k, v in c.items() if k != "seconds"} for c in r.candidates]

    assert np.array_equal(a.steps.xyz, b.steps.xyz) and figures(a) == figures(b)
    assert not np.array_equal(a.steps.xyz, c.steps.xyz)


def test_corner_cut_through_wall_does_not_survive():
    """The raw track (a 6 deg residual not in the candidates) cuts through the corridor wall
    next to a door; the matched one enters through the door."""
    model, fl = two_storey(2)
    rng = np.random.default_rng(7)
    yc = sum(fl.corridor) / 2
    room = next(j for j, sp in enumerate(fl.spaces) if sp.space == "room"
                and (fl.doors[j].a[0] + fl.doors[j].b[0]) / 2 > 12.0)
    d, sp = fl.doors[room], fl.spaces[room]
    xd, yw, ny = (d.a[0] + d.b[0]) / 2, d.a[1], d.swing[1]
    way = [(1.5, yc), (xd, yc), (xd, yw + 0.9 * ny), sp.seed]
    xy = _to_local(_sample(way, 0.7, rng))
    z = np.zeros(len(xy))
    level = np.zeros(len(xy), int)
    t0, t1, xyz, floor, e = imu_version(xy, z, rng, rot=math.radians(6.0), scale=1.0, walk_deg=0.1,
                                        drift_deg=0)
    st = np.zeros(len(xy), bool)
    res = match_track(t0, t1, xyz, floor, st, model, xy[0], 0, [0.0], rng=np.random.default_rng(1))
    raw_cross = wall_crossings(res.steps.xyz_raw, level, model)
    assert len(raw_cross) > 0  # the raw track goes through a wall
    assert res.crossings == 0 and len(wall_crossings(res.steps.xyz, level, model)) == 0
    assert res.steps.room[-1] == sp.label
    door = _geom(LineString([d.a, d.b])).buffer(0.07)
    path = LineString(res.steps.xyz[:, :2])
    assert path.intersects(door)  # it entered through the door
    # a short walk along one corridor: the residual is only loosely determined
    assert abs(_wrap(res.rotation_rad - (math.radians(6.0) - e.mean()))) < math.radians(3.0)


def test_bad_input():
    model, fl = two_storey(1)
    rng = np.random.default_rng(0)
    xy, z, level, st = true_walk(fl, rng)
    t0, t1, xyz, floor, e = imu_version(xy, z, rng)
    with pytest.raises(InputError, match="length"):
        match_track(t0[:-1], t1, xyz, floor, st, model, xy[0], 0, CANDIDATES)
    with pytest.raises(InputError, match="outside the outline"):
        match_track(t0, t1, xyz, floor, st, model, xy[0] + np.array([500.0, 0.0]), 0, CANDIDATES)
    with pytest.raises(InputError, match="start level 5"):
        match_track(t0, t1, xyz, floor, st, model, xy[0], 5, CANDIDATES)
    with pytest.raises(InputError, match="rotation"):
        match_track(t0, t1, xyz, floor, st, model, xy[0], 0, [])
    with pytest.raises(InputError, match="standard deviations"):
        match_track(t0, t1, xyz, floor, st, model, xy[0], 0, CANDIDATES, stride_sd=-0.1)
    with pytest.raises(InputError, match=r"\(M, 3\)"):
        match_track(t0, t1, xyz[:, :2], floor, st, model, xy[0], 0, CANDIDATES)


def test_wall_crossings_exact():
    model, fl = two_storey(1)
    yc = sum(fl.corridor) / 2
    ya = fl.walls[4].a[1]  # the corridor's top wall
    d = next(d for d in fl.doors if abs(d.a[1] - ya) < 1e-9)
    xd = (d.a[0] + d.b[0]) / 2
    x_wall = xd + 2.0 if xd + 2.0 < fl.length_m - 1 else xd - 2.0  # 2 m from the door: solid wall
    through_door = _to_local([(xd, yc), (xd, ya - 1.0)])
    through_wall = _to_local([(x_wall, yc), (x_wall, ya - 1.0)])
    lv = np.zeros(2, int)
    assert len(wall_crossings(through_door, lv, model)) == 0
    assert list(wall_crossings(through_wall, lv, model)) == [1]


def test_all_dead_recovers_and_warns():
    """A spurious 3 m sideways stride (through the corridor wall) and its way back kill every
    particle: the filter recovers (counted, warned), the path stays wall-free and returns to the
    truth."""
    model, fl = two_storey(3)
    rng = np.random.default_rng(2)
    xy, z, level, st = true_walk(fl, rng)
    t0, t1, xyz, floor, e = imu_version(xy, z, rng)
    k = 12  # in the corridor, before the first room
    jump = np.array([0.0, 3.0, 0.0])  # IMU frame: 3 m to the side (rotated by ~90 deg)
    rot = np.array([[math.cos(-TRUE_ROT), -math.sin(-TRUE_ROT)], [math.sin(-TRUE_ROT), math.cos(-TRUE_ROT)]])
    side = _to_local([(0.0, 1.0)])[0] - _to_local([(0.0, 0.0)])[0]  # plan y: across the corridor
    jump[:2] = rot @ (3.0 * side)
    bad = xyz.copy()
    bad[k:] += jump
    bad[k + 1:] -= jump  # one spurious stride there and back
    res = match_track(t0, t1, bad, floor, st, model, xy[0], 0, CANDIDATES, rng=np.random.default_rng(1))
    assert res.recoveries >= 1 and any("died" in w for w in res.warnings)
    assert res.crossings == 0 and len(wall_crossings(res.steps.xyz, res.steps.floor, model)) == 0
    # the survivors of the retry may have taken a door next to the glitch: the track is off
    # there for a while, then back on the truth
    assert _rms(res.steps.xyz, xy) < 0.5
    assert _rms(res.steps.xyz[k + 30:], xy[k + 30:]) < 0.3
    chosen = min(range(4), key=lambda j: abs(_wrap(CANDIDATES[j] - res.frame["rotation_rad"])))
    assert chosen == 1


def test_raster_is_conservative():
    """Every random stride the exact test finds touching a wall is also caught by the raster,
    and the raster flags few more (only strides grazing a wall)."""
    from indoormap.fusion.mapmatch import _rasterize, _test_strides

    model, fl = two_storey(5)
    cfg = MatchConfig()
    ras = _rasterize(model, cfg)
    rng = np.random.default_rng(0)
    n = 20000
    a = _to_local(np.column_stack([rng.uniform(0.5, fl.length_m - 0.5, n),
                                   rng.uniform(0.5, fl.depth_m - 0.5, n)]))
    ang = rng.uniform(0, 2 * math.pi, n)
    b = a + 0.7 * np.column_stack([np.cos(ang), np.sin(ang)])
    lv = np.zeros(n, np.int64)
    f = _test_strides(a[:, 0], a[:, 1], b[:, 0], b[:, 1], lv, lv, ras.masks, ras.x0, ras.y0, 1 / ras.cell)
    raster = (f & 1) > 0
    xy = np.empty((2 * n, 2))
    xy[0::2], xy[1::2] = a, b
    exact = np.zeros(n, bool)
    hit = wall_crossings(xy, np.zeros(2 * n, int), model, cfg.wall_margin_m)
    hit = hit[hit % 2 == 1]  # the strides a -> b (odd indices), not b -> next a
    exact[(hit - 1) // 2] = True
    assert exact.sum() > 1000
    assert not np.any(exact & ~raster)
    extra = raster & ~exact
    assert extra.sum() < 0.25 * exact.sum()  # a band of ~1.2 cells either side of a wall
    # the extra ones graze a wall
    bodies = unary_union([w.line.buffer(w.thickness_m / 2 - cfg.wall_margin_m, cap_style="flat")
                          for w in model.floors[0].walls])
    segs = linestrings(np.stack([a[extra], b[extra]], axis=1))
    # dilation 1.2 cells + a cell centre 0.71 cells from a sample + half-cell sampling
    # + the rasterizer's edge rule
    gap = bodies.distance(segs)
    assert np.all(gap <= 2.5 * ras.cell), np.sort(gap)[-5:]


def test_splice_repairs_a_mean_through_a_jamb():
    """A mean path pushed sideways into a door jamb gets its crossing strides (only those, and
    their nearest neighbours) from a wall-free lineage."""
    from indoormap.fusion.mapmatch import _splice

    model, fl = two_storey(1)
    rng = np.random.default_rng(0)
    yc = sum(fl.corridor) / 2
    j = next(j for j, sp in enumerate(fl.spaces) if sp.space == "room")
    d, sp = fl.doors[j], fl.spaces[j]
    xd, yw, ny = (d.a[0] + d.b[0]) / 2, d.a[1], d.swing[1]
    plan = _sample([(1.5, yc), (xd, yc), (xd, yw + 0.9 * ny), sp.seed], 0.7, rng)
    shifted = plan.copy()
    near = np.abs(plan[:, 1] - yw) < 1.2
    shifted[near, 0] += 0.8 * d.width_m  # into the jamb
    truth, mean = _to_local(plan), _to_local(shifted)
    lv = np.zeros(len(plan), int)
    assert len(wall_crossings(mean, lv, model)) > 0 and len(wall_crossings(truth, lv, model)) == 0
    xy, levels = _splice(mean, lv, truth[None], lv[None], model, 0.02)
    assert len(wall_crossings(xy, levels, model)) == 0
    changed = np.flatnonzero(np.any(xy != mean, axis=1))
    assert len(changed) and np.allclose(xy[changed], truth[changed])
    assert len(changed) <= near.sum() + 4  # a local repair, not the whole lineage


def test_floor_change_outside_a_stair_kills():
    """The IMU reports a floor change in the corridor, far from the stair: no particle may take
    it (every one dies, the recovery is counted and warned about)."""
    model, fl = two_storey(2)
    rng = np.random.default_rng(4)
    xy, z, level, st = true_walk(fl, rng)
    t0, t1, xyz, floor, e = imu_version(xy, z, rng)
    n = 15
    fake = np.zeros(n, int)
    fake[10:] = 1
    cfg = MatchConfig(particles=500)
    ok = match_track(t0[:n], t1[:n], xyz[:n], np.zeros(n, int), st[:n], model, xy[0], 0, [math.pi / 2], cfg)
    bad = match_track(t0[:n], t1[:n], xyz[:n], fake, st[:n], model, xy[0], 0, [math.pi / 2], cfg)
    assert ok.recoveries == 0 and not ok.warnings
    assert bad.recoveries == 1 and bad.candidates[0]["deaths"] >= 500
    assert any("died" in w for w in bad.warnings)


def test_floors_without_stair_spaces_accept_floor_changes_with_a_warning():
    """A plan that shows no stairwell cannot constrain where the floor changes: the change is
    accepted anywhere on that floor, and the result says so."""
    import dataclasses

    model, fl = two_storey(1)
    rng = np.random.default_rng(10)
    xy, z, level, st = true_walk(fl, rng)
    t0, t1, xyz, floor, _e = imu_version(xy, z, rng)
    bare = dataclasses.replace(model, floors=tuple(
        dataclasses.replace(f, rooms=tuple(dataclasses.replace(r, space="room") if r.space == "stair" else r
                                           for r in f.rooms)) for f in model.floors))
    assert not any(f.stairs for f in bare.floors)
    res = match_track(t0, t1, xyz, floor, st, bare, xy[0], 0, CANDIDATES, MatchConfig(particles=600),
                      rng=np.random.default_rng(5))
    assert any("no stair space on floor(s) 0, 1" in w for w in res.warnings)
    assert res.recoveries == 0 and res.crossings == 0
    assert np.array_equal(res.steps.floor, level)
    assert _rms(res.steps.xyz, xy) < 0.4
