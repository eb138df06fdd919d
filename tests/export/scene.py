"""A synthetic fused session for the exporter tests: :func:`session_result`.

The building ("two_floor_office"): a 20 x 10 m outline in EPSG:25832 with the local origin at
(513000, 5402000, 250 m) (near Stuttgart, lon/lat ~ (9.177, 48.768)), two floors (level 0 at
z 0, level 1 at z 3 m, storey height 3 m) with the same layout: a corridor along y 4..6 m, two
rooms south of it (x 0..10, 10..20), two rooms and a stair room north of it (x 0..8, 8..16,
16..20). Walls on the cell boundaries (exterior 0.3 m, interior 0.2 m thick) cut by 1 m door
gaps; rooms are the cells shrunk by half the wall thickness. Floor 0 carries two symbols
(a fire extinguisher F001 and an emergency exit E001) and the "you are here" at (2, 5).

The walk starts at "you are here", goes east along the corridor, climbs the stairs (z 0 -> 3 m
inside the stair room) and walks west along the corridor of floor 1 into room 1.03. The matched
footfalls are 0.7 m apart, one a second; the raw track is the matched one turned by 2 degrees
about the start and stretched by 2 % (plus 2 cm noise): what an uncorrected IMU would give.
Two RGB-D captures (room 0.01 on floor 0, room 1.04 on floor 1; the second flagged) hold a few
thousand coloured points on the room's floor and walls.

Everything is seeded; :func:`session_result` (``seed``) is the stable entry point that other
tests import.
"""

from __future__ import annotations

import math

import numpy as np
from shapely.geometry import LineString, Point, box

from indoormap.model.indoor import Door, Floor, IndoorModel, Room, Symbol, Wall
from indoormap.model.results import Capture, MatchedSteps, SessionResult, Track

CRS = "EPSG:25832"
ORIGIN = (513000.0, 5402000.0, 250.0)
SIZE = (20.0, 10.0)
STOREY_M = 3.0
EXT_T, INT_T = 0.3, 0.2
STRIDE_M = 0.7
TRACK_HZ = 20.0

# cells: (x0, y0, x1, y1, space, name suffix)
CELLS = (
    (0.0, 0.0, 10.0, 4.0, "room", "01"),
    (10.0, 0.0, 20.0, 4.0, "room", "02"),
    (0.0, 6.0, 8.0, 10.0, "room", "03"),
    (8.0, 6.0, 16.0, 10.0, "room", "04"),
    (16.0, 6.0, 20.0, 10.0, "stair", "ST"),
    (0.0, 4.0, 20.0, 6.0, "corridor", "C"),
)
# door gaps (x0, x1) on the corridor walls y = 4 and y = 6
DOORS_Y4 = ((4.0, 5.0), (14.0, 15.0))
DOORS_Y6 = ((3.0, 4.0), (11.0, 12.0), (17.0, 18.0))


def _gapped(y: float, gaps) -> list[LineString]:
    """The wall y = const from x 0..20 cut at the door gaps."""
    xs = [0.0] + [v for g in gaps for v in g] + [SIZE[0]]
    return [LineString([(xs[i], y), (xs[i + 1], y)]) for i in range(0, len(xs), 2)]


