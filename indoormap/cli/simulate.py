"""``indoormap simulate ...``: synthetic recordings with ground truth."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Optional

import typer

# defined before importing main: main imports the simulate_* modules, which import this name
simulate_app = typer.Typer(help="Write synthetic data with ground truth.", no_args_is_help=True)

from .main import app, echo_warnings  # noqa: E402

app.add_typer(simulate_app, name="simulate")


class Sensor(str, Enum):
    ideal = "ideal"
    mpu9250 = "mpu9250"
    gx3 = "3dm-gx3"


@simulate_app.command("walk")
def walk_command(
    out: Path = typer.Option(..., "-o", "--out", help="Output folder."),
    seed: int = typer.Option(0, "--seed", min=0,
                             help="Random seed: route, gait, mounting tilt, sensor errors."),
    rate: float = typer.Option(200.0, "--rate", help="Sample rate in Hz."),
    speed: float = typer.Option(1.3, "--speed", help="Walking speed in m/s (stride ~1.4 m at 1.3 m/s)."),
    length: float = typer.Option(300.0, "--length", help="Horizontal length of the walk in metres."),
    sensor: Sensor = typer.Option(Sensor.mpu9250, "--sensor", help="Sensor error model."),
    floors: int = typer.Option(2, "--floors", min=1, help="Floors visited (up and back down; 1: no stairs)."),
    floor_height: float = typer.Option(3.0, "--floor-height", help="Storey height in metres."),
    building_azimuth: Optional[float] = typer.Option(
        None, "--building-azimuth",
        help="Building principal direction, degrees clockwise from north (default: from the seed)."),
    mounting: str = typer.Option(
        "z-up", "--mounting",
        help="Sensor on the foot: z-up or z-down, optionally ',yaw=DEG' (turned in the shoe), "
             "',pitch=DEG', ',roll=DEG', ',tilt=DEG' (max random tilt, default 3; 0: exact)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing output folder."),
) -> None:
    """Simulate a foot-mounted IMU walk through a generated building, with ground truth.

    The route runs along corridors (right-angle corners, a 45-degree corridor, a curved path),
    stops a few times, and climbs and descends stairs between floors. Writes OUT/imu.csv
    (canonical CSV: t,ax,ay,az,gx,gy,gz in s, m/s^2, rad/s), OUT/truth/trajectory.tum (true
    sensor pose), OUT/truth/steps.csv (true footfalls), OUT/truth/walk.json (the walk, the
    building azimuth, the sensor's initial heading, the sensor parameters) and OUT/summary.json.

    Examples:

      indoormap simulate walk -o sim/walk1 --seed 1

      indoormap simulate walk -o sim/gx3 --seed 2 --rate 200 --sensor 3dm-gx3 --mounting z-down

      indoormap simulate walk -o sim/tall --floors 3 --floor-height 3.5 --length 500 --building-azimuth 30
    """
    from ..sim.walk import simulate_walk

    body = simulate_walk(out, seed=seed, rate_hz=rate, speed_mps=speed, length_m=length,
                         sensor=sensor.value, floors=floors, floor_height_m=floor_height,
                         building_azimuth_deg=building_azimuth, mounting=mounting, overwrite=overwrite)
    typer.echo(
        f"{body['steps']} steps, {body['distance_m']:.1f} m in {body['duration_s']:.1f} s, "
        f"{body['stair_flights']} stair flights, {body['floors']} floor(s); {body['samples']} samples "
        f"at {body['rate_hz']:g} Hz ({body['sensor']})")
    echo_warnings(body.get("warnings"))
    typer.echo(f"wrote {out}/ (imu.csv, truth/trajectory.tum, truth/steps.csv, truth/walk.json, "
               "summary.json)")
