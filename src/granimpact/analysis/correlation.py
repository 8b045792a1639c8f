"""Building blocks of the force-fluctuation analysis on plain arrays: uniform resampling, the slow force, autocorrelations, decay times, the exponential tail, and the intruder force signal of a run."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .._util.fitting import linear_fit
from .._util.validation import as_1d, check_choice, check_range
from ..errors import InputError
from ._base import Computed, axes, load_run_arg


# ---------------------------------------------------------------------------------------------
# building blocks on plain arrays
# ---------------------------------------------------------------------------------------------

SLOW_METHODS = ("poly", "savgol")
TAU_METHODS = ("efold", "fit", "integral")
#: The 'integral' decay time integrates the acf up to its first zero or this many tau_efold.
INTEGRAL_WINDOW = 6.0
COMPONENTS = ("fy", "fx", "magnitude")


def uniform_signal(t, F):
    """Return (t, F, dt) on a uniform grid (linear resampling at the median spacing if needed)."""
    t = as_1d("t", t, 3)
    F = as_1d("F", F, 3)
    if t.size != F.size:
        raise InputError(f"F: length {F.size} differs from t length {t.size}")
    dts = np.diff(t)
    if not np.all(dts > 0):
        raise InputError("t: must be strictly increasing")
    dt = float(np.median(dts))
    if np.max(np.abs(dts - dt)) > 1e-6 * dt:
        n = int(math.floor((t[-1] - t[0]) / dt + 1e-9)) + 1
        tu = t[0] + dt * np.arange(n)
        return tu, np.interp(tu, t, F), dt
    return t, F, dt


def slow_force(t, F, slow: str = "poly", order: int = 3, window: float | None = None):
    """F_slow(t): polynomial fit of degree ``order`` or Savitzky-Golay smoothing over ``window``."""
    check_choice("slow", slow, SLOW_METHODS)
    order = int(check_range("order", order, 0, 12))
    t = np.asarray(t, float)
    F = np.asarray(F, float)
    if slow == "poly":
        if t.size <= order + 1:
            raise InputError(f"F: polynomial of order {order} needs more than {order + 1} samples")
        return np.polynomial.Polynomial.fit(t, F, order)(t)
    if window is None:
        raise InputError("window: savgol smoothing needs a window (time units), got None")
    dt = float(np.median(np.diff(t)))
    nwin = int(round(check_range("window", window, 0, lo_open=True) / dt)) | 1  # odd
    if nwin <= order or nwin > t.size:
        raise InputError(
            f"window: must span more than order+1={order + 1} samples and at most the signal "
            f"({t.size} samples of {dt:g}), got {window}"
        )
    return _savgol(F, nwin, order)


def _savgol(F, nwin: int, order: int):
    """Savitzky-Golay smoothing, equal to ``scipy.signal.savgol_filter(F, nwin, order,
    mode='interp')`` but with an FFT convolution (fast for windows of thousands of samples)."""
    from scipy.signal import oaconvolve, savgol_coeffs

    y = oaconvolve(F, savgol_coeffs(nwin, order), mode="same")
    half = nwin // 2
    x = np.arange(nwin, dtype=float)
    for sl, out in ((slice(0, nwin), slice(0, half)), (slice(F.size - nwin, F.size), slice(F.size - half, F.size))):
        p = np.polynomial.Polynomial.fit(x, F[sl], order)
        y[out] = p(x[:half] if out.start == 0 else x[nwin - half:])
    return y


def _longest_true_run(mask: np.ndarray) -> slice:
    if not mask.any():
        return slice(0, 0)
    m = np.concatenate(([False], mask, [False]))
    d = np.diff(m.astype(np.int8))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    k = int(np.argmax(ends - starts))
    return slice(int(starts[k]), int(ends[k]))


def lagged_sums(x, max_lag: int):
    """(S, n): ``S[k] = sum_i x_i x_{i+k}`` and ``n[k] = len(x) - k`` for k = 0..max_lag (FFT)."""
    x = np.asarray(x, float)
    n = x.size
    nfft = 1 << int(math.ceil(math.log2(max(2 * n, 2))))
    X = np.fft.rfft(x, nfft)
    full = np.fft.irfft(X * np.conj(X), nfft)[: min(n, max_lag + 1)]
    S = np.zeros(max_lag + 1)
    S[: full.size] = full
    counts = np.clip(n - np.arange(max_lag + 1), 0, None).astype(float)
    return S, counts


def autocorrelation(signals, max_lag: int):
    """Pooled autocorrelation of several mean-removed sequences (see the module docstring)."""
    max_lag = int(max_lag)
    S = np.zeros(max_lag + 1)
    N = np.zeros(max_lag + 1)
    for x in signals:
        x = np.asarray(x, float)
        s, c = lagged_sums(x - x.mean(), max_lag)
        S += s
        N += c
    with np.errstate(invalid="ignore", divide="ignore"):
        A = np.where(N > 0, S / N, np.nan)
    return A / A[0]


def decay_time(lags, acf, method: str = "efold", fit_floor: float = 0.1):
    """Decay time of an autocorrelation (definitions in the module docstring). NaN if undefined."""
    check_choice("tau_method", method, TAU_METHODS)
    lags = np.asarray(lags, float)
    acf = np.asarray(acf, float)
    good = np.isfinite(acf)
    if method == "efold":
        below = np.flatnonzero(good & (acf < 1.0 / math.e))
        if below.size == 0 or below[0] == 0:
            return math.nan
        k = below[0]
        a0, a1 = acf[k - 1], acf[k]
        return float(lags[k - 1] + (a0 - 1.0 / math.e) / (a0 - a1) * (lags[k] - lags[k - 1]))
    if method == "integral":
        t_e = decay_time(lags, acf, "efold")
        if not math.isfinite(t_e):
            return math.nan
        t_cut = INTEGRAL_WINDOW * t_e
        neg = np.flatnonzero(good & (acf <= 0))
        if neg.size and lags[neg[0]] <= t_cut:  # stop at the first zero crossing
            k = neg[0]
            a0, a1 = acf[k - 1], acf[k]
            t0 = lags[k - 1] + a0 / (a0 - a1) * (lags[k] - lags[k - 1])
            return float(np.trapezoid(acf[:k], lags[:k]) + 0.5 * a0 * (t0 - lags[k - 1]))
        if lags[good][-1] < t_cut:
            return math.nan  # acf not known out to the window
        sel = good & (lags <= t_cut)
        x = np.append(lags[sel], t_cut)
        y = np.append(acf[sel], np.interp(t_cut, lags[good], acf[good]))
        return float(np.trapezoid(y, x))
    # fit
    below = np.flatnonzero(good & (acf < fit_floor))
    if below.size == 0:
        return math.nan
    kmax = below[0]
    sel = slice(1, kmax)
    if kmax - 1 < 3:
        return math.nan
    # ln acf = ln A - lag/tau, weights acf^2 (constant absolute noise on acf)
    _, b, _, _ = linear_fit(lags[sel], np.log(acf[sel]), w=acf[sel] ** 2)
    return float(-1.0 / b) if b < 0 else math.nan


def exponential_tail(eta, tail_min: float = 1.0):
    """Maximum-likelihood exponential tail above ``tail_min``: (eta0, n_tail)."""
    eta = np.asarray(eta, float)
    tail = eta[eta > tail_min] - tail_min
    if tail.size < 10:
        raise InputError(f"tail_min: fewer than 10 samples above {tail_min}; lower it")
    return float(tail.mean()), int(tail.size)


def force_signal(run, component: str = "fy", until_stop: bool = True):
    """(t, F) of the contact force on the intruder from a run (path or loaded run).

    ``component``: 'fy' (default; vertical, positive = grains push the intruder up, i.e. the
    drag while it descends), 'fx', or 'magnitude'. Only t >= 0 (after first contact) is kept,
    and with ``until_stop`` only up to the first sample where the intruder stops descending
    (vz <= 0, z positive downward). Units: t in tau_c, F in m d / tau_c^2.
    """
    check_choice("component", component, COMPONENTS)
    run = load_run_arg(run)
    s = run.series
    t = np.asarray(s["t"], float)
    if component == "magnitude":
        F = np.hypot(np.asarray(s["fx"], float), np.asarray(s["fy"], float))
    else:
        F = np.asarray(s[component], float)
    keep = t >= 0
    t, F = t[keep], F[keep]
    if until_stop and "vz" in s:
        vz = np.asarray(s["vz"], float)[keep]
        stop = np.flatnonzero(vz <= 0)
        if stop.size and stop[0] > 0:
            t, F = t[: stop[0]], F[: stop[0]]
    return t, F


def read_signal(path: str | Path, component: str = "fy", until_stop: bool = True):
    """(t, F) from a file: ``.csv`` (columns t and F, or t and fy, else the first two columns),
    ``.npz`` (arrays ``t`` and ``F``), otherwise a DEM run file via :func:`force_signal`."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"runs: file not found: {path}")
    if p.suffix.lower() == ".csv":
        import pandas as pd

        try:
            df = pd.read_csv(p)
        except Exception as exc:  # pandas raises many types
            raise InputError(f"runs: cannot read CSV {path}: {exc}") from None
        cols = [c.strip() for c in df.columns]
        df.columns = cols
        fcol = next((c for c in ("F", "force", component) if c in cols), None)
        if "t" in cols and fcol:
            return df["t"].to_numpy(float), df[fcol].to_numpy(float)
        if df.shape[1] < 2:
            raise InputError(f"runs: CSV {path} needs columns t,F")
        return df.iloc[:, 0].to_numpy(float), df.iloc[:, 1].to_numpy(float)
    if p.suffix.lower() == ".npz":
        with np.load(p) as z:
            if "t" not in z or "F" not in z:
                raise InputError(f"runs: NPZ {path} needs arrays 't' and 'F', has {list(z)}")
            return z["t"].astype(float), z["F"].astype(float)
    return force_signal(p, component=component, until_stop=until_stop)


