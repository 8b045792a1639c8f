"""The one place this package imports the run-file reader (repoint here if it moves)."""

from ..io.exports import intruder_outline
from ..io.runfile import Run, Snapshot, load_run

__all__ = ["Run", "Snapshot", "intruder_outline", "load_run"]
