"""The ``granimpact`` command group. Each command is thin over the Python API."""

from __future__ import annotations

import sys
import traceback

import typer
from pydantic import ValidationError

from ..errors import InputError, SimulationBlowup

app = typer.Typer(
    help="granimpact: grain-scale simulation and analysis of granular impact. "
    "DEM quantities are in units of d (length), m (grain mass) and tau_c (time).",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
    rich_markup_mode=None,  # units such as [d/tau_c] are literal text, not markup
)

from . import analyze, cache, dem, export, photoelastic, poncelet, shape, sweep  # noqa: E402

dem.register(app)
export.register(app)
sweep.register(app)
app.add_typer(poncelet.app, name="poncelet")
app.add_typer(shape.app, name="shape")
app.add_typer(analyze.app, name="analyze")
app.add_typer(cache.app, name="cache")
photoelastic.register(app)


def _print_version(value: bool) -> None:
    if value:
        from .. import __version__

        print(f"granimpact {__version__}")
        raise typer.Exit()


#: Options of the root command, read by `main` (``verbose``: how many -v were given).
STATE = {"verbose": 0}


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_print_version,
                                       is_eager=True, help="print the package version and exit"),
          verbose: int = typer.Option(0, "-v", "--verbose", count=True,
                                      help="more log output on stderr (-v: debug messages); "
                                      "on an error, also print its traceback"),
          quiet: bool = typer.Option(False, "-q", "--quiet",
                                     help="log only warnings and errors on stderr")):
    from .._util.logs import configure

    STATE["verbose"] = verbose
    configure(verbose, quiet)


def main() -> None:
    """Console-script entry point and the one error handler of every command: bad input
    (InputError, a config ValidationError, a file or folder that cannot be read or written)
    exits 2, a simulation failure (SimulationBlowup) exits 3, each with one line on stderr
    naming the field, flag or path; any other error exits 1 with one line. ``-v`` adds the
    traceback."""
    try:
        app()
    except (InputError, ValidationError) as exc:
        _fail(2, _describe(exc))
    except SimulationBlowup as exc:
        _fail(3, f"simulation blew up: {exc}")
    except OSError as exc:  # a path the user gave: read-only, missing, a file for a folder
        where = f": {exc.filename}" if exc.filename else ""
        _fail(2, f"{exc.strerror or exc}{where}")
    except Exception as exc:  # a bug: still one line unless -v
        _fail(1, f"internal error: {type(exc).__name__}: {exc} (run with -v for the traceback)")


def _fail(code: int, message: str) -> None:
    if STATE["verbose"]:
        traceback.print_exc()
    print(f"error: {message}", file=sys.stderr)
    sys.exit(code)


def _describe(exc) -> str:
    if isinstance(exc, ValidationError):
        from ..config import describe_validation

        return describe_validation(exc)
    return str(exc)