def _floor(level: int) -> Floor:
    z = level * STOREY_M
    w, h = SIZE
    walls = [Wall(LineString(c), EXT_T, True) for c in
             (((0, 0), (w, 0)), ((w, 0), (w, h)), ((w, h), (0, h)), ((0, h), (0, 0)))]
    walls += [Wall(ln, INT_T) for ln in _gapped(4.0, DOORS_Y4) + _gapped(6.0, DOORS_Y6)]
    walls += [Wall(LineString([(10, 0), (10, 4)]), INT_T), Wall(LineString([(8, 6), (8, 10)]), INT_T),
              Wall(LineString([(16, 6), (16, 10)]), INT_T)]
    doors = tuple(Door(LineString([(a, 4.0), (b, 4.0)]), b - a) for a, b in DOORS_Y4) + \
        tuple(Door(LineString([(a, 6.0), (b, 6.0)]), b - a) for a, b in DOORS_Y6)
    rooms = []
    for x0, y0, x1, y1, space, suffix in CELLS:
        def half(v: float, edge: float) -> float:  # half the thickness of the wall at v
            return (EXT_T if v == edge else INT_T) / 2.0
        b = box(x0 + half(x0, 0.0), y0 + half(y0, 0.0), x1 - half(x1, w), y1 - half(y1, h))
        name = f"{level}.{suffix}" if space == "room" else (f"Stair {level}" if space == "stair" else f"Corridor {level}")
        rooms.append(Room(b, space, name))
    if level == 0:
        symbols = (Symbol(Point(1.0, 5.0), "fire_equipment", "F001", 0.93),
                   Symbol(Point(19.6, 5.0), "safe_condition", "E001", 0.88))
        yah = Point(2.0, 5.0)
    else:
        symbols, yah = (), None
    return Floor(level=level, z_m=z, height_m=STOREY_M, walls=tuple(walls), doors=doors, rooms=tuple(rooms),
                 symbols=symbols, outline=box(0, 0, w, h), you_are_here=yah, source=f"plan_{level}.jpg")


def model() -> IndoorModel:
    """The two-floor building (no randomness)."""
    return IndoorModel(crs=CRS, origin=ORIGIN, floors=(_floor(0), _floor(1)))


# the walk: (x, y, z) waypoints, local
WAYPOINTS = np.array([
    (2.0, 5.0, 0.0), (17.5, 5.0, 0.0), (17.5, 7.0, 0.0),           # corridor 0, into the stair room
    (19.2, 7.0, 0.0), (19.2, 9.2, 1.5), (17.0, 9.2, 1.5),           # up the first flight, landing
    (17.0, 7.0, 3.0), (17.5, 7.0, 3.0), (17.5, 5.0, 3.0),           # second flight, out to corridor 1
    (3.5, 5.0, 3.0), (3.5, 8.0, 3.0),                               # west, into room 1.03
])


