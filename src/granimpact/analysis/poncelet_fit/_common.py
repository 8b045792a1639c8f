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
def _wls_lines(x, y, w):
    """Weighted lines y = c0 + c1 x, per column, for each row of weights.

    x, y : (T, J) with NaN for missing; w : (B, T) trajectory weights (bootstrap counts).
    Returns c0, c1 (B, J); NaN where fewer than two distinct x values carry weight.
    """
    M = np.isfinite(x) & np.isfinite(y)
    x0 = np.where(M, x, 0.0)
    y0 = np.where(M, y, 0.0)
    Mf = M.astype(float)
    Sw = w @ Mf
    Sx = w @ x0
    Sy = w @ y0
    Sxx = w @ (x0 * x0)
    Sxy = w @ (x0 * y0)
    with np.errstate(divide="ignore", invalid="ignore"):
        den = Sw * Sxx - Sx * Sx
        c1 = (Sw * Sxy - Sx * Sy) / den
        c0 = (Sy - c1 * Sx) / Sw
        bad = ~(den > 1e-12 * np.maximum(Sw * Sxx, 1e-300))
    c0[bad] = np.nan
    c1[bad] = np.nan
    return c0, c1


def _ols_errors(x, y, c0, c1):
    """Standard errors of OLS intercept and slope per column (x, y: (T, J); c0, c1: (J,))."""
    M = np.isfinite(x) & np.isfinite(y)
    n = M.sum(axis=0)
    x0 = np.where(M, x, np.nan)
    r = np.where(M, y - c0 - c1 * x0, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        s2 = np.sum(r * r, axis=0) / (n - 2)
        xbar = np.nanmean(x0, axis=0)
        sxx = np.nansum((x0 - xbar) ** 2, axis=0)
        se1 = np.sqrt(s2 / sxx)
        se0 = np.sqrt(s2 * (1.0 / n + xbar**2 / sxx))
    se0[n < 3] = np.nan
    se1[n < 3] = np.nan
    return se0, se1, n


def _line_fit_rows(z, Y, mask):
    """OLS of each row of Y (B, J) against z (J,) over ``mask`` (ignoring NaN): (c0, c1)."""
    Z = np.broadcast_to(z, Y.shape)
    W = (mask[None, :] & np.isfinite(Y)).astype(float)
    Y0 = np.where(W > 0, Y, 0.0)
    Sw = W.sum(1)
    Sz = (W * Z).sum(1)
    Sy = (W * Y0).sum(1)
    Szz = (W * Z * Z).sum(1)
    Szy = (W * Z * Y0).sum(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        c1 = (Sw * Szy - Sz * Sy) / (Sw * Szz - Sz * Sz)
        c0 = (Sy - c1 * Sz) / Sw
    return c0, c1


def _bootstrap_weights(n_traj, n_boot, seed):
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n_traj, size=(n_boot, n_traj))
    w = np.zeros((n_boot, n_traj))
    np.add.at(w, (np.arange(n_boot)[:, None], idx), 1.0)
    return w


def _nanstd(x, axis=0):
    """Standard deviation ignoring NaN (NaN where fewer than 2 finite values)."""
    import warnings

    x = np.asarray(x, dtype=float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        s = np.nanstd(x, axis=axis, ddof=1)
    n = np.sum(np.isfinite(x), axis=axis)
    return np.where(n > 1, s, np.nan)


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

