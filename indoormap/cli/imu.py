"""``indoormap imu LOG -o OUT``: foot track, steps, floors from a foot-mounted IMU log."""

from __future__ import annotations

import contextlib
import dataclasses
from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from .main import app, configure_logging, echo_warnings, load_cfg, state


class Fmt(str, Enum):
    auto = "auto"
    csv = "csv"
    openshoe = "openshoe"
    rosbag = "rosbag"


class Detector(str, Enum):
    shoe = "shoe"
    ared = "ared"
    mv = "mv"
    mag = "mag"


@app.command("imu")
def imu_command(
    log_file: Path = typer.Argument(..., metavar="LOG", help="IMU log: CSV, OpenShoe text, ROS bag."),
    out: Path = typer.Option(..., "-o", "--out", help="Output folder."),
    fmt: Fmt = typer.Option(Fmt.auto, "--format", help="Force the input format."),
    rate: Optional[float] = typer.Option(None, "--rate", help="Sample rate in Hz (rebuilds the timestamps)."),
    detector: Optional[Detector] = typer.Option(None, "--detector", help="Zero-velocity detector."),
    building_azimuth: Optional[float] = typer.Option(
        None, "--building-azimuth", help="Building principal direction, degrees clockwise from north."),
    floor_height: Optional[float] = typer.Option(None, "--floor-height", help="Storey height in metres."),
    initial_heading: Optional[float] = typer.Option(
        None, "--initial-heading", help="Start heading of the sensor x axis, degrees CCW from east."),
    acc_unit: Optional[str] = typer.Option(None, "--acc-unit", help="g or m/s2 (overrides header and data)."),
    gyro_unit: Optional[str] = typer.Option(None, "--gyro-unit", help="deg/s or rad/s."),
    time_unit: Optional[str] = typer.Option(None, "--time-unit", help="s, ms, us or ns."),
    topic: Optional[str] = typer.Option(None, "--topic", help="ROS topic with sensor_msgs/Imu."),
    strict: bool = typer.Option(False, "--strict", help="Refuse timestamp and sample repairs."),
    loop: bool = typer.Option(False, "--loop", help="The walk ends where it started: judge the "
                              "end-to-start distance in track.png."),
    no_plot: bool = typer.Option(False, "--no-plot", help="Do not draw track.png."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing output folder."),
    verbose: int = typer.Option(0, "--verbose", "-v", count=True, help="More log output (as before the command)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Only errors (as before the command)."),
) -> None:
    """Navigate a foot-mounted IMU walk: ZUPT-aided EKF, steps, principal-direction alignment,
    stairs and floors.

    Writes OUT/trajectory.tum, steps.csv, zupt.csv, summary.json and track.png.

    Examples:

      indoormap imu samples/session/imu.csv -o out/walk

      indoormap imu loop.txt --format openshoe --loop --building-azimuth 23.5 -o out/loop

      indoormap imu walk.bag --topic /imu/data --floor-height 3.5 -o out/bag
    """
    from ..config import to_dict
    from ..imu.io import read_imu
    from ..imu.navigate import navigate
    from ..imu.options import with_options
    from ..imu.outputs import PlotWorker, write_imu_outputs
    from ..output import output_folder
    from .progress import stage_progress

    if verbose or quiet:
        configure_logging(verbose, quiet)
    cfg = load_cfg()
    imu = with_options(cfg.imu, format=fmt.value if fmt != Fmt.auto else None, rate=rate,
                       acc_unit=acc_unit, gyro_unit=gyro_unit, time_unit=time_unit, topic=topic,
                       strict=strict, detector=detector.value if detector else None,
                       building_azimuth=building_azimuth, floor_height=floor_height,
                       initial_heading=initial_heading, plot=not no_plot, loop=loop)
    cfg = dataclasses.replace(cfg, imu=imu)

    with output_folder(out, overwrite=overwrite) as tmp, \
            stage_progress("indoormap imu", quiet=getattr(state, "quiet", False)) as say, \
            (PlotWorker() if imu.plot else contextlib.nullcontext()) as worker:
        say("reading " + str(log_file))
        rec = read_imu(log_file, imu.reader)
        track = navigate(rec, imu, progress=say)
        say("writing outputs")
        body = write_imu_outputs(tmp, track, rec, to_dict(cfg), plot=imu.plot, worker=worker)
    pct = body.get("end_to_start_horizontal_pct")
    end = body["end_to_start_horizontal_m"]
    if imu.closed_loop:
        closing = f"loop closure error {end:.2f} m horizontal" + (f" ({pct:.2f} % of distance)" if pct else "")
    else:
        closing = f"ends {end:.2f} m from its start"
    typer.echo(
        f"{body['steps']} steps, {body['distance_m']:.1f} m in {body['duration_s']:.1f} s, "
        f"{body['stair_flights']} stair flights, {body['floors']} floor(s); {closing}")
    echo_warnings(body.get("warnings"))
    typer.echo(f"wrote {out}/ (trajectory.tum, steps.csv, zupt.csv, summary.json"
               + (", track.png" if imu.plot else "") + ")")
