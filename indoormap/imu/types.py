"""Records passed between the IMU steps. Arrays are float64 unless stated; N samples, M steps."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class ImuRecording:
    """A checked IMU log in SI units, in the sensor (body) frame.

    t : ndarray, shape (N,)        seconds, strictly increasing (after the logged repairs)
    acc_mps2 : ndarray, shape (N, 3)  specific force, m/s^2 (reads +g upward at rest)
    gyro_rps : ndarray, shape (N, 3)  angular rate, rad/s
    rate_hz : nominal sample rate
    path : the file it came from; fmt : the format it was read as
    units : the units found (``{"time": "s", "acc": "g", "gyro": "rad/s"}``) and how
            (``"acc_source": "header" | "data" | "option"``)
    repairs : counts of each repair made (``{"nonfinite_dropped": 3, "gap_resampled": 1, ...}``)
    warnings : one line each, also logged
    """

    t: np.ndarray
    acc_mps2: np.ndarray
    gyro_rps: np.ndarray
    rate_hz: float
    path: str = ""
    fmt: str = "csv"
    units: dict = field(default_factory=dict)
    repairs: dict = field(default_factory=dict)
    warnings: tuple = ()

    def __post_init__(self) -> None:
        n = len(self.t)
        if self.acc_mps2.shape != (n, 3) or self.gyro_rps.shape != (n, 3):
            raise ValueError(
                f"ImuRecording: t {self.t.shape}, acc {self.acc_mps2.shape}, gyro {self.gyro_rps.shape}"
            )

    @property
    def n(self) -> int:
        return len(self.t)


@dataclass(frozen=True)
class InsResult:
    """Output of the strapdown EKF at every sample.

    positions : (N, 3) ENU metres; velocities : (N, 3) m/s
    quat_wxyz : (N, 4) body-to-world attitude, scalar first
    acc_bias : (N, 3); gyro_bias : (N, 3) (zeros when the state is switched off)
    pos_var : (N, 3) diagonal position variance; yaw_var : (N,)
    """

    positions: np.ndarray
    velocities: np.ndarray
    quat_wxyz: np.ndarray
    acc_bias: np.ndarray
    gyro_bias: np.ndarray
    pos_var: np.ndarray
    yaw_var: np.ndarray


@dataclass(frozen=True)
class Steps:
    """One row per stance phase (footfall). M steps.

    i_start, i_end : (M,) int sample indices of the stance (inclusive start, exclusive end)
    t_start, t_end : (M,) seconds
    xyz : (M, 3) foot position during the stance (mean over it)
    heading : (M,) radians CCW from east of the stride that ended at this footfall (step 0: nan)
    stride : (M,) horizontal stride length in metres (step 0: 0)
    floor : (M,) int floor index (0 = start level); stair : (M,) bool
    """

    i_start: np.ndarray
    i_end: np.ndarray
    t_start: np.ndarray
    t_end: np.ndarray
    xyz: np.ndarray
    heading: np.ndarray
    stride: np.ndarray
    floor: np.ndarray
    stair: np.ndarray

    @property
    def n(self) -> int:
        return len(self.i_start)


@dataclass(frozen=True)
class Segment:
    """A straight segment: steps ``first..last`` (inclusive) with mean ``heading`` (rad)."""

    first: int
    last: int
    heading: float


@dataclass(frozen=True)
class Flight:
    """A stair flight: steps ``first..last`` (inclusive), ``direction`` +1 up / -1 down,
    ``rise_m`` the height gained (negative going down)."""

    first: int
    last: int
    direction: int
    rise_m: float


@dataclass(frozen=True)
class Track:
    """The result of :func:`indoormap.imu.navigate.navigate`.

    t : (N,) input timestamps; positions : (N, 3) final foot track (aligned, levelled)
    quat_wxyz : (N, 4) body-to-world; zero_velocity : (N,) bool
    raw_positions : (N, 3) the EKF track before alignment and levelling (for plots)
    steps, segments, flights : see their records
    principal_direction_rad : building principal direction in the ENU frame (CCW from east,
        modulo pi/2); ``rotation_rad`` the rotation about z applied by the alignment
    figures : summary figures; warnings : tuple of lines
    yaw_sd : (N,) standard deviation of the EKF's yaw (rad) at each sample, or None
    """

    t: np.ndarray
    positions: np.ndarray
    quat_wxyz: np.ndarray
    zero_velocity: np.ndarray
    raw_positions: np.ndarray
    steps: Steps
    segments: tuple
    flights: tuple
    principal_direction_rad: float
    rotation_rad: float
    figures: dict = field(default_factory=dict)
    warnings: tuple = ()
    yaw_sd: np.ndarray | None = None
