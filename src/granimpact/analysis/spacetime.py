"""Space-time maps of the grain-scale force response beneath the intruder; front speed, decay.

The seed paper coarse-grains photoelastic frames into a map of the response against time and
distance below the intruder, measures the front speed v_f from the slope of the pulses, and
fits the decay of pulse intensity with distance to exp(-r/L_d), inside a thin angular slice
(width pi/8) centred directly beneath the intruder.

Input is any sequence of :class:`Frame` (time, grain positions, one scalar per grain, intruder
position and radius, periodic width); :func:`frames_from_run` adapts a DEM run file and
:func:`read_frames` a plain ``.npz`` file. Snapshots may be sparse and unevenly spaced in time.

Geometry (DEM convention: y up, the intruder moves toward -y)
    For each grain, ``dx`` (minimum image when the box is periodic with width L) and
    ``dy = y - y_o`` relative to the origin o. The angle from straight down is
    ``theta = atan2(dx, -dy)``; a grain is in the slice when ``|theta - direction| <=
    slice_width/2``. Its distance is ``r = |(dx, dy)| - R_i`` (``distance='surface'``, default:
    distance from the intruder's surface) or ``|(dx, dy)|`` (``distance='center'``).
    ``origin='intruder'`` (default) uses the intruder's position in each frame, so r is the
    distance below the *moving* intruder and v_f is the front speed relative to it;
    ``origin='fixed'`` uses the intruder's position in the first frame (lab frame).
Coarse-graining kernel (in r only; no smoothing in time)
    ``'gaussian'`` (default): ``W(s) = exp(-s^2/(2w^2)) / (sqrt(2 pi) w)``, w = ``kernel_width``.
    ``'lucy'``: ``W(s) = 5/(4c) (1 + 3|s|/c)(1 - |s|/c)^3`` for ``|s| < c`` (c = ``kernel_width``,
    the support), the 1-D normalised Lucy kernel. Both integrate to 1.
    The slice is a sector, so its area per unit distance grows with the distance rho_i of a
    grain from the intruder centre; the areal weight ``a_i = 1/(slice_width * rho_i)`` turns
    the kernel sum into a density per unit area. ``normalize='mean'`` (default):
    ``phi(r) = sum_i a_i v_i W(r - r_i) / sum_i a_i W(r - r_i)``, the area-weighted mean of the
    per-grain scalar (intensive: a uniform field maps to itself, and the growth of the sector
    does not shift phi toward larger r; NaN where no grain lies within the kernel's reach).
    ``normalize='area'``: ``phi(r) = sum_i a_i v_i W(r - r_i)``, the scalar per unit area.
    ``normalize='sum'``: ``phi(r) = sum_i v_i W(r - r_i)``, the scalar per unit distance in the
    slice (extensive, grows with the arc length; closest to a summed photoelastic intensity).
Front (:func:`detect_front`)
    Per distance bin: baseline b(r) ('first' frame, which must precede the pulse, e.g. the
    snapshot at first contact; 'min' over time; or 'none' = 0), amplitude
    a(r) = max_t phi - b. ``method='threshold'`` (default): the arrival t_a(r) is the first
    time phi >= b + threshold * a (default threshold 0.5, half maximum), linearly interpolated
    between the two frames around the crossing. ``method='peak'``: the time of the maximum,
    refined by a parabola through the three frames around it. Bins with a(r) below
    ``min_amplitude`` times the largest a in the fitted range, or whose crossing happens at the
    first frame, are dropped. Then ``t_a = t0 + r / v_f`` is fitted by least squares (r is
    exact): ``v_f = 1/slope`` and ``sigma_vf = sigma_slope / slope^2``. Neighbouring bins are
    correlated through the kernel, so the OLS error is inflated by ``sqrt(max(1, ell/dr))``,
    with ``ell = (int W)^2 / int W^2`` the kernel's equivalent width (2 sqrt(pi) w for the
    Gaussian, 28/25 c = 1.12 c for Lucy): ``v_f_err`` is this corrected value, ``v_f_err_ols`` the raw one.
Decay (:func:`fit_decay`)
    Pulse intensity ``I(r) = int (phi - b) dt`` over the frames in ``t_range`` (trapezoid;
    ``intensity='peak'`` uses max_t instead), and ``ln I = ln A - r / L_d`` fitted by least
    squares over ``r_range`` (bins with I > 0 and with grains in every frame used: a bin that
    the moving intruder brings within reach of the bottom wall is left out). The error of L_d carries the same kernel
    correction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from ..kinds import GRAIN
from ..errors import InputError
from .._util.fitting import linear_fit
from .._util.validation import check_choice, check_range
from ._base import Computed, axes, load_run_arg
from .frames import (  # noqa: F401  (re-exported: the public names of this topic)
    BASELINES, DISTANCES, FRONT_METHODS, Frame, KERNELS, NORMALIZATIONS, ORIGINS, QUANTITIES,
    frames_from_arrays, frames_from_run, grain_scalar, kernel, kernel_equivalent_width,
    read_frames, relative_polar, _kernel_reach, _wrap
)


# ---------------------------------------------------------------------------------------------
# front and decay on plain arrays
# ---------------------------------------------------------------------------------------------


def _baseline(field, baseline):
    if baseline == "first":
        return np.nan_to_num(field[0], nan=0.0)
    if baseline == "min":
        return np.nan_to_num(np.nanmin(np.where(np.isnan(field), np.inf, field), axis=0), posinf=0.0)
    return np.zeros(field.shape[1])


def _select(r, r_range):
    if r_range is None:
        return np.ones(r.size, bool)
    lo, hi = r_range
    return (r >= lo) & (r <= hi)


class Front:
    """Result of :func:`detect_front`: arrival times per distance and the fitted front speed.

    Properties: ``r``, ``arrival`` (NaN where undetected), ``used`` (bins in the fit), ``v_f``,
    ``v_f_err`` (kernel-corrected), ``v_f_err_ols``, ``t0`` (t_a = t0 + r/v_f), ``n_fit``,
    ``method``, ``threshold``; ``front_distance(t)`` = v_f (t - t0); ``plot(ax)``.
    """

    def __init__(self, r, arrival, used, slope, se_slope, t0, se_t0, inflate, method, threshold):
        self._r, self._arr, self._used = r, arrival, used
        self._slope, self._se, self._t0, self._se_t0 = slope, se_slope, t0, se_t0
        self._inflate, self._method, self._threshold = inflate, method, threshold

    r = property(lambda self: self._r.copy())
    arrival = property(lambda self: self._arr.copy())
    used = property(lambda self: self._used.copy())
    method = property(lambda self: self._method)
    threshold = property(lambda self: self._threshold)
    t0 = property(lambda self: self._t0)
    n_fit = property(lambda self: int(self._used.sum()))

    @property
    def v_f(self) -> float:
        return 1.0 / self._slope

    @property
    def v_f_err_ols(self) -> float:
        return self._se / self._slope**2

    @property
    def v_f_err(self) -> float:
        return self.v_f_err_ols * self._inflate

    def front_distance(self, t):
        """Front position r_f(t) = v_f (t - t0) in the map's distance coordinate."""
        return self.v_f * (np.asarray(t, float) - self._t0)

    @property
    def summary(self) -> dict:
        return {"v_f": self.v_f, "v_f_err": self.v_f_err, "v_f_err_ols": self.v_f_err_ols,
                "t0": self.t0, "n_fit": self.n_fit, "front_method": self.method,
                "threshold": self.threshold}

    def to_frame(self):
        """One row per distance: r, arrival time (NaN: no arrival) and whether it was fitted."""
        import pandas as pd

        return pd.DataFrame({"r": self._r, "arrival": self._arr, "used": self._used})

    def plot(self, ax=None):
        fig, (a,) = axes(ax, 1)
        ok = np.isfinite(self._arr)
        a.plot(self._arr[ok & ~self._used], self._r[ok & ~self._used], "x", color="grey")
        a.plot(self._arr[self._used], self._r[self._used], "o", ms=3, label="arrival")
        rr = self._r[self._used]
        a.plot(self._t0 + rr * self._slope, rr, "r--",
               label=rf"$v_f$ = {self.v_f:.3g} $\pm$ {self.v_f_err:.2g}")
        a.set_xlabel("t")
        a.set_ylabel("r")
        a.legend(fontsize=7)
        return fig


