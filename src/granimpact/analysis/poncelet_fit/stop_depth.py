"""Stopping-depth method: z_stop = a ln(b' K0 + 1) + c against impact energy."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np

from ...errors import InputError
from ._common import _new_figure
from .data import Labelled, UNIT_LABELS
from .smoothing import Smoothing, prepare


# ==============================================================================================
# stopping depth against impact energy
# ==============================================================================================
@dataclass
class StopDepthFit(Labelled):
    """z_stop = a ln(b' K0 + 1) + c over trajectories, and what it says about (f0, h).

    For f = f0 (k = 0), h = b the law gives exactly a = m/(2b), a b' = 1/(f0 - m g), c = 0, hence h_eff = m/(2a) and f0_eff = m g + 1/(a b'). With k > 0 the
    logarithm absorbs part of k and these are effective values only.
    """

    K0: np.ndarray
    z_stop: np.ndarray
    labels_traj: list
    a: float
    a_err: float
    b_prime: float
    b_prime_err: float
    c: float
    c_err: float
    cov: np.ndarray
    h_eff: float
    h_eff_err: float
    f0_eff: float
    f0_eff_err: float
    mass: float
    g: float
    units: str
    method: str = "stop_depth"

    @property
    def summary(self) -> dict:
        return {"a": self.a, "a_err": self.a_err, "b_prime": self.b_prime,
                "b_prime_err": self.b_prime_err, "c": self.c, "c_err": self.c_err,
                "a_times_b_prime": self.a * self.b_prime, "h_eff": self.h_eff,
                "h_eff_err": self.h_eff_err, "f0_eff": self.f0_eff, "f0_eff_err": self.f0_eff_err,
                "n_trajectories": int(self.K0.size), "units": self.units}

    def predict(self, K0):
        return self.a * np.log1p(self.b_prime * np.asarray(K0, float)) + self.c

    def to_frame(self):
        import pandas as pd

        L = self.labels
        return pd.DataFrame({"label": self.labels_traj, f"K0 [{L['K']}]": self.K0,
                             f"z_stop [{L['z']}]": self.z_stop,
                             f"z_stop_fit [{L['z']}]": self.predict(self.K0)})

    def plot(self, ax=None):
        """z_stop against K0 with the fitted a ln(b' K0 + 1) + c."""
        L = self.labels
        fig, (axis,) = _new_figure(ax)
        axis.plot(self.K0, self.z_stop, "o", label="trajectories")
        kk = np.linspace(0.0, self.K0.max() * 1.05, 200)
        axis.plot(kk, self.predict(kk), "-",
                  label=f"a ln(b'K0+1)+c: a = {self.a:.3g} {L['z']}, b' = {self.b_prime:.3g} "
                        f"{L['bprime']}, c = {self.c:.2g} {L['z']}")
        axis.set_xlabel(f"K0 [{L['K']}]")
        axis.set_ylabel(f"z_stop [{L['z']}]")
        axis.set_title(f"stopping depth: h_eff = {self.h_eff:.3g} {L['h']}, f0_eff = "
                       f"{self.f0_eff:.3g} {L['f']}", fontsize="medium")
        axis.legend(fontsize="small")
        return fig


def fit_stop_depth(data, *, smoothing: Optional[Smoothing] = None) -> StopDepthFit:
    """Fit z_stop = a ln(b' K0 + 1) + c to the stopped trajectories (>= 4 needed).

    b' is scanned on a logarithmic grid (a, c linear least squares for each), then refined with
    ``scipy.optimize.curve_fit``; errors from its covariance, propagated to h_eff and f0_eff.
    """
    from scipy.optimize import curve_fit

    ps = prepare(data, smoothing)
    m, g = ps.mass, ps.g
    use = [d for d in ps.descents if d.stopped and d.starts_above]
    if len(use) < 4:
        raise InputError(f"stop-depth fit: needs >= 4 trajectories that start above the surface "
                         f"and stop within the record, got {len(use)}")
    K0 = np.array([d.K0 for d in use])
    zst = np.array([d.z_stop for d in use])
    if np.ptp(K0) <= 0:
        raise InputError("stop-depth fit: all impact energies are equal")

    def model(K, a, bp, c):
        return a * np.log1p(bp * K) + c

    best = None
    for bp in np.logspace(-4, 4, 161) / np.max(K0):
        A = np.vstack([np.log1p(bp * K0), np.ones_like(K0)]).T
        coef, *_ = np.linalg.lstsq(A, zst, rcond=None)
        rss = float(np.sum((A @ coef - zst) ** 2))
        if best is None or rss < best[0]:
            best = (rss, coef[0], bp, coef[1])
    _, a0, bp0, c0 = best
    try:
        popt, pcov = curve_fit(model, K0, zst, p0=[a0, bp0, c0], maxfev=20000)
    except (RuntimeError, ValueError):
        popt, pcov = np.array([a0, bp0, c0]), np.full((3, 3), np.nan)
    a, bp, c = (float(x) for x in popt)
    if not np.all(np.isfinite(pcov)):
        pcov = np.full((3, 3), np.nan)
    err = np.sqrt(np.abs(np.diag(pcov)))
    h_eff = m / (2.0 * a)
    f0_eff = m * g + 1.0 / (a * bp)
    # delta method: dh/da = -m/(2a^2); df/da = -1/(a^2 b'), df/db' = -1/(a b'^2)
    gh = np.array([-m / (2 * a * a), 0.0, 0.0])
    gf = np.array([-1.0 / (a * a * bp), -1.0 / (a * bp * bp), 0.0])
    h_err = float(np.sqrt(gh @ pcov @ gh))
    f_err = float(np.sqrt(gf @ pcov @ gf))
    return StopDepthFit(K0=K0, z_stop=zst, labels_traj=[d.label for d in use], a=a,
                        a_err=float(err[0]), b_prime=bp, b_prime_err=float(err[1]), c=c,
                        c_err=float(err[2]), cov=pcov, h_eff=h_eff, h_eff_err=h_err,
                        f0_eff=f0_eff, f0_eff_err=f_err, mass=m, g=g, units=ps.units)


