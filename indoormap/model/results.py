"""Records of the fused session, handed from :mod:`indoormap.fusion` to :mod:`indoormap.export`.

All coordinates are in the model's local frame (:mod:`indoormap.model.indoor`): metres, x east
(CRS easting), y north (CRS northing), z up, origin ``IndoorModel.origin``. Times are seconds on
the IMU clock.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .indoor import IndoorModel


@dataclass(frozen=True)
class Track:
    """A foot track: ``t`` (N,) s; ``xyz`` (N, 3) m, local frame."""

    t: np.ndarray
    xyz: np.ndarray


@dataclass(frozen=True)
class MatchedSteps:
    """Footfalls after map matching, M of them.

    t_start, t_end : (M,) s; xyz : (M, 3) matched foot position (local); xyz_raw : (M, 3) the
    IMU footfall after the initial alignment only (start at "you are here", heading from the
    plan), before map matching; heading : (M,) rad CCW from east of the matched stride that
    ended there (step 0: nan); stride : (M,) m; floor : (M,) int level; stair : (M,) bool;
    room : (M,) object, the name (or space) of the room each footfall lies in ("" outside);
    spread : (M,) m, RMS distance of the particles from the estimate (0 when not filtered).
    """

    t_start: np.ndarray
    t_end: np.ndarray
    xyz: np.ndarray
    xyz_raw: np.ndarray
    heading: np.ndarray
    stride: np.ndarray
    floor: np.ndarray
    stair: np.ndarray
    room: np.ndarray
    spread: np.ndarray

    @property
    def n(self) -> int:
        return len(self.t_start)


@dataclass(frozen=True)
class Capture:
    """One RGB-D capture fitted to the model.

    name : the capture's name (its folder under ``cloud/``); t : (K,) frame stamps (IMU clock);
    poses : (K, 4, 4) camera-to-local after the fit to the model; points : (P, 3) float64 local,
    colors : (P, 3) float32 0..1 of the fused room cloud in the local frame; fitness, rmse_m :
    of the final ICP against the model faces (nan when not run); flagged : True when the fit is
    poor (the cloud is then left at its first guess); note : why; registration : figures of the
    frame-to-frame registration (frames, registered, breaks ...).
    """

    name: str
    t: np.ndarray
    poses: np.ndarray
    points: np.ndarray
    colors: np.ndarray
    fitness: float = float("nan")
    rmse_m: float = float("nan")
    flagged: bool = False
    note: str = ""
    registration: dict = field(default_factory=dict)

    @property
    def position(self) -> np.ndarray:
        """(3,) camera position of the first frame, local."""
        return self.poses[0, :3, 3]


@dataclass(frozen=True)
class PlanSheet:
    """A plan photo for the report: ``floor`` level, ``path`` of the image, ``pixel_to_local``
    (3, 3) from its pixels to the local frame (x, y), or None when not georeferenced."""

    floor: int
    path: str
    pixel_to_local: np.ndarray | None = None


@dataclass(frozen=True)
class SessionResult:
    """Everything the exporters write. ``raw_track``: the IMU track after the initial alignment
    (before map matching); ``track``: the matched track (None when matching failed);
    ``steps``: the matched footfalls (None likewise); ``warnings``: one line each; ``figures``:
    numbers for the report (stage timings, matching figures ...)."""

    model: IndoorModel
    raw_track: Track | None = None
    track: Track | None = None
    steps: MatchedSteps | None = None
    captures: tuple[Capture, ...] = ()
    plans: tuple[PlanSheet, ...] = ()
    warnings: tuple[str, ...] = ()
    figures: dict = field(default_factory=dict)
