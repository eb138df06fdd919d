"""``indoormap run SESSION -o OUT``: the stages of a session in order, then the fusion and the
exports.

Order (each stage writes its folder under OUT through its own library face):

1. ``plan/floor_<L>/`` for each ``[[plan]]`` (:func:`indoormap.plans.interpret.interpret`),
   georeferenced with the building's footprint or the plan's control points;
2. the coarse model from the plans (:func:`indoormap.fusion.model.build_model`): floors stacked
   by level, origin at the start plan's "you are here";
3. ``imu/`` (:func:`indoormap.imu.navigate.navigate`) with the building's principal direction
   from the plan outline as ``--building-azimuth`` (unless ``[imu] building_azimuth`` is given)
   and the session's floor height;
4. ``cloud/<name>/`` for each ``[[rgbd]]`` (:func:`indoormap.cloud.run.run_cloud`);
5. fusion: map matching of the footfalls in the model (:mod:`indoormap.fusion.mapmatch`), each
   capture placed from the matched track and fitted to the model's faces
   (:mod:`indoormap.fusion.align`);
6. exports: ``model.geojson``, ``model.gpkg``, ``model.kmz``, ``model.glb``, ``cloud.laz``,
   ``track_matched.tum``, ``report.html``, ``summary.json``.

Caching: a stage's key is the SHA-256 of its name, the tool version, the content hashes of its
input files and its resolved configuration (plus the options that reach it, e.g. the building
azimuth from the plan). The key is stored in the stage's ``summary.json`` under ``stage``; a
re-run whose key matches reuses the folder as it is. Every later step reads the stage outputs
from their files, cached or not, so there is one code path.

Failures: the session is checked before anything runs (bad input: exit 2). A stage or export
that fails later is recorded (``summary.json: failures``: step, error) and the run goes on with
what it has; the command then exits 3.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import logging
import math
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .. import __version__
from ..config import Config, to_dict
from ..errors import IndoorMapError, InputError, OutputExistsError
from ..model.results import Capture, MatchedSteps, PlanSheet, SessionResult, Track
from ..output import atomic_path, file_sha256, jsonable, output_folder
from .model import PlanStage, build_model, principal_azimuth_deg
from .session import Session, apply_config, check_capture_times

log = logging.getLogger(__name__)

SUMMARY = "summary.json"
#: the fused outputs at the top of OUT
OUTPUTS = ("model.geojson", "model.gpkg", "model.kmz", "model.glb", "cloud.laz", "track_matched.tum",
           "steps_matched.csv", "report.html")


@dataclass
class StageRecord:
    """What happened to one step: ``status`` ok | cached | failed | skipped."""

    name: str
    folder: str = ""
    status: str = "ok"
    seconds: float = 0.0
    key: str = ""
    error: str = ""


@dataclass
class RunReport:
    """The outcome of :func:`run`: the stage records, the failures, the summary body."""

    out: Path
    stages: list[StageRecord] = field(default_factory=list)
    failures: list[dict] = field(default_factory=list)
    summary: dict = field(default_factory=dict)
    result: SessionResult | None = None

    @property
    def exit_code(self) -> int:
        return 3 if self.failures else 0


# ------------------------------------------------------------------------------ keys and cache


def _files_of(path: Path) -> list[Path]:
    if path.is_dir():
        return sorted(p for p in path.rglob("*") if p.is_file() and "truth" not in p.relative_to(path).parts)
    return [path]


def stage_key(name: str, inputs: list[Path], config: dict, extra: dict | None = None) -> str:
    """SHA-256 over the stage name, tool version, input contents and configuration."""
    h = hashlib.sha256()
    doc = {"stage": name, "version": __version__, "config": config, "extra": extra or {}}
    h.update(json.dumps(jsonable(doc), sort_keys=True).encode())
    for p in inputs:
        for f in _files_of(Path(p)):
            h.update(f.name.encode())
            h.update(file_sha256(f).encode())
    return h.hexdigest()


def _cached(folder: Path, key: str) -> bool:
    try:
        doc = json.loads((folder / SUMMARY).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(doc, dict) and (doc.get("stage") or {}).get("key") == key


def _stamp(folder: Path, name: str, key: str) -> None:
    """Add the stage's key to its summary.json (atomically)."""
    path = folder / SUMMARY
    doc = json.loads(path.read_text(encoding="utf-8"))
    doc["stage"] = {"name": name, "key": key}
    _write_text(path, json.dumps(jsonable(doc), indent=2, allow_nan=False) + "\n")


