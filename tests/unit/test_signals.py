"""Force fluctuations: F_slow, eta, pooled autocorrelation, tau_d, exponential PDF of eta.

Synthetic eta with a known correlation time AND an exactly exponential PDF:
eta = (X1^2 + X2^2)/2 with X1, X2 independent unit-variance Gaussian AR(1) processes
(Ornstein-Uhlenbeck sampled at dt) of correlation time 2 tau. Then eta ~ Exp(1) exactly
(chi^2 with 2 degrees of freedom, halved) and, since Cov(X_t^2, X_s^2) = 2 rho^2 for Gaussians,
its autocorrelation is rho_X^2 = exp(-lag/tau) exactly.
"""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.signal import lfilter

from granimpact.analysis.signals import (
    ForceFluctuations,
    autocorrelation,
    decay_time,
    fluctuations,
    uniform_signal,
)
from granimpact.errors import InputError

TAU = 0.5  # tau_c
DT = 0.05  # tau_c: 10 samples per correlation time
N_RUN = 20000
N_RUNS = 40  # 8e5 pooled samples


def gaussian_ar1(rng, n, tau, dt):
    phi = math.exp(-dt / tau)
    e = rng.standard_normal(n) * math.sqrt(1 - phi**2)
    return lfilter([1.0], [1.0, -phi], e, zi=[phi * rng.standard_normal()])[0]


def synthetic_eta(rng, n=N_RUN, tau=TAU, dt=DT):
    x1, x2 = gaussian_ar1(rng, n, 2 * tau, dt), gaussian_ar1(rng, n, 2 * tau, dt)
    return (x1**2 + x2**2) / 2


def slow_truth(t):
    # a decelerating-drag-like slow force, positive everywhere
    s = t / t[-1]
    return 40.0 * (1.0 + 0.8 * s - 1.2 * s**2)


@pytest.fixture(scope="module")
def pooled():
    rng = np.random.default_rng(20240601)
    ff = ForceFluctuations(order=2, max_lag=5.0)
    t = DT * np.arange(N_RUN)
    for _ in range(N_RUNS):
        ff.compute(t, slow_truth(t) * synthetic_eta(rng), reset=False)
    return ff


def test_pooled_decay_time_recovered(pooled):
    # Statistical error of the acf at lag tau (Bartlett, N = 8e5, 2 tau_int/dt = 20 samples):
    # about 0.005-0.01 on acf = 1/e, i.e. 1.5-3 % on tau. 5 % is about 2-3 sigma.
    assert pooled.n_runs == N_RUNS
    assert pooled.tau_efold == pytest.approx(TAU, rel=0.05)
    assert pooled.tau_fit == pytest.approx(TAU, rel=0.05)
    # 'integral' stops at 6 tau_efold: bias -0.25 %, inside the same 5 %
    assert pooled.tau_integral == pytest.approx(TAU, rel=0.05)
    assert pooled.tau_d == pooled.tau_efold  # default definition
    # the acf itself follows exp(-lag/tau) out to 3 tau (absolute noise ~0.01, 3 sigma 0.03)
    lags = pooled.lags
    sel = lags <= 3 * TAU
    np.testing.assert_allclose(pooled.acf[sel], np.exp(-lags[sel] / TAU), atol=0.03)


def test_exponential_pdf_recovered(pooled):
    # eta ~ Exp(1): tail scale 1 above any tail_min. n_eff ~ 8e5 * e^-1 / 20 ~ 1.5e4, so the
    # MLE error is ~1/sqrt(1.5e4) = 0.8 %; 3 % is ~4 sigma. The F_slow fit (degree 2 on 20000
    # correlated samples) moves eta by a per-run factor of a few 1e-2, which averages out.
    assert pooled.tail_scale == pytest.approx(1.0, rel=0.03)
    assert pooled.tail_rate == pytest.approx(1.0, rel=0.03)
    assert pooled.tail_rate_lsq == pytest.approx(1.0, rel=0.05)  # binned: a bit noisier
    # the reported error is of the right order (correlation-corrected, conservative)
    assert 0.003 < pooled.tail_scale_err < 0.05
    assert abs(pooled.tail_scale - 1.0) < 3 * pooled.tail_scale_err
    # eta has mean 1 and, for Exp(1), standard deviation 1
    assert pooled.eta_mean == pytest.approx(1.0, abs=0.02)
    assert pooled.eta_std == pytest.approx(1.0, rel=0.05)
    # density at the bin centres follows exp(-eta) where counts are large (>= 400: 5 % noise)
    c, p, n = pooled.pdf_centers, pooled.pdf, pooled.pdf_counts
    ok = n >= 400
    # exp(-eta) varies over a bin (width ~0.12); the bin average exceeds the centre value by
    # ~ w^2/24 = 0.06 %. 10 % covers noise plus the F_slow factors.
    np.testing.assert_allclose(p[ok], np.exp(-c[ok]), rtol=0.10)


