"""Kinetic-energy method: K(z) = S(z) K0 + Q(z) across trajectories gives h(z) and f(z)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np

from ...errors import InputError
from ..._util.fitting import bootstrap_weights
from ._common import _nanstd, _new_figure, _range_mask, speed_levels
from .acceleration import _plot_fh
from .data import Labelled, UNIT_LABELS
from .smoothing import Smoothing, _common_range, prepare


# ==============================================================================================
# kinetic-energy method
# ==============================================================================================
@dataclass
class EnergyFit(Labelled):
    """f(z), h(z) from K(z) = S(z) K_ref + Q(z) across trajectories (velocities only)."""

    z: np.ndarray
    S: np.ndarray
    S_err: np.ndarray
    Q: np.ndarray
    Q_err: np.ndarray
    f: np.ndarray
    f_err: np.ndarray
    h: np.ndarray
    h_err: np.ndarray
    n: np.ndarray
    reference: str
    f0: float
    f0_err: float
    k: float
    k_err: float
    b: float
    b_err: float
    fit_range: tuple
    deriv_window: float
    mass: float
    g: float
    units: str
    smoothing: dict
    method: str = "energy"

    @property
    def summary(self) -> dict:
        return {**self.law_params, "reference": self.reference,
                "deriv_window": self.deriv_window, "fit_range": list(self.fit_range),
                "units": self.units}

    def to_frame(self):
        import pandas as pd

        L = self.labels
        return pd.DataFrame({f"z [{L['z']}]": self.z, "S [1]": self.S, "S_err [1]": self.S_err,
                             f"Q [{L['Q']}]": self.Q, f"Q_err [{L['Q']}]": self.Q_err,
                             f"f [{L['f']}]": self.f, f"f_err [{L['f']}]": self.f_err,
                             f"h [{L['h']}]": self.h, f"h_err [{L['h']}]": self.h_err,
                             "n_trajectories": self.n})

    def plot(self, kind: str = "fh", ax=None):
        """``kind="fh"``: f(z), h(z) with bootstrap error bars; ``kind="SQ"``: S(z) and Q(z)."""
        if kind == "fh":
            return _plot_fh(self, ax, f"kinetic-energy method ({self.units} units)")
        if kind != "SQ":
            raise InputError(f"kind: must be 'fh' or 'SQ', got {kind!r}")
        L = self.labels
        fig, (a1, a2) = _new_figure(ax, 1, 2, figsize=(10.0, 4.0))
        a1.fill_between(self.z, self.S - self.S_err, self.S + self.S_err, alpha=0.3)
        a1.plot(self.z, self.S, "-")
        a1.set_xlabel(f"z [{L['z']}]")
        a1.set_ylabel("S = dK/dK_ref [1]")
        a2.fill_between(self.z, self.Q - self.Q_err, self.Q + self.Q_err, alpha=0.3)
        a2.plot(self.z, self.Q, "-")
        a2.set_xlabel(f"z [{L['z']}]")
        a2.set_ylabel(f"Q [{L['Q']}]")
        fig.suptitle(f"K(z) = S(z) K_ref + Q(z), K_ref = {self.reference}")
        return fig


def fit_energy(data, *, n_depths: int = 120, deriv_window: Optional[float] = None,
               reference: str = "auto", fit_range=None, smoothing: Optional[Smoothing] = None,
               n_boot: int = 200, seed: int = 0, min_traj: int = 3) -> EnergyFit:
    """Kinetic-energy method, velocities only.

    K_i(z) = m v_i(z)^2 / 2 is linear in K_ref,i across trajectories: K = S(z) K_ref + Q(z). With
    K_ref = K0 (``reference="impact"``) this is the exact K-equation solution; K at any common depth
    z_r works as well (``reference="depth"``: the shallowest depth all trajectories cover; h and f
    do not depend on that choice). ``"auto"``: impact if every record starts above the surface.

    Profiles: on ``n_depths`` depths, each window of width ``deriv_window`` (default 1/8 of the
    range) is fitted with K_i(z) = (S0 + S1 dz + S2 dz^2) K_ref,i + (Q0 + Q1 dz + Q2 dz^2) over
    the trajectories that cover the whole window (at least ``min_traj`` of them, of two distinct
    K_ref at least); then h = -(m/2) S1/S0 and
    f = m g - Q1 - (2h/m) Q0. Errors: bootstrap over trajectories (``n_boot`` resamples).

    (f0, k, b) over ``fit_range``: b from the slope of ln S(z) (ln S = const - (2b/m) z), then
    f0, k by linear least squares of Q(z) on the closed form started at the top z_a of the range,
    Q = Q(z_a) e^{-c2 D} + (m g - f(z_a)) D E1(c2 D) - k D^2 E2(c2 D), D = z - z_a, c2 = 2b/m
    (Q(z_a) free, so a transient above z_a or an offset of K_ref does not
    bias the fit). No derivative of the data is used. Errors: the same bootstrap.
    """
    from ...models.poncelet import relax_e1, relax_e2

    ps = prepare(data, smoothing)
    m, g = ps.mass, ps.g
    z_lo, z_hi = _common_range(ps, min_traj, "energy fit")
    if reference == "auto":
        reference = "impact" if all(d.starts_above for d in ps.descents) else "depth"
    if reference not in ("impact", "depth"):
        raise InputError(f"reference: must be 'auto', 'impact' or 'depth', got {reference!r}")
    if reference == "depth":
        z_lo = max(d.z[0] for d in ps.descents)
        if not min(d.z[-1] for d in ps.descents) > z_lo:
            raise InputError("depth: with reference='depth' every trajectory must cover the "
                             f"common start depth {z_lo:.4g} {ps.labels['z']}")
    if int(n_depths) < 8:
        raise InputError(f"n_depths: need at least 8, got {n_depths}")
    zg = np.linspace(z_lo, z_hi, int(n_depths))
    dz = zg[1] - zg[0]
    T, G = len(ps), zg.size
    Kz = np.full((T, G), np.nan)
    for i, d in enumerate(ps.descents):
        zu, iu = np.unique(d.z, return_index=True)
        inside = (zg >= zu[0]) & (zg <= zu[-1])
        Kz[i, inside] = 0.5 * m * np.interp(zg[inside], zu, d.v[iu]) ** 2
    if reference == "impact":
        Kref = np.array([d.K0 for d in ps.descents])
        z_r = 0.0
        ref_desc = "K0 (impact)"
    else:
        Kref = Kz[:, 0].copy()
        z_r = float(z_lo)
        ref_desc = f"K at z = {z_lo:.4g} {ps.labels['z']}"
    covered = np.isfinite(Kz)
    n = covered.sum(axis=0)
    win = deriv_window if deriv_window is not None else (z_hi - z_lo) / 8.0
    if not win > 0:
        raise InputError(f"deriv_window: must be > 0 (depth units), got {deriv_window}")
    hw = max(int(round(0.5 * win / dz)), 2)
    if 2 * hw + 1 > G:
        raise InputError(f"deriv_window: {win:g} is longer than the depth range {z_hi - z_lo:.4g}")
    wb = np.vstack([np.ones((1, T)), bootstrap_weights(T, n_boot, seed)])  # row 0: the data
    B = wb.shape[0]
    S0 = np.full((B, G), np.nan)
    S1 = np.full((B, G), np.nan)
    Q0 = np.full((B, G), np.nan)
    Q1 = np.full((B, G), np.nan)
    scale = np.nanmax(Kref) if np.nanmax(Kref) > 0 else 1.0
    for c in range(G):
        lo, hi = max(0, c - hw), min(G, c + hw + 1)
        use = np.all(covered[:, lo:hi], axis=1) & np.isfinite(Kref)
        # K = S K_ref + Q needs a spread of K_ref: drops of one speed only (the deepest
        # depths, reached by the fastest drops) leave S and Q undetermined
        if use.sum() < min_traj or speed_levels(Kref[use]) < 2:
            continue
        u = (zg[lo:hi] - zg[c]) / dz  # window coordinate in grid steps
        x = Kref[use] / scale
        # design per trajectory i and depth j: [x, x u, x u^2, 1, u, u^2]
        X = np.stack([np.outer(x, u**0), np.outer(x, u), np.outer(x, u * u),
                      np.outer(np.ones_like(x), u**0), np.outer(np.ones_like(x), u),
                      np.outer(np.ones_like(x), u * u)], axis=-1)  # (Tu, W, 6)
        y = Kz[use, lo:hi] / scale
        P = np.einsum("iwp,iwq->ipq", X, X)
        r = np.einsum("iwp,iw->ip", X, y)
        w = wb[:, use]
        N = np.einsum("bi,ipq->bpq", w, P)
        R = np.einsum("bi,ip->bp", w, r)
        ok = np.linalg.cond(N) < 1e12
        sol = np.full((B, 6), np.nan)
        if np.any(ok):
            sol[ok] = np.linalg.solve(N[ok], R[ok][..., None])[..., 0]
        S0[:, c], S1[:, c] = sol[:, 0], sol[:, 1] / dz
        Q0[:, c], Q1[:, c] = sol[:, 3] * scale, sol[:, 4] * scale / dz
    with np.errstate(divide="ignore", invalid="ignore"):
        h_all = -0.5 * m * S1 / S0
        f_all = m * g - Q1 - 2.0 * h_all / m * Q0
    if np.sum(np.isfinite(f_all[0])) < 2:
        raise InputError("energy fit: too few depths where >= 3 trajectories cover a whole "
                         "derivative window; use a shorter deriv_window or more trajectories")
    mask = _range_mask(zg, fit_range) & np.isfinite(S0[0]) & (S0[0] > 0)
    if mask.sum() < 4:
        raise InputError("energy fit: fewer than 4 valid depths in the fit range")

    z_a = float(zg[mask].min())  # the closed form is started at the top of the fit range

    def law_params(S, Q):
        """b from ln S, then (f0, k) from Q, for each bootstrap row."""
        out = np.full((S.shape[0], 3), np.nan)
        D = zg - z_a
        for bi in range(S.shape[0]):
            ok = mask & np.isfinite(S[bi]) & (S[bi] > 0) & np.isfinite(Q[bi])
            if ok.sum() < 4:
                continue
            slope = np.polyfit(D[ok], np.log(S[bi, ok]), 1)[0]
            bb = max(-0.5 * m * slope, 0.0)
            c2D = (2.0 * bb / m) * D[ok]
            # Q(z) = Q(z_a) e^{-c2 D} + (m g - f(z_a)) D E1(c2 D) - k D^2 E2(c2 D)
            A = np.vstack([np.exp(-c2D), D[ok] * relax_e1(c2D), -(D[ok] ** 2) * relax_e2(c2D)]).T
            coef, *_ = np.linalg.lstsq(A, Q[bi, ok], rcond=None)
            f_a, kk = m * g - coef[1], coef[2]  # f_a = f(z_a) = f0 + k z_a
            out[bi] = (f_a - kk * z_a, kk, bb)
        return out

    pars = law_params(S0, Q0)
    f0, k, b = (float(v) for v in pars[0])
    f0_err, k_err, b_err = (float(v) for v in _nanstd(pars[1:], axis=0))
    lo_z = float(zg[mask].min())
    hi_z = float(zg[mask].max())
    return EnergyFit(z=zg, S=S0[0], S_err=_nanstd(S0[1:]), Q=Q0[0], Q_err=_nanstd(Q0[1:]),
                     f=f_all[0], f_err=_nanstd(f_all[1:]), h=h_all[0], h_err=_nanstd(h_all[1:]),
                     n=n, reference=ref_desc, f0=f0, f0_err=f0_err, k=k, k_err=k_err, b=b,
                     b_err=b_err, fit_range=(lo_z, hi_z), deriv_window=(2 * hw) * dz, mass=m,
                     g=g, units=ps.units, smoothing=ps.smoothing)