def detect_front(t, r, field, method="threshold", threshold=0.5, baseline="first", r_range=None,
                 min_amplitude=0.05, correlation_length=0.0) -> Front:
    """Front arrival times t_a(r) on a map ``field[t_index, r_index]`` and v_f (module docstring).

    ``correlation_length`` (same unit as r): the kernel's equivalent width, to inflate the OLS
    error for correlated bins; 0 means no correction.
    """
    t = np.asarray(t, float)
    r = np.asarray(r, float)
    field = np.asarray(field, float)
    if field.shape != (t.size, r.size):
        raise InputError(f"field: shape must be (n_t, n_r) = ({t.size}, {r.size}), got {field.shape}")
    if t.size < 3:
        raise InputError(f"t: front detection needs at least 3 frames, got {t.size}")
    if not np.all(np.diff(t) > 0):
        raise InputError("t: frame times must be strictly increasing")
    check_choice("method", method, FRONT_METHODS)
    check_choice("baseline", baseline, BASELINES)
    threshold = check_range("threshold", threshold, 0, 1, lo_open=True, hi_open=True)
    min_amplitude = check_range("min_amplitude", min_amplitude, 0, 1)
    b = _baseline(field, baseline)
    g = np.where(np.isnan(field), -np.inf, field - b)  # NaN (no grains) never crosses
    amp = np.max(g, axis=0)
    arrival = np.full(r.size, np.nan)
    for j in range(r.size):
        if not (np.isfinite(amp[j]) and amp[j] > 0):
            continue
        col = g[:, j]
        if method == "threshold":
            level = threshold * amp[j]
            above = np.flatnonzero(col >= level)
            k = above[0]
            if k == 0 or not np.isfinite(col[k - 1]):
                continue
            arrival[j] = t[k - 1] + (level - col[k - 1]) / (col[k] - col[k - 1]) * (t[k] - t[k - 1])
        else:
            k = int(np.argmax(col))
            if k == 0 or k == t.size - 1 or not np.all(np.isfinite(col[k - 1:k + 2])):
                continue
            tt, yy = t[k - 1:k + 2], col[k - 1:k + 2]
            c2, c1, _ = np.polyfit(tt - tt[1], yy, 2)
            arrival[j] = tt[1] - c1 / (2 * c2) if c2 < 0 else tt[1]
    sel = _select(r, r_range) & np.isfinite(arrival)
    if sel.any():
        sel &= amp >= min_amplitude * np.max(amp[sel])
    if sel.sum() < 3:
        raise InputError(
            f"field: a front was found in only {int(sel.sum())} distance bins (need >= 3); "
            "check r_range, threshold, or the time range of the frames"
        )
    a, s, se_a, se_s = linear_fit(r[sel], arrival[sel])
    if not s > 0:
        raise InputError("field: arrival times do not increase with distance; no outgoing front")
    dr = float(np.median(np.diff(r))) if r.size > 1 else 1.0
    inflate = math.sqrt(max(1.0, correlation_length / dr)) if correlation_length > 0 else 1.0
    return Front(r, arrival, sel, s, se_s, a, se_a, inflate, method, threshold)


