"""``indoormap plan IMAGE -o OUT``: a photographed evacuation plan to a vector model."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Optional

import typer

from .main import app, configure_logging, echo_warnings, load_cfg, state


@app.command("plan")
def plan_command(
    image: Path = typer.Argument(..., metavar="IMAGE", help="Plan photo or scan: JPEG, PNG, TIFF or PDF."),
    out: Path = typer.Option(..., "-o", "--out", help="Output folder."),
    footprint: Optional[Path] = typer.Option(
        None, "--footprint", help="Building footprint polygon (GeoJSON or GeoPackage) in --crs."),
    control_points: Optional[Path] = typer.Option(
        None, "--control-points", help="CSV px,py,x,y: image pixels and their --crs coordinates."),
    crs: Optional[str] = typer.Option(None, "--crs", help="CRS of the footprint / control points, e.g. EPSG:25832."),
    plan_azimuth: Optional[float] = typer.Option(
        None, "--plan-azimuth", help="Rough direction of the image's right (+x) on the map, degrees clockwise "
        "from north: decides a symmetric footprint's orientation."),
    georef_kind: Optional[str] = typer.Option(
        None, "--georef", help="Transform fitted in the rectified plan frame: affine (default), "
        "similarity or homography."),
    templates: Optional[Path] = typer.Option(
        None, "--templates", help="Folder of PNG symbol templates (file name = class or ISO 7010 code)."),
    debug_dir: Optional[Path] = typer.Option(None, "--debug-dir", help="Write each step's image here."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing output folder."),
    verbose: int = typer.Option(0, "--verbose", "-v", count=True, help="More log output (as before the command)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Only errors (as before the command)."),
) -> None:
    """Interpret an evacuation plan: sheet, plan area, outline, symbols, walls, rooms, doors, and
    georeferencing with a footprint or control points.

    Writes OUT/plan_pixels.geojson, overlay.png, summary.json, and with georeferencing
    model.geojson (RFC 7946) and model.gpkg (layers in --crs).

    Examples:

      indoormap plan plan.jpg -o out/plan

      indoormap plan plan.jpg --footprint footprint.geojson --crs EPSG:25832 -o out/plan

      indoormap plan scan.pdf --control-points cps.csv --crs EPSG:25832 --debug-dir out/dbg -o out/plan
    """
    from ..config import to_dict
    from ..output import output_folder
    from ..plans.interpret import interpret
    from ..plans.outputs import write_plan_outputs
    from .progress import stage_progress

    if verbose or quiet:
        configure_logging(verbose, quiet)
    cfg = load_cfg()
    plan = cfg.plan
    if georef_kind is not None:
        plan = dataclasses.replace(plan, georef=dataclasses.replace(plan.georef, kind=georef_kind))
    cfg = dataclasses.replace(cfg, plan=plan)
    inputs = [p for p in (image, footprint, control_points) if p is not None and p.is_file()]
    if templates is not None and templates.is_dir():
        inputs.append(templates)
    with output_folder(out, overwrite=overwrite) as tmp, \
            stage_progress("indoormap plan", quiet=getattr(state, "quiet", False)) as say:
        model = interpret(image, plan, templates_dir=templates, footprint=footprint,
                          control_points=control_points, crs=crs, prior_azimuth_deg=plan_azimuth,
                          debug=debug_dir is not None, progress=say)
        say("writing outputs")
        body = write_plan_outputs(tmp, model, to_dict(cfg), inputs, debug_dir)
    sp = body["spaces"]
    sy = body["symbols"]
    typer.echo(f"{body['walls']} walls ({body['exterior_walls']} exterior), {sum(sp.values())} spaces "
               f"({sp['room']} rooms, {sp['corridor']} corridors, {sp['stair']} stairs), {body['doors']} doors, "
               f"{sy['safe_condition']} safe-condition and {sy['fire_equipment']} fire-equipment signs, "
               + ("'you are here' found" if sy["you_are_here"] else "no 'you are here'")
               + f"; {body['total_seconds']:.2f} s")
    if body.get("georeferenced"):
        typer.echo(f"georeferenced in {model.georef.crs}: RMSE {body['georef_rmse_m']:.3f} m "
                   f"({body['georef_kind']}, {body['georef_method']})")
    echo_warnings(body.get("warnings"))
    typer.echo(f"wrote {out}/ (plan_pixels.geojson, overlay.png, summary.json"
               + (", model.geojson, model.gpkg" if body.get("georeferenced") else "") + ")")
