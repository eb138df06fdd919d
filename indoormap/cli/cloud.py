"""``indoormap cloud RGBD -o OUT``: RGB-D frames to camera poses and a fused room cloud."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Optional

import typer

from .main import app, configure_logging, echo_warnings, load_cfg, state


@app.command("cloud")
def cloud_command(
    rgbd: Path = typer.Argument(..., metavar="RGBD", help="Folder in TUM layout (rgb.txt, depth.txt) "
                                "or numbered layout (color/, depth/)."),
    out: Path = typer.Option(..., "-o", "--out", help="Output folder."),
    camera: str = typer.Option("kinect-v1", "--camera", help="kinect-v1, tum-fr1, tum-fr2, tum-fr3, "
                               "or a camera JSON file (with a 'depth' part for unregistered depth)."),
    depth_scale: Optional[float] = typer.Option(
        None, "--depth-scale", help="Depth units per metre (default 5000 in TUM layout, 1000 numbered)."),
    disparity: bool = typer.Option(False, "--disparity", help="Depth images hold raw Kinect disparity."),
    features: Optional[str] = typer.Option(None, "--features", help="sift (default), orb or auto."),
    weights: Optional[str] = typer.Option(
        None, "--weights", help="ray (default: the depth noise along each point's ray), depth (the "
        "paper's scalar w = 1/(sigma_Z1^2 + sigma_Z2^2)) or none."),
    loop: bool = typer.Option(False, "--loop", help="The walk ends where it started: measure the "
                              "closing error and close the loop."),
    fast: bool = typer.Option(False, "--fast", help="ORB features, coarser clouds, one ICP level."),
    icp: Optional[bool] = typer.Option(None, "--icp/--no-icp", help="ICP refinement of each pair."),
    tsdf: bool = typer.Option(False, "--tsdf", help="Also write a TSDF mesh (mesh.ply)."),
    frames: Optional[str] = typer.Option(None, "--frames", help="Frame positions START:STOP[:STEP] "
                                         "(0-based, STOP excluded), e.g. 0:300:2."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing output folder."),
    verbose: int = typer.Option(0, "--verbose", "-v", count=True, help="More log output (as before the command)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Only errors (as before the command)."),
) -> None:
    """Register RGB-D frames: SIFT/ORB keypoints to 3-D pairs, RANSAC and least squares weighted
    by the depth noise, geometry when texture fails, point-to-plane ICP, keyframe loop closures
    and a pose graph; then fuse a coloured cloud.

    Writes OUT/trajectory.tum, pairs.csv, cloud.ply, registration.png and summary.json.

    Examples:

      indoormap cloud rgbd_dataset_freiburg1_xyz --camera tum-fr1 -o out/fr1

      indoormap cloud room1 --loop --weights none -o out/room1_unweighted

      indoormap cloud scans/kitchen --depth-scale 1000 --fast -o out/kitchen
    """
    from ..cloud.camera import rig as make_rig
    from ..cloud.io import read_rgbd
    from ..cloud.run import run_cloud
    from ..errors import InputError
    from .progress import stage_progress

    if verbose or quiet:
        configure_logging(verbose, quiet)
    cfg = load_cfg()
    c = cfg.cloud
    if fast:
        from ..cloud.pipeline import fast_preset

        c = fast_preset(c)
    load = dataclasses.replace(c.load, disparity=disparity or c.load.disparity,
                               depth_scale=depth_scale if depth_scale is not None else c.load.depth_scale)
    feat = c.features if features is None else dataclasses.replace(c.features, kind=features)
    if feat.kind not in ("sift", "orb", "auto"):
        raise InputError(f"--features must be sift, orb or auto, got {feat.kind!r}")
    est = c.estimate if weights is None else dataclasses.replace(c.estimate, weights=weights)
    if est.weights not in ("ray", "depth", "none"):
        raise InputError(f"--weights must be ray, depth or none, got {est.weights!r}")
    icp_cfg = c.icp if icp is None else dataclasses.replace(c.icp, enabled=icp)
    fuse_cfg = dataclasses.replace(c.fuse, tsdf=tsdf or c.fuse.tsdf)
    c = dataclasses.replace(c, load=load, features=feat, estimate=est, icp=icp_cfg, fuse=fuse_cfg)
    cfg = dataclasses.replace(cfg, cloud=c)
    seq = read_rgbd(rgbd, c.load)
    the_rig = make_rig(camera)
    selection = _frames(frames, len(seq))
    with stage_progress("indoormap cloud", quiet=getattr(state, "quiet", False)) as say:
        body = run_cloud(seq, the_rig, cfg, out, loop=loop, frames=selection, overwrite=overwrite,
                         camera_spec=camera, progress=say)
    modes = ", ".join(f"{v} {k}" for k, v in sorted(body["pair_modes"].items()))
    typer.echo(f"{body['registered']} of {body['frames']} frames registered ({modes}), "
               f"{body['breaks']} breaks, {body['loop_closures']} loop closures; "
               f"{body['fused_points']} points in cloud.ply; {body['total_seconds']:.1f} s "
               f"({body['pairs_per_second'] or 0:.1f} pairs/s)")
    if loop and "closing_distance_m" in body:
        typer.echo(f"closing error {body['closing_distance_m'] * 100:.1f} cm / "
                   f"{body['closing_angle_deg']:.2f} deg chained, "
                   f"{body['closing_distance_after_m'] * 100:.1f} cm / "
                   f"{body['closing_angle_after_deg']:.2f} deg after the pose graph")
    echo_warnings(body.get("warnings"))
    typer.echo(f"wrote {out}/ (trajectory.tum, pairs.csv, cloud.ply, registration.png, summary.json"
               + (", mesh.ply" if c.fuse.tsdf else "") + ")")


def _frames(spec: str | None, n: int) -> list[int] | None:
    """``START:STOP[:STEP]`` to frame positions; None for all."""
    from ..errors import InputError

    if spec is None:
        return None
    try:
        parts = [int(p) if p else None for p in spec.split(":")]
        if not 1 < len(parts) <= 3:
            raise ValueError
        sel = list(range(n))[slice(*parts)]
    except ValueError:
        raise InputError(f"--frames must be START:STOP[:STEP], got {spec!r}") from None
    if len(sel) < 2:
        raise InputError(f"--frames {spec} selects {len(sel)} of the {n} frames; need at least 2")
    return sel