def _write_text(path: Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


class _Runner:
    def __init__(self, out: Path, rerun: bool, say: Callable[[str], None]):
        self.out = out
        self.rerun = rerun
        self.say = say
        self.stages: list[StageRecord] = []
        self.failures: list[dict] = []
        self.warnings: list[str] = []

    def stage(self, name: str, folder: Path, key: str, work: Callable[[Path], None]) -> bool:
        """Run ``work(folder)`` unless the cached folder has ``key``; True when the folder is
        usable afterwards."""
        rec = StageRecord(name, str(folder.relative_to(self.out)), key=key)
        self.stages.append(rec)
        t0 = time.perf_counter()
        if not self.rerun and _cached(folder, key):
            rec.status = "cached"
            self.say(f"{name}: unchanged, reusing {rec.folder}/")
            return True
        self.say(name)
        try:
            work(folder)
            _stamp(folder, name, key)
        except Exception as err:  # noqa: BLE001 - a stage's failure is recorded, the run goes on
            self.fail(rec, err)
            return False
        finally:
            rec.seconds = round(time.perf_counter() - t0, 3)
        return True

    def fail(self, rec: StageRecord, err: BaseException) -> None:
        rec.status = "failed"
        rec.error = str(err) if isinstance(err, IndoorMapError) else f"{type(err).__name__}: {err}"
        self.failures.append({"step": rec.name, "error": rec.error})
        log.error("%s failed: %s", rec.name, rec.error)
        if not isinstance(err, IndoorMapError):
            log.debug("%s", traceback.format_exc())

    def step(self, name: str, work: Callable[[], object]):
        """A step without a folder of its own (fusion, an export): its result or None."""
        rec = StageRecord(name)
        self.stages.append(rec)
        t0 = time.perf_counter()
        self.say(name)
        try:
            return work()
        except Exception as err:  # noqa: BLE001
            self.fail(rec, err)
            return None
        finally:
            rec.seconds = round(time.perf_counter() - t0, 3)


# ------------------------------------------------------------------------------ stage outputs


def read_steps_csv(path: Path) -> dict[str, np.ndarray]:
    """``steps.csv`` of the IMU stage -> {column: array}."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise InputError("no footfalls", path=str(path))
    cols = {k: np.array([float(r[k]) if r[k] not in ("", "nan") else np.nan for r in rows]) for k in rows[0]}
    return cols


def _tum(path: Path) -> tuple[np.ndarray, np.ndarray]:
    from ..cloud.se3 import read_tum

    return read_tum(path)


def _read_ply(path: Path) -> tuple[np.ndarray, np.ndarray]:
    import open3d as o3d

    if not path.is_file():
        raise InputError("the cloud stage wrote no cloud.ply", path=str(path.parent))
    pc = o3d.io.read_point_cloud(str(path))
    P = np.asarray(pc.points, dtype=np.float64)
    if len(P) == 0 or not np.isfinite(P).all():
        raise InputError("cloud.ply holds no valid points", path=str(path))
    C = np.asarray(pc.colors, dtype=np.float32) if pc.has_colors() else np.full((len(P), 3), 0.6, np.float32)
    return P, C


# ------------------------------------------------------------------------------ the stages


def _plan_stage(r: _Runner, session: Session, cfg: Config, spec) -> PlanStage | None:
    from ..plans.interpret import interpret
    from ..plans.outputs import write_plan_outputs

    folder = r.out / "plan" / f"floor_{spec.floor}"
    if spec.control_points is not None:  # the plan's own control points win
        footprint, cps = None, spec.control_points
    else:
        footprint, cps = session.footprint, (None if session.footprint else session.control_points)
    inputs = [p for p in (spec.file, footprint, cps, spec.templates) if p is not None]
    extra = {"crs": session.crs, "plan_azimuth": spec.plan_azimuth}
    key = stage_key("plan", inputs, to_dict(cfg.plan), extra)

    def work(dst: Path) -> None:
        with output_folder(dst, overwrite=True) as tmp:
            model = interpret(spec.file, cfg.plan, templates_dir=spec.templates, footprint=footprint,
                              control_points=cps, crs=session.crs, prior_azimuth_deg=spec.plan_azimuth)
            write_plan_outputs(tmp, model, to_dict(cfg), [p for p in inputs if p.is_file()])

    if not r.stage(f"plan floor {spec.floor}", folder, key, work):
        return None
    doc = json.loads((folder / SUMMARY).read_text(encoding="utf-8"))
    if not doc.get("georeferenced"):
        rec = r.stages[-1]
        r.fail(rec, InputError("the plan could not be georeferenced", path=str(spec.file)))
        return None
    return PlanStage(spec.floor, folder, spec.file, np.asarray(doc["pixel_to_crs"], dtype=np.float64))


def _imu_stage(r: _Runner, session: Session, cfg: Config, azimuth: float | None, rec=None) -> Path | None:
    """The IMU stage; ``rec`` the recording already read by the session check (reused when it
    was read with the same reader settings)."""
    from ..imu.io import read_imu
    from ..imu.navigate import navigate
    from ..imu.options import with_options
    from ..imu.outputs import write_imu_outputs

    opts = dict(session.imu_options)
    if opts.get("building_azimuth") is None and azimuth is not None:
        opts["building_azimuth"] = azimuth
    opts.setdefault("floor_height", session.floor_height_m)
    imu_cfg = with_options(cfg.imu, **opts)
    c = dataclasses.replace(cfg, imu=imu_cfg)
    folder = r.out / "imu"
    key = stage_key("imu", [session.imu_file], to_dict(imu_cfg))

    def work(dst: Path) -> None:
        with output_folder(dst, overwrite=True) as tmp:
            got = rec[1] if rec is not None and rec[0] == imu_cfg.reader else read_imu(session.imu_file, imu_cfg.reader)
            track = navigate(got, imu_cfg)
            write_imu_outputs(tmp, track, got, to_dict(c), plot=imu_cfg.plot)

    return folder if r.stage("imu", folder, key, work) else None


def _cloud_stage(r: _Runner, session: Session, cfg: Config, spec) -> Path | None:
    from ..cloud.camera import rig as make_rig
    from ..cloud.io import read_rgbd
    from ..cloud.run import run_cloud

    load = cfg.cloud.load if spec.depth_scale is None else dataclasses.replace(cfg.cloud.load, depth_scale=spec.depth_scale)
    c = dataclasses.replace(cfg, cloud=dataclasses.replace(cfg.cloud, load=load))
    folder = r.out / "cloud" / spec.name
    cam_files = [Path(spec.camera)] if Path(spec.camera).is_file() else []
    key = stage_key("cloud", [spec.folder] + cam_files, to_dict(c.cloud), {"camera": Path(spec.camera).name})

    def work(dst: Path) -> None:
        seq = read_rgbd(spec.folder, load)
        run_cloud(seq, make_rig(spec.camera), c, dst, overwrite=True, camera_spec=spec.camera)

    return folder if r.stage(f"cloud {spec.name}", folder, key, work) else None


# ------------------------------------------------------------------------------ fusion


def _rot2(a: float) -> np.ndarray:
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def _place_capture(name: str, folder: Path, spec, model, steps: MatchedSteps | None, axis: float,
                   cfg: Config) -> Capture:
    """A cloud stage's cloud placed from the matched track and fitted to the model."""
    from .align import align_capture

    t, poses = _tum(folder / "trajectory.tum")
    P, C = _read_ply(folder / "cloud.ply")
    reg_doc = json.loads((folder / SUMMARY).read_text(encoding="utf-8"))
    registration = {k: reg_doc.get(k) for k in ("frames", "registered", "breaks", "segments") if k in reg_doc}
    if steps is None:
        raise InputError(f"capture {name}: no matched track to place it from")
    t0 = float(t[0])
    mid = 0.5 * (steps.t_start + steps.t_end)
    k = int(np.argmin(np.abs(mid - t0)))
    inside = np.nonzero((steps.t_start <= t0) & (t0 <= steps.t_end))[0]
    if inside.size:
        k = int(inside[0])
    # walking direction: the last real stride before the capture
    prev = [j for j in range(k, 0, -1) if steps.stride[j] > 0.3 and np.isfinite(steps.heading[j])]
    heading = float(steps.heading[prev[0]]) if prev else 0.0
    level = int(steps.floor[k])
    # the frames of the piece holding the first frame (the cloud stage fused that piece)
    seg = (reg_doc.get("segments") or [{}])[0]
    keep = (t >= seg.get("first", -np.inf) - 1e-6) & (t <= seg.get("last", np.inf) + 1e-6)
    t, poses = t[keep], poses[keep]
    from ..cloud.camera import rig as make_rig
    from ..cloud.fuse import frame_points, fuse
    from ..cloud.io import read_rgbd

    seq = read_rgbd(spec.folder, cfg.cloud.load if spec.depth_scale is None
                    else dataclasses.replace(cfg.cloud.load, depth_scale=spec.depth_scale))
    by_t = {round(f.t, 6): i for i, f in enumerate(seq.frames)}
    frames = [by_t[round(float(x), 6)] for x in t]
    the_rig = make_rig(spec.camera)
    al = cfg.fusion.align
    thin = dataclasses.replace(cfg.cloud.fuse, stride=max(int(al.drift_stride), 1))
    loaded = [seq.load(i) for i in frames]  # read once: for the fit, then for the fused cloud
    fpts = [frame_points(rgb, depth, the_rig, thin)[0] for rgb, depth in loaded]
    res = align_capture(P, model, level, steps.xyz[k, :2], heading, spec.camera_height_m, axis, al,
                        frame_points=fpts, chain=poses)
    poses_w = res.poses if res.poses is not None else np.einsum("ij,njk->nik", res.T, poses)
    cloud, _used = fuse(((rgb, depth, W) for (rgb, depth), W in zip(loaded, poses_w)), the_rig, cfg.cloud.fuse)
    Pw = np.asarray(cloud.points, dtype=np.float64)
    C = np.asarray(cloud.colors, dtype=np.float32)
    registration.update(room=res.room, level=level, footfall=k, **res.figures)
    return Capture(name=name, t=t, poses=poses_w, points=Pw, colors=C, fitness=res.fitness, rmse_m=res.rmse_m,
                   flagged=res.flagged, note=res.note, registration=registration)


def _match(model, imu_folder: Path, cfg: Config, start_level: int, warnings: list[str]):
    """Map matching of the IMU footfalls -> (MatchResult, raw Track, matched Track, imu quats)."""
    from .mapmatch import aligned_track, match_track, matched_track

    s = read_steps_csv(imu_folder / "steps.csv")
    t, poses = _tum(imu_folder / "trajectory.tum")
    fl = model.floor(start_level)
    if fl is None or fl.you_are_here is None:
        raise InputError("the start plan has no 'you are here': the track cannot be placed in the plan")
    start = np.array([fl.you_are_here.x, fl.you_are_here.y])
    xyz = np.column_stack([s["x"], s["y"], s["z"]])
    heading_sd = None
    if "heading_sd" in s:  # the EKF's yaw variance growth per stride, floored by the config's
        var = np.nan_to_num(s["heading_sd"], nan=0.0) ** 2
        inc = np.sqrt(np.maximum(np.diff(var, prepend=var[:1]), 0.0))
        heading_sd = np.maximum(inc, math.radians(cfg.fusion.match.heading_sd_deg))
    res = match_track(s["t_start"], s["t_end"], xyz, s["floor"].astype(int), s["stair"].astype(bool), model,
                      start, start_level, [k * math.pi / 2 for k in range(4)], cfg.fusion.match,
                      rng=np.random.default_rng(0), heading_sd=heading_sd)
    warnings.extend(res.warnings)
    xyz_full = poses[:, :3, 3]
    track = matched_track(t, xyz_full, res)
    raw = aligned_track(t, xyz_full, res)
    return res, raw, track, poses


def write_matched_steps(path: Path, s: MatchedSteps) -> None:
    """``steps_matched.csv``: the columns of ``steps.csv`` for the matched footfalls (local
    frame, absolute floor level), then ``room``, ``spread`` (m) and the raw ``raw_x``, ``raw_y``."""
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["step", "t_start", "t_end", "x", "y", "z", "heading", "stride", "floor", "stair", "room",
                "spread", "raw_x", "raw_y"])
    for i in range(s.n):
        h = "nan" if not np.isfinite(s.heading[i]) else f"{s.heading[i]:.5f}"
        w.writerow([i, f"{s.t_start[i]:.6f}", f"{s.t_end[i]:.6f}", f"{s.xyz[i, 0]:.4f}", f"{s.xyz[i, 1]:.4f}",
                    f"{s.xyz[i, 2]:.4f}", h, f"{s.stride[i]:.4f}", int(s.floor[i]), int(bool(s.stair[i])),
                    s.room[i] or "", f"{s.spread[i]:.3f}", f"{s.xyz_raw[i, 0]:.4f}", f"{s.xyz_raw[i, 1]:.4f}"])
    _write_text(path, buf.getvalue())


