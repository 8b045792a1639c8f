"""Acceleration method: in each depth bin, a against v^2 across trajectories gives f(z) and h(z)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np

from ...errors import InputError
from ..._util.fitting import bootstrap_weights, ols_line_errors, wls_lines
from ._common import _nanstd, _new_figure, _range_mask, speed_levels
from .data import Labelled, UNIT_LABELS
from .smoothing import Smoothing, _common_range, prepare


# ==============================================================================================
# acceleration method
# ==============================================================================================
@dataclass
class AccelerationFit(Labelled):
    """f(z), h(z) from a against v^2 in depth bins (one point per trajectory and bin)."""

    z: np.ndarray
    z_edges: np.ndarray
    f: np.ndarray
    f_err: np.ndarray
    h: np.ndarray
    h_err: np.ndarray
    n: np.ndarray
    points: object  # DataFrame: label, bin, z, v2, a
    f0: float
    f0_err: float
    k: float
    k_err: float
    b: float
    b_err: float
    fit_range: tuple
    mass: float
    g: float
    units: str
    smoothing: dict
    method: str = "acceleration"

    @property
    def summary(self) -> dict:
        return {**self.law_params, "n_bins": int(np.sum(np.isfinite(self.f))),
                "fit_range": list(self.fit_range), "units": self.units}

    def to_frame(self):
        import pandas as pd

        L = self.labels
        return pd.DataFrame({f"z [{L['z']}]": self.z, f"f [{L['f']}]": self.f,
                             f"f_err [{L['f']}]": self.f_err, f"h [{L['h']}]": self.h,
                             f"h_err [{L['h']}]": self.h_err, "n_trajectories": self.n})

    def plot(self, kind: str = "a_vs_v2", depths=None, ax=None):
        """``kind="a_vs_v2"``: a against v^2 at up to four ``depths`` (nearest bins), with the
        fitted lines; ``kind="fh"``: f(z) and h(z) with error bars and the f0 + k z, b fits."""
        L = self.labels
        if kind == "fh":
            return _plot_fh(self, ax, f"acceleration method ({self.units} units)")
        if kind != "a_vs_v2":
            raise InputError(f"kind: must be 'a_vs_v2' or 'fh', got {kind!r}")
        fig, (axis,) = _new_figure(ax)
        good = np.nonzero(np.isfinite(self.f))[0]
        if depths is None:
            chosen = good[np.linspace(0, good.size - 1, min(4, good.size)).round().astype(int)]
        else:
            chosen = [int(good[np.argmin(np.abs(self.z[good] - d))]) for d in np.atleast_1d(depths)]
        pts = self.points
        for j in dict.fromkeys(chosen):
            sel = pts[pts["bin"] == j]
            line = axis.plot(sel["v2"], sel["a"], "o", ms=4,
                             label=f"z = {self.z[j]:.3g} {L['z']}")[0]
            xx = np.linspace(0.0, float(sel["v2"].max()) * 1.05, 50)
            alpha = self.g - self.f[j] / self.mass
            axis.plot(xx, alpha - self.h[j] / self.mass * xx, "-", color=line.get_color())
        axis.set_xlabel(f"v^2 [{L['v2']}]")
        axis.set_ylabel(f"a [{L['a']}]")
        axis.set_title(f"a versus v^2 at fixed depth ({self.units} units)")
        axis.legend(fontsize="small")
        return fig


def fit_acceleration(data, *, bins: Union[int, Sequence[float]] = 12, fit_range=None,
                     smoothing: Optional[Smoothing] = None, n_boot: int = 200,
                     seed: int = 0, min_traj: int = 3) -> AccelerationFit:
    """Acceleration method: a = g - f(z)/m - (h(z)/m) v^2 fitted across trajectories per bin.

    bins : number of equal depth bins over the range covered by >= ``min_traj`` trajectories, or
    the bin edges. Each trajectory contributes its mean a and mean v^2 in a bin. Per-bin errors
    are the OLS standard errors. (f0, k, b): weighted line f0 + k z through f(z) and weighted mean of
    h(z) over ``fit_range`` (z_min, z_max), with bootstrap errors (``n_boot`` resamples of the
    trajectories).
    """
    ps = prepare(data, smoothing)
    m, g = ps.mass, ps.g
    z_lo, z_hi = _common_range(ps, min_traj, "acceleration fit")
    if np.ndim(bins) == 0:
        nb = int(bins)
        if nb < 2:
            raise InputError(f"bins: need at least 2 bins, got {bins}")
        edges = np.linspace(z_lo, z_hi, nb + 1)
    else:
        edges = np.asarray(bins, dtype=float)
        if edges.ndim != 1 or edges.size < 3 or np.any(np.diff(edges) <= 0):
            raise InputError("bins: edges must be an increasing sequence of at least 3 depths")
    J, T = edges.size - 1, len(ps)
    X = np.full((T, J), np.nan)  # mean v^2
    Y = np.full((T, J), np.nan)  # mean a
    rows = []
    for i, d in enumerate(ps.descents):
        jb = np.searchsorted(edges, d.z, side="right") - 1
        for j in np.unique(jb[(jb >= 0) & (jb < J)]):
            sel = jb == j
            if sel.sum() < 2:
                continue
            X[i, j] = np.mean(d.v[sel] ** 2)
            Y[i, j] = np.mean(d.a[sel])
            rows.append((d.label, int(j), float(np.mean(d.z[sel])), X[i, j], Y[i, j]))
    c0, c1 = wls_lines(X, Y, np.ones((1, T)))
    c0, c1 = c0[0], c1[0]
    se0, se1, n = ols_line_errors(X, Y, c0, c1)
    # a bin reached only by drops of one impact speed (the deepest ones, typically) has no
    # spread in v^2 beyond noise: its slope is noise, not h
    v0 = np.array([d.v0 for d in ps.descents])
    levels = np.array([speed_levels(v0[np.isfinite(X[:, j])]) for j in range(J)])
    enough = (n >= min_traj) & (levels >= 2)
    c0[~enough] = np.nan
    c1[~enough] = np.nan
    f = m * (g - c0)
    h = -m * c1
    f_err = m * se0
    h_err = m * se1
    zc = 0.5 * (edges[1:] + edges[:-1])
    if np.sum(np.isfinite(f)) < 2:
        raise InputError("acceleration fit: fewer than 2 depth bins with >= "
                         f"{min_traj} trajectories; use fewer bins")
    mask = _range_mask(zc, fit_range) & np.isfinite(f)

    def summary_of(fz, hz):
        wf = 1.0 / np.where(np.isfinite(f_err) & (f_err > 0), f_err, np.inf) ** 2
        wh = 1.0 / np.where(np.isfinite(h_err) & (h_err > 0), h_err, np.inf) ** 2
        out = []
        for F, H in zip(np.atleast_2d(fz), np.atleast_2d(hz)):
            ok = mask & np.isfinite(F) & np.isfinite(H) & (wf > 0)
            if ok.sum() < 2:
                out.append((np.nan, np.nan, np.nan))
                continue
            A = np.vstack([np.ones(ok.sum()), zc[ok]]).T * np.sqrt(wf[ok])[:, None]
            coef, *_ = np.linalg.lstsq(A, F[ok] * np.sqrt(wf[ok]), rcond=None)
            out.append((coef[0], coef[1], np.sum(wh[ok] * H[ok]) / np.sum(wh[ok])))
        return np.array(out)

    f0, k, b = summary_of(f, h)[0]
    wb = bootstrap_weights(T, n_boot, seed)
    bc0, bc1 = wls_lines(X, Y, wb)
    boot = summary_of(m * (g - bc0), -m * bc1)
    f0_err, k_err, b_err = _nanstd(boot, axis=0)
    import pandas as pd

    points = pd.DataFrame(rows, columns=["label", "bin", "z", "v2", "a"])
    lo = float(zc[mask].min())
    hi = float(zc[mask].max())
    return AccelerationFit(z=zc, z_edges=edges, f=f, f_err=f_err, h=h, h_err=h_err, n=n,
                           points=points, f0=float(f0), f0_err=float(f0_err), k=float(k),
                           k_err=float(k_err), b=float(b), b_err=float(b_err), fit_range=(lo, hi),
                           mass=m, g=g, units=ps.units, smoothing=ps.smoothing)


def _plot_fh(res, ax, title):
    L = res.labels
    fig, (af, ah) = _new_figure(ax, 1, 2, figsize=(10.0, 4.0))
    ok = np.isfinite(res.f)
    af.errorbar(res.z[ok], res.f[ok], yerr=res.f_err[ok], fmt="o", ms=3, capsize=2, label="f(z)")
    lo, hi = res.fit_range
    zz = np.linspace(lo, hi, 20)
    af.plot(zz, res.f0 + res.k * zz, "-", label=f"f0 + k z: f0 = {res.f0:.3g}, k = {res.k:.3g}")
    af.axhline(res.mass * res.g, color="0.5", ls=":", label="m g")
    af.set_xlabel(f"z [{L['z']}]")
    af.set_ylabel(f"f [{L['f']}]")
    af.legend(fontsize="small")
    ok = np.isfinite(res.h)
    ah.errorbar(res.z[ok], res.h[ok], yerr=res.h_err[ok], fmt="o", ms=3, capsize=2, label="h(z)")
    ah.plot([lo, hi], [res.b, res.b], "-", label=f"b = {res.b:.3g} {L['h']}")
    ah.set_xlabel(f"z [{L['z']}]")
    ah.set_ylabel(f"h [{L['h']}]")
    ah.legend(fontsize="small")
    fig.suptitle(title)
    return fig


