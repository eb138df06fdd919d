"""``session.toml``: the parts of a field session, read and checked before anything runs.

The schema is the contract's (docs/formats.md, ``indoormap run``); paths are relative to the
session folder. Every problem is an :class:`~indoormap.errors.InputError` naming
``session.toml`` and the key (``[imu].file``, ``[[rgbd]] #2 .camera_height_m``): a missing
file, an unknown key, a value of the wrong type, a CRS pyproj does not know, two plans for one
floor, two captures with one name. RGB-D timestamps that fall outside the IMU recording are
checked by :func:`check_capture_times` once the IMU log has been read (the pipeline does it
before any stage runs).

``[imu]`` takes ``file`` plus the options of ``indoormap imu`` (``format``, ``rate``,
``detector``, ``building_azimuth``, ``floor_height``, ``acc_unit``, ``gyro_unit``,
``time_unit``, ``topic``, ``strict``, ``loop``, ``initial_heading``; dashes or underscores).
``[[plan]]`` takes ``file``, ``floor`` and optionally ``control_points`` (CSV ``px,py,x,y`` in the
building CRS, instead of the footprint), ``plan_azimuth``, ``templates``. ``[[rgbd]]`` takes
``folder``, ``camera`` (a preset or a camera JSON, relative to the session), ``camera_height_m``
and optionally ``name`` (default: the folder's name), ``depth_scale``. A ``[config]`` table
overrides the configuration like ``--config`` does (same keys as ``indoormap config dump``).
"""

from __future__ import annotations

import logging
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, InputError

log = logging.getLogger(__name__)

NAME = "session.toml"
CAMERA_PRESETS = ("kinect-v1", "tum-fr1", "tum-fr2", "tum-fr3")

_IMU_OPTIONS = {
    "format": str, "rate": float, "detector": str, "building_azimuth": float, "floor_height": float,
    "acc_unit": str, "gyro_unit": str, "time_unit": str, "topic": str, "strict": bool, "loop": bool,
    "initial_heading": float,
}
_TOP = {"building", "imu", "plan", "rgbd", "config", "name"}
_BUILDING = {"crs", "footprint", "control_points", "floor_height_m", "height_m"}
_PLAN = {"file", "floor", "control_points", "plan_azimuth", "templates"}
_RGBD = {"folder", "camera", "camera_height_m", "name", "depth_scale"}


@dataclass(frozen=True)
class PlanSpec:
    """One photographed plan: ``file``, ``floor`` level, optional ``control_points`` CSV,
    ``plan_azimuth`` (deg, the plan's right-hand side clockwise from north), ``templates``."""

    file: Path
    floor: int
    control_points: Path | None = None
    plan_azimuth: float | None = None
    templates: Path | None = None


@dataclass(frozen=True)
class RgbdSpec:
    """One RGB-D capture: ``folder`` (TUM layout, stamps on the IMU clock), ``camera`` (a
    preset name or a camera JSON path as text), ``camera_height_m`` above the floor, ``name``
    (its folder under ``cloud/``), ``depth_scale`` (None: the camera's)."""

    folder: Path
    camera: str
    camera_height_m: float
    name: str
    depth_scale: float | None = None


@dataclass(frozen=True)
class Session:
    """A checked session. ``folder`` the session folder; ``crs`` the projected CRS text;
    ``footprint`` (or per-plan control points); ``floor_height_m``; ``height_m`` the height of
    floor 0's surface in the CRS's vertical sense (for KMZ altitudes; 0 = on the ground);
    ``imu_file`` and ``imu_options`` ({option: value}); ``plans`` sorted by floor; ``rgbd``;
    ``config`` the raw ``[config]`` table; ``name``."""

    folder: Path
    crs: str
    footprint: Path | None
    control_points: Path | None
    floor_height_m: float
    height_m: float
    imu_file: Path
    imu_options: dict = field(default_factory=dict)
    plans: tuple[PlanSpec, ...] = ()
    rgbd: tuple[RgbdSpec, ...] = ()
    config: dict = field(default_factory=dict)
    name: str = ""

    @property
    def toml(self) -> Path:
        return self.folder / NAME

    def input_files(self) -> list[Path]:
        """Every file the session names (for the hashes of summary.json)."""
        out = [self.toml, self.imu_file]
        out += [p for p in (self.footprint, self.control_points) if p is not None]
        for p in self.plans:
            out += [x for x in (p.file, p.control_points, p.templates) if x is not None]
        for c in self.rgbd:  # a folder is hashed over its files
            out.append(c.folder)
            if Path(c.camera).is_file() and not Path(c.camera).resolve().is_relative_to(c.folder.resolve()):
                out.append(Path(c.camera))
        return out


