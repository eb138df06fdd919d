"""``indoormap simulate session``: one coherent simulated building session, with all the truth.

One floor is generated (:func:`indoormap.sim.indoor_route.generate_session_floor`, 40..60 m x
15..20 m from the seed) and stacked twice (the same walls, doors and stair cell on every floor,
``floor_height_m`` apart; rooms numbered 1xx on floor 0 and 2xx on floor 1). From it come:

* a photographed evacuation plan per floor (:func:`indoormap.sim.plan.make_plan` with the
  prebuilt floor; floor 0's "you are here" tip exactly at the walk's start);
* the walk (:func:`indoormap.sim.indoor_route.indoor_route`): corridors, room rounds, a
  dog-leg staircase up, floor 1, the same stairs down, >= ``length_m`` m, three capture stops
  in three different rooms; the foot-IMU recording of it (:func:`indoormap.sim.walk.simulate`);
* up to three RGB-D captures at the stops (:mod:`indoormap.sim.capture`), stamped on the IMU
  clock inside the stop.

Frames. The plan frame (m, x right, y down) maps to EPSG:25832 by ``plan_to_crs`` (the plan's x
axis at ``building_azimuth_deg`` clockwise from grid north, :func:`~indoormap.sim.plan.plan_to_crs_matrix`).
The session's **local frame** (:mod:`indoormap.model.indoor`) is the CRS minus ``origin``, the
CRS position of the first footfall's heel (floor 0's surface is z = 0): x east, y north, z up.
The IMU walk's ENU frame is this local frame (grid north taken as north); note that the walk
simulator's ``truth/trajectory.tum`` and ``truth/steps.csv`` are relative to the *sensor* at
t = 0, which sits ``imu_origin_local`` (a few cm, and the sensor height) from the heel.

OUT (written atomically): ``session.toml`` (docs/formats.md, ``indoormap run``),
``footprint.geojson``, ``plan_0.jpg``, ``plan_1.jpg``, ``imu.csv``, ``rgbd/<room>/`` (TUM
layout), ``truth/plan_<level>/plan_pixels.geojson`` + ``georef.json`` + ``layout.json``,
``truth/trajectory.tum``, ``truth/steps.csv``, ``truth/walk.json`` (the walk simulator's),
``truth/session.json`` (below), ``truth/model_local.geojson`` (``"frame": "local_enu"``: walls,
rooms, doors, stairs, outline of every floor, each with ``floor`` and ``z_m``), ``summary.json``.

``truth/session.json``: ``seed``, ``crs``, ``origin`` {``E``, ``N``, ``H``}, ``building_azimuth_deg``,
``floor_height_m``, ``floors`` (per level: ``level``, ``z_m``, ``plan``, ``floor_name``,
``plan_to_crs``, ``plan_to_local``, ``you_are_here_local``, ``labels``), ``captures`` (``name``,
``folder``, ``floor``, ``room``, ``space_index``, ``t0``, ``t1``, ``stand_xy``, ``heading_rad``,
``footfall``, ``rendered``), ``walk`` (``length_m``, ``footfalls``, ``duration_s``, ...),
``imu_origin_local`` and ``floor_plan`` (the generated floor in plan metres, for
:func:`true_model`).
"""

from __future__ import annotations

import importlib.util
import json
import logging
import math
import re
import time
from copy import deepcopy
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from shapely.geometry import LineString, Point, Polygon, mapping

from ..errors import InputError, OutputExistsError
from .floorplan import Floor
from .indoor_route import (MIN_LENGTH_M, IndoorRoute, IndoorRouteParams, generate_session_floor, indoor_route,
                           plan_geometry_local)
from .plan import SimulatedPlan, make_plan, plan_to_crs_matrix, plan_truth_docs
from .plan_render import PhotoConfig, RenderConfig, apply_h, choose_scale, wall_thicknesses

log = logging.getLogger(__name__)

CRS = "EPSG:25832"
FLOORS = 2
FLOOR_NAMES = ("Ground floor", "1st floor", "2nd floor", "3rd floor")
CAPTURE_RATE_HZ = 30.0
CAMERA_HEIGHT_M = 1.4


