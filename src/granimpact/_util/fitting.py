"""Straight-line fits: weighted least squares with standard errors."""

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
