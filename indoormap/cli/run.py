"""``indoormap run SESSION -o OUT`` and ``indoormap demo [-o OUT]``."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from .main import app, configure_logging, echo_warnings, load_cfg, state

#: the session ``indoormap demo`` runs on by default (in a source checkout)
SAMPLE_SESSION = Path(__file__).resolve().parents[2] / "samples" / "session"


def _run(session_dir: Path, out: Path, overwrite: bool, rerun: bool, title: str) -> int:
    from ..fusion.pipeline import run
    from ..fusion.session import read_session
    from .progress import stage_progress

    session = read_session(session_dir)
    with stage_progress(title, quiet=getattr(state, "quiet", False)) as say:
        rep = run(session, load_cfg(), out, overwrite=overwrite, rerun=rerun, progress=say)
    s = rep.summary
    cached = [x.name for x in rep.stages if x.status == "cached"]
    line = f"{len(s.get('floors', []))} floor(s)"
    if "steps" in s:
        line += (f"; track: {s['steps']} footfalls, {s['distance_m']:.0f} m, matched with "
                 f"{s['wall_crossings']} strides through walls")
    caps = s.get("captures", [])
    if caps:
        ok = sum(1 for c in caps if not c["flagged"])
        line += f"; {ok} of {len(caps)} captures fitted to the model"
    typer.echo(line + f"; {s['total_seconds']:.1f} s" + (f" ({len(cached)} stages reused)" if cached else ""))
    echo_warnings(s.get("warnings"))
    for f in rep.failures:
        typer.echo(f"failed: {f['step']}: {f['error']}", err=True)
    typer.echo(f"wrote {out}/ ({', '.join(s.get('outputs', []))}, summary.json; stage folders "
               "imu/, plan/, cloud/)")
    return rep.exit_code


@app.command("run")
def run_command(
    session: Path = typer.Argument(..., metavar="SESSION", help="Session folder with session.toml."),
    out: Path = typer.Option(..., "-o", "--out", help="Output folder."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing output folder; its stages "
                                   "whose inputs and configuration are unchanged are reused."),
    rerun: bool = typer.Option(False, "--rerun", help="Recompute every stage, even unchanged ones."),
    verbose: int = typer.Option(0, "--verbose", "-v", count=True, help="More log output."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Only errors."),
) -> None:
    """Run a whole session: plans, IMU track, RGB-D captures, map matching, clouds fitted to
    the model, and the exports.

    OUT gets the stage folders (plan/floor_<L>/, imu/, cloud/<name>/) and model.geojson,
    model.gpkg, model.kmz, model.glb, cloud.laz, track_matched.tum, steps_matched.csv, report.html,
    summary.json.
    Exit code 3 when a part failed (named in summary.json); the rest is still written.

    Examples:

      indoormap run field/2026-12-01 -o out/run1

      indoormap --config my.toml run field/2026-12-01 -o out/run1 --overwrite
    """
    if verbose or quiet:
        configure_logging(verbose, quiet)
    code = _run(session, out, overwrite, rerun, "indoormap run")
    if code:
        raise typer.Exit(code)


@app.command("demo")
def demo_command(
    out: Path = typer.Option(Path("out/demo"), "-o", "--out", help="Output folder (replaced)."),
    session: Optional[Path] = typer.Option(None, "--session", help="Another session folder."),
    verbose: int = typer.Option(0, "--verbose", "-v", count=True, help="More log output."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Only errors."),
) -> None:
    """Run the bundled sample session (samples/session: a simulated two-floor building with
    two plan photos, a foot-IMU walk and RGB-D captures) and say what to open first.

    The output folder is replaced; unchanged stages of a previous demo are reused.
    """
    from ..errors import InputError

    if verbose or quiet:
        configure_logging(verbose, quiet)
    src = session or SAMPLE_SESSION
    if not (src / "session.toml").is_file():
        raise InputError("the sample session is not here (run the demo from a source checkout, or give "
                         "--session)", path=str(src))
    code = _run(src, out, True, False, "indoormap demo")
    typer.echo(f"Open {out}/report.html first (plans with the model and the matched track, floors, "
               f"captures). Then {out}/model.kmz in Google Earth, {out}/model.gpkg in QGIS, "
               f"{out}/model.glb in a glTF viewer, {out}/cloud.laz in a point-cloud viewer.")
    if code:
        raise typer.Exit(code)