@dataclass(frozen=True)
class SessionParams:
    """What a simulated session is asked for (lengths m, sizes px, durations s)."""

    seed: int = 0
    length_m: float = 420.0
    floor_height_m: float = 3.0
    photo_size: tuple[int, int] = (4000, 3000)
    frames: int = 36
    captures: int = 3
    rgbd_size: tuple[int, int] = (640, 480)
    rate_hz: float = 200.0
    easting: float = 513000.0
    northing: float = 5402000.0
    px_per_mm: float = 5.0

    @property
    def capture_s(self) -> float:
        """The stop at each capture spot: the frames plus 1 s before and 2 s after."""
        return (self.frames - 1) / CAPTURE_RATE_HZ + 3.0

    def check(self) -> None:
        if isinstance(self.seed, bool) or int(self.seed) != self.seed or self.seed < 0:
            raise InputError(f"seed {self.seed!r} must be a non-negative integer")
        if not (math.isfinite(self.length_m) and MIN_LENGTH_M <= self.length_m <= 5000.0):
            raise InputError(f"walk length {self.length_m} m is outside {MIN_LENGTH_M:g}..5000 m")
        if not (math.isfinite(self.floor_height_m) and 2.5 <= self.floor_height_m <= 4.5):
            raise InputError(f"floor height {self.floor_height_m} m is outside 2.5..4.5 m")
        w, h = self.photo_size
        if not (320 <= int(w) <= 12000 and 240 <= int(h) <= 12000):
            raise InputError(f"photo size {w}x{h} is outside 320x240..12000x12000")
        if isinstance(self.frames, bool) or int(self.frames) != self.frames or not (2 <= self.frames <= 900):
            raise InputError(f"frames {self.frames!r} must be an integer in 2..900")
        if isinstance(self.captures, bool) or int(self.captures) != self.captures or not (0 <= self.captures <= 3):
            raise InputError(f"captures {self.captures!r} must be an integer in 0..3")
        w, h = self.rgbd_size
        if not (32 <= int(w) <= 1920 and 24 <= int(h) <= 1440):
            raise InputError(f"RGB-D size {w}x{h} is outside 32x24..1920x1440")
        if not (math.isfinite(self.rate_hz) and 50.0 <= self.rate_hz <= 2000.0):
            raise InputError(f"IMU rate {self.rate_hz} Hz is outside 50..2000 Hz")
        if not (math.isfinite(self.easting) and math.isfinite(self.northing)):
            raise InputError("easting and northing must be finite")
        if self.captures > 0 and importlib.util.find_spec("indoormap.sim.capture") is None:
            raise InputError("RGB-D captures need indoormap.sim.capture, which is not installed; "
                             "use --captures 0")


