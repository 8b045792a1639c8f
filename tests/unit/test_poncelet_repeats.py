"""Fits across speeds with drops repeated at each speed (as the DEM studies do: several drop
positions per speed). The deepest depths are reached only by the fastest drops, all of one
speed: there a regression across speeds has no leverage, and the energy and a-v^2 methods must
leave those depths out instead of fitting noise.

The synthetic drops are generated here with solve_ivp (DOP853, rtol 1e-11) of
m z'' = m g - (f0 + k z) - b v|v|, sampled at 10 kHz with 0.2 mm tracking noise: m = 0.2 kg,
f0 = 2.65 N, k = 30 N/m, b = 0.5 kg/m, four speeds 1.5..6 m/s, three drops each.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from granimpact.analysis.poncelet_fit import (Smoothing, TrajectorySet, fit_acceleration,
                                              fit_energy, fit_global, from_arrays, prepare)
from granimpact.analysis.poncelet_fit._common import speed_levels

M, F0, K, B, G = 0.2, 2.65, 30.0, 0.5, 9.81


def drop(v0, rng, fs=1e4, noise=2e-4):
    def rhs(t, y):
        z, v = y
        return [v, G - (F0 + K * z) / M - B / M * v * abs(v)] if z >= 0 else [v, G]

    stop = lambda t, y: y[1]  # noqa: E731
    stop.terminal, stop.direction = True, -1
    sol = solve_ivp(rhs, (0, 10), [0.0, v0], method="DOP853", rtol=1e-11, atol=1e-13,
                    events=stop, dense_output=True)
    ts = sol.t_events[0][0]
    t = np.arange(-0.01, ts + 0.01, 1.0 / fs)
    z = np.where(t < 0, v0 * t + 0.5 * G * t**2, sol.y_events[0][0][0])
    inside = (t >= 0) & (t <= ts)
    z[inside] = sol.sol(t[inside])[0]
    return t, z + rng.normal(0.0, noise, t.size)


@pytest.fixture(scope="module")
def repeated():
    rng = np.random.default_rng(5)
    trs = [from_arrays(*drop(v0, rng), mass=M, g=G, units="SI", label=f"v0={v0}_{k}")
           for v0 in (1.5, 3.0, 4.5, 6.0) for k in range(3)]
    return prepare(TrajectorySet(trs), Smoothing(method="savgol", window=0.02))


def test_speed_levels():
    assert speed_levels([1.0, 1.01, 0.99, 2.0, 2.02, 3.0]) == 3
    assert speed_levels([1.0, 1.0, 1.0]) == 1
    assert speed_levels([1.0, 1.06]) == 2  # 6 % apart: two speeds at the 5 % tolerance
    assert speed_levels([np.nan, 2.0]) == 1 and speed_levels([]) == 0


def test_energy_method_with_repeated_speeds(repeated):
    # before the depths of one speed were left out, b came out near 0 or negative here
    e = fit_energy(repeated, n_boot=100)
    assert e.b == pytest.approx(B, rel=0.05)  # noise-free pipeline error ~1 %, noise ~2 %
    assert abs(e.b - B) < 4 * e.b_err
    # the fitted range stops where fewer than two speeds are left (the 6 m/s drops alone)
    deepest_second = max(d.z[-1] for d in repeated.descents if d.v0 < 5)
    assert e.fit_range[1] <= deepest_second + 1e-9


def test_acceleration_bins_need_two_speeds(repeated):
    a = fit_acceleration(repeated, bins=16, n_boot=50)
    deepest_second = max(d.z[-1] for d in repeated.descents if d.v0 < 5)
    assert np.all(np.isnan(a.h[a.z_edges[:-1] > deepest_second]))
    assert a.b == pytest.approx(B, rel=0.08)


def test_methods_agree_on_repeated_speeds(repeated):
    g = fit_global(repeated)
    e = fit_energy(repeated, n_boot=100)
    a = fit_acceleration(repeated, n_boot=100)
    for r in (e, a):
        assert abs(r.b - g.b) < 2 * np.hypot(r.b_err, g.b_err), (r.method, r.b, g.b)