def test_f_slow_recovered(pooled):
    # A degree-2 fit to 20000 samples with relative noise 1 and tau_int = 10 samples:
    # n_eff = 1000, so the fit is good to a few percent.
    t = pooled.t[0]
    np.testing.assert_allclose(pooled.f_slow[0], slow_truth(DT * np.arange(N_RUN))[: t.size],
                               rtol=0.08)


def test_pooled_autocorrelation_matches_brute_force():
    rng = np.random.default_rng(5)
    xs = [rng.standard_normal(37), rng.standard_normal(80) + 3.0, rng.standard_normal(5)]
    max_lag = 12
    num = np.zeros(max_lag + 1)
    cnt = np.zeros(max_lag + 1)
    for x in xs:
        y = x - x.mean()
        for k in range(max_lag + 1):
            if k < y.size:
                num[k] += np.dot(y[: y.size - k], y[k:])
                cnt[k] += y.size - k
    expected = (num / cnt) / (num[0] / cnt[0])
    np.testing.assert_allclose(autocorrelation(xs, max_lag), expected, rtol=1e-10, atol=1e-12)


def test_decay_time_definitions_on_exact_exponential():
    lags = 0.01 * np.arange(2000)
    acf = np.exp(-lags / 1.3)
    # linear interpolation of exp over 0.01/1.3 of a decay: error ~ (0.0077)^2/8 ~ 1e-5
    assert decay_time(lags, acf, "efold") == pytest.approx(1.3, rel=1e-4)
    assert decay_time(lags, acf, "fit") == pytest.approx(1.3, rel=1e-9)
    # integral to 6 tau: tau (1 - e^-6)
    assert decay_time(lags, acf, "integral") == pytest.approx(1.3 * (1 - math.exp(-6)), rel=1e-4)
    assert math.isnan(decay_time(lags[:10], acf[:10], "efold"))  # never reaches 1/e


def test_savgol_slow_force():
    # Savitzky-Golay smoothing keeps the slowest fluctuations in F_slow (a fraction of order
    # 2.25 (2 tau_int/dt) / n_window of the variance of eta for a quadratic filter), which
    # shortens tau_d. Measured over 4 seeds (8e5 samples each): window 200 tau_c (4000 samples)
    # -3.5 % relative to the polynomial fit, 800 tau_c -0.2 %. At 400 tau_c (8000 samples) the
    # bias is ~ -1.7 %; with ~1 % noise, 5 % is safe.
    rng = np.random.default_rng(11)
    t = DT * np.arange(N_RUN)
    ff = ForceFluctuations(slow="savgol", order=2, window=400.0, max_lag=5.0)
    for _ in range(N_RUNS):
        ff.compute(t, slow_truth(t) * synthetic_eta(rng), reset=False)
    assert ff.tau_d == pytest.approx(TAU, rel=0.05)
    assert ff.tail_scale == pytest.approx(1.0, rel=0.05)
    # a short window removes much more (eps ~ 10-20 % at 40 tau): tau_d is biased low
    short = ForceFluctuations(slow="savgol", order=2, window=40 * TAU, max_lag=5.0)
    short.compute(t, slow_truth(t) * synthetic_eta(rng))
    assert short.tau_d < 0.9 * TAU


def test_fast_savgol_equals_scipy():
    from scipy.signal import savgol_filter

    from granimpact.analysis.signals import slow_force

    rng = np.random.default_rng(0)
    t = DT * np.arange(3000)
    F = rng.standard_normal(3000).cumsum()
    for window, order in [(5.0, 2), (100.0, 3), (0.55, 0)]:
        n = int(round(window / DT)) | 1
        # same algorithm, FFT vs direct convolution: agreement to rounding (1e-12 relative)
        np.testing.assert_allclose(slow_force(t, F, "savgol", order, window),
                                   savgol_filter(F, n, order, mode="interp"),
                                   rtol=0, atol=1e-12 * np.abs(F).max())