def _write_matched_tum(path: Path, track: Track, imu_poses: np.ndarray, rotation: float) -> None:
    """The matched foot track as ``indoormap imu`` writes its own (ENU, body-to-world, the
    input stamps with 9 decimals): the IMU attitude turned by the matched rotation."""
    from ..cloud.se3 import to_tum_row
    from ..imu.outputs import write_trajectory_tum

    Rz = np.eye(4)
    Rz[:2, :2] = _rot2(rotation)
    q = to_tum_row(np.einsum("ij,njk->nik", Rz, imu_poses))[:, 3:]  # qx qy qz qw
    write_trajectory_tum(path, track.t, track.xyz, np.column_stack([q[:, 3], q[:, :3]]),
                         comment="map-matched, in the model's local frame (origin in summary.json)")


# ------------------------------------------------------------------------------ run


def prepare_out(out: Path, overwrite: bool) -> None:
    """OUT must be new, or replaced with ``overwrite`` (a previous run's stages are then reused
    where their keys match)."""
    if out.exists() and not out.is_dir():
        raise OutputExistsError("output path exists and is not a folder", path=str(out))
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise OutputExistsError("output folder exists (use --overwrite to replace it; the stages whose "
                                "inputs and configuration are unchanged are then reused)", path=str(out))
    out.mkdir(parents=True, exist_ok=True)