class Decay:
    """Result of :func:`fit_decay`: ``r``, ``intensity``, ``used``, ``L_d``, ``L_d_err``,
    ``L_d_err_ols``, ``amplitude`` (I = A exp(-r/L_d)); ``plot(ax)`` on a semi-log axis."""

    def __init__(self, r, intensity, used, a, b, se_b, inflate, kind):
        self._r, self._I, self._used = r, intensity, used
        self._a, self._b, self._se_b, self._inflate, self._kind = a, b, se_b, inflate, kind

    r = property(lambda self: self._r.copy())
    intensity = property(lambda self: self._I.copy())
    used = property(lambda self: self._used.copy())
    amplitude = property(lambda self: math.exp(self._a))
    kind = property(lambda self: self._kind)

    @property
    def L_d(self) -> float:
        return -1.0 / self._b

    @property
    def L_d_err_ols(self) -> float:
        return self._se_b / self._b**2

    @property
    def L_d_err(self) -> float:
        return self.L_d_err_ols * self._inflate

    @property
    def summary(self) -> dict:
        return {"L_d": self.L_d, "L_d_err": self.L_d_err, "L_d_err_ols": self.L_d_err_ols,
                "decay_amplitude": self.amplitude, "n_decay_fit": int(self._used.sum()),
                "intensity": self._kind}

    def to_frame(self):
        """One row per distance: r, pulse intensity and whether it was fitted."""
        import pandas as pd

        return pd.DataFrame({"r": self._r, "intensity": self._I, "used": self._used})

    def plot(self, ax=None):
        fig, (a,) = axes(ax, 1)
        pos = self._I > 0
        a.semilogy(self._r[pos], self._I[pos], "o", ms=3, label="pulse intensity")
        rr = self._r[self._used]
        a.semilogy(rr, self.amplitude * np.exp(-rr / self.L_d), "r--",
                   label=rf"$e^{{-r/L_d}}$, $L_d$ = {self.L_d:.3g} $\pm$ {self.L_d_err:.2g}")
        a.set_xlabel("r")
        a.set_ylabel("I(r)")
        a.legend(fontsize=7)
        return fig


