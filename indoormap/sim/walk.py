"""``indoormap simulate walk``: a foot-mounted IMU recording of a walk through a building,
with its ground truth.

Pipeline: :func:`indoormap.sim.building.generate_route` (footfalls) ->
:func:`indoormap.sim.gait.plan_motion` (foot pose as a smooth function of time) -> exact
specific force and angular rate of the sensor at every sample -> sensor mounting ->
:func:`indoormap.sim.imu_model.apply_errors` -> files.

Signals (sensor frame ``s``, world ENU ``w``): with the sensor-to-world rotation
``R_ws = R_wf M`` (``R_wf`` foot to world, ``M`` the mounting, sensor to foot), the sensor's
world acceleration ``a_w`` and gravity ``g_w = (0, 0, -9.80665)``::

    f_s = R_ws^T (a_w - g_w)          (at rest: +9.80665 on the axis pointing up)
    w_s = M^T w_f                     (w_f: the foot's body rate, rad/s)

(Titterton & Weston, *Strapdown Inertial Navigation Technology*, 2nd ed. 2004, sec. 3.2.)

OUT: ``imu.csv`` (canonical CSV), ``truth/trajectory.tum``, ``truth/steps.csv``,
``truth/walk.json``, ``summary.json`` (see docs/formats.md and :func:`simulate_walk`).
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from .building import KIND_CODES, Route, RouteParams, generate_route
from ..units import G0 as GRAVITY_MPS2
from .gait import FootGeometry, FootMotion, GaitParams, plan_motion, stride_for_speed
from .imu_model import SensorModel, apply_errors, sensor_model

log = logging.getLogger(__name__)

CHUNK = 20000  # samples evaluated at once (memory ~ 100 MB)


# --------------------------------------------------------------------------------------------
# mounting
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Mounting:
    """How the sensor sits on the foot.

    base : ``z-up`` (sensor x forward, y left, z up) or ``z-down`` (x forward, y right, z down:
        rotated 180 deg about x); then rotated by ``yaw_deg`` about the foot's vertical (turned
        in the shoe), ``pitch_deg`` and ``roll_deg``; then a random small tilt of up to
        ``tilt_deg`` about a random horizontal axis, drawn from the seed.
    """

    base: str = "z-up"
    yaw_deg: float = 0.0
    pitch_deg: float = 0.0
    roll_deg: float = 0.0
    tilt_deg: float = 3.0

    def text(self) -> str:
        parts = [self.base]
        for k in ("yaw", "pitch", "roll", "tilt"):
            v = getattr(self, f"{k}_deg")
            if (k != "tilt" and v != 0.0) or (k == "tilt" and v != 3.0):
                parts.append(f"{k}={v:g}")
        return ",".join(parts)


def parse_mounting(spec: str | Mounting) -> Mounting:
    """``z-up`` | ``z-down``, optionally followed by ``,yaw=DEG``, ``,pitch=DEG``, ``,roll=DEG``,
    ``,tilt=DEG`` (maximum random tilt, default 3; 0 for an exact mounting).

    Examples: ``z-down``, ``z-up,yaw=90``, ``z-down,yaw=-30,tilt=0``.
    """
    if isinstance(spec, Mounting):
        m = spec
    else:
        text = str(spec).strip().lower()
        parts = [p.strip() for p in text.split(",") if p.strip()]
        if not parts:
            raise InputError("empty mounting (use z-up or z-down)")
        kw: dict[str, float] = {}
        for p in parts[1:]:
            key, sep, val = p.partition("=")
            if not sep or key not in ("yaw", "pitch", "roll", "tilt"):
                raise InputError(f"mounting option {p!r} is not one of yaw=, pitch=, roll=, tilt=")
            try:
                kw[f"{key}_deg"] = float(val)
            except ValueError:
                raise InputError(f"mounting option {p!r}: {val!r} is not a number") from None
        m = Mounting(base=parts[0], **kw)
    if m.base not in ("z-up", "z-down"):
        raise InputError(f"mounting {m.base!r} is not z-up or z-down")
    for k in ("yaw_deg", "pitch_deg", "roll_deg", "tilt_deg"):
        if not math.isfinite(getattr(m, k)):
            raise InputError(f"mounting {k} is not finite")
    if not (0.0 <= m.tilt_deg <= 20.0):
        raise InputError(f"mounting tilt {m.tilt_deg} deg is outside 0..20")
    return m


def _rot(axis: int, a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    R = np.eye(3)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R[i, i] = R[j, j] = c
    R[i, j], R[j, i] = -s, s
    return R


def mounting_matrix(m: Mounting, rng: np.random.Generator) -> np.ndarray:
    """Sensor-to-foot rotation M (3, 3): v_foot = M v_sensor."""
    B = _rot(0, math.pi) if m.base == "z-down" else np.eye(3)
    E = (_rot(2, math.radians(m.yaw_deg)) @ _rot(1, math.radians(m.pitch_deg))
         @ _rot(0, math.radians(m.roll_deg)))
    # random tilt: angle U(0, tilt) about a random horizontal axis (Rodrigues' formula)
    ang = math.radians(m.tilt_deg) * float(rng.uniform(0.0, 1.0))
    phi = float(rng.uniform(0.0, 2 * math.pi))
    k = np.array([math.cos(phi), math.sin(phi), 0.0])
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    T = np.eye(3) + math.sin(ang) * K + (1 - math.cos(ang)) * (K @ K)
    return T @ E @ B


# --------------------------------------------------------------------------------------------
# quaternions (scalar first)
# --------------------------------------------------------------------------------------------


def quat_wxyz_from_matrix(R: np.ndarray) -> np.ndarray:
    """(N, 4) unit quaternions, scalar first, w >= 0, from (N, 3, 3) rotation matrices
    (Shepperd 1978, "Quaternion from rotation matrix", J. Guid. Control 1(3):223: the largest
    of the four squared components decides the formula, for accuracy)."""
    R = np.asarray(R, dtype=float)
    n = R.shape[0]
    tr = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]
    cand = np.stack([tr, R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]], axis=1)
    k = np.argmax(cand, axis=1)
    q = np.empty((n, 4))
    for case in range(4):
        sel = k == case
        if not np.any(sel):
            continue
        r = R[sel]
        if case == 0:
            s = 2.0 * np.sqrt(1.0 + tr[sel])
            q[sel] = np.column_stack([0.25 * s, (r[:, 2, 1] - r[:, 1, 2]) / s,
                                      (r[:, 0, 2] - r[:, 2, 0]) / s, (r[:, 1, 0] - r[:, 0, 1]) / s])
        elif case == 1:
            s = 2.0 * np.sqrt(1.0 + r[:, 0, 0] - r[:, 1, 1] - r[:, 2, 2])
            q[sel] = np.column_stack([(r[:, 2, 1] - r[:, 1, 2]) / s, 0.25 * s,
                                      (r[:, 0, 1] + r[:, 1, 0]) / s, (r[:, 0, 2] + r[:, 2, 0]) / s])
        elif case == 2:
            s = 2.0 * np.sqrt(1.0 + r[:, 1, 1] - r[:, 0, 0] - r[:, 2, 2])
            q[sel] = np.column_stack([(r[:, 0, 2] - r[:, 2, 0]) / s, (r[:, 0, 1] + r[:, 1, 0]) / s,
                                      0.25 * s, (r[:, 1, 2] + r[:, 2, 1]) / s])
        else:
            s = 2.0 * np.sqrt(1.0 + r[:, 2, 2] - r[:, 0, 0] - r[:, 1, 1])
            q[sel] = np.column_stack([(r[:, 1, 0] - r[:, 0, 1]) / s, (r[:, 0, 2] + r[:, 2, 0]) / s,
                                      (r[:, 1, 2] + r[:, 2, 1]) / s, 0.25 * s])
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


# --------------------------------------------------------------------------------------------
# the simulated walk in memory
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SimulatedWalk:
    """Everything of one simulated walk. N samples, M footfalls.

    t : (N,) s; acc_mps2, gyro_rps : (N, 3) measured (sensor errors applied)
    acc_true_mps2, gyro_true_rps : (N, 3) exact specific force and rate in the sensor frame
    positions : (N, 3) sensor position, ENU, origin at the sensor at t=0
    velocities : (N, 3) m/s; quat_wxyz : (N, 4) sensor-to-world (body-to-world), scalar first
    steps : dict of (M,) arrays ``t_start, t_end, x, y, z, heading, stride, floor, stair``
    route, motion : the footfalls and the gait timeline; mounting_matrix : (3, 3) sensor-to-foot
    meta : the walk.json document
    """

    t: np.ndarray
    acc_mps2: np.ndarray
    gyro_rps: np.ndarray
    acc_true_mps2: np.ndarray
    gyro_true_rps: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    quat_wxyz: np.ndarray
    steps: dict
    route: Route
    motion: FootMotion
    mounting_matrix: np.ndarray
    meta: dict = field(default_factory=dict)
    warnings: tuple = ()


def _check_args(seed, rate_hz, speed_mps, length_m, floors, floor_height_m, building_azimuth_deg):
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed {seed!r} must be a non-negative integer")
    for name, v, lo, hi in (("rate", rate_hz, 20.0, 5000.0), ("speed", speed_mps, 0.5, 2.0),
                            ("length", length_m, 20.0, 20000.0), ("floor height", floor_height_m, 2.2, 8.0)):
        try:
            fv = float(v)
        except (TypeError, ValueError):
            raise InputError(f"{name} {v!r} is not a number") from None
        if not (math.isfinite(fv) and lo <= fv <= hi):
            raise InputError(f"{name} {v!r} is outside {lo:g}..{hi:g}")
    if isinstance(floors, bool) or not isinstance(floors, (int, np.integer)) or not (1 <= floors <= 20):
        raise InputError(f"floors {floors!r} must be an integer in 1..20")
    if building_azimuth_deg is not None:
        try:
            az = float(building_azimuth_deg)
        except (TypeError, ValueError):
            raise InputError(f"building azimuth {building_azimuth_deg!r} is not a number") from None
        if not math.isfinite(az):
            raise InputError(f"building azimuth {building_azimuth_deg!r} is not finite")


def simulate(seed: int = 0, rate_hz: float = 200.0, speed_mps: float = 1.3, length_m: float = 300.0,
             sensor: str | SensorModel = "mpu9250", floors: int = 2, floor_height_m: float = 3.0,
             building_azimuth_deg: float | None = None, mounting: str | Mounting = "z-up",
             geometry: FootGeometry | None = None, gait: GaitParams | None = None,
             route: Route | None = None) -> SimulatedWalk:
    """Simulate a walk in memory (no files). Same arguments as :func:`simulate_walk`.

    route : a prebuilt :class:`~indoormap.sim.building.Route` to walk instead of generating one
        (``length_m``, ``floors``, ``building_azimuth_deg`` are then not used for the route, and
        the floor indices use ``route.floor_height_m``).

    Deterministic for a seed: the route, the gait, the mounting tilt and the sensor errors come
    from independent streams of ``np.random.SeedSequence(seed)``, so changing the sensor or the
    mounting leaves the route and the gait (the truth track) unchanged.
    """
    _check_args(seed, rate_hz, speed_mps, length_m, floors, floor_height_m, building_azimuth_deg)
    rate_hz = float(rate_hz)
    model = sensor_model(sensor)
    mount = parse_mounting(mounting)
    geometry = geometry or FootGeometry()
    gait = gait or GaitParams(speed_mps=float(speed_mps))
    if gait.speed_mps != float(speed_mps):
        from dataclasses import replace

        gait = replace(gait, speed_mps=float(speed_mps))
    gait.check()
    ss = np.random.SeedSequence(int(seed))
    r_route, r_gait, r_mount, r_sensor = (np.random.default_rng(s) for s in ss.spawn(4))
    warnings: list[str] = []

    stride = gait.stride_m or stride_for_speed(gait.speed_mps)
    rp = RouteParams(length_m=float(length_m), floors=int(floors), floor_height_m=float(floor_height_m),
                     building_azimuth_deg=(None if building_azimuth_deg is None
                                           else float(building_azimuth_deg)),
                     stride_m=stride)
    if route is None:
        route = generate_route(rp, r_route)
    else:
        floor_height_m = route.floor_height_m
        floors = int(np.max(route.floor)) + 1 if route.n else 1
    if floors == 1:
        warnings.append("one floor: the walk has no stair flights")
    motion = plan_motion(route.heel, route.yaw, route.pause_s, gait, r_gait, geometry)
    n = int(math.floor(motion.duration_s * rate_hz + 1e-9)) + 1
    t = np.arange(n) / rate_hz
    M = mounting_matrix(mount, r_mount)

    pos = np.empty((n, 3))
    vel = np.empty((n, 3))
    f_s = np.empty((n, 3))
    w_s = np.empty((n, 3))
    R_ws = np.empty((n, 3, 3))
    g_w = np.array([0.0, 0.0, -GRAVITY_MPS2])
    for a in range(0, n, CHUNK):
        b = min(n, a + CHUNK)
        st = motion.evaluate(t[a:b])
        Rw = st.R @ M  # sensor to world
        R_ws[a:b] = Rw
        pos[a:b] = st.pos
        vel[a:b] = st.vel
        f_s[a:b] = np.einsum("nji,nj->ni", Rw, st.acc - g_w)
        w_s[a:b] = st.omega @ M  # M^T w_f, row-wise
    origin = pos[0].copy()
    pos -= origin
    quat = quat_wxyz_from_matrix(R_ws)
    acc_m, gyro_m, info = apply_errors(f_s, w_s, rate_hz, model, r_sensor)
    for key, what in (("acc_saturated_samples", "accelerometer"), ("gyro_saturated_samples", "gyro")):
        if info[key]:
            warnings.append(f"{what} saturated in {info[key]} of {n} samples ({model.name} range)")

    # steps: one per footfall; sensor position during the stance (constant there)
    m = route.n
    t_mid = 0.5 * (motion.ts + motion.te)
    xyz = motion.evaluate(t_mid).pos - origin
    d = np.diff(xyz[:, :2], axis=0)
    stride_m = np.concatenate([[0.0], np.hypot(d[:, 0], d[:, 1])])
    heading = np.concatenate([[np.nan], np.arctan2(d[:, 1], d[:, 0])])
    floor = np.floor(xyz[:, 2] / float(floor_height_m) + 0.5).astype(np.int64)
    stair = route.stair.astype(bool)
    steps = {"t_start": motion.ts.copy(), "t_end": motion.te.copy(), "x": xyz[:, 0], "y": xyz[:, 1],
             "z": xyz[:, 2], "heading": heading, "stride": stride_m, "floor": floor,
             "stair": stair.astype(np.int64), "kind": route.kind.copy()}

    x_axis = R_ws[0, :, 0]
    initial_heading = math.degrees(math.atan2(x_axis[1], x_axis[0]))
    az = route.building_azimuth_deg
    principal = float((math.radians(90.0 - az) + math.pi / 4) % (math.pi / 2) - math.pi / 4)
    flights = []
    for f in route.flights:
        a, b = int(f["first"]), int(f["last"])
        flights.append({"first": a, "last": b, "direction": int(f["direction"]),
                        "rise_m": float(xyz[b, 2] - xyz[a - 1, 2]), "risers": int(f["risers"]),
                        "staircase": int(f["staircase"]), "layout": f["layout"],
                        "t_start": float(motion.ts[a - 1] if a > 0 else 0.0), "t_end": float(motion.te[b])})
    pauses = [{"step": int(i), "t_start": float(motion.ts[i]), "duration_s": float(route.pause_s[i])}
              for i in range(1, m - 1) if route.pause_s[i] > 0]
    gm = _kind_summary(route, stride_m)
    meta = {
        "format": "indoormap simulated walk, truth",
        "seed": int(seed),
        "rate_hz": rate_hz,
        "samples": n,
        "sensor": model.as_dict(),
        "sensor_draw": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in info.items()},
        "building_azimuth_deg": az,
        "principal_direction_rad": principal,
        "principal_direction_note": "ENU, CCW from east, modulo pi/2 in [-pi/4, pi/4)",
        "building_x_axis_rad": route.building_x_rad,
        "building_size_m": list(route.size_m),
        "footprint_enu_m": route.footprint.tolist(),
        "floor_height_m": float(floor_height_m),
        "riser_m": route.riser_m,
        "tread_m": route.tread_m,
        "risers_per_floor": route.risers_per_floor,
        "initial_heading_deg": initial_heading,
        "initial_heading_note": "yaw CCW from east of the horizontal projection of the sensor x axis at t0",
        "distance_m": float(np.sum(stride_m)),
        "duration_s": float(t[-1] - t[0]),
        "steps": m,
        "stair_flights": flights,
        "floors": sorted({int(v) for v in floor}),
        "start_still_s": float(motion.te[0]),
        "end_still_s": float(motion.te[-1] - motion.ts[-1]),
        "pauses": pauses,
        "speed_mps": float(gait.speed_mps),
        "stride_nominal_m": float(stride),
        "gait": asdict(gait),
        "foot": asdict(geometry),
        "mounting": {"spec": mount.text(), **asdict(mount), "sensor_to_foot": M.tolist()},
        "toe_out_deg": math.degrees(route.toe_out_rad),
        "origin": "sensor position at t0 (the start footfall), ENU",
        "route": {"pieces": list(route.pieces), "by_kind": gm},
        "gravity_mps2": GRAVITY_MPS2,
        "conventions": {
            "frame": "ENU, x east, y north, z up",
            "quaternion": "trajectory.tum: qx qy qz qw of sensor-to-world (body-to-world)",
            "specific_force": "f_s = R_ws^T (a_w - g_w), g_w = (0, 0, -g): +g on the up axis at rest",
            "steps": "one row per flat stance of the instrumented foot; heading of the stride that "
                     "ended there (rad CCW from east, step 0 nan); stride horizontal (step 0: 0); "
                     "floor = floor(z / floor_height + 1/2); stair 1 if that stride climbed or "
                     "descended risers",
        },
    }
    log.info("simulated walk: %d samples at %g Hz, %d steps, %.1f m, %d flights", n, rate_hz, m,
             meta["distance_m"], len(flights))
    return SimulatedWalk(t=t, acc_mps2=acc_m, gyro_rps=gyro_m, acc_true_mps2=f_s, gyro_true_rps=w_s,
                         positions=pos, velocities=vel, quat_wxyz=quat, steps=steps, route=route,
                         motion=motion, mounting_matrix=M, meta=meta, warnings=tuple(warnings))


def _kind_summary(route: Route, stride: np.ndarray) -> dict:
    out = {}
    for code, name in enumerate(KIND_CODES):
        sel = route.kind == code
        if np.any(sel):
            out[name] = {"footfalls": int(np.count_nonzero(sel)), "length_m": float(np.sum(stride[sel]))}
    return out


# --------------------------------------------------------------------------------------------
# files
# --------------------------------------------------------------------------------------------


def write_imu_csv(path: str | Path, t: np.ndarray, acc: np.ndarray, gyro: np.ndarray) -> None:
    """The canonical IMU CSV: header ``t,ax,ay,az,gx,gy,gz``; s, m/s^2, rad/s; 9 decimals."""
    data = np.column_stack([t, acc, gyro])
    with open(path, "w", encoding="ascii", newline="\n") as fh:
        fh.write("t,ax,ay,az,gx,gy,gz\n")
        np.savetxt(fh, data, fmt="%.9f", delimiter=",")


def write_tum(path: str | Path, t: np.ndarray, positions: np.ndarray, quat_wxyz: np.ndarray,
              comment: str = "") -> None:
    """TUM trajectory ``t tx ty tz qx qy qz qw`` (quaternion reordered from scalar-first)."""
    q = quat_wxyz
    data = np.column_stack([t, positions, q[:, 1], q[:, 2], q[:, 3], q[:, 0]])
    with open(path, "w", encoding="ascii", newline="\n") as fh:
        for line in comment.splitlines():
            fh.write(f"# {line}\n")
        fh.write("# t tx ty tz qx qy qz qw\n")
        np.savetxt(fh, data, fmt=["%.9f"] + ["%.6f"] * 3 + ["%.9f"] * 4, delimiter=" ")


def write_steps_csv(path: str | Path, steps: dict) -> None:
    """``step,t_start,t_end,x,y,z,heading,stride,floor,stair`` (contract of docs/formats.md)."""
    m = len(steps["t_start"])
    with open(path, "w", encoding="ascii", newline="\n") as fh:
        fh.write("step,t_start,t_end,x,y,z,heading,stride,floor,stair\n")
        for i in range(m):
            h = steps["heading"][i]
            hs = "nan" if not np.isfinite(h) else f"{h:.6f}"
            fh.write(f"{i},{steps['t_start'][i]:.6f},{steps['t_end'][i]:.6f},{steps['x'][i]:.6f},"
                     f"{steps['y'][i]:.6f},{steps['z'][i]:.6f},{hs},{steps['stride'][i]:.6f},"
                     f"{int(steps['floor'][i])},{int(steps['stair'][i])}\n")


def simulate_walk(out_dir: str | Path, seed: int = 0, rate_hz: float = 200.0, speed_mps: float = 1.3,
                  length_m: float = 300.0, sensor: str = "mpu9250", floors: int = 2,
                  floor_height_m: float = 3.0, building_azimuth_deg: float | None = None,
                  mounting: str = "z-up", overwrite: bool = False) -> dict:
    """Simulate a walk and write it to ``out_dir`` (atomically). Returns the summary body.

    seed : route, gait, mounting tilt and sensor errors (deterministic); rate_hz : sample rate;
    speed_mps : walking speed (stride from speed, ~1.4 m at 1.3 m/s); length_m : horizontal
    length of the walking line; sensor : ``ideal`` | ``mpu9250`` | ``3dm-gx3``; floors : floors
    visited (up to ``floors-1`` and back; 2 gives two staircases); floor_height_m : storey
    height; building_azimuth_deg : principal direction clockwise from north (None: from the
    seed); mounting : see :func:`parse_mounting`; overwrite : replace an existing ``out_dir``.

    Writes ``imu.csv``, ``truth/trajectory.tum``, ``truth/steps.csv``, ``truth/walk.json``,
    ``summary.json``. Raises :class:`~indoormap.errors.InputError` on bad arguments and
    :class:`~indoormap.errors.OutputExistsError` when ``out_dir`` exists without ``overwrite``.
    """
    from ..output import jsonable, output_folder, write_summary

    out_dir = Path(out_dir)
    if out_dir.exists() and not overwrite:
        # fail before the work, with the same error output_folder would raise
        from ..errors import OutputExistsError

        raise OutputExistsError("output folder exists (use --overwrite to replace it)", path=str(out_dir))
    walk = simulate(seed=seed, rate_hz=rate_hz, speed_mps=speed_mps, length_m=length_m, sensor=sensor,
                    floors=floors, floor_height_m=floor_height_m, building_azimuth_deg=building_azimuth_deg,
                    mounting=mounting)
    meta = walk.meta
    config = {"simulate": {"walk": {
        "seed": int(seed), "rate_hz": float(rate_hz), "speed_mps": float(speed_mps),
        "length_m": float(length_m), "sensor": meta["sensor"]["name"], "floors": int(floors),
        "floor_height_m": float(floor_height_m),
        "building_azimuth_deg": None if building_azimuth_deg is None else float(building_azimuth_deg),
        "mounting": meta["mounting"]["spec"]}}}
    with output_folder(out_dir, overwrite=overwrite) as tmp:
        (tmp / "truth").mkdir()
        write_imu_csv(tmp / "imu.csv", walk.t, walk.acc_mps2, walk.gyro_rps)
        write_tum(tmp / "truth" / "trajectory.tum", walk.t, walk.positions, walk.quat_wxyz,
                  comment=f"indoormap simulated walk, seed {seed}: true sensor pose, ENU, origin at the "
                          f"sensor at t0;\nquaternion sensor-to-world (body-to-world)")
        write_steps_csv(tmp / "truth" / "steps.csv", walk.steps)
        text = json.dumps(jsonable(meta), indent=2, allow_nan=False) + "\n"
        (tmp / "truth" / "walk.json").write_text(text, encoding="utf-8")
        body = {
            "distance_m": meta["distance_m"], "duration_s": meta["duration_s"], "steps": meta["steps"],
            "stair_flights": len(meta["stair_flights"]), "floors": len(meta["floors"]),
            "samples": meta["samples"], "rate_hz": meta["rate_hz"], "sensor": meta["sensor"]["name"],
            "seed": meta["seed"], "building_azimuth_deg": meta["building_azimuth_deg"],
            "initial_heading_deg": meta["initial_heading_deg"],
            "acc_saturated_samples": meta["sensor_draw"]["acc_saturated_samples"],
            "gyro_saturated_samples": meta["sensor_draw"]["gyro_saturated_samples"],
            "files": ["imu.csv", "truth/trajectory.tum", "truth/steps.csv", "truth/walk.json"],
            "warnings": list(walk.warnings),
        }
        write_summary(tmp, body, config, inputs=[])
    log.info("wrote %s", out_dir)
    return body