class _Reader:
    def __init__(self, folder: Path):
        self.folder = folder
        self.path = folder / NAME

    def fail(self, key: str, message: str) -> InputError:
        return InputError(message, path=str(self.path), where=key)

    def table(self, doc: dict, key: str, allowed: set[str]) -> dict:
        v = doc.get(key)
        if v is None:
            return {}
        if not isinstance(v, dict):
            raise self.fail(f"[{key}]", "must be a table")
        self.known(v, allowed, f"[{key}]")
        return v

    def tables(self, doc: dict, key: str, allowed: set[str]):
        """The ``[[key]]`` array of tables (a single ``[key]`` table too): ``(where, table)``
        pairs, each checked for unknown keys."""
        raw = doc.get(key, [])
        if isinstance(raw, dict):
            raw = [raw]
        if not isinstance(raw, list):
            raise self.fail(f"[[{key}]]", "must be an array of tables")
        out = []
        for k, t in enumerate(raw, 1):
            where = f"[[{key}]] #{k}"
            if not isinstance(t, dict):
                raise self.fail(where, "must be a table")
            self.known(t, allowed, where)
            out.append((where, t))
        return out

    def known(self, d: dict, allowed: set[str], where: str) -> None:
        for k in d:
            if k not in allowed:
                raise self.fail(f"{where}.{k}", f"unknown key '{k}' (known: {', '.join(sorted(allowed))})")

    def number(self, d: dict, key: str, where: str, lo: float, hi: float, default=None) -> float | None:
        v = d.get(key, default)
        if v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
            raise self.fail(f"{where}.{key}", f"must be a number, got {v!r}")
        if not (lo <= float(v) <= hi):
            raise self.fail(f"{where}.{key}", f"{v} is outside {lo:g}..{hi:g}")
        return float(v)

    def text(self, d: dict, key: str, where: str, required: bool = False) -> str | None:
        v = d.get(key)
        if v is None:
            if required:
                raise self.fail(f"{where}.{key}", "is missing")
            return None
        if not isinstance(v, str) or not v.strip():
            raise self.fail(f"{where}.{key}", f"must be a non-empty string, got {v!r}")
        return v.strip()

    def file(self, d: dict, key: str, where: str, required: bool = False, folder: bool = False) -> Path | None:
        v = self.text(d, key, where, required)
        if v is None:
            return None
        p = Path(v)
        p = p if p.is_absolute() else self.folder / p
        ok = p.is_dir() if folder else p.is_file()
        if not ok:
            what = "folder" if folder else "file"
            raise self.fail(f"{where}.{key}", f"{what} not found: {p}")
        return p


