"""``indoormap simulate session``: one simulated building session with ground truth.

Registered on import (``indoormap.cli.main`` imports this module).
"""

from __future__ import annotations

from pathlib import Path

import typer

from .main import echo_warnings
from .simulate import simulate_app


@simulate_app.command("session")
def session_command(
    out: Path = typer.Option(..., "-o", "--out", help="Output folder."),
    seed: int = typer.Option(0, "--seed", min=0, help="Random seed: building, plans, walk, sensor, captures."),
    length: float = typer.Option(420.0, "--length", help="Horizontal walk length in metres, at least (>= 60)."),
    floor_height: float = typer.Option(3.0, "--floor-height", help="Storey height in metres (2.5..4.5)."),
    photo_size: str = typer.Option("4000x3000", "--photo-size", help="Size of the plan photos, WxH pixels."),
    frames: int = typer.Option(36, "--frames", help="RGB-D frames per capture (30 Hz)."),
    captures: int = typer.Option(3, "--captures", help="RGB-D captures to render, 0..3."),
    rgbd_size: str = typer.Option("640x480", "--rgbd-size", help="RGB-D image size, WxH (kinect-v1 scaled)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing output folder."),
) -> None:
    """Simulate a whole field session in one generated two-storey building.

    The same generated floor feeds a photographed evacuation plan per floor (plan_0.jpg,
    plan_1.jpg; floor 0's "you are here" is where the walk starts), a foot-IMU walk of at least
    --length metres through corridors and rooms, up a dog-leg staircase, over floor 1 and back
    down (imu.csv, 200 Hz), and RGB-D captures at three stops in three different rooms
    (rgbd/<room>/, TUM layout, stamps on the IMU clock). Writes OUT/session.toml (the
    'indoormap run' schema), OUT/footprint.geojson, OUT/truth/ (plans' pixel truth and georef,
    the true trajectory and steps, session.json with the frames and captures, model_local.geojson
    with the true model in the local frame) and OUT/summary.json.

    Examples:

      indoormap simulate session -o sim/session1 --seed 1

      indoormap simulate session -o sim/quick --length 120 --photo-size 1600x1200 --frames 30 --rgbd-size 320x240
    """
    from ..sim.session import parse_size, simulate_session

    body = simulate_session(out, seed=seed, length_m=length, floor_height_m=floor_height,
                            photo_size=parse_size(photo_size, "photo size"), frames=frames, captures=captures,
                            rgbd_size=parse_size(rgbd_size, "RGB-D size"), overwrite=overwrite)
    caps = [c for c in body["captures"] if c["rendered"]]
    typer.echo(f"{body['length_m']:.1f} m walk, {body['footfalls']} footfalls, {body['flights']} stair flights, "
               f"{body['room_rounds']} room rounds in {body['duration_s']:.1f} s; "
               f"{body['building_size_m'][0]:.1f} x {body['building_size_m'][1]:.1f} m building, 2 floors; "
               f"{len(caps)} RGB-D capture(s); in {body['generation_s']:.1f} s")
    echo_warnings(body.get("warnings"))
    typer.echo(f"wrote {out}/ (session.toml, plan_0.jpg, plan_1.jpg, footprint.geojson, imu.csv"
               f"{', rgbd/' if caps else ''}, truth/, summary.json)")