def run(session: Session, cfg: Config, out: str | Path, overwrite: bool = False, rerun: bool = False,
        progress: Callable[[str], None] | None = None) -> RunReport:
    """Run a checked session into ``out`` (see the module doc). Bad input found before the
    stages start raises InputError; later failures are in the report (exit code 3)."""
    from ..imu.io import read_imu
    from ..imu.options import with_options

    t_start = time.perf_counter()
    out = Path(out)
    say = progress or (lambda _m: None)
    cfg = apply_config(session, cfg)
    # checks before anything runs: the IMU log is read once here for the capture times
    say("checking the session")
    reader = with_options(cfg.imu, **{k: v for k, v in session.imu_options.items()
                                      if k in ("format", "rate", "acc_unit", "gyro_unit", "time_unit", "topic",
                                               "strict")}).reader
    rec = read_imu(session.imu_file, reader)
    spans = check_capture_times(session, float(rec.t[0]), float(rec.t[-1]))
    prepare_out(out, overwrite)
    r = _Runner(out, rerun, say)
    for f in OUTPUTS:  # a failed export must not leave the previous run's file behind
        if (out / f).exists():
            (out / f).unlink()

    plans = [p for p in (_plan_stage(r, session, cfg, spec) for spec in session.plans) if p is not None]
    levels = [p.floor for p in session.plans]
    start_level = 0 if 0 in levels else min(levels)  # the start plan: floor 0, else the lowest
    built = r.step("model", lambda: build_model(plans, session.crs, session.floor_height_m, start_level,
                                                 session.height_m)) if plans else None
    model = None
    axis_deg = None
    if built is not None:
        model, w = built
        r.warnings.extend(w)
        f0 = model.floor(start_level)
        if f0 is not None and f0.outline is not None:
            axis_deg = principal_azimuth_deg(f0.outline)
    elif not plans:
        r.failures.append({"step": "model", "error": "no plan stage finished: there is no model"})
    imu_folder = _imu_stage(r, session, cfg, axis_deg, (reader, rec))
    del rec
    clouds = {spec.name: _cloud_stage(r, session, cfg, spec) for spec in session.rgbd}

    match = raw = track = imu_poses = None
    if model is not None and imu_folder is not None and cfg.fusion.match.enabled:
        got = r.step("map matching", lambda: _match(model, imu_folder, cfg, start_level, r.warnings))
        if got is not None:
            match, raw, track, imu_poses = got
    steps = match.steps if match is not None else None
    captures = []
    axis = math.radians(90.0 - axis_deg) if axis_deg is not None else 0.0
    for spec in session.rgbd:
        folder = clouds.get(spec.name)
        if folder is None or model is None or not cfg.fusion.align.enabled:
            continue
        cap = r.step(f"fit {spec.name} to the model",
                     lambda spec=spec, folder=folder: _place_capture(spec.name, folder, spec, model, steps, axis, cfg))
        if cap is not None:
            captures.append(cap)
            if cap.flagged:
                r.warnings.append(f"capture {cap.name}: {cap.note}")
    figures = _figures(match, steps, captures, r, spans)
    sheets = tuple(PlanSheet(p.floor, str(p.image), _pixel_to_local(p.pixel_to_crs, model)) for p in plans) if model else ()
    result = SessionResult(model=model, raw_track=raw, track=track, steps=steps, captures=tuple(captures),
                           plans=sheets, warnings=tuple(r.warnings), figures=figures) if model is not None else None
    written = _exports(r, out, result, track, imu_poses, match)
    figures["stage_seconds"] = {s.name: s.seconds for s in r.stages}
    figures["total_seconds"] = round(time.perf_counter() - t_start, 2)
    body = _summary(session, cfg, r, model, figures, written)
    if result is not None:
        # the page shows the headline figures; the per-capture and per-candidate details are in
        # its tables and in summary.json
        shown = {k: v for k, v in figures.items() if k not in ("captures", "capture_spans", "match_candidates")}
        shown.update(session=session.name, failures=r.failures)
        result = dataclasses.replace(result, figures=shown)
        ok = r.step("report.html", lambda: _report(out, result))
        if ok:
            body["outputs"].append("report.html")
    body["failures"] = r.failures
    body["stages"] = [dataclasses.asdict(s) for s in r.stages]
    body["total_seconds"] = round(time.perf_counter() - t_start, 2)
    from ..output import write_summary

    write_summary(out, body, to_dict(cfg), session.input_files())
    return RunReport(out, r.stages, r.failures, body, result)