def read_session(folder: str | Path) -> Session:
    """Read and check ``folder/session.toml`` -> :class:`Session` (InputError naming the key)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError("session folder not found", path=str(folder))
    r = _Reader(folder)
    try:
        doc = tomllib.loads(r.path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"no {NAME} in the session folder", path=str(folder)) from None
    except UnicodeDecodeError:
        raise InputError("not UTF-8 text", path=str(r.path)) from None
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"not valid TOML: {err}", path=str(r.path)) from None
    r.known(doc, _TOP, "")
    b = r.table(doc, "building", _BUILDING)
    crs_text = r.text(b, "crs", "[building]", required=True)
    from ..geo import check_crs

    try:
        crs = check_crs(crs_text)
    except InputError as err:
        raise r.fail("[building].crs", err.message) from None
    if not crs.is_projected:
        raise r.fail("[building].crs", f"{crs_text} is not a projected CRS (metres are needed, e.g. a UTM zone)")
    footprint = r.file(b, "footprint", "[building]")
    cps = r.file(b, "control_points", "[building]")
    fh = r.number(b, "floor_height_m", "[building]", 2.0, 10.0, default=3.0)
    h0 = r.number(b, "height_m", "[building]", -500.0, 9000.0, default=0.0)

    imu = doc.get("imu")
    if not isinstance(imu, dict):
        raise r.fail("[imu]", "is missing (it names the foot-IMU log: [imu] file = \"imu.csv\")")
    r.known(imu, {"file"} | set(_IMU_OPTIONS) | {k.replace("_", "-") for k in _IMU_OPTIONS}, "[imu]")
    imu_file = r.file(imu, "file", "[imu]", required=True)
    opts: dict[str, Any] = {}
    for k, v in imu.items():
        if k == "file":
            continue
        key = k.replace("-", "_")
        kind = _IMU_OPTIONS[key]
        if kind is bool and not isinstance(v, bool):
            raise r.fail(f"[imu].{k}", f"must be true or false, got {v!r}")
        if kind is float and (isinstance(v, bool) or not isinstance(v, (int, float))):
            raise r.fail(f"[imu].{k}", f"must be a number, got {v!r}")
        if kind is str and not isinstance(v, str):
            raise r.fail(f"[imu].{k}", f"must be a string, got {v!r}")
        opts[key] = float(v) if kind is float else v

    plan_tables = r.tables(doc, "plan", _PLAN)
    if not plan_tables:
        raise r.fail("[[plan]]", "at least one plan is needed ([[plan]] file = \"plan.jpg\", floor = 0)")
    plans = []
    for where, p in plan_tables:
        fl = p.get("floor", 0)
        if isinstance(fl, bool) or not isinstance(fl, int) or not -20 <= fl <= 200:
            raise r.fail(f"{where}.floor", f"must be an integer floor level, got {fl!r}")
        plans.append(PlanSpec(r.file(p, "file", where, required=True), int(fl),
                              r.file(p, "control_points", where),
                              r.number(p, "plan_azimuth", where, -360.0, 360.0),
                              r.file(p, "templates", where, folder=True)))
    levels = [p.floor for p in plans]
    for lv in levels:
        if levels.count(lv) > 1:
            raise r.fail("[[plan]]", f"two plans for floor {lv}")
    if footprint is None and cps is None and any(p.control_points is None for p in plans):
        raise r.fail("[building].footprint", "is missing: the plans need a footprint or control points "
                     "to be georeferenced")

    rgbd = []
    for where, c in r.tables(doc, "rgbd", _RGBD):
        fold = r.file(c, "folder", where, required=True, folder=True)
        cam = r.text(c, "camera", where) or "kinect-v1"
        if cam not in CAMERA_PRESETS:
            cp = Path(cam)
            cp = cp if cp.is_absolute() else folder / cp
            if not cp.is_file():
                raise r.fail(f"{where}.camera", f"neither a preset ({', '.join(CAMERA_PRESETS)}) nor a "
                             f"camera file: {cp} not found")
            cam = str(cp)
        height = r.number(c, "camera_height_m", where, 0.2, 3.0, default=1.4)
        name = r.text(c, "name", where) or fold.name
        if not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
            raise r.fail(f"{where}.name", f"{name!r} is not a plain folder name (letters, digits, _ . -)")
        rgbd.append(RgbdSpec(fold, cam, float(height), name, r.number(c, "depth_scale", where, 1.0, 1e5)))
    names = [c.name for c in rgbd]
    for nm in names:
        if names.count(nm) > 1:
            raise r.fail("[[rgbd]]", f"two captures named {nm!r} (give them a 'name')")
    cfg = doc.get("config", {})
    if not isinstance(cfg, dict):
        raise r.fail("[config]", "must be a table")
    name = doc.get("name", folder.resolve().name)
    if not isinstance(name, str):
        raise r.fail("name", f"must be a string, got {name!r}")
    return Session(folder, crs_text, footprint, cps, float(fh), float(h0), imu_file, opts,
                   tuple(sorted(plans, key=lambda p: p.floor)), tuple(rgbd), cfg, name)


def apply_config(session: Session, cfg):
    """``cfg`` with the session's ``[config]`` table applied (ConfigError naming session.toml)."""
    if not session.config:
        return cfg
    from ..config import update

    try:
        return update(cfg, session.config, "config")
    except ConfigError as err:
        raise ConfigError(err.message, path=str(session.toml)) from None


def capture_stamps(spec: RgbdSpec) -> np.ndarray:
    """The rgb stamps of a capture (TUM ``rgb.txt``), without reading its images."""
    from ..cloud.io import read_rgbd

    seq = read_rgbd(spec.folder)
    if seq.layout != "tum" or not len(seq):
        raise InputError("a session capture needs the TUM layout (rgb.txt, depth.txt) with its "
                         "timestamps on the IMU clock", path=str(spec.folder))
    stamps = np.array([f.t for f in seq.frames], dtype=np.float64)
    return stamps


def check_capture_times(session: Session, t0: float, t1: float) -> dict[str, tuple[float, float]]:
    """Each capture's first and last stamp; InputError when a capture lies outside the IMU
    recording ``t0..t1`` (s)."""
    out = {}
    for k, c in enumerate(session.rgbd, 1):
        st = capture_stamps(c)
        a, b = float(st.min()), float(st.max())
        if a < t0 or b > t1:
            raise InputError(f"capture {c.name!r}: timestamps {a:.3f}..{b:.3f} s fall outside the IMU "
                             f"recording {t0:.3f}..{t1:.3f} s (they must be on the IMU clock)",
                             path=str(session.toml), where=f"[[rgbd]] #{k}")
        out[c.name] = (a, b)
    return out
