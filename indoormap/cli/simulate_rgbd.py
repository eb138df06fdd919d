"""``indoormap simulate rgbd``: a simulated Kinect v1 RGB-D sequence with ground truth.

Registered on import (``indoormap.cli.main`` imports this module).
"""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from .simulate import simulate_app


class Texture(str, Enum):
    rich = "rich"
    poor = "poor"


@simulate_app.command("rgbd")
def rgbd_command(
    out: Path = typer.Option(..., "-o", "--out", help="Output folder."),
    seed: int = typer.Option(0, "--seed", min=0,
                             help="Random seed: building and room, furniture, textures, loop, noise."),
    texture: Texture = typer.Option(Texture.rich, "--texture",
                                    help="rich: procedural textures; poor: uniform colours (geometry only)."),
    frames: Optional[int] = typer.Option(None, "--frames", min=2,
                                         help="Keep only the first N frames (default: the whole closed loop)."),
    step: int = typer.Option(1, "--step", min=1,
                             help="Keep every N-th frame of the 30 Hz loop (the closing frame is kept)."),
    speed: float = typer.Option(0.5, "--speed", help="Walking speed along the loop in m/s."),
    unregistered: bool = typer.Option(False, "--unregistered",
                                      help="Depth from a separate IR camera (f = 580, 2.5 cm left of the colour "
                                           "camera)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing output folder."),
) -> None:
    """Simulate a handheld Kinect v1 loop through a room of a generated building.

    The room (walls, doors with reveals, floor, ceiling, 2-5 furniture boxes) is one of the
    floor that 'indoormap simulate plan --seed N' draws; it is ray-cast on the CPU with
    procedural textures (--texture poor: uniform colours), Kinect v1 depth noise (disparity
    noise and quantization, missing depth at grazing angles, edges and in the projector's
    shadow) and a closed loop at walking pace, 30 Hz, with hand shake. Writes OUT in TUM
    layout: OUT/rgb/*.png, OUT/depth/*.png (16-bit, metres x 5000), OUT/rgb.txt,
    OUT/depth.txt, OUT/camera.json, OUT/truth/trajectory.tum (true colour-camera poses),
    OUT/truth/scene.json and OUT/summary.json.

    Examples:

      indoormap simulate rgbd -o sim/room1 --seed 1

      indoormap simulate rgbd -o sim/plain --seed 1 --texture poor

      indoormap simulate rgbd -o sim/quick --frames 60 --unregistered
    """
    from ..sim.rgbd import simulate_rgbd
    from .main import state
    from .progress import stage_progress

    with stage_progress("indoormap simulate rgbd", quiet=getattr(state, "quiet", False)) as say:
        body = simulate_rgbd(out, seed=seed, texture=texture.value, frames=frames, step=step,
                             speed_mps=speed, registered=not unregistered, overwrite=overwrite,
                             progress=say)
    typer.echo(
        f"wrote {out}/: {body['frames']} frames ({body['duration_s']:.1f} s, "
        f"{body['path_length_m']:.1f} m{', closed loop' if body['closed_loop'] else ''}) of a "
        f"{body['room']['area_m2']:.1f} m2 room, {body['texture']} texture, "
        f"{'registered' if body['registered'] else 'unregistered'} depth, in "
        f"{body['generation_s']:.1f} s (rgb/, depth/, rgb.txt, depth.txt, camera.json, "
        "truth/trajectory.tum, truth/scene.json, summary.json)")