def parse_size(text: str, what: str = "size") -> tuple[int, int]:
    """``"4000x3000"`` -> (4000, 3000); InputError otherwise."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", str(text))
    if not m:
        raise InputError(f"{what} {text!r} is not WIDTHxHEIGHT (e.g. 640x480)")
    return int(m.group(1)), int(m.group(2))


@dataclass
class SimulatedSession:
    """A session in memory. ``plans`` one :class:`~indoormap.sim.plan.SimulatedPlan` per level;
    ``floors`` the plan-frame floor of each level (relabelled); ``route`` the footfalls;
    ``walk`` the :class:`~indoormap.sim.walk.SimulatedWalk` (None with ``imu=False``);
    ``captures`` the rendered RGB-D captures; ``truth`` the ``truth/session.json`` document;
    ``model_features`` the Features of ``truth/model_local.geojson`` (local frame)."""

    params: SessionParams
    plans: list[SimulatedPlan]
    floors: list[Floor]
    route: IndoorRoute
    walk: object | None
    captures: list
    truth: dict
    model_features: list[dict]
    warnings: list[str] = field(default_factory=list)


def _relabel(floor: Floor, level: int) -> Floor:
    """A copy of ``floor`` with the room numbers of ``level`` (1xx -> (level+1)xx)."""
    fl = deepcopy(floor)
    for sp in fl.spaces:
        head, _, rest = sp.label.partition(" ")
        if head.isdigit():
            sp.label = f"{int(head) % 100 + 100 * (level + 1)} {rest}".strip()
    return fl


def _floor_doc(floor: Floor) -> dict:
    """The generated floor as plain data (plan metres)."""
    return {
        "length_m": floor.length_m, "depth_m": floor.depth_m, "t_ext_m": floor.t_ext_m,
        "t_int_m": floor.t_int_m, "corridor": list(floor.corridor),
        "walls": [{"a": list(w.a), "b": list(w.b), "thickness_m": w.thickness_m, "exterior": w.exterior}
                  for w in floor.walls],
        "wall_pieces": [{"wall": i, "coords": [list(c) for c in ln.coords]} for i, ln in floor.wall_pieces()],
        "doors": [{"wall": d.wall, "a": list(d.a), "b": list(d.b), "width_m": d.width_m, "exit": d.exit}
                  for d in floor.doors],
        "spaces": [{"space": sp.space, "label": sp.label, "seed": list(sp.seed),
                    "polygon": [list(c) for c in sp.polygon.exterior.coords]} for sp in floor.spaces],
    }


def model_features(floor_doc: dict, levels: list[dict], plan_to_local: np.ndarray) -> list[dict]:
    """Features of the true model in the local frame: per level walls (centre-line pieces),
    rooms (every space), doors, stairs (the stair space) and the outline, with ``floor`` and ``z_m``."""
    out = []
    T = np.asarray(plan_to_local, float)

    def loc(g):
        return plan_geometry_local(g, T)

    for lv in levels:
        base = {"floor": int(lv["level"]), "z_m": float(lv["z_m"])}
        walls = floor_doc["walls"]
        for wp in floor_doc["wall_pieces"]:
            w = walls[wp["wall"]]
            out.append({"type": "Feature", "geometry": mapping(loc(LineString(wp["coords"]))),
                        "properties": {"kind": "wall", **base, "exterior": bool(w["exterior"]),
                                       "thickness_m": float(w["thickness_m"])}})
        for k, sp in enumerate(floor_doc["spaces"]):
            g = loc(Polygon(sp["polygon"]))
            props = {**base, "space": sp["space"], "name": lv["labels"][k], "area_m2": round(g.area, 3)}
            out.append({"type": "Feature", "geometry": mapping(g), "properties": {"kind": "room", **props}})
            if sp["space"] == "stair":
                out.append({"type": "Feature", "geometry": mapping(g), "properties": {"kind": "stair", **props}})
        for d in floor_doc["doors"]:
            out.append({"type": "Feature", "geometry": mapping(loc(LineString([d["a"], d["b"]]))),
                        "properties": {"kind": "door", **base, "width_m": float(d["width_m"]),
                                       "exit": bool(d["exit"])}})
        L, D = floor_doc["length_m"], floor_doc["depth_m"]
        out.append({"type": "Feature", "geometry": mapping(loc(Polygon([(0, 0), (L, 0), (L, D), (0, D)]))),
                    "properties": {"kind": "outline", **base}})
    return out


def make_session(seed: int = 0, length_m: float = 420.0, floor_height_m: float = 3.0,
                 photo_size: tuple[int, int] = (4000, 3000), frames: int = 36, captures: int = 3,
                 rgbd_size: tuple[int, int] = (640, 480), imu: bool = True, rate_hz: float = 200.0,
                 easting: float = 513000.0, northing: float = 5402000.0, px_per_mm: float = 5.0,
                 plans: bool = True) -> SimulatedSession:
    """Simulate a session in memory; deterministic per ``seed``.

    length_m : horizontal walk length, at least (>= 60 m; default 420); floor_height_m : storey
    height; photo_size : (w, h) px of the plan photos; frames : RGB-D frames per capture (30 Hz);
    captures : RGB-D captures rendered (0..3; the walk always stops at the three spots);
    rgbd_size : (w, h) of the depth camera images (kinect-v1 scaled); imu : synthesise the IMU
    recording (needed for captures: their stamps come from its clock); plans : render the plans.
    Raises InputError on bad arguments.
    """
    p = SessionParams(seed=seed, length_m=float(length_m), floor_height_m=float(floor_height_m),
                      photo_size=(int(photo_size[0]), int(photo_size[1])), frames=frames, captures=captures,
                      rgbd_size=(int(rgbd_size[0]), int(rgbd_size[1])), rate_hz=float(rate_hz),
                      easting=float(easting), northing=float(northing), px_per_mm=float(px_per_mm))
    p.check()
    if captures and not imu:
        raise InputError("RGB-D captures need the IMU clock (imu=True)")
    seed = int(seed)
    warnings: list[str] = []
    ss = np.random.SeedSequence([seed, 0x5E55])
    r_bld, r_floor, r_route, r_cap = (np.random.default_rng(s) for s in ss.spawn(4))
    L = round(float(r_bld.uniform(40.0, 60.0)), 1)
    D = round(float(r_bld.uniform(15.0, 20.0)), 1)
    az = float(r_bld.uniform(0.0, 360.0))
    dE, dN = (float(v) for v in r_bld.uniform(-200.0, 200.0, 2))
    render = RenderConfig(px_per_mm=p.px_per_mm)
    scale = choose_scale(L, D, render)
    t_ext, t_int = wall_thicknesses(scale, render)
    rparams = IndoorRouteParams(length_m=p.length_m, floor_height_m=p.floor_height_m, capture_s=p.capture_s)
    base_floor = generate_session_floor(r_floor, t_ext, t_int, L, D, rparams)
    floors = [_relabel(base_floor, lv) for lv in range(FLOORS)]
    labels = {lv: [sp.label for sp in floors[lv].spaces] for lv in range(FLOORS)}
    ir = indoor_route(base_floor, r_route, az, rparams, labels=labels)
    plan_to_crs = plan_to_crs_matrix(L, D, az, p.easting + dE, p.northing + dN)
    origin = apply_h(plan_to_crs, [ir.start_plan_m])[0]
    plan_to_local = plan_to_crs.copy()
    plan_to_local[:2, 2] -= origin
    if not np.allclose(plan_to_local, ir.plan_to_local, atol=1e-6):
        raise RuntimeError("plan -> local of the route and of the plans disagree")
    # plans
    sims: list[SimulatedPlan] = []
    if plans:
        pcfg = PhotoConfig(width=p.photo_size[0], height=p.photo_size[1])
        for lv in range(FLOORS):
            sims.append(make_plan(seed, photo=True, building_azimuth_deg=az, easting=p.easting,
                                  northing=p.northing, render=render, photo_cfg=pcfg, floor=floors[lv],
                                  floor_name=FLOOR_NAMES[lv], yah_tip_m=ir.start_plan_m if lv == 0 else None,
                                  centre_offset_m=(dE, dN), stream=lv + 1))
    # the walk
    walk = None
    if imu:
        from .walk import simulate

        walk = simulate(seed=seed, rate_hz=p.rate_hz, length_m=max(p.length_m, 20.0), floors=FLOORS,
                        floor_height_m=p.floor_height_m, building_azimuth_deg=az, route=ir.route)
        warnings += list(walk.warnings)
    # the captures: t0 one second into the stop
    cap_docs = []
    rendered = []
    for k, c in enumerate(ir.captures):
        doc = {"name": None, "folder": None, "floor": c["level"], "room": c["label"],
               "space_index": c["space_index"], "stand_xy": c["stand_xy"], "heading_rad": c["heading_rad"],
               "footfall": c["footfall"], "pause_s": c["pause_s"], "t0": None, "t1": None,
               "rendered": False}
        if walk is not None:
            ts = float(walk.motion.ts[c["footfall"]])
            doc["t0"] = round(ts + 1.0, 6)
            doc["t1"] = round(doc["t0"] + (p.frames - 1) / CAPTURE_RATE_HZ, 6)
            doc["stance_s"] = [ts, float(walk.motion.te[c["footfall"]])]
        if k < p.captures:
            from ..cloud.camera import camera_preset
            from .capture import render_capture

            cam = camera_preset("kinect-v1")
            if tuple(p.rgbd_size) != (cam.width, cam.height):
                cam = cam.scaled(*p.rgbd_size)
            lv = c["level"]
            cap = render_capture(floors[lv], c["space_index"], plan_to_local, lv * p.floor_height_m,
                                 c["stand_xy"], c["heading_rad"], doc["t0"], r_cap, frames=p.frames,
                                 rate_hz=CAPTURE_RATE_HZ, camera_height_m=CAMERA_HEIGHT_M, camera=cam,
                                 level=lv, height_m=min(2.7, p.floor_height_m - 0.3))
            doc.update({"name": cap.name, "folder": f"rgbd/{cap.name}", "rendered": True,
                        "t0": float(cap.stamps[0]), "t1": float(cap.stamps[-1])})
            warnings += [f"capture {cap.name}: {w}" for w in cap.meta.get("warnings", [])]
            rendered.append(cap)
        cap_docs.append(doc)
    # truth
    fdoc = _floor_doc(base_floor)
    levels = []
    for lv in range(FLOORS):
        yah = None
        if sims:
            f = [f for f in sims[lv].features if f["properties"]["kind"] == "symbol"
                 and f["properties"]["category"] == "you_are_here"][0]
            q = apply_h(sims[lv].pixel_to_crs, [f["geometry"]["coordinates"]])[0] - origin
            yah = [float(q[0]), float(q[1])]
        levels.append({"level": lv, "z_m": lv * p.floor_height_m, "plan": f"plan_{lv}.jpg",
                       "floor_name": FLOOR_NAMES[lv], "plan_to_crs": plan_to_crs, "plan_to_local": plan_to_local,
                       "you_are_here_local": yah, "labels": labels[lv]})
    feats = model_features(fdoc, levels, plan_to_local)
    route = ir.route
    walk_doc = {"length_m": route.horizontal_length_m, "footfalls": route.n, "flights": len(route.flights),
                "room_rounds": len(ir.visits),
                "duration_s": None if walk is None else float(walk.t[-1]),
                "samples": None if walk is None else int(len(walk.t)), "rate_hz": p.rate_hz}
    imu_origin = None
    if walk is not None:
        imu_origin = walk.motion.evaluate(np.array([0.0])).pos[0].tolist()
    truth = {
        "format": "indoormap simulated session, truth", "seed": seed, "crs": CRS,
        "origin": {"E": float(origin[0]), "N": float(origin[1]), "H": 0.0},
        "origin_note": "CRS position of the first footfall's heel; floor 0's surface is H = 0",
        "frame": "local: CRS minus origin, x east, y north, z up, metres",
        "building_azimuth_deg": az, "floor_height_m": p.floor_height_m,
        "building_size_m": [L, D], "scale_denominator": scale,
        "start_plan_m": list(ir.start_plan_m), "stair_space_index": ir.stair_index,
        "floors": levels, "captures": cap_docs, "walk": walk_doc, "imu_origin_local": imu_origin,
        "imu_origin_note": "sensor position at t = 0 in the local frame: the origin of the walk's "
                           "truth/trajectory.tum and truth/steps.csv",
        "floor_plan": fdoc,
    }
    from ..output import jsonable

    return SimulatedSession(p, sims, floors, ir, walk, rendered, jsonable(truth), feats, warnings)


def true_model(session_truth):
    """The :class:`~indoormap.model.indoor.IndoorModel` of a session's truth: ``session_truth``
    the ``truth/session.json`` document (dict), a path to it, or the session folder."""
    from ..model.indoor import Door, Floor as MFloor, IndoorModel, Room, Wall

    doc = session_truth
    if not isinstance(doc, dict):
        path = Path(doc)
        if path.is_dir():
            path = path / "truth" / "session.json"
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise InputError("file not found", path=path) from None
    fp = doc["floor_plan"]
    out = []
    for lv in doc["floors"]:
        T = np.asarray(lv["plan_to_local"], float)

        def loc(g):
            return plan_geometry_local(g, T)

        walls = tuple(Wall(loc(LineString(wp["coords"])), float(fp["walls"][wp["wall"]]["thickness_m"]),
                           bool(fp["walls"][wp["wall"]]["exterior"])) for wp in fp["wall_pieces"])
        doors = tuple(Door(loc(LineString([d["a"], d["b"]])), float(d["width_m"])) for d in fp["doors"])
        rooms = tuple(Room(loc(Polygon(sp["polygon"])), sp["space"], lv["labels"][k])
                      for k, sp in enumerate(fp["spaces"]))
        L, D = fp["length_m"], fp["depth_m"]
        yah = lv.get("you_are_here_local")
        out.append(MFloor(level=int(lv["level"]), z_m=float(lv["z_m"]), height_m=float(doc["floor_height_m"]),
                          walls=walls, doors=doors, rooms=rooms,
                          outline=loc(Polygon([(0, 0), (L, 0), (L, D), (0, D)])),
                          you_are_here=None if yah is None else Point(yah), source=lv["plan"]))
    o = doc["origin"]
    return IndoorModel(crs=doc["crs"], origin=(float(o["E"]), float(o["N"]), float(o["H"])), floors=tuple(out))


def session_toml(sess: SimulatedSession) -> str:
    """The ``session.toml`` text (docs/formats.md, ``indoormap run``)."""
    p = sess.params
    lines = ["# indoormap simulated session, seed %d" % p.seed, "[building]", f'crs = "{CRS}"',
             'footprint = "footprint.geojson"', f"floor_height_m = {p.floor_height_m!r}", "",
             "[imu]", 'file = "imu.csv"', ""]
    # the plan's orientation as a user reads it off the north arrow (to 15 degrees): it decides
    # between the corner correspondences of a symmetric (rectangular) footprint
    az = round(float(sess.truth["building_azimuth_deg"]) / 15.0) * 15.0 % 360.0
    for lv in range(FLOORS):
        lines += ["[[plan]]", f'file = "plan_{lv}.jpg"', f"floor = {lv}", f"plan_azimuth = {az!r}", ""]
    for c in sess.truth["captures"]:
        if not c["rendered"]:
            continue
        cam = '"kinect-v1"' if tuple(p.rgbd_size) == (640, 480) else f'"{c["folder"]}/camera.json"'
        lines += ["[[rgbd]]", f'folder = "{c["folder"]}"', f"camera = {cam}",
                  f"camera_height_m = {CAMERA_HEIGHT_M!r}", ""]
    return "\n".join(lines)


def simulate_session(out_dir: str | Path, seed: int = 0, length_m: float = 420.0, floor_height_m: float = 3.0,
                     photo_size: tuple[int, int] = (4000, 3000), frames: int = 36, captures: int = 3,
                     rgbd_size: tuple[int, int] = (640, 480), overwrite: bool = False,
                     rate_hz: float = 200.0, easting: float = 513000.0, northing: float = 5402000.0,
                     px_per_mm: float = 5.0) -> dict:
    """Simulate a session and write it to ``out_dir`` (atomically); return the summary body.

    See :func:`make_session` for the arguments and the module text for the files. Raises
    InputError on bad arguments, OutputExistsError when ``out_dir`` exists without ``overwrite``.
    """
    from ..export.geojson import write_frame_geojson
    from ..output import jsonable, output_folder, write_summary
    from .walk import write_imu_csv, write_steps_csv, write_tum

    out_dir = Path(out_dir)
    if out_dir.exists() and not overwrite:
        raise OutputExistsError("output folder exists (use --overwrite to replace it)", path=str(out_dir))
    tick = time.perf_counter()
    sess = make_session(seed, length_m, floor_height_m, photo_size, frames, captures, rgbd_size, imu=True,
                        rate_hz=rate_hz, easting=easting, northing=northing, px_per_mm=px_per_mm)
    walk = sess.walk
    files = ["session.toml", "footprint.geojson", "imu.csv"]
    with output_folder(out_dir, overwrite=overwrite) as tmp:
        (tmp / "truth").mkdir()
        for lv, sim in enumerate(sess.plans):
            name = f"plan_{lv}.jpg"
            q = sim.meta["photo_effects"]["jpeg_quality"]
            ok, buf = cv2.imencode(".jpg", sim.image, [cv2.IMWRITE_JPEG_QUALITY, int(q)])
            if not ok:
                raise RuntimeError("image encoding failed")
            (tmp / name).write_bytes(buf.tobytes())
            truth, georef = plan_truth_docs(sim, name)
            td = tmp / "truth" / f"plan_{lv}"
            td.mkdir()
            _dump(td / "plan_pixels.geojson", truth)
            _dump(td / "georef.json", georef)
            _dump(td / "layout.json", sim.layout)
            files += [name, f"truth/plan_{lv}/plan_pixels.geojson", f"truth/plan_{lv}/georef.json",
                      f"truth/plan_{lv}/layout.json"]
        _dump(tmp / "footprint.geojson", sess.plans[0].footprint)
        write_imu_csv(tmp / "imu.csv", walk.t, walk.acc_mps2, walk.gyro_rps)
        write_tum(tmp / "truth" / "trajectory.tum", walk.t, walk.positions, walk.quat_wxyz,
                  comment=f"indoormap simulated session, seed {seed}: true sensor pose, local ENU minus "
                          f"imu_origin_local (the sensor at t0);\nquaternion sensor-to-world (body-to-world)")
        write_steps_csv(tmp / "truth" / "steps.csv", walk.steps)
        (tmp / "truth" / "walk.json").write_text(json.dumps(jsonable(walk.meta), indent=2, allow_nan=False) + "\n",
                                                 encoding="utf-8")
        files += ["truth/trajectory.tum", "truth/steps.csv", "truth/walk.json"]
        if sess.captures:
            from .capture import write_capture

            (tmp / "rgbd").mkdir()
            for cap in sess.captures:
                write_capture(tmp / "rgbd" / cap.name, cap)
                files.append(f"rgbd/{cap.name}/")
        (tmp / "truth" / "session.json").write_text(json.dumps(jsonable(sess.truth), indent=2, allow_nan=False)
                                                    + "\n", encoding="utf-8")
        write_frame_geojson(tmp / "truth" / "model_local.geojson", sess.model_features, "local_enu",
                            name="true model", origin=sess.truth["origin"], origin_crs=CRS)
        files += ["truth/session.json", "truth/model_local.geojson"]
        (tmp / "session.toml").write_text(session_toml(sess) + "\n", encoding="utf-8")
        elapsed = time.perf_counter() - tick
        w = sess.truth["walk"]
        body = {"seed": int(seed), "length_m": w["length_m"], "footfalls": w["footfalls"],
                "flights": w["flights"], "room_rounds": w["room_rounds"], "duration_s": w["duration_s"],
                "samples": w["samples"], "rate_hz": float(rate_hz), "floors": FLOORS,
                "floor_height_m": float(floor_height_m), "building_size_m": sess.truth["building_size_m"],
                "building_azimuth_deg": sess.truth["building_azimuth_deg"], "origin": sess.truth["origin"],
                "captures": [{k: c[k] for k in ("name", "floor", "room", "t0", "t1", "rendered")}
                             for c in sess.truth["captures"]],
                "photo_size": list(sess.params.photo_size), "generation_s": round(elapsed, 3),
                "files": files, "warnings": list(sess.warnings)}
        config = {"simulate": {"session": {
            "seed": int(seed), "length_m": float(length_m), "floor_height_m": float(floor_height_m),
            "photo_size": list(photo_size), "frames": int(frames), "captures": int(captures),
            "rgbd_size": list(rgbd_size), "rate_hz": float(rate_hz), "easting": float(easting),
            "northing": float(northing), "px_per_mm": float(px_per_mm)}}}
        write_summary(tmp, body, config, inputs=[])
    log.info("wrote %s in %.1f s", out_dir, elapsed)
    return body


def _dump(path: Path, doc) -> None:
    from ..output import jsonable

    path.write_text(json.dumps(jsonable(doc), allow_nan=False) + "\n", encoding="utf-8")