def _pixel_to_local(pixel_to_crs: np.ndarray, model) -> np.ndarray:
    S = np.eye(3)
    S[0, 2], S[1, 2] = -model.origin[0], -model.origin[1]
    return S @ pixel_to_crs


def _report(out: Path, result: SessionResult) -> bool:
    from ..export.report import write_report

    write_report(out / "report.html", result)
    return True


def _exports(r: _Runner, out: Path, result: SessionResult | None, track, imu_poses, match) -> list[str]:
    written: list[str] = []
    if result is None:
        return written
    from ..export import gltf, kml, las, vector

    jobs = [("model.geojson", lambda: vector.write_model_geojson(out / "model.geojson", result)),
            ("model.gpkg", lambda: vector.write_model_gpkg(out / "model.gpkg", result)),
            ("model.kmz", lambda: kml.write_kmz(out / "model.kmz", result)),
            ("model.glb", lambda: gltf.write_glb(out / "model.glb", result))]
    if result.captures:
        jobs.append(("cloud.laz", lambda: las.write_session_laz(out / "cloud.laz", result)))
    if result.steps is not None:
        jobs.append(("steps_matched.csv", lambda: write_matched_steps(out / "steps_matched.csv", result.steps)))
    if track is not None:
        jobs.append(("track_matched.tum", lambda: _write_matched_tum(out / "track_matched.tum", track, imu_poses,
                                                                      match.rotation_rad)))
    for name, job in jobs:
        if r.step(name, lambda job=job: job() or True) is not None:
            written.append(name)
    return written


