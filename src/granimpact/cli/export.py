"""``granimpact export``: a run file's snapshots in formats that OVITO, ParaView, HOOMD and ASE
read (docs/exports.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from .common import JSON_HELP, console, emit

LAMMPS_DATA = "lammps-data"
FRAMES_HELP = ("snapshots to export: all, one index, a comma list such as 0,2,-1, or a slice "
               "start:stop:step such as 0:10:2 (indices from 0, negative from the end)")


def register(app: typer.Typer) -> None:
    from ..io.exports import FORMATS

    # io's FORMATS are the run-file formats io writes alone; lammps-data needs the engine's
    # contact law (granimpact.interop.lammps), above io, so it is dispatched here
    format_help = ("output format: " + "; ".join(f"{k} = {v.description}" for k, v in FORMATS.items())
                   + f"; {LAMMPS_DATA} = LAMMPS data file (read_data) of a bed file or of one "
                   "snapshot (--frames K) of a run file, with an input script OUT.in beside it")

    @app.command("export")
    def export_cmd(
        run: Path = typer.Argument(..., help="run file (.h5) written by granimpact impact; for lammps-data also a bed file"),
        format: str = typer.Option(..., "--format", help=format_help),
        frames: str = typer.Option("all", "--frames", help=FRAMES_HELP),
        out: Optional[Path] = typer.Option(
            None, "--out", help="output file (default: the run file's name with the format's "
            "suffix; xdmf also writes OUT.h5 beside it)"),
        as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
    ):
        """Export snapshots of a run file: per body id, kind (grain, wall, intruder), radius
        [d], mass [m], position [d], velocity [d/tau_c], omega [1/tau_c], force magnitude
        [m d/tau_c^2] and stress [m/tau_c^2]; the box [d]; contacts as bonds (gsd) or lines
        (xdmf)."""
        from ..io.exports import export_run

        if not as_json:
            console.print(f"exporting {run} as {format}")
        if format == LAMMPS_DATA:
            from ..interop.lammps import export_data

            emit(export_data(run, out=out, frames=frames), as_json, "export")
            return
        if format not in FORMATS:
            from ..errors import InputError

            raise InputError(f"--format: unknown format {format!r}; choose one of "
                             f"{', '.join([*FORMATS, LAMMPS_DATA])}")
        res = export_run(run, format, out=out, frames=frames)
        emit(res.summary, as_json, "export")