def test_nonuniform_sampling_resampled():
    t = np.array([0.0, 0.1, 0.2, 0.35, 0.4, 0.5])
    tu, Fu, dt = uniform_signal(t, 2 * t + 1)
    assert dt == pytest.approx(0.1)
    np.testing.assert_allclose(Fu, 2 * tu + 1)  # linear interpolation is exact for a line


def test_plot_and_convenience():
    rng = np.random.default_rng(2)
    t = DT * np.arange(4000)
    ff = fluctuations([(t, 5 * synthetic_eta(rng, 4000)), (t, 5 * synthetic_eta(rng, 4000))],
                      order=1)
    assert ff.n_runs == 2 and ff.n_samples == 8000
    fig = ff.plot()
    assert len(fig.axes) == 3
    assert set(ff.summary) >= {"tau_d", "tail_scale", "tail_rate", "n_runs"}


def test_bad_input():
    t = DT * np.arange(500)
    with pytest.raises(InputError, match="F_slow"):
        ForceFluctuations().compute(t, -np.ones(500))  # upward drag must be positive
    with pytest.raises(InputError, match="window"):
        ForceFluctuations(slow="savgol").compute(t, np.ones(500))
    with pytest.raises(InputError, match="tau_method"):
        ForceFluctuations(tau_method="bogus")
    ff = ForceFluctuations().compute(t, 1 + 0.1 * np.sin(t))
    with pytest.raises(InputError, match="spacing"):
        ff.compute(0.5 * t, 1 + 0.1 * np.sin(t), reset=False)
    with pytest.raises(RuntimeError):
        ForceFluctuations().tau_d  # noqa: B018 (before compute)


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-c", "from granimpact.cli import main; main()", "analyze", *args],
        capture_output=True, text=True, timeout=60,
    )


@pytest.mark.slow  # a CLI subprocess (interpreter and imports: seconds)
def test_cli_fluctuations(tmp_path):
    rng = np.random.default_rng(3)
    files = []
    for k in range(3):
        t = DT * np.arange(N_RUN)
        F = slow_truth(t) * synthetic_eta(rng)
        path = tmp_path / f"sig{k}.csv"
        np.savetxt(path, np.column_stack([t, F]), delimiter=",", header="t,F", comments="")
        files.append(str(path))
    out = tmp_path / "plots"
    res = _cli("fluctuations", *files, "--order", "2", "--max-lag", "5", "--json", "--out", str(out))
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)  # exactly one JSON object
    assert summary["n_runs"] == 3
    # 6e4 samples: acf noise ~0.02 at 1/e -> ~6 % on tau; 15 % is ~2.5 sigma
    assert summary["tau_d"] == pytest.approx(TAU, rel=0.15)
    assert summary["tail_scale"] == pytest.approx(1.0, rel=0.1)
    # CSV signals carry no unit: times are labelled as the input's, eta is dimensionless
    assert summary["units"]["tau_d"] == "time unit of the input"
    assert summary["units"]["tail_rate"] == "1"
    assert (out / "fluctuations.png").stat().st_size > 0


@pytest.mark.slow  # a CLI subprocess (interpreter and imports: seconds)
def test_cli_errors(tmp_path):
    assert _cli("fluctuations", str(tmp_path / "missing.csv"), "--json").returncode == 2
    p = tmp_path / "s.csv"
    np.savetxt(p, np.column_stack([np.arange(100.0), np.ones(100)]), delimiter=",",
               header="t,F", comments="")
    res = _cli("fluctuations", str(p), "--tau-method", "bogus")
    assert res.returncode == 2 and "tau_method" in res.stderr
    assert _cli("fluctuations", "--help").returncode == 0


def test_force_signal_from_run_object():
    # duck-typed run: contact force fy, intruder stops (vz <= 0) at t = 3
    import pandas as pd

    from granimpact.analysis.signals import force_signal

    t = np.arange(-1.0, 6.0, 0.5)
    series = pd.DataFrame({"t": t, "fx": 0.0 * t, "fy": 2.0 + t, "vz": 3.0 - t})
    run = type("Run", (), {"series": series})()
    tt, F = force_signal(run)
    np.testing.assert_allclose(tt, np.arange(0.0, 3.0, 0.5))  # t >= 0, before the stop
    np.testing.assert_allclose(F, 2.0 + tt)
    tt, F = force_signal(run, component="magnitude", until_stop=False)
    assert tt[-1] == 5.5 and np.all(F == np.abs(2.0 + tt))
