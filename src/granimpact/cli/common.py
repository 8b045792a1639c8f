"""Helpers shared by the CLI commands: JSON summaries, console, error exits."""

from __future__ import annotations

import json
import math

import numpy as np
from rich.console import Console

#: Progress bars and human-readable output go to stderr so that ``--json`` keeps stdout clean.
console = Console(stderr=True)

JSON_HELP = "Print the summary as one JSON object on stdout (for scripts)."


def _clean(obj):
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if hasattr(obj, "__fspath__"):
        return str(obj)
    return obj


def emit(summary: dict, as_json: bool, title: str = "") -> None:
    """Print ``summary`` as one JSON object (stdout) or as a readable table (stderr)."""
    if as_json:
        print(json.dumps(_clean(summary)))
        return
    from rich.table import Table

    table = Table(title=title or None, show_header=False)
    for k, v in _clean(summary).items():
        if isinstance(v, float):
            v = f"{v:.6g}"
        table.add_row(str(k), str(v))
    Console().print(table)
