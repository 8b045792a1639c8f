"""The ``granimpact`` command group. Each command is thin over the Python API."""

from __future__ import annotations

import sys

import typer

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


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_print_version,
                                       is_eager=True, help="print the package version and exit"),
          verbose: int = typer.Option(0, "-v", "--verbose", count=True,
                                      help="more log output on stderr (-v: debug messages)"),
          quiet: bool = typer.Option(False, "-q", "--quiet",
                                     help="log only warnings and errors on stderr")):
    from .._util.logs import configure

    configure(verbose, quiet)


def main() -> None:
    """Console-script entry point: maps bad input to exit 2 and blow-ups to exit 3."""
    from pydantic import ValidationError

    try:
        app()
    except (InputError, ValidationError) as exc:
        _traceback_if_verbose()
        print(f"error: {_describe(exc)}", file=sys.stderr)
        sys.exit(2)
    except SimulationBlowup as exc:
        _traceback_if_verbose()
        print(f"error: simulation blew up: {exc}", file=sys.stderr)
        sys.exit(3)


def _traceback_if_verbose() -> None:
    """With -v (debug logging) an error also shows where it was raised."""
    import logging
    import traceback

    if logging.getLogger("granimpact").isEnabledFor(logging.DEBUG):
        traceback.print_exc()


def _describe(exc) -> str:
    from pydantic import ValidationError

    if isinstance(exc, ValidationError):
        parts = []
        for err in exc.errors():
            loc = ".".join(str(p) for p in err["loc"]) or "config"
            parts.append(f"{loc}: {err['msg']}")
        return "; ".join(parts)
    return str(exc)
