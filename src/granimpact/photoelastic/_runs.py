"""The one place this package imports the run-file reader (repoint here if it moves)."""

from ..io.runfile import Run, Snapshot, load_run

__all__ = ["Run", "Snapshot", "load_run"]