def fit_decay(t, r, field, t_range=None, r_range=None, intensity="integral", baseline="first",
              correlation_length=0.0) -> Decay:
    """Pulse intensity vs distance and its exp(-r/L_d) fit (module docstring)."""
    t = np.asarray(t, float)
    r = np.asarray(r, float)
    field = np.asarray(field, float)
    if field.shape != (t.size, r.size):
        raise InputError(f"field: shape must be (n_t, n_r) = ({t.size}, {r.size}), got {field.shape}")
    check_choice("intensity", intensity, ("integral", "peak"))
    check_choice("baseline", baseline, BASELINES)
    b = _baseline(field, baseline)
    g = np.nan_to_num(field - b, nan=0.0)
    keep = np.ones(t.size, bool) if t_range is None else (t >= t_range[0]) & (t <= t_range[1])
    if keep.sum() < 2:
        raise InputError(f"t_range: needs at least 2 frames inside, got {int(keep.sum())}")
    I = np.trapezoid(g[keep], t[keep], axis=0) if intensity == "integral" else g[keep].max(axis=0)
    complete = np.all(np.isfinite(field[keep]), axis=0)  # a bin without grains in some frame
    I = np.where(complete, I, np.nan)                     # (e.g. below the bed's bottom) is out
    sel = _select(r, r_range) & complete & (I > 0)
    if sel.sum() < 3:
        raise InputError(f"r_range: needs >= 3 bins with positive intensity, got {int(sel.sum())}")
    a, s, _, se_s = linear_fit(r[sel], np.log(I[sel]))
    if not s < 0:
        raise InputError("field: pulse intensity does not decay with distance; no L_d")
    dr = float(np.median(np.diff(r))) if r.size > 1 else 1.0
    inflate = math.sqrt(max(1.0, correlation_length / dr)) if correlation_length > 0 else 1.0
    return Decay(r, I, sel, a, s, se_s, inflate, intensity)


# ---------------------------------------------------------------------------------------------
# the space-time map
# ---------------------------------------------------------------------------------------------


