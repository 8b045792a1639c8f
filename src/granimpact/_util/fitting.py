"""Straight-line fits, all in one place: `linear_fit` (weighted least squares with standard
errors), `wls_lines` and `ols_line_errors` (many lines at once, for bootstrap resampling with
`bootstrap_weights`), and `power_law_fit` (a line in log-log)."""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError


def linear_fit(x, y, w=None) -> tuple[float, float, float, float]:
    """Weighted least squares ``y = a + b x``; returns (a, b, se_a, se_b).

    ``w`` are relative weights (1/sigma^2 up to a common factor); the residual scale is
    estimated from the scatter, so the standard errors are the usual OLS/WLS ones.
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    n = x.size
    if n < 3:
        raise InputError(f"fit: needs at least 3 points, got {n}")
    w = np.ones(n) if w is None else np.asarray(w, float)
    W = w.sum()
    xm = (w * x).sum() / W
    ym = (w * y).sum() / W
    sxx = (w * (x - xm) ** 2).sum()
    if not sxx > 0:
        raise InputError("fit: all abscissae are equal")
    b = (w * (x - xm) * (y - ym)).sum() / sxx
    a = ym - b * xm
    s2 = (w * (y - a - b * x) ** 2).sum() / (n - 2)
    return float(a), float(b), math.sqrt(s2 * (1.0 / W + xm**2 / sxx)), math.sqrt(s2 / sxx)


def wls_lines(x, y, w):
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


def ols_line_errors(x, y, c0, c1):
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


def bootstrap_weights(n_traj, n_boot, seed):
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n_traj, size=(n_boot, n_traj))
    w = np.zeros((n_boot, n_traj))
    np.add.at(w, (np.arange(n_boot)[:, None], idx), 1.0)
    return w


def power_law_fit(x, y) -> tuple[float, float]:
    """Least-squares ln y = a + b ln x: (b, se_b)."""
    lx, ly = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    if lx.size < 2 or np.ptp(lx) == 0:
        return math.nan, math.nan
    A = np.column_stack([np.ones_like(lx), lx])
    coef, *_ = np.linalg.lstsq(A, ly, rcond=None)
    if lx.size > 2:
        res = ly - A @ coef
        s2 = float(res @ res) / (lx.size - 2)
        se = math.sqrt(s2 / float(np.sum((lx - lx.mean()) ** 2)))
    else:
        se = math.nan
    return float(coef[1]), se
