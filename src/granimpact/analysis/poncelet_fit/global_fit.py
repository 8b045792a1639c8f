"""Global method: one least-squares fit of (f0, k, b) to the v(z) of all trajectories at once."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np

from ...errors import InputError
from ._common import _new_figure
from .data import Labelled, MIN_DESCENT_POINTS, UNIT_LABELS
from .smoothing import Smoothing, prepare


# ==============================================================================================
# global fit of (f0, k, b)
# ==============================================================================================
@dataclass
class GlobalFit(Labelled):
    """(f0, k, b) of f = f0 + k z, h = b fitted to v(z) of all trajectories at once."""

    f0: float
    f0_err: float
    k: float
    k_err: float
    b: float
    b_err: float
    cov: np.ndarray
    v_ref: np.ndarray
    labels_traj: list
    z_ref: float
    rms: float
    n_points: int
    tau_int: float
    initial: tuple
    data: list  # (z, v) per trajectory
    mass: float
    g: float
    units: str
    smoothing: dict
    at_bound: list = field(default_factory=list)
    v_ref_mode: str = "fit"
    method: str = "global"

    @property
    def summary(self) -> dict:
        return {**self.law_params, "z_ref": self.z_ref, "rms_v": self.rms,
                "n_points": self.n_points, "tau_int_samples": self.tau_int,
                "v_ref": self.v_ref_mode, "at_bound": list(self.at_bound), "units": self.units}

    def to_frame(self):
        import pandas as pd

        L = self.labels
        return pd.DataFrame({"parameter": ["f0", "k", "b"], "unit": [L["f"], L["k"], L["h"]],
                             "value": [self.f0, self.k, self.b],
                             "std_err": [self.f0_err, self.k_err, self.b_err]})

    def law(self):
        """The fitted :class:`~granimpact.models.poncelet.PonceletLaw` (linear)."""
        from ...models.poncelet import PonceletLaw

        return PonceletLaw.linear(self.mass, self.f0, self.k, self.b, g=self.g)

    def plot(self, ax=None):
        """Smoothed v(z) of each trajectory (dots) and the fitted model (lines)."""
        from ...models.poncelet import v_linear

        L = self.labels
        fig, (axis,) = _new_figure(ax)
        for (z, v), vr, lab in zip(self.data, self.v_ref, self.labels_traj):
            p = axis.plot(z, v, ".", ms=1.5, alpha=0.5)[0]
            zz = np.linspace(self.z_ref, z.max(), 100)
            vm = v_linear(self.mass, self.f0 + self.k * self.z_ref, self.k, self.b, vr,
                          zz - self.z_ref, g=self.g)
            axis.plot(zz, vm, "-", color=p.get_color(), lw=1)
        axis.set_xlabel(f"z [{L['z']}]")
        axis.set_ylabel(f"v [{L['v']}]")
        axis.set_title(f"global fit: f0 = {self.f0:.3g} {L['f']}, k = {self.k:.3g} {L['k']}, "
                       f"b = {self.b:.3g} {L['h']}", fontsize="medium")
        return fig


def _tau_int(r):
    """Integrated autocorrelation time (samples) of a residual series, 1 + 2 sum of rho up to
    the first negative lag (at least 1)."""
    r = np.asarray(r) - np.mean(r)
    n = r.size
    if n < 4 or not np.any(r):
        return 1.0
    fr = np.fft.rfft(r, 2 * n)
    ac = np.fft.irfft(fr * np.conj(fr))[:n]
    ac = ac / ac[0]
    neg = np.nonzero(ac[1:] <= 0)[0]
    last = int(neg[0]) + 1 if neg.size else n
    return max(1.0, 1.0 + 2.0 * float(np.sum(ac[1:last])))


def energy_regression(data, *, z_range=None, smoothing: Optional[Smoothing] = None):
    """Linear least squares for (f0, k, b) from the integrated K-equation (fast, velocity only):

    K(z) - K(z1) - m g (z - z1) = -f0 (z - z1) - k (z^2 - z1^2)/2 - (2b/m) int_{z1}^z K dz'
    over every sample of every trajectory (z1 its first sample). Used as the initial guess of
    :func:`fit_global`. Returns (f0, k, b).
    """
    from scipy.integrate import cumulative_trapezoid

    ps = prepare(data, smoothing)
    m, g = ps.mass, ps.g
    rows, rhs = [], []
    for d in ps.descents:
        sel = _zsel(d.z, z_range)
        if sel.sum() < 3:
            continue
        z, v = d.z[sel], d.v[sel]
        K = 0.5 * m * v**2
        IK = cumulative_trapezoid(K, z, initial=0.0)
        rows.append(np.vstack([-(z - z[0]), -(z**2 - z[0] ** 2) / 2, -(2.0 / m) * IK]).T)
        rhs.append(K - K[0] - m * g * (z - z[0]))
    if not rows:
        raise InputError("global fit: no trajectory has 3 samples in the depth range")
    A = np.vstack(rows)
    y = np.concatenate(rhs)
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    return tuple(float(c) for c in coef)


def _zsel(z, z_range):
    lo, hi = (z_range or (None, None))
    sel = np.ones(z.shape, bool)
    if lo is not None:
        sel &= z >= lo
    if hi is not None:
        sel &= z <= hi
    return sel


def fit_global(data, *, z_range=None, smoothing: Optional[Smoothing] = None,
               v_ref: str = "fit", max_points: int = 300) -> GlobalFit:
    """Least-squares fit of (f0, k, b) to the smoothed v(z) of all trajectories at once.

    Model: v_i(z) = sqrt(2 K(z)/m) with the closed-form K of f = f0 + k z, h = b, started at
    z_ref = z_range[0] (default 0, the impact) from a speed v_ref,i per trajectory.
    ``v_ref="fit"`` (default) makes them free nuisance parameters: needed below the surface, and
    the impact-speed errors then neither bias the fit nor shrink its error bars (with fixed
    measured speeds the errors came out 2-4x too small on synthetic drops). ``"impact"`` uses the
    measured impact speeds (z_ref = 0 only), useful when the law fits the data poorly near the
    surface and free speeds drift. k >= 0, b >= 0 are enforced.
    Each trajectory is thinned to at most ``max_points`` evenly spaced samples (neighbouring
    smoothed samples carry the same information). Errors: Gauss-Newton covariance
    s^2 (J^T J)^-1, inflated by the integrated autocorrelation time of the residuals; NaN for
    a parameter pinned at its bound 0 (listed in ``at_bound``).
    """
    from scipy.optimize import least_squares

    from ...models.poncelet import K_linear

    ps = prepare(data, smoothing)
    m, g = ps.mass, ps.g
    z_ref = float(z_range[0]) if (z_range and z_range[0] is not None) else 0.0
    if v_ref not in ("impact", "fit"):
        raise InputError(f"v_ref: must be 'fit' or 'impact', got {v_ref!r}")
    if v_ref == "impact" and z_ref != 0.0:
        raise InputError("v_ref: 'impact' needs the fit range to start at z = 0")
    data_zv, labs, v_imp = [], [], []
    for d in ps.descents:
        sel = np.flatnonzero(_zsel(d.z, z_range) & (d.z >= z_ref))
        if sel.size >= MIN_DESCENT_POINTS:
            # smoothed samples are correlated over the filter width: keep <= max_points each
            sel = sel[:: max(1, int(math.ceil(sel.size / max_points)))]
            data_zv.append((d.z[sel], d.v[sel]))
            labs.append(d.label)
            v_imp.append(d.v0)
    if not data_zv:
        raise InputError(f"global fit: no trajectory has {MIN_DESCENT_POINTS} samples in the depth "
                         f"range {z_range}")
    f0_i, k_i, b_i = energy_regression(ps, z_range=z_range)
    x0_law = [f0_i, max(k_i, 0.0), max(b_i, 0.0)]
    if v_ref == "fit":
        v_start = []
        for z, v in data_zv:  # speed at z_ref from the first samples (linear extrapolation)
            nfit = min(10, z.size)
            c = np.polyfit(z[:nfit] - z_ref, v[:nfit], 1)
            v_start.append(max(float(c[1]), 1e-6))
        x0 = np.array(x0_law + v_start)
    else:
        x0 = np.array(x0_law)
    sizes = [z.size for z, _ in data_zv]
    zs_all = np.concatenate([z for z, _ in data_zv]) - z_ref
    v_all = np.concatenate([v for _, v in data_zv])
    owner = np.repeat(np.arange(len(data_zv)), sizes)
    v_fixed = np.asarray(v_imp)

    def speeds(x):
        return np.abs(x[3:]) if v_ref == "fit" else v_fixed

    def resid(x):
        f0, k, b = x[:3]
        K = K_linear(m, f0 + k * z_ref, max(k, 0.0), max(b, 0.0), speeds(x)[owner], zs_all, g=g)
        return np.sqrt(np.maximum(2.0 * np.asarray(K) / m, 0.0)) - v_all

    # Levenberg-Marquardt (MINPACK); k, b and the speeds enter the model through max(., 0) and
    # |.|, so the optimum respects k >= 0, b >= 0 without bounds
    sol = least_squares(resid, x0, x_scale="jac", method="lm")
    at_bound = [name for name, val in zip(("k", "b"), sol.x[1:3]) if val <= 0.0]
    sol.x[1:3] = np.maximum(sol.x[1:3], 0.0)
    sol.x[3:] = np.abs(sol.x[3:])
    r = resid(sol.x)
    v_ref_values = speeds(sol.x)
    dof = max(r.size - x0.size, 1)
    s2 = float(np.sum(r * r) / dof)
    splits = np.split(r, np.cumsum(sizes)[:-1])
    tau = float(np.average([_tau_int(ri) for ri in splits], weights=sizes))
    J = sol.jac if sol.jac is not None else np.zeros((r.size, x0.size))
    try:
        cov = np.linalg.pinv(J.T @ J) * s2 * tau
    except np.linalg.LinAlgError:
        cov = np.full((x0.size, x0.size), np.nan)
    err = np.sqrt(np.abs(np.diag(cov)))
    for name in at_bound:  # the data want k < 0 or b < 0: no meaningful error at the bound
        err[1 if name == "k" else 2] = np.nan
    f0, k, b = (float(v) for v in sol.x[:3])
    return GlobalFit(at_bound=at_bound, v_ref_mode=v_ref, f0=f0, f0_err=float(err[0]), k=k, k_err=float(err[1]), b=b,
                     b_err=float(err[2]), cov=cov[:3, :3], v_ref=v_ref_values, labels_traj=labs,
                     z_ref=z_ref, rms=float(np.sqrt(np.mean(r * r))), n_points=int(r.size),
                     tau_int=tau, initial=tuple(x0_law), data=data_zv, mass=m, g=g,
                     units=ps.units, smoothing=ps.smoothing)


