"""Helpers shared by the fit methods: bootstrap weights, NaN statistics, depth masks, figures."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np

from ..._util.plotting import new_figure
from ...errors import InputError


# ==============================================================================================
# small statistics helpers
# ==============================================================================================
def _nanstd(x, axis=0):
    """Standard deviation ignoring NaN (NaN where fewer than 2 finite values)."""
    import warnings

    x = np.asarray(x, dtype=float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        s = np.nanstd(x, axis=axis, ddof=1)
    n = np.sum(np.isfinite(x), axis=axis)
    return np.where(n > 1, s, np.nan)


#: Two impact speeds closer than this (relative) count as one: drops repeated at one speed (other
#: positions, other beds) give a fit across speeds no leverage.
SPEED_RTOL = 0.05


def speed_levels(v, rtol: float = SPEED_RTOL) -> int:
    """Number of distinct values among ``v`` (sorted; a new level starts where the gap to the
    previous value exceeds ``rtol`` times its magnitude)."""
    x = np.sort(np.abs(np.asarray(v, dtype=float)[np.isfinite(v)]))
    if x.size == 0:
        return 0
    return 1 + int(np.sum(np.diff(x) > rtol * np.maximum(x[1:], 1e-300)))


def _range_mask(z, fit_range):
    lo, hi = (fit_range or (None, None))
    m = np.ones(z.shape, bool)
    if lo is not None:
        m &= z >= lo
    if hi is not None:
        m &= z <= hi
    if m.sum() < 2:
        raise InputError(f"fit_range: {fit_range} keeps fewer than 2 depths of {z.min():.4g}-"
                         f"{z.max():.4g}")
    return m


def _new_figure(ax, nrows=1, ncols=1, figsize=(6.0, 4.5)):
    if ax is None:
        fig = new_figure(figsize=figsize)
        axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
        return fig, list(axes)
    axes = list(np.ravel(ax)) if isinstance(ax, (list, tuple, np.ndarray)) else [ax]
    if len(axes) < nrows * ncols:
        raise InputError(f"ax: this plot needs {nrows * ncols} axes, got {len(axes)}")
    return axes[0].figure, axes

