"""Helpers shared by the CLI commands: JSON summaries, console, error exits."""

from __future__ import annotations

import json
import math

import numpy as np
from rich.console import Console

from .._util.jsonable import jsonable

#: Progress bars and human-readable output go to stderr so that ``--json`` keeps stdout clean.
console = Console(stderr=True)

JSON_HELP = "Print the summary as one JSON object on stdout (for scripts)."
CACHE_DIR_HELP = "bed cache folder (default $GRANIMPACT_CACHE, else ~/.cache/granimpact/beds)"


def emit(summary: dict, as_json: bool, title: str = "") -> None:
    """Print ``summary`` as one JSON object (stdout) or as a readable table (stderr)."""
    if as_json:
        print(json.dumps(jsonable(summary)))
        return
    from rich.table import Table

    table = Table(title=title or None, show_header=False)
    for k, v in jsonable(summary).items():
        if isinstance(v, float):
            v = f"{v:.6g}"
        table.add_row(str(k), str(v))
    Console().print(table)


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