class SpaceTime(Computed):
    """Coarse-grained map phi(t, r) of a per-grain scalar in an angular slice below the intruder.

    Parameters (lengths in d, angles in radians; see the module docstring for definitions)
    ----------
    slice_width : full opening angle of the slice, in (0, 2 pi]; default pi/8 (the paper's).
    direction : slice centre, measured from straight down, in [-pi, pi]; default 0.
    r_min, r_max, dr : the distance grid r_min, r_min + dr, ... <= r_max.
    kernel, kernel_width : 'gaussian' (w = std) or 'lucy' (c = support); default 1 d.
    normalize : 'mean' (area-weighted mean per grain), 'area' (per unit area) or 'sum' (per
        unit distance).
    origin : 'intruder' (co-moving, default) or 'fixed' (the first frame's intruder position).
    distance : 'surface' (default) or 'center'.

    ``compute(frames)`` returns self; then ``t``, ``r``, ``field``, ``weight``, ``n_in_slice``,
    ``intruder_pos``, ``intruder_speed``; ``front(...)``, ``decay(...)``, ``plot(ax)``.
    """

    def __init__(self, slice_width=math.pi / 8, direction=0.0, r_min=0.0, r_max=30.0, dr=0.5,
                 kernel="gaussian", kernel_width=1.0, normalize="mean", origin="intruder",
                 distance="surface"):
        self._slice = check_range("slice_width", slice_width, 0, 2 * math.pi, lo_open=True)
        self._dir = check_range("direction", direction, -math.pi, math.pi)
        self._r_min = check_range("r_min", r_min, -1e6, 1e6)
        self._r_max = check_range("r_max", r_max, self._r_min, 1e6, lo_open=True)
        self._dr = check_range("dr", dr, 0, self._r_max - self._r_min, lo_open=True)
        self._kernel = check_choice("kernel", kernel, KERNELS)
        self._kw = check_range("kernel_width", kernel_width, 0, 1e6, lo_open=True)
        self._norm = check_choice("normalize", normalize, NORMALIZATIONS)
        self._origin = check_choice("origin", origin, ORIGINS)
        self._distance = check_choice("distance", distance, DISTANCES)

    def compute(self, frames: Sequence[Frame]):
        frames = list(frames)
        if len(frames) < 1:
            raise InputError("frames: need at least one frame")
        frames.sort(key=lambda f: f.t)
        ts = np.array([f.t for f in frames])
        if np.any(np.diff(ts) <= 0):
            raise InputError("frames: frame times must be distinct")
        r = self._r_min + self._dr * np.arange(int(math.floor((self._r_max - self._r_min) / self._dr + 1e-9)) + 1)
        field = np.full((len(frames), r.size), np.nan)
        weight = np.zeros((len(frames), r.size))
        n_in = np.zeros(len(frames), int)
        reach = _kernel_reach(self._kernel, self._kw)
        o_fixed = frames[0].intruder_pos
        for k, f in enumerate(frames):
            origin = f.intruder_pos if self._origin == "intruder" else o_fixed
            ri, th = relative_polar(f.pos, origin, f.intruder_radius, f.width, self._distance)
            sel = (np.abs(_wrap(th - self._dir)) <= 0.5 * self._slice) & (ri >= r[0] - reach) & (ri <= r[-1] + reach)
            if self._distance == "surface":
                sel &= ri >= -0.5  # grains overlapping the intruder by more than 0.5 d: not below it
            n_in[k] = int(sel.sum())
            if not n_in[k]:
                continue
            W = kernel(r[None, :] - ri[sel, None], self._kernel, self._kw)  # (n_sel, n_r)
            rho = ri[sel] + f.intruder_radius if self._distance == "surface" else ri[sel]
            area_w = 1.0 / (self._slice * np.maximum(rho, 0.5))  # 1/(arc length per unit r)
            weight[k] = W.sum(axis=0)
            if self._norm == "sum":
                field[k] = f.value[sel] @ W
                continue
            Wa = W * area_w[:, None]
            wsum = Wa.sum(axis=0)  # grains per unit area
            vsum = f.value[sel] @ Wa
            if self._norm == "area":
                field[k] = vsum
            else:
                ok = W.sum(axis=0) > 1e-3 * kernel(0.0, self._kernel, self._kw)
                field[k, ok] = vsum[ok] / wsum[ok]
        self._t, self._r, self._field, self._weight, self._n_in = ts, r, field, weight, n_in
        self._ipos = np.array([f.intruder_pos for f in frames])
        self._done = True
        return self

    t = property(lambda self: (self._need(), self._t.copy())[1])
    r = property(lambda self: (self._need(), self._r.copy())[1])
    field = property(lambda self: (self._need(), self._field.copy())[1],
                     doc="phi[t_index, r_index]; NaN where no grain is within the kernel ('mean').")
    weight = property(lambda self: (self._need(), self._weight.copy())[1],
                      doc="sum_i W(r - r_i): the number of slice grains per unit distance.")
    n_in_slice = property(lambda self: (self._need(), self._n_in.copy())[1])
    intruder_pos = property(lambda self: (self._need(), self._ipos.copy())[1])

    @property
    def correlation_length(self) -> float:
        return kernel_equivalent_width(self._kernel, self._kw)

    def intruder_speed(self, t_range=None) -> float:
        """Mean downward intruder speed (d/tau_c) between the first and last frame in t_range."""
        self._need()
        keep = np.ones(self._t.size, bool) if t_range is None else (self._t >= t_range[0]) & (self._t <= t_range[1])
        idx = np.flatnonzero(keep)
        if idx.size < 2:
            return math.nan
        i, j = idx[0], idx[-1]
        return float(-(self._ipos[j, 1] - self._ipos[i, 1]) / (self._t[j] - self._t[i]))

    def front(self, method="threshold", threshold=0.5, baseline="first", r_range=None,
              min_amplitude=0.05) -> Front:
        """Detect the front and fit v_f (see :func:`detect_front`)."""
        self._need()
        return detect_front(self._t, self._r, self._field, method, threshold, baseline, r_range,
                            min_amplitude, self.correlation_length)

    def decay(self, t_range=None, r_range=None, intensity="integral", baseline="first") -> Decay:
        """Pulse intensity vs distance and L_d (see :func:`fit_decay`)."""
        self._need()
        return fit_decay(self._t, self._r, self._field, t_range, r_range, intensity, baseline,
                         self.correlation_length)

    def config(self) -> dict:
        return {"slice_width": self._slice, "direction": self._dir, "r_min": self._r_min,
                "r_max": self._r_max, "dr": self._dr, "kernel": self._kernel,
                "kernel_width": self._kw, "normalize": self._norm, "origin": self._origin,
                "distance": self._distance}

    @property
    def summary(self) -> dict:
        """The map's settings and size (fits are in `front` and `decay`)."""
        self._need()
        return {**self.config(), "n_frames": int(self._t.size), "n_r": int(self._r.size),
                "correlation_length": self.correlation_length}

    def to_frame(self):
        """The map in long form: one row per (t, r) with field, weight and grains in slice."""
        import pandas as pd

        self._need()
        tt, rr = np.meshgrid(self._t, self._r, indexing="ij")
        return pd.DataFrame({"t": tt.ravel(), "r": rr.ravel(), "field": self._field.ravel(),
                             "weight": self._weight.ravel(),
                             "n_in_slice": np.repeat(self._n_in, self._r.size)})

    def plot(self, ax=None, front: Front | None = None):
        """The map as an image (x: time, y: distance below the intruder); the fitted front dashed."""
        self._need()
        fig, (a,) = axes(ax, 1, figsize=(6, 3.6))
        t, r = self._t, self._r
        te = np.concatenate(([t[0] - 0.5 * (t[1] - t[0]) if t.size > 1 else t[0] - 0.5],
                             0.5 * (t[1:] + t[:-1]),
                             [t[-1] + 0.5 * (t[-1] - t[-2]) if t.size > 1 else t[0] + 0.5]))
        re = np.concatenate(([r[0] - 0.5 * self._dr], r + 0.5 * self._dr))
        m = a.pcolormesh(te, re, np.ma.masked_invalid(self._field.T), shading="flat")
        fig.colorbar(m, ax=a, label=r"$\phi$")
        if front is not None:
            rr = front.r[front.used]
            a.plot(front.t0 + rr / front.v_f, rr, "w--", lw=1.2,
                   label=rf"$v_f$ = {front.v_f:.3g}")
            a.legend(fontsize=7)
        a.set_xlabel(r"t [$\tau_c$]")
        a.set_ylabel(f"r [d] ({self._distance}, {self._origin} frame)")
        a.set_ylim(re[0], re[-1])
        return fig
