"""Helpers shared by the CLI commands: JSON summaries, console, error exits."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
from rich.console import Console

from .._util.jsonable import jsonable
from ..errors import InputError

#: Progress bars and human-readable output go to stderr so that ``--json`` keeps stdout clean.
console = Console(stderr=True)

JSON_HELP = "Print the summary as one JSON object on stdout (for scripts)."
THREADS_HELP = "numba threads per process, >= 0; 0 = all cores"
CACHE_DIR_HELP = "bed cache folder (default $GRANIMPACT_CACHE, else ~/.cache/granimpact/beds)"


#: The physical quantity of each summary key that several commands share (one vocabulary: the
#: same key means the same thing everywhere); `emit` labels them in the summary's system.
SUMMARY_QUANTITIES = {
    **dict.fromkeys(("z_stop", "z_max", "z_final", "z_rest", "rebound", "surface_local",
                     "surface_height", "x0", "diameter", "width", "height", "depth"), "length"),
    **dict.fromkeys(("t_stop", "t_at_z_max", "t_contact", "t_rest", "duration", "dt",
                     "settle_time"), "time"),
    **dict.fromkeys(("v0", "speed"), "velocity"),
    **dict.fromkeys(("mass", "intruder_mass"), "mass"),
    **dict.fromkeys(("g", "gravity"), "acceleration"),
    **dict.fromkeys(("ke_final", "K0"), "energy"),
    **dict.fromkeys(("f0",), "force"),
    **dict.fromkeys(("k",), "stiffness"),
    **dict.fromkeys(("b",), "drag"),
    **dict.fromkeys(("angle",), "angle"),
    **dict.fromkeys(("packing_fraction", "coordination", "rattler_fraction", "restitution",
                     "requested_e", "e", "mu"), "dimensionless"),
}
#: Wall-clock quantities: seconds whatever the unit system.
WALL_CLOCK_UNITS = {"wall_s": "s", "settle_wall_s": "s", "sim_wall_s": "s",
                    "particle_steps_per_s": "1/s", "render_s_per_frame": "s",
                    "seconds_per_grain": "s"}


def summary_units(summary: dict, system: str) -> dict:
    """``{key: unit label}`` for the keys of ``summary`` with a unit, in ``system`` (SI or DEM);
    ``KEY_err`` (a standard error) takes the unit of ``KEY``."""
    from ..units import QUANTITY_LABELS

    table = QUANTITY_LABELS[system]
    out = {}
    for key in summary:
        base = key[:-4] if key.endswith("_err") else key
        if base in WALL_CLOCK_UNITS:
            out[key] = WALL_CLOCK_UNITS[base]
        elif base in SUMMARY_QUANTITIES:
            out[key] = table[SUMMARY_QUANTITIES[base]]
    return out


def emit(summary: dict, as_json: bool, title: str = "", system: str | None = None) -> None:
    """Print ``summary`` as one JSON object (stdout) or as a readable table (stderr).

    ``system`` (SI or DEM): add ``units``, an object keyed like the values (`summary_units`;
    entries already in ``summary["units"]`` win). ``units`` is always such an object.
    """
    if system is not None:
        summary = {**summary, "units": {**summary_units(summary, system),
                                        **(summary.get("units") or {})}}
    if "units" in summary and not isinstance(summary["units"], dict):
        raise TypeError("summary['units'] must be an object keyed like the values "
                        f"(docs/cli.md), got {summary['units']!r}")
    if as_json:
        print(json.dumps(jsonable(summary)))
        return
    from rich.table import Table

    table = Table(title=title or None, show_header=False)
    units = summary.get("units", {})
    for k, v in jsonable(summary).items():
        if k == "units":
            continue
        if isinstance(v, float):
            v = f"{v:.6g}"
        label = f"{k} [{units[k]}]" if k in units and units[k] != "1" else str(k)
        table.add_row(label, str(v))
    console.print(table)


class RichSweepProgress:
    """A `granimpact.sweep.SweepProgress` drawn as a rich progress bar on stderr."""

    def __init__(self, show: bool = True):
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                   TimeElapsedColumn, TimeRemainingColumn)

        cols = [TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                TextColumn("running {task.fields[running]}  failed {task.fields[failed]}"
                           "  beds {task.fields[beds]}"),
                TimeElapsedColumn(), TextColumn("left"), TimeRemainingColumn()]
        self.show = show
        self.verbose = not console.is_terminal
        self._bar = Progress(*cols, console=console, disable=not show, transient=False)
        self._task = None

    def __enter__(self):
        self._bar.__enter__()
        return self

    def __exit__(self, *exc):
        if self._task is not None:
            self._bar.update(self._task, running=0)
        self._bar.__exit__(*exc)

    def start(self, title: str, total: int, beds: int) -> None:
        self._task = self._bar.add_task(title, total=total, running=0, failed=0, beds=beds)

    def update(self, **fields: int) -> None:
        self._bar.update(self._task, **fields)

    def advance(self) -> None:
        self._bar.advance(self._task)

    def message(self, text: str, level: str = "info") -> None:
        if level == "warning" and not (self.verbose or self.show):
            return
        style = {"warning": "[yellow]", "error": "[red]"}.get(level, "")
        self._bar.console.print(style + text)


def file_stem(name: str, flag: str = "--name") -> str:
    """A file name without folder parts (so that it stays inside the output folder)."""
    if (not name or name in (".", "..") or "/" in name or "\\" in name or "\0" in name
            or name.startswith(".")):
        raise InputError(f"{flag} {name!r}: must be a plain file name without '/' or '\\', "
                         f"not starting with '.'")
    return name


def finite(value: float, flag: str, lo: float | None = None, lo_open: bool = True,
           hi: float | None = None, hi_open: bool = True) -> float:
    """``value`` if finite and inside the range, else an InputError naming ``flag``."""
    ok = math.isfinite(value)
    if ok and lo is not None:
        ok = value > lo if lo_open else value >= lo
    if ok and hi is not None:
        ok = value < hi if hi_open else value <= hi
    if not ok:
        lo_s = "" if lo is None else f"{'>' if lo_open else '>='} {lo:g}"
        hi_s = "" if hi is None else f"{'<' if hi_open else '<='} {hi:g}"
        rng = " and ".join(x for x in (lo_s, hi_s) if x)
        raise InputError(f"{flag} = {value}: must be finite{' and ' + rng if rng else ''}")
    return value
