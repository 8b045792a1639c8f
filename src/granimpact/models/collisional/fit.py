"""The drag coefficient B0 fitted to measured h0 of several shapes (least squares, SI units)."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import integrate, optimize

from ...errors import InputError
from .shapes import Circle, Ogive, Shape, Triangle, eval_lower, lower_parts, triangle_nose_area
from .functionals import I_functional
from .model import CollisionalModel


# --------------------------------------------------------------------------------------------
# B0 fit
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class B0Fit:
    """Zero-intercept least-squares fit h0 = B0 I: B0 and its standard error (kg/m^2)."""

    B0: float
    stderr: float
    I: np.ndarray
    h0: np.ndarray

    @property
    def residuals(self) -> np.ndarray:
        return self.h0 - self.B0 * self.I

    def plot(self, ax=None):
        from ..._util.plotting import new_axes

        if ax is None:
            ax = new_axes()
        ax.plot(self.I, self.h0, "o")
        x = np.linspace(0.0, 1.05 * self.I.max(), 2)
        ax.plot(x, self.B0 * x, "-", label=f"B0 = {self.B0:.3g} ± {self.stderr:.2g} kg/m²")
        ax.set_xlabel("I[C] (m)")
        ax.set_ylabel("h0 (kg/m)")
        ax.legend()
        return ax.figure


def fit_B0(data, h0=None, sigma=None, model=None) -> B0Fit:
    """Fit h0 = B0 I through the origin.

    ``data``: either (shape, h0) pairs, or I values (m) with ``h0`` (kg/m) given separately.
    Shapes have their model tip drag (``model.tip``) subtracted from h0 first. With ``sigma``
    (kg/m, per point) the fit is weighted and stderr is the propagated one; otherwise stderr is
    from the residual scatter (needs >= 2 points).
    """
    model = model or CollisionalModel()
    items = list(data)
    if h0 is None:
        try:
            items, h0 = zip(*items)
        except (TypeError, ValueError):
            raise InputError("data: give (shape, h0) pairs, or I values with h0") from None
    I, h = [], np.asarray(h0, float)
    if len(items) != len(h):
        raise InputError(f"h0: {len(h)} values for {len(items)} shapes")
    h = h.copy()
    for j, it in enumerate(items):
        if isinstance(it, Shape):
            I.append(I_functional(it))
            h[j] -= model.tip_drag(it)
        else:
            I.append(float(it))
    I = np.asarray(I, float)
    if len(I) < (1 if sigma is not None else 2) or not np.any(I > 0):
        raise InputError("data: need at least 2 (shape, h0) points with I > 0 to fit B0")
    w = np.ones_like(I) if sigma is None else 1.0 / np.asarray(sigma, float) ** 2
    sxx = float(np.sum(w * I * I))
    B0 = float(np.sum(w * I * h)) / sxx
    if sigma is None:
        stderr = math.sqrt(float(np.sum((h - B0 * I) ** 2)) / (len(I) - 1) / sxx)
    else:
        stderr = 1.0 / math.sqrt(sxx)
    return B0Fit(B0, stderr, I, h)


