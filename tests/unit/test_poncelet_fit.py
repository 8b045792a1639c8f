"""Fits of the Poncelet law to synthetic trajectories with known f(z), h(z).

The synthetic experiments are generated here, independently of the code under test: free fall
before the impact (exact), solve_ivp (DOP853, rtol 1e-11) of m z'' = m g - f - h v|v| in the bed,
rest after the first stop; sampled at 10 kHz with 0.5 mm Gaussian tracking noise (the issue's
numbers). Intruder: m = 0.2 kg, f = f0 + k z with f0 = 1.35 m g = 2.65 N (docs/theory.md 3 item 3),
k = 30 N/m, h = b = 0.5 kg/m; ten drops at v0 = 1..6 m/s (stopping depths 5-28 cm).

Tolerances: from a study over 8 noise seeds with the same settings (docs/poncelet.md, "Accuracy"),
each tolerance is about 1.5x the largest error seen there, rounded up. The pull |fit - truth| / err
is also checked (< 4), so that the reported standard errors are honest to within a factor ~2.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from granimpact.analysis.poncelet_fit import (
    Smoothing,
    Trajectory,
    TrajectorySet,
    descent,
    fit_acceleration,
    fit_all,
    fit_energy,
    fit_global,
    fit_stop_depth,
    from_arrays,
    load_csv,
    load_trajectories,
    prepare,
)
from granimpact.errors import InputError

M, F0, K, B, G = 0.2, 2.65, 30.0, 0.5, 9.81
V0S = np.linspace(1.0, 6.0, 10)
SG20 = Smoothing(method="savgol", window=0.02)  # 20 ms cubic SG: ~0.6/omega, bias < 0.3 %


def synth(m, f, h, g, v0, rng=None, fs=1e4, t_pre=0.02, t_post=0.02, noise=5e-4, rebound=False):
    """(t, z) of one synthetic drop: z = 0 at t = 0, positive down."""

    def rhs(t, y):
        z, v = y
        if z < 0:
            return [v, g]
        return [v, g - f(z) / m - h(z) / m * v * abs(v)]

    stop = lambda t, y: y[1]  # noqa: E731
    stop.terminal, stop.direction = True, -1
    sol = solve_ivp(rhs, (0, 10), [0.0, v0], method="DOP853", rtol=1e-11, atol=1e-13,
                    events=stop, dense_output=True)
    ts, zs = sol.t_events[0][0], sol.y_events[0][0][0]
    t = np.arange(-t_pre, ts + t_post, 1.0 / fs)
    z = np.where(t < 0, v0 * t + 0.5 * g * t**2, zs)
    inside = (t >= 0) & (t <= ts)
    z[inside] = sol.sol(t[inside])[0]
    if rebound:  # go on with the ODE as written: f pushes back, the intruder rises again
        after = t > ts
        sol2 = solve_ivp(rhs, (ts, t[-1] + 1e-9), [zs, 0.0], method="DOP853", rtol=1e-11,
                         atol=1e-13, dense_output=True)
        z[after] = sol2.sol(t[after])[0]
    if rng is not None:
        z = z + rng.normal(0.0, noise, t.size)
    return t, z, ts, zs


def make_set(f, h, v0s=V0S, seed=1, noise=5e-4, **kw):
    rng = np.random.default_rng(seed) if noise else None
    trs = []
    for v0 in v0s:
        t, z, _, _ = synth(M, f, h, G, v0, rng=rng, noise=noise, **kw)
        trs.append(from_arrays(t, z, mass=M, g=G, units="SI", label=f"v0={v0:.2f}"))
    return TrajectorySet(trs)


f_lin = lambda z: F0 + K * z  # noqa: E731
h_const = lambda z: B + 0.0 * z  # noqa: E731
h_transient = lambda z: B * (1 - 0.6 * np.exp(-z / 0.02))  # noqa: E731  h(0) = 0.4 b, 2 cm


@pytest.fixture(scope="module")
def linear_set():
    return prepare(make_set(f_lin, h_const, seed=11), SG20)


@pytest.fixture(scope="module")
def transient_set():
    return prepare(make_set(f_lin, h_transient, seed=12), SG20)


def check(res, tol, pull=4.0):
    """Relative errors within ``tol`` = (f0, k, b) and pulls below ``pull``."""
    for name, truth, t in zip(("f0", "k", "b"), (F0, K, B), tol):
        val, err = getattr(res, name), getattr(res, name + "_err")
        assert abs(val / truth - 1) < t, f"{res.method} {name} = {val:.4g} vs {truth} (tol {t})"
        assert err > 0 and abs(val - truth) < pull * err, f"{res.method} {name}: pull too large"


# ---------------------------------------------------------------------------------------------
def test_noise_free_pipeline_has_no_bias():
    # exact data: what remains is smoothing / binning bias; 20 ms SG gave < 0.3 % in the study
    ps = prepare(make_set(f_lin, h_const, v0s=np.linspace(1, 6, 6), noise=0.0), SG20)
    for res in (fit_acceleration(ps, n_boot=20), fit_energy(ps, n_boot=20), fit_global(ps)):
        for name, truth in (("f0", F0), ("k", K), ("b", B)):
            assert getattr(res, name) == pytest.approx(truth, rel=5e-3), (res.method, name)


def test_acceleration_method_recovers_law(linear_set):
    res = fit_acceleration(linear_set, n_boot=100)
    check(res, tol=(0.30, 0.15, 0.07))  # study: max errors 19 %, 10 %, 4.8 %
    # per-bin h(z) is flat within its scatter: mean of the bins within 5 % of b
    ok = np.isfinite(res.h)
    assert np.mean(res.h[ok]) == pytest.approx(B, rel=0.05)
    assert set(res.points.columns) >= {"v2", "a", "bin"}


def test_energy_method_recovers_law(linear_set):
    res = fit_energy(linear_set, n_boot=100)
    check(res, tol=(0.15, 0.11, 0.025))  # study: max errors 9.4 %, 7.2 %, 1.4 %
    assert res.reference == "K0 (impact)"
    # S(z) = exp(-2 b z / m) for constant h (docs/theory.md 1.2 item 4). Smoothed v scatters by
    # ~0.02 m/s (2-4 % in K of the slow drops); seen over two seeds: < 3 % where >= 5
    # trajectories reach, < 5.5 % at the ends (3 trajectories)
    dev = np.abs(res.S / np.exp(-2 * B * res.z / M) - 1)
    assert np.all(dev[res.n >= 5] < 0.035) and np.all(dev < 0.07)


def test_global_fit_recovers_law(linear_set):
    res = fit_global(linear_set)
    check(res, tol=(0.02, 0.02, 0.015))  # study: max errors 0.7 %, 0.4 %, 0.8 %
    assert res.tau_int > 1  # smoothed residuals are correlated; errors are inflated for it


def test_surface_transient_fits_below_it(transient_set):
    fr = (0.08, None)  # 4 transient lengths: h within 2 % of b there
    check(fit_acceleration(transient_set, fit_range=fr, n_boot=100), tol=(0.35, 0.20, 0.10))
    check(fit_energy(transient_set, fit_range=fr, n_boot=100), tol=(0.45, 0.25, 0.05))
    check(fit_global(transient_set, z_range=fr), tol=(0.03, 0.03, 0.03))
    # study over 8 seeds: max errors A 20/12/7.3 %, E 29/17/3.4 %, G 1.9/1.8/1.7 %


def test_profiles_resolve_the_transient_without_noise():
    # noise-free drops, 2 ms SG window, 5 mm derivative window: the local h(z) follows the 2 cm
    # transient (0.2 -> 0.47 kg/m). With 0.5 mm noise a 1 cm local h scatters by > 0.5 kg/m, so
    # the transient can then only be fitted around (test above), not resolved.
    ps = prepare(make_set(f_lin, h_transient, v0s=np.linspace(1, 6, 6), noise=0.0),
                 Smoothing(window=0.002))
    en = fit_energy(ps, n_boot=10, deriv_window=0.005)
    sel = (en.z > 0.003) & (en.z < 0.05)
    np.testing.assert_allclose(en.h[sel], h_transient(en.z[sel]), atol=0.005)  # seen: 0.0015
    np.testing.assert_allclose(en.f[sel], f_lin(en.z[sel]), atol=0.1)  # seen: 0.035 N
    acc = fit_acceleration(ps, bins=np.linspace(0.0, 0.05, 11), n_boot=10)
    np.testing.assert_allclose(acc.h, h_transient(acc.z), atol=0.01)  # bin average vs centre
    np.testing.assert_allclose(acc.f, f_lin(acc.z), atol=0.05)


def test_lowpass_133hz_smoothing():
    ps = prepare(make_set(f_lin, h_const, seed=13), Smoothing(method="lowpass"))
    assert ps.smoothing["cutoff"] == 133.0  # the paper's value is the SI default
    check(fit_energy(ps, n_boot=100), tol=(0.15, 0.11, 0.045))  # study: 8.9 %, 7.3 %, 2.9 %
    check(fit_global(ps), tol=(0.02, 0.015, 0.02))  # study: 1.1 %, 0.7 %, 1.3 %


def test_stop_depth_fit_relation_to_f0_and_b():
    # k = 0: z_stop = (m/2b) ln(1 + (2b/m) K0/(f0 - m g)) exactly, so a = m/2b, a b' = 1/(f0 - mg)
    S = make_set(lambda z: F0 + 0 * z, h_const, v0s=np.linspace(1, 6, 8), seed=14)
    res = fit_stop_depth(S, smoothing=SG20)
    A = F0 - M * G
    assert res.a == pytest.approx(M / (2 * B), rel=0.015)  # study: 0.7 %
    assert res.a * res.b_prime == pytest.approx(1 / A, rel=0.06)  # study: 3.9 %
    assert abs(res.c) < 0.008  # study: 5 mm
    assert res.h_eff == pytest.approx(B, rel=0.015)
    assert res.f0_eff == pytest.approx(F0, rel=0.02)  # study: 1.1 %
    fig = res.plot()
    assert fig.axes[0].get_xlabel() == "K0 [J]"


def test_only_descending_part_is_used():
    # a rebound after the stop (ODE continued, f pushes back) must not enter the fits
    t, z, ts, zs = synth(M, f_lin, h_const, G, 4.0, rng=np.random.default_rng(5), rebound=True,
                         t_post=0.08)
    assert z[-1] < zs - 0.01  # the record really rebounds by more than 1 cm
    d = descent(from_arrays(t, z, mass=M, g=G), SG20)
    assert np.all(d.v > 0) and d.t[-1] <= ts + 1e-3
    assert d.z_stop == pytest.approx(zs, abs=1e-3)  # 2 noise sigmas
    assert d.v0 == pytest.approx(4.0, abs=0.02)  # free-fall fit of 200 samples: sigma ~ 6 mm/s


def test_csv_loading_with_column_map_and_units(tmp_path, linear_set):
    import pandas as pd

    t, z, _, _ = synth(M, f_lin, h_const, G, 3.0, rng=np.random.default_rng(3))
    p = tmp_path / "drop.csv"
    pd.DataFrame({"time_ms": t * 1e3, "height_mm": -z * 1e3}).to_csv(p, index=False)
    tr = load_csv(p, mass=M, g=G, columns={"t": "time_ms", "z": "height_mm"}, t_scale=1e-3,
                  z_scale=-1e-3)
    np.testing.assert_allclose(tr.z, z, atol=1e-12)
    np.testing.assert_allclose(tr.t, t, atol=1e-12)
    # DEM-unit CSV like the engine's NAME.csv (t, z, vz, az columns): measured v, a are used
    q = tmp_path / "run.csv"
    v = np.gradient(z, t)
    pd.DataFrame({"t": t, "z": z, "vz": v, "az": np.gradient(v, t), "x": 0 * t}).to_csv(q, index=False)
    trd = load_csv(q, mass=M, g=G, units="DEM")
    assert trd.v is not None and trd.a is not None and trd.units == "DEM"
    with pytest.raises(InputError, match="mass and g"):
        load_csv(q, mass=None, g=None)
    with pytest.raises(InputError, match="column"):
        load_csv(p, mass=M, g=G)  # no t/z columns under the default names


def test_sweep_folder_with_run_files(tmp_path, monkeypatch):
    # stand-in for granimpact.io.runfile (the engine is not needed to test the loader)
    import sys
    import types

    import pandas as pd

    series = {}
    for i, v0 in enumerate((0.3, 0.5, 0.8, 1.0)):
        tt = np.linspace(-0.2, 200, 2003)  # 2 samples before contact, like the engine
        zz = np.where(tt < 0, v0 * tt, v0 * 40 * (1 - np.exp(-np.maximum(tt, 0) / 40)))
        sub = tmp_path / f"v{i}"
        sub.mkdir()
        (sub / "run.h5").write_bytes(b"")
        pd.DataFrame({"t": tt, "z": zz}).to_csv(sub / "run.csv", index=False)  # skipped: has .h5
        series[str(sub / "run.h5")] = pd.DataFrame({"t": tt, "z": zz, "vz": np.gradient(zz, tt),
                                                    "az": 0 * tt})

    def load_run(path):
        return types.SimpleNamespace(series=series[str(path)], intruder_mass=50.0, g=1.2e-3,
                                     config={}, summary={})

    fake = types.ModuleType("granimpact.io.runfile")
    fake.load_run = load_run
    monkeypatch.setitem(sys.modules, "granimpact.io.runfile", fake)
    (tmp_path / "v0" / "run.checkpoint.h5").write_bytes(b"")  # left by a blown-up run: skipped
    ts = load_trajectories([tmp_path])
    assert len(ts) == 4 and ts.units == "DEM" and ts.mass == 50.0
    assert [tr.label for tr in ts] == ["v0/run", "v1/run", "v2/run", "v3/run"]
    assert ts[0].v is not None
    d = descent(ts[1], Smoothing(window=5.0))
    assert d.v0_source == "measured v at impact" and d.v0 == pytest.approx(0.5, rel=1e-3)


def test_bad_input_errors():
    t = np.linspace(0, 0.1, 200)
    z = 2.0 * t
    with pytest.raises(InputError, match="too few points"):
        from_arrays(t[:5], z[:5], mass=M, g=G)
    tb = t.copy()
    tb[50] = tb[49]
    with pytest.raises(InputError, match="strictly increasing"):
        from_arrays(tb, z, mass=M, g=G)
    zb = z.copy()
    zb[7] = np.nan
    with pytest.raises(InputError, match="NaN"):
        from_arrays(t, zb, mass=M, g=G)
    with pytest.raises(InputError, match="mixed intruder masses"):
        TrajectorySet([from_arrays(t, z, mass=M, g=G), from_arrays(t, z, mass=2 * M, g=G)])
    with pytest.raises(InputError, match="units"):
        from_arrays(t, z, mass=M, g=G, units="furlongs")
    # depth ranges that do not overlap: records that start well inside the bed
    trs = []
    for i, z0 in enumerate((0.0, 0.0, 0.0, 0.5, 0.5, 0.5)):
        tt, zz, _, _ = synth(M, f_lin, h_const, G, 3.0 - 0.2 * i, rng=None, t_pre=0)
        trs.append(from_arrays(tt, zz + z0 * (tt > -1), mass=M, g=G, label=f"r{i}"))
    with pytest.raises(InputError, match="do not overlap"):
        fit_all(TrajectorySet(trs), smoothing=SG20, n_boot=10)
    # too few trajectories for a per-depth regression
    with pytest.raises(InputError, match="at least 3 trajectories"):
        fit_energy(TrajectorySet(trs[:2]), smoothing=SG20)


def test_results_plots_tables_and_save(tmp_path, linear_set):
    from matplotlib.figure import Figure

    res = fit_all(linear_set, n_boot=30)
    assert not res.skipped
    figs = [res.acceleration.plot("a_vs_v2", depths=[0.05, 0.1]), res.acceleration.plot("fh"),
            res.energy.plot("fh"), res.energy.plot("SQ"), res.global_.plot(),
            res.stop_depth.plot()]
    assert all(isinstance(f, Figure) for f in figs)
    assert figs[0].axes[0].get_xlabel() == "v^2 [m^2/s^2]"
    table = res.to_frame()
    assert list(table["method"])[:3] == ["acceleration", "energy", "global"]
    assert "f0 [N]" in table.columns and "b [kg/m]" in table.columns
    assert "h [kg/m]" in res.energy.to_frame().columns
    summary = res.summary
    assert summary["units"] == "SI" and summary["unit_labels"]["f"] == "N"
    files = res.save(tmp_path / "out")
    names = {p.name for p in files}
    assert {"poncelet_fit.csv", "a_vs_v2.png", "f_h_energy.png", "z_stop_vs_K0.png"} <= names
    assert all(p.exists() and p.stat().st_size > 0 for p in files)
    # the fitted law predicts the stopping depths of the data to 2 mm
    law = res.global_.law()
    for d in linear_set.descents:
        assert law.z_stop(d.v0) == pytest.approx(d.z_stop, abs=2e-3)


def test_dem_units_are_labelled():
    t, z, _, _ = synth(M, f_lin, h_const, G, 3.0, rng=None)
    tr = Trajectory(t=t, z=z, mass=M, g=G, units="DEM", label="x")
    ps = prepare(TrajectorySet([tr] * 4), SG20)
    res = fit_global(ps)
    assert res.units == "DEM" and res.to_frame()["unit"].tolist() == ["m d/tau_c^2", "m/tau_c^2", "m/d"]
    assert math.isfinite(res.b)
