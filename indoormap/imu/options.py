"""The options of ``indoormap imu`` applied to the IMU configuration (the command line and the
session runner's ``[imu]`` table share this)."""

from __future__ import annotations

import dataclasses

from ..config import ImuConfig


def with_options(imu: ImuConfig, *, format: str | None = None, rate: float | None = None,
                 acc_unit: str | None = None, gyro_unit: str | None = None, time_unit: str | None = None,
                 topic: str | None = None, strict: bool = False, detector: str | None = None,
                 building_azimuth: float | None = None, floor_height: float | None = None,
                 initial_heading: float | None = None, plot: bool | None = None,
                 loop: bool = False) -> ImuConfig:
    """A copy of ``imu`` with the options that are given (None / False leave a key as it is)."""
    r = imu.reader
    reader = dataclasses.replace(
        r, format=format if format not in (None, "auto") else r.format,
        rate_hz=rate if rate is not None else r.rate_hz, acc_unit=acc_unit or r.acc_unit,
        gyro_unit=gyro_unit or r.gyro_unit, time_unit=time_unit or r.time_unit,
        topic=topic or r.topic, strict=strict or r.strict)
    det = dataclasses.replace(imu.detector, name=detector or imu.detector.name)
    head = dataclasses.replace(imu.heading, building_azimuth_deg=building_azimuth if building_azimuth is not None
                               else imu.heading.building_azimuth_deg)
    height = dataclasses.replace(imu.height, floor_height_m=floor_height if floor_height is not None
                                 else imu.height.floor_height_m)
    filt = dataclasses.replace(imu.filter, initial_heading_deg=initial_heading if initial_heading is not None
                               else imu.filter.initial_heading_deg)
    return dataclasses.replace(imu, reader=reader, detector=det, heading=head, height=height, filter=filt,
                               plot=imu.plot if plot is None else (imu.plot and plot),
                               closed_loop=imu.closed_loop or loop)
