"""What every analysis shares: reading a run-file argument, figure axes, the computed-state
guard of the result classes (``compute()`` returns self; results are properties)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._util.plotting import new_figure
from ..errors import InputError


def load_run_arg(run):
    """``run`` itself if it looks like a loaded run, else ``granimpact.io.runfile.load_run(run)``."""
    if hasattr(run, "series") or hasattr(run, "snapshot"):
        return run
    if not Path(run).exists():
        raise InputError(f"run: file not found: {run}")
    try:
        from ..io.runfile import load_run
    except ImportError as exc:  # the analysis layer works without the DEM engine
        raise InputError(
            f"run: cannot read DEM run file {run}: granimpact.io.runfile is not available "
            f"({exc}); pass plain arrays instead"
        ) from None
    try:
        return load_run(run)
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(f"run: cannot read {run}: {exc}") from None


def axes(ax, n: int, figsize=None):
    """(figure, list of n Axes); creates the figure when ``ax`` is None."""
    if ax is None:
        fig = new_figure(figsize=figsize or (4.2 * n, 3.4))
        return fig, list(fig.subplots(1, n, squeeze=False)[0])
    axes = list(np.atleast_1d(np.asarray(ax, dtype=object)).ravel())
    if len(axes) != n:
        raise InputError(f"ax: expected {n} Axes, got {len(axes)}")
    return axes[0].figure, axes


class Computed:
    """Base of the analysis classes: properties raise a clear error before compute()."""

    _done = False

    def _need(self):
        if not self._done:
            raise RuntimeError(f"{type(self).__name__}: call compute(...) first")
