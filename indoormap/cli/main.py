"""``indoormap``: the console script. Known errors become one line on stderr and an exit code.

Heavy imports happen inside the commands, so ``indoormap --help`` is instant.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Optional

import typer

from .. import __version__
from ..errors import IndoorMapError

app = typer.Typer(
    name="indoormap",
    help=(
        "Indoor maps from a foot-mounted IMU, photographed evacuation plans and RGB-D frames.\n\n"
        "Examples:\n\n"
        "  indoormap demo\n\n"
        "  indoormap run SESSION -o OUT\n\n"
        "  indoormap imu samples/session/imu.csv -o out/walk\n\n"
        "  indoormap plan plan.jpg --footprint fp.geojson --crs EPSG:25832 -o out/plan\n\n"
        "  indoormap cloud rgbd_room --camera tum-fr1 --loop -o out/room\n\n"
        "  indoormap simulate walk -o sim/walk1 --seed 1\n\n"
        "  indoormap config dump > my.toml; indoormap --config my.toml imu LOG -o OUT"
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)

config_app = typer.Typer(help="Show the configuration.", no_args_is_help=True)
app.add_typer(config_app, name="config")


class _State:
    config_path: Optional[Path] = None
    quiet: bool = False


state = _State()


def _version(value: bool) -> None:
    if value:
        typer.echo(f"indoormap {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    config: Optional[Path] = typer.Option(
        None, "--config", help="TOML file overriding the defaults (see 'indoormap config dump')."
    ),
    verbose: int = typer.Option(0, "--verbose", "-v", count=True, help="More log output (-vv: debug)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Only errors; no progress bars."),
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                 help="Print the version and exit."),
) -> None:
    configure_logging(verbose, quiet)
    state.config_path = config


def configure_logging(verbose: int = 0, quiet: bool = False) -> None:
    """Log to stderr through rich: warnings by default, -v info, -vv debug, -q errors only."""
    from rich.console import Console
    from rich.logging import RichHandler

    level = logging.ERROR if quiet else (logging.WARNING, logging.INFO, logging.DEBUG)[min(verbose, 2)]
    handler = RichHandler(console=Console(stderr=True), show_time=False, show_path=False)
    logging.basicConfig(level=level, format="%(message)s", handlers=[handler], force=True)
    state.quiet = quiet


@config_app.command("dump")
def config_dump() -> None:
    """Print the configuration (defaults, or with --config FILE applied) as TOML."""
    from ..config import dump_toml, load_config

    typer.echo(dump_toml(load_config(state.config_path)), nl=False)


def echo_warnings(lines) -> None:
    """Each warning of a command's summary on stderr, one line each."""
    for w in lines or []:
        typer.echo(f"warning: {w}", err=True)


def load_cfg():
    """The configuration for a command: defaults overridden by ``--config``."""
    from ..config import load_config

    return load_config(state.config_path)


# subcommands register themselves on import
from . import imu as _imu  # noqa: E402,F401
from . import plan as _plan  # noqa: E402,F401
from . import cloud as _cloud  # noqa: E402,F401
from . import simulate as _simulate  # noqa: E402,F401
from . import simulate_plan as _simulate_plan  # noqa: E402,F401
from . import simulate_rgbd as _simulate_rgbd  # noqa: E402,F401
from . import simulate_session as _simulate_session  # noqa: E402,F401
from . import run as _run  # noqa: E402,F401


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app, turning known errors into one line and an exit code."""
    try:
        app(args=argv, standalone_mode=False)
    except IndoorMapError as err:
        typer.echo(f"indoormap: error: {err}", err=True)
        return err.exit_code
    except typer.Exit as ex:
        return ex.exit_code
    except typer.Abort:
        typer.echo("indoormap: aborted", err=True)
        return 1
    except Exception as err:
        # usage errors of the command-line parser (typer vendors click: match by behaviour, not
        # by the class's module): the parser's own message and its exit code, 2
        if callable(getattr(err, "show", None)) and isinstance(getattr(err, "exit_code", None), int):
            err.show()
            return err.exit_code
        if type(err).__name__ == "Exit" and isinstance(getattr(err, "exit_code", None), int):
            return err.exit_code
        raise
    return 0