def _resample(wp: np.ndarray, step: float) -> np.ndarray:
    seg = np.linalg.norm(np.diff(wp[:, :2], axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = int(math.floor(s[-1] / step))
    q = np.concatenate([np.arange(n + 1) * step, [s[-1]]]) if s[-1] - n * step > 0.2 else np.arange(n + 1) * step
    return np.stack([np.interp(q, s, wp[:, k]) for k in range(3)], axis=1)


def _track_from_steps(t_start, t_end, xyz) -> Track:
    """A foot track at TRACK_HZ: still between footfall and the next lift-off, linear in swing."""
    t = np.arange(0.0, t_end[-1] + 0.5, 1.0 / TRACK_HZ)
    # knots: the foot rests at xyz[i] from t_end[i] to t_start[i+1]
    kt = [0.0]
    kx = [xyz[0]]
    for i in range(len(t_end)):
        if i > 0:
            kt.append(t_end[i])
            kx.append(xyz[i])
        if i + 1 < len(t_end):
            kt.append(t_start[i + 1])
            kx.append(xyz[i])
    kt.append(t[-1])
    kx.append(xyz[-1])
    kt, kx = np.asarray(kt), np.asarray(kx)
    out = np.stack([np.interp(t, kt, kx[:, k]) for k in range(3)], axis=1)
    return Track(t=t, xyz=out)


def _steps(m: IndoorModel, rng) -> tuple[MatchedSteps, Track, Track]:
    xyz = _resample(WAYPOINTS, STRIDE_M)
    m_n = len(xyz)
    t_end = 1.0 + np.arange(m_n, dtype=np.float64)
    t_start = t_end - 0.6
    t_start[0] = 0.0
    d = np.diff(xyz[:, :2], axis=0)
    heading = np.concatenate([[np.nan], np.arctan2(d[:, 1], d[:, 0])])
    stride = np.concatenate([[0.0], np.linalg.norm(np.diff(xyz, axis=0), axis=1)])
    floor = np.rint(xyz[:, 2] / STOREY_M).astype(int)
    stair = (xyz[:, 2] > 0.01) & (xyz[:, 2] < STOREY_M - 0.01)
    rooms = []
    for p, lv in zip(xyz, floor):
        r = m.floor(int(lv)).room_at(p[0], p[1])
        rooms.append("" if r is None else (r.name or r.space))
    room = np.array(rooms, dtype=object)
    spread = rng.uniform(0.05, 0.35, m_n)
    a = math.radians(2.0)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    raw = xyz.copy()
    raw[:, :2] = (xyz[:, :2] - xyz[0, :2]) @ rot.T * 1.02 + xyz[0, :2]
    raw[1:, :2] += rng.normal(0.0, 0.02, (m_n - 1, 2))
    steps = MatchedSteps(t_start=t_start, t_end=t_end, xyz=xyz, xyz_raw=raw, heading=heading, stride=stride,
                         floor=floor, stair=stair, room=room, spread=spread)
    return steps, _track_from_steps(t_start, t_end, xyz), _track_from_steps(t_start, t_end, raw)


def _capture(name: str, room: Room, z: float, height: float, t0: float, n_points: int, rng,
             flagged: bool = False) -> Capture:
    """Coloured points on the floor and the four wall faces of ``room``; 10 frames turning on
    the spot at the room centre, 1.4 m above the floor."""
    x0, y0, x1, y1 = room.polygon.bounds
    n_floor = n_points // 3
    pts = [np.stack([rng.uniform(x0, x1, n_floor), rng.uniform(y0, y1, n_floor), np.full(n_floor, z)], axis=1)]
    cols = [np.tile([0.55, 0.45, 0.35], (n_floor, 1))]
    n_wall = (n_points - n_floor) // 4
    for k, ((ax, ay), (bx, by)) in enumerate((((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)),
                                             ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0)))):
        u = rng.uniform(0, 1, n_wall)
        pts.append(np.stack([ax + u * (bx - ax), ay + u * (by - ay), z + rng.uniform(0, height - 0.3, n_wall)], axis=1))
        cols.append(np.tile([0.9, 0.9 - 0.15 * k, 0.8], (n_wall, 1)))
    points = np.concatenate(pts)
    colors = np.clip(np.concatenate(cols) + rng.normal(0, 0.03, (len(points), 3)), 0, 1).astype(np.float32)
    k = 10
    c = np.array([(x0 + x1) / 2, (y0 + y1) / 2, z + 1.4])
    poses = np.tile(np.eye(4), (k, 1, 1))
    for i in range(k):
        yaw = 2 * math.pi * i / k
        cy, sy = math.cos(yaw), math.sin(yaw)
        # camera looks along its +z: horizontal, towards yaw; camera y down
        r = np.array([[-sy, 0.0, cy], [cy, 0.0, sy], [0.0, -1.0, 0.0]])
        poses[i, :3, :3] = r
        poses[i, :3, 3] = c
    t = t0 + np.arange(k) / 3.0
    reg = {"frames": k, "registered": k - (1 if flagged else 0), "breaks": 1 if flagged else 0}
    return Capture(name=name, t=t, poses=poses, points=points, colors=colors,
                   fitness=0.41 if flagged else 0.93, rmse_m=0.071 if flagged else 0.018, flagged=flagged,
                   note="fitness 0.41 below 0.6: left at the first guess" if flagged else "", registration=reg)


def session_result(seed: int = 0) -> SessionResult:
    """The fused session of the two-floor office (see the module docstring), seeded."""
    rng = np.random.default_rng(seed)
    m = model()
    steps, track, raw_track = _steps(m, rng)
    f0, f1 = m.floor(0), m.floor(1)
    caps = (_capture("room_001", f0.rooms[0], f0.z_m, f0.height_m, 3.0, 3000, rng),
            _capture("room_104", f1.rooms[3], f1.z_m, f1.height_m, 50.0, 2400, rng, flagged=True))
    return SessionResult(model=m, raw_track=raw_track, track=track, steps=steps, captures=caps,
                         warnings=("capture room_104: fitness 0.41 below 0.6",),
                         figures={"scene": "two_floor_office", "seed": seed})
