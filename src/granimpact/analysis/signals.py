"""Intruder force fluctuations: F_slow, eta = F/F_slow, autocorrelation, tau_d, PDF of eta.

The seed paper (section "A grain-scale force picture") normalises the force on the intruder by
its slow part, ``eta(t) = F(t) / F_slow(t)`` with F_slow "a low-order polynomial fit to F(t)",
and reports, pooled over ~20 runs, an autocorrelation of eta that decays in tau_d ~ 1 ms and a
PDF ``P(eta) ~ exp(-eta)``.

Definitions used here (see also ``docs/analysis.md``):

F_slow
    ``slow='poly'`` (default): least-squares polynomial of degree ``order`` (default 3) in t over
    the analysed window. ``slow='savgol'``: Savitzky-Golay smoothing of degree ``order`` over a
    window of ``window`` time units. Smoothing leaves the slowest fluctuations in F_slow, a
    fraction of order ``2.25 * (2 tau_int) / window`` (quadratic filter) of the variance of eta,
    which shortens tau_d: use ``window`` of hundreds of tau_d (measured: 40 tau_d -> -30 %,
    400 tau_d -> -3.5 %, 1600 tau_d -> -0.2 %). Only samples with ``F_slow > min_slow_fraction * max(F_slow)``
    are used (near first contact and near the stop F_slow -> 0 and eta is meaningless); of
    those, the longest contiguous stretch is kept.
Autocorrelation
    ``x = eta - <eta>_run`` (each run's own mean removed).
    ``A(k) = [sum_runs sum_i x_i x_{i+k}] / [sum_runs (n_run - k)]``, pooled over runs, and
    ``acf(k) = A(k)/A(0)``; lags in the signal's time unit (tau_c for DEM runs). Samples must be
    uniform in time: a run whose spacing varies by more than 1e-6 relative is linearly
    resampled on a uniform grid of its median spacing. All runs must share one spacing.
tau_d (``tau_method``)
    ``'efold'`` (default): first crossing of acf = 1/e, linearly interpolated between lags.
    ``'fit'``: weighted least-squares fit of ``ln acf = ln A - lag/tau`` (weights acf^2) over
    lags 1 ... the first crossing of ``fit_floor`` (default 0.1). ``'integral'``: trapezoid
    integral of acf from 0 to its first zero or to 6 tau_efold, whichever comes first (for an
    exponential this is tau (1 - e^-6) = 0.9975 tau). All three equal tau for an exactly
    exponential acf; all three are always reported.
PDF of eta
    Histogram of all pooled eta samples (``bins`` bins from min(eta) to the 99.9 % quantile),
    normalised by the *total* number of samples (so it integrates to the fraction inside the
    range). The exponential tail ``P ~ exp(-(eta - eta_min)/eta0)`` above ``tail_min``
    (default 1) is fitted by maximum likelihood, ``eta0 = <eta - tail_min | eta > tail_min>``
    (exact for an exponential tail, whatever tail_min), with standard error
    ``eta0 / sqrt(n_eff)``, where ``n_eff = n_tail / max(1, 2 tau_int/dt)`` corrects
    approximately for correlated samples. A least-squares slope of ln P over the tail bins with
    at least 5 counts is reported too (``tail_rate_lsq``). The paper's law is rate 1/eta0 = 1.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .._util.fitting import linear_fit
from .._util.validation import as_1d, check_choice, check_range
from ..errors import InputError
from ._base import Computed, axes, load_run_arg
from .correlation import (  # noqa: F401  (re-exported: the public names of this topic)
    COMPONENTS, INTEGRAL_WINDOW, SLOW_METHODS, TAU_METHODS, autocorrelation, decay_time,
    exponential_tail, force_signal, lagged_sums, read_signal, slow_force, uniform_signal,
    _longest_true_run
)


# ---------------------------------------------------------------------------------------------
# the analysis
# ---------------------------------------------------------------------------------------------


class ForceFluctuations(Computed):
    """Fluctuations eta = F/F_slow of the force on the intruder, pooled over runs (freud-like).

    >>> ff = ForceFluctuations(order=3)
    >>> for t, F in signals:                       # doctest: +SKIP
    ...     ff.compute(t, F, reset=False)
    >>> ff.tau_d, ff.tail_rate                     # doctest: +SKIP

    Parameters
    ----------
    slow, order, window : F_slow method ('poly' | 'savgol'), degree, savgol window (time units).
    min_slow_fraction : keep samples with F_slow > this fraction of max(F_slow), in [0, 1).
    max_lag : largest lag (time units) of the autocorrelation; default half the first run.
    tau_method : 'efold' (default) | 'fit' | 'integral' for :attr:`tau_d`.
    fit_floor : lower acf limit of the 'fit' window, in (0, 1).
    bins : number of PDF bins; tail_min : lower edge of the exponential tail fit.
    t_range : optional (t_min, t_max) window applied to every signal before anything else.
    """

    def __init__(
        self,
        slow: str = "poly",
        order: int = 3,
        window: float | None = None,
        min_slow_fraction: float = 0.1,
        max_lag: float | None = None,
        tau_method: str = "efold",
        fit_floor: float = 0.1,
        bins: int = 60,
        tail_min: float = 1.0,
        t_range: tuple[float, float] | None = None,
    ):
        self._slow = check_choice("slow", slow, SLOW_METHODS)
        self._order = int(check_range("order", order, 0, 12))
        self._window = None if window is None else check_range("window", window, 0, lo_open=True)
        self._min_frac = check_range("min_slow_fraction", min_slow_fraction, 0, 1, hi_open=True)
        self._max_lag = None if max_lag is None else check_range("max_lag", max_lag, 0, lo_open=True)
        self._tau_method = check_choice("tau_method", tau_method, TAU_METHODS)
        self._fit_floor = check_range("fit_floor", fit_floor, 0, 1, lo_open=True, hi_open=True)
        self._bins = int(check_range("bins", bins, 3, 10000))
        self._tail_min = check_range("tail_min", tail_min)
        if t_range is not None:
            t_range = (float(t_range[0]), float(t_range[1]))
            if not t_range[1] > t_range[0]:
                raise InputError(f"t_range: needs t_min < t_max, got {t_range}")
        self._t_range = t_range
        self.reset()

    # -- accumulation --------------------------------------------------------------------------
    def reset(self):
        self._runs = []  # (t, F, F_slow, valid slice)
        self._S = None
        self._N = None
        self._dt = None
        self._nlag = None
        self._done = False
        self._cache = {}
        return self

    def compute(self, t, F, reset: bool = True):
        """Add one force signal (t, F); returns self. ``reset=False`` pools with earlier ones."""
        if reset:
            self.reset()
        t, F, dt = uniform_signal(t, F)
        if self._t_range is not None:
            keep = (t >= self._t_range[0]) & (t <= self._t_range[1])
            t, F = t[keep], F[keep]
        if self._dt is not None and abs(dt - self._dt) > 1e-6 * self._dt:
            raise InputError(f"t: sample spacing {dt:g} differs from earlier runs ({self._dt:g})")
        Fs = slow_force(t, F, self._slow, self._order, self._window)
        mask = Fs > self._min_frac * np.max(Fs)
        seg = _longest_true_run(mask & (Fs > 0))
        n = seg.stop - seg.start
        if n < 20:
            raise InputError(
                f"F: only {n} samples with F_slow > {self._min_frac} max(F_slow) > 0; need >= 20 "
                "(is F the upward drag, positive while the intruder descends?)"
            )
        eta = F[seg] / Fs[seg]
        if self._nlag is None:
            self._dt = dt
            lag = self._max_lag if self._max_lag is not None else 0.5 * n * dt
            self._nlag = max(2, int(round(lag / dt)))
            self._S = np.zeros(self._nlag + 1)
            self._N = np.zeros(self._nlag + 1)
        s, c = lagged_sums(eta - eta.mean(), self._nlag)
        self._S += s
        self._N += c
        self._runs.append((t, F, Fs, seg, eta))
        self._cache = {}
        self._done = True
        return self

    def compute_runs(self, runs, component: str = "fy", until_stop: bool = True, reset=True):
        """Pool several runs (paths, loaded runs, or (t, F) pairs); returns self."""
        if reset:
            self.reset()
        runs = list(runs)
        if not runs:
            raise InputError("runs: need at least one run")
        for r in runs:
            if isinstance(r, (tuple, list)) and len(r) == 2:
                t, F = r
            elif isinstance(r, (str, Path)):
                t, F = read_signal(r, component, until_stop)
            else:
                t, F = force_signal(r, component, until_stop)
            self.compute(t, F, reset=False)
        return self

    # -- results -------------------------------------------------------------------------------
    @property
    def n_runs(self) -> int:
        self._need()
        return len(self._runs)

    @property
    def n_samples(self) -> int:
        """Number of pooled eta samples."""
        self._need()
        return int(sum(r[4].size for r in self._runs))

    @property
    def dt(self) -> float:
        self._need()
        return self._dt

    @property
    def t(self) -> list:
        """Per run: the times of the analysed samples."""
        self._need()
        return [r[0][r[3]] for r in self._runs]

    @property
    def force(self) -> list:
        self._need()
        return [r[1][r[3]] for r in self._runs]

    @property
    def f_slow(self) -> list:
        self._need()
        return [r[2][r[3]] for r in self._runs]

    @property
    def eta(self) -> list:
        """Per run: eta = F/F_slow on the analysed samples."""
        self._need()
        return [r[4] for r in self._runs]

    @property
    def eta_pooled(self) -> np.ndarray:
        self._need()
        if "pool" not in self._cache:
            self._cache["pool"] = np.concatenate(self.eta)
        return self._cache["pool"]

    @property
    def lags(self) -> np.ndarray:
        self._need()
        return self._dt * np.arange(self._nlag + 1)

    @property
    def acf(self) -> np.ndarray:
        """Pooled autocorrelation of eta at :attr:`lags` (NaN where no pair exists)."""
        self._need()
        with np.errstate(invalid="ignore", divide="ignore"):
            A = np.where(self._N > 0, self._S / np.where(self._N > 0, self._N, 1), np.nan)
        return A / A[0]

    @property
    def tau_efold(self) -> float:
        return decay_time(self.lags, self.acf, "efold")

    @property
    def tau_fit(self) -> float:
        return decay_time(self.lags, self.acf, "fit", self._fit_floor)

    @property
    def tau_integral(self) -> float:
        return decay_time(self.lags, self.acf, "integral")

    @property
    def tau_d(self) -> float:
        """Decay time by ``tau_method`` (time units of the input)."""
        return decay_time(self.lags, self.acf, self._tau_method, self._fit_floor)

    @property
    def tau_method(self) -> str:
        return self._tau_method

    def _pdf(self):
        if "pdf" not in self._cache:
            eta = self.eta_pooled
            lo, hi = float(eta.min()), float(np.quantile(eta, 0.999))
            edges = np.linspace(lo, hi, self._bins + 1)
            counts, _ = np.histogram(eta, edges)
            dens = counts / (eta.size * np.diff(edges))
            self._cache["pdf"] = (edges, counts, dens)
        return self._cache["pdf"]

    @property
    def pdf_edges(self) -> np.ndarray:
        return self._pdf()[0]

    @property
    def pdf_centers(self) -> np.ndarray:
        e = self._pdf()[0]
        return 0.5 * (e[1:] + e[:-1])

    @property
    def pdf_counts(self) -> np.ndarray:
        return self._pdf()[1]

    @property
    def pdf(self) -> np.ndarray:
        """Probability density of eta in each bin (normalised by all samples)."""
        return self._pdf()[2]

    @property
    def tail_min(self) -> float:
        return self._tail_min

    @property
    def tail_scale(self) -> float:
        """eta0 of P ~ exp(-eta/eta0) above tail_min (maximum likelihood)."""
        self._need()
        return exponential_tail(self.eta_pooled, self._tail_min)[0]

    @property
    def tail_scale_err(self) -> float:
        """Approximate standard error of :attr:`tail_scale` (correlation-corrected n_eff)."""
        eta0, n = exponential_tail(self.eta_pooled, self._tail_min)
        tau_int = self.tau_integral
        corr = 1.0 if not math.isfinite(tau_int) else max(1.0, 2.0 * tau_int / self._dt)
        return eta0 / math.sqrt(n / corr)

    @property
    def tail_rate(self) -> float:
        """1/eta0: the paper's P(eta) ~ exp(-eta) is rate 1."""
        return 1.0 / self.tail_scale

    @property
    def tail_rate_lsq(self) -> float:
        """Least-squares slope -d ln P/d eta over tail bins (center >= tail_min, >= 5 counts)."""
        c, n, p = self.pdf_centers, self.pdf_counts, self.pdf
        sel = (c >= self._tail_min) & (n >= 5)
        if sel.sum() < 3:
            return math.nan
        _, b, _, _ = linear_fit(c[sel], np.log(p[sel]), w=n[sel])
        return -b

    @property
    def eta_mean(self) -> float:
        return float(self.eta_pooled.mean())

    @property
    def eta_std(self) -> float:
        return float(self.eta_pooled.std())

    @property
    def summary(self) -> dict:
        """The scalar results as a dict (the CLI's --json keys)."""
        return {
            "n_runs": self.n_runs,
            "n_samples": self.n_samples,
            "dt": self.dt,
            "slow": self._slow,
            "order": self._order,
            "eta_mean": self.eta_mean,
            "eta_std": self.eta_std,
            "tau_d": self.tau_d,
            "tau_method": self._tau_method,
            "tau_efold": self.tau_efold,
            "tau_fit": self.tau_fit,
            "tau_integral": self.tau_integral,
            "tail_min": self._tail_min,
            "tail_scale": self.tail_scale,
            "tail_scale_err": self.tail_scale_err,
            "tail_rate": self.tail_rate,
            "tail_rate_lsq": self.tail_rate_lsq,
        }

    def to_frame(self):
        """The pooled autocorrelation: one row per lag (tau_c) with acf."""
        import pandas as pd

        self._need()
        return pd.DataFrame({"lag": self.lags, "acf": self.acf})

    def plot(self, ax=None):
        """Three panels: eta(t) of the first run, the pooled autocorrelation, the PDF (semi-log).

        ``ax``: None (new figure) or a sequence of 3 Axes. Returns the Figure.
        """
        self._need()
        fig, (a1, a2, a3) = axes(ax, 3)
        a1.plot(self.t[0], self.eta[0], lw=0.6)
        a1.axhline(1.0, color="k", lw=0.8)
        a1.set_xlabel("t")
        a1.set_ylabel(r"$\eta = F/F_{slow}$")
        lags, acf, tau = self.lags, self.acf, self.tau_d
        a2.plot(lags, acf, label="pooled")
        if math.isfinite(tau):
            a2.plot(lags, np.exp(-lags / tau), "--", label=rf"$e^{{-t/\tau_d}}$, $\tau_d$={tau:.3g}")
        a2.axhline(1 / math.e, color="grey", lw=0.6)
        a2.set_xlim(0, min(lags[-1], 6 * tau) if math.isfinite(tau) else lags[-1])
        a2.set_xlabel("lag")
        a2.set_ylabel(r"$\langle\delta\eta(t)\delta\eta(t+\tau)\rangle$ (norm.)")
        a2.legend(fontsize=7)
        c, p = self.pdf_centers, self.pdf
        pos = p > 0
        a3.semilogy(c[pos], p[pos], "o", ms=3, label="pooled")
        eta0 = self.tail_scale
        frac = np.mean(self.eta_pooled > self._tail_min)
        x = np.linspace(self._tail_min, c[-1], 50)
        a3.semilogy(x, frac / eta0 * np.exp(-(x - self._tail_min) / eta0), "--",
                    label=rf"$\propto e^{{-\eta/{eta0:.3g}}}$")
        a3.set_xlabel(r"$\eta$")
        a3.set_ylabel(r"$P(\eta)$")
        a3.legend(fontsize=7)
        return fig


def fluctuations(signals, **kwargs) -> ForceFluctuations:
    """Convenience: ``ForceFluctuations(**kwargs).compute_runs(signals)``.

    ``signals``: a list of (t, F) pairs, run-file paths, CSV/NPZ paths or loaded runs.
    """
    return ForceFluctuations(**kwargs).compute_runs(signals)