def _figures(match, steps, captures, r: _Runner, spans) -> dict:
    fig: dict = {}
    if steps is not None:
        d = np.diff(steps.xyz[:, :2], axis=0)
        fig.update(distance_m=round(float(np.hypot(d[:, 0], d[:, 1]).sum()), 2), steps=int(steps.n),
                   floors=sorted({int(v) for v in steps.floor}),
                   matched_rotation_deg=round(math.degrees(match.rotation_rad), 3),
                   match_candidates=match.candidates, wall_crossings=int(match.crossings),
                   recoveries=int(match.recoveries),
                   matched_spread_median_m=round(float(np.median(steps.spread)), 3),
                   matched_shift_rms_m=round(float(np.sqrt(np.mean(np.sum((steps.xyz[:, :2] - steps.xyz_raw[:, :2]) ** 2, 1)))), 3),
                   **{f"match_{k}": v for k, v in match.figures.items()})
    fig["captures"] = [{"name": c.name, "t0": round(float(c.t[0]), 3), "t1": round(float(c.t[-1]), 3),
                        "frames": int(len(c.t)), "fitness": _num(c.fitness), "rmse_m": _num(c.rmse_m),
                        "flagged": c.flagged, "note": c.note, "points": int(len(c.points)),
                        "position": [round(float(v), 3) for v in c.position], **c.registration}
                       for c in captures]
    fig["capture_spans"] = {k: [round(a, 3), round(b, 3)] for k, (a, b) in spans.items()}
    return fig


def _num(v: float):
    return None if v is None or not math.isfinite(v) else round(float(v), 4)


def _summary(session: Session, cfg: Config, r: _Runner, model, figures: dict, written: list[str]) -> dict:
    body = {"command": "indoormap run", "session": str(session.folder), "name": session.name,
            "crs": session.crs, "origin": list(model.origin) if model is not None else None,
            "origin_note": "CRS easting, northing and height of the local frame's origin (the start plan's "
                           "'you are here'); local x east, y north, z up, metres",
            "floors": list(model.levels) if model is not None else [],
            "floor_height_m": session.floor_height_m, **figures,
            "outputs": list(written), "warnings": list(r.warnings)}
    return body
