"""Forward Poncelet model against independent computations.

References: direct ODE integration with scipy's solve_ivp (DOP853, rtol 1e-12, atol 1e-14, so
errors ~1e-10 relative, far below the 1e-6 asked of the closed forms), closed forms written out
here from docs/docs/theory.md section 1.2, and brentq root finding.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from granimpact.errors import InputError
from granimpact.models.poncelet import (
    K_linear,
    PonceletLaw,
    t_linear,
    t_stop_linear,
    z_stop_lambert,
    z_stop_linear,
)

G = 9.81
G_DEM = math.pi**2 / (2 * 4000.0)  # DEM gravity for k_n = 4000, in d/tau_c^2

# (m, f0, k, b, g, v0 values): SI cases plus one in DEM units (lengths d, mass m, time tau_c)
CASES = [
    pytest.param(0.2, 2.65, 30.0, 0.5, G, [0.3, 1.0, 3.0, 6.0], id="f0=1.35mg,k,b"),
    pytest.param(0.219, 0.0, 200.0, 0.3, G, [0.5, 4.0, 16.0], id="docs/theory.md-item6"),
    pytest.param(0.2, 1.0, 30.0, 0.5, G, [0.0, 0.2, 2.0], id="f0<mg-sinks-first"),
    pytest.param(1.0, 20.0, 0.0, 2.0, G, [0.5, 3.0, 10.0], id="k=0"),
    pytest.param(0.5, 8.0, 0.0, 0.0, G, [0.5, 3.0], id="b=0,k=0"),
    pytest.param(0.5, 2.0, 50.0, 0.0, G, [0.0, 0.5, 3.0], id="b=0,k>0"),
    pytest.param(0.2, 2.65, 1e-6, 0.5, G, [1.0, 6.0], id="k->0"),
    pytest.param(0.2, 2.65, 30.0, 1e-7, G, [1.0, 6.0], id="b->0"),
    pytest.param(100.0, 0.1666, 0.02, 5.0, G_DEM, [0.1, 0.5, 1.0], id="DEM-units"),
]


def ode_stop(m, f, h, g, v0):
    """Independent (z_stop, t_stop): integrate m z'' = m g - f - h v|v| until v = 0."""
    if v0 == 0 and f(0.0) >= m * g:
        return 0.0, 0.0

    def rhs(t, y):
        return [y[1], g - f(y[0]) / m - h(y[0]) * y[1] * abs(y[1]) / m]

    def stop(t, y):
        return y[1]

    stop.terminal, stop.direction = True, -1
    sol = solve_ivp(rhs, (0, 1e4), [0.0, v0], method="DOP853", rtol=1e-12, atol=1e-14,
                    events=stop)
    assert sol.status == 1, "reference ODE did not stop"
    return sol.y_events[0][0][0], sol.t_events[0][0]


def ode_time_to(m, f, h, g, v0, z_target, max_step=np.inf):
    """Independent t(z): the time the ODE solution first reaches z_target."""

    def rhs(t, y):
        return [y[1], g - f(y[0]) / m - h(y[0]) * y[1] * abs(y[1]) / m]

    def reach(t, y):
        return y[0] - z_target

    reach.terminal, reach.direction = True, 1
    sol = solve_ivp(rhs, (0, 1e4), [0.0, v0], method="DOP853", rtol=1e-12, atol=1e-14,
                    events=reach, max_step=max_step)
    return sol.t_events[0][0]


def ode_K(m, f, h, g, K0, z_eval):
    """Independent K(z) from the K-equation dK/dz = m g - f - (2h/m) K."""
    sol = solve_ivp(lambda z, K: [m * g - f(z) - 2 * h(z) / m * K[0]], (0, z_eval[-1]), [K0],
                    method="DOP853", rtol=1e-12, atol=1e-14, t_eval=z_eval)
    return sol.y[0]


@pytest.mark.parametrize("m,f0,k,b,g,v0s", CASES)
def test_closed_forms_match_ode(m, f0, k, b, g, v0s):
    f = lambda z: f0 + k * z  # noqa: E731
    h = lambda z: b  # noqa: E731
    zs = np.atleast_1d(z_stop_linear(m, f0, k, b, v0s, g=g))
    ts = np.atleast_1d(t_stop_linear(m, f0, k, b, v0s, g=g))
    for i, v0 in enumerate(v0s):
        z_ref, t_ref = ode_stop(m, f, h, g, v0)
        # 1e-6 relative, the requirement; the reference is good to ~1e-10
        assert zs[i] == pytest.approx(z_ref, rel=1e-6, abs=1e-12)
        assert ts[i] == pytest.approx(t_ref, rel=1e-6, abs=1e-12)
        if z_ref == 0:
            continue
        zq = z_ref * np.array([0.1, 0.3, 0.7, 0.95])
        K_ref = ode_K(m, f, h, g, 0.5 * m * v0**2, zq)
        scale = max(0.5 * m * v0**2, np.max(K_ref))  # K -> 0 at z_stop: compare to its scale
        np.testing.assert_allclose(K_linear(m, f0, k, b, v0, zq, g=g), K_ref, rtol=0,
                                   atol=1e-6 * scale)
        for zz in zq[[0, 2, 3]]:  # max_step: polynomial solutions (b = k = 0) get huge steps
            assert t_linear(m, f0, k, b, v0, zz, g=g) == pytest.approx(
                ode_time_to(m, f, h, g, v0, zz, max_step=t_ref / 50), rel=1e-6)


def paper_K(m, f0, k, b, g, K0, z):
    """K(z) exactly as printed in the paper (Eq. k-z-simp), for b > 0."""
    c2 = 2 * b / m
    c1 = ((m * g - f0) * c2 + k) / c2**2
    c3 = k / c2
    return (K0 - c1) * np.exp(-c2 * z) + c1 - c3 * z, c1


@pytest.mark.parametrize("m,f0,k,b,v0", [
    (0.2, 2.65, 30.0, 0.5, 6.0),   # K0 > c1: positive Lambert argument
    (0.2, 2.65, 30.0, 0.5, 3.0),   # K0 < c1 with f0 > m g
    (0.2, 1.0, 30.0, 0.5, 0.2),    # K0 < c1: negative argument, concave K(z), two real roots
    (0.2, 1.0, 30.0, 0.5, 0.0),    # rest start with f0 < m g: sinks, then stops
    (0.219, 0.0, 200.0, 0.3, 16.0),
    (0.2, 2.65, 0.5, 0.5, 6.0),    # small k: large |c1/c3|
])
def test_lambert_branch_against_root_finding(m, f0, k, b, v0):
    K0 = 0.5 * m * v0**2
    K = lambda z: paper_K(m, f0, k, b, G, K0, z)[0]  # noqa: E731
    # bracket the first positive root: K decreases to -inf, scan outward from 0
    hi = 1e-3
    while K(hi) > 0:
        hi *= 1.5
    lo = 0.0 if K0 > 0 else 1e-12  # v0 = 0: K(0) = 0 is the trivial root, K > 0 just below
    z_root = brentq(K, lo, hi, xtol=1e-15, rtol=1e-14)
    # the raw Lambert form is well conditioned here: 1e-9 relative
    assert z_stop_lambert(m, f0, k, b, v0, g=G) == pytest.approx(z_root, rel=1e-9)
    assert z_stop_linear(m, f0, k, b, v0, g=G) == pytest.approx(z_root, rel=1e-12)


def test_lambert_argument_signs_covered():
    # the two parametrised branches above really have opposite signs of K0 - c1
    _, c1 = paper_K(0.2, 2.65, 30.0, 0.5, G, 0.0, 0.0)
    assert 0.5 * 0.2 * 6.0**2 > c1 > 0.5 * 0.2 * 3.0**2
    _, c1 = paper_K(0.2, 1.0, 30.0, 0.5, G, 0.0, 0.0)
    assert 0.5 * 0.2 * 0.2**2 < c1


def test_printed_z_stop_formula_has_a_sign_error():
    m, f0, k, b, v0 = 0.2, 2.65, 30.0, 0.5, 3.0
    K0 = 0.5 * m * v0**2
    zs = z_stop_linear(m, f0, k, b, v0, g=G)
    c = k * m / (2 * b)

    def rhs(sign):  # the implicit equation z = (m/2b) ln[...] with +/- k m/(2b)
        num = 2 * b / m * K0 + f0 + sign * c - m * G
        den = f0 + k * zs + sign * c - m * G
        return m / (2 * b) * math.log(num / den)

    assert rhs(-1) == pytest.approx(zs, rel=1e-10)  # corrected form (docs/theory.md 4.1) holds
    assert abs(rhs(+1) - zs) > 0.1 * zs  # the printed form does not


def test_k0_limits_closed_forms_and_trends():
    m, f0, b = 0.2, 2.65, 0.5
    A = f0 - m * G
    v0 = np.array([0.5, 1.0, 3.0, 6.0, 30.0])
    z_formula = m / (2 * b) * np.log(1 + b * v0**2 / A)  # docs/theory.md 1.2 item 6
    t_formula = m / np.sqrt(b * A) * np.arctan(v0 * np.sqrt(b / A))
    np.testing.assert_allclose(z_stop_linear(m, f0, 0.0, b, v0, g=G), z_formula, rtol=1e-13)
    np.testing.assert_allclose(t_stop_linear(m, f0, 0.0, b, v0, g=G), t_formula, rtol=1e-13)
    # k -> 0 is continuous (Lambert branch + polish at k = 1e-9): dz/dk ~ z^2 ~ 1, so 1e-8 abs
    np.testing.assert_allclose(z_stop_linear(m, f0, 1e-9, b, v0, g=G), z_formula, atol=1e-8)
    np.testing.assert_allclose(t_stop_linear(m, f0, 1e-9, b, v0, g=G), t_formula, atol=1e-8)
    # trend 5: t_stop rises monotonically and saturates at (pi/2) m / sqrt(b (f0 - m g))
    t_inf = 0.5 * math.pi * m / math.sqrt(b * A)
    ts = t_stop_linear(m, f0, 0.0, b, np.linspace(0.1, 200, 50), g=G)
    assert np.all(np.diff(ts) > 0) and ts[-1] < t_inf and ts[-1] > 0.99 * t_inf


def test_theory_doc_trend6_values():
    # docs/theory.md 3 item 6: m = 0.219 kg, b = 0.3 kg/m, k = 200 N/m, f0 = 0: 70.9 -> 47.4 ms
    ts = t_stop_linear(0.219, 0.0, 200.0, 0.3, [0.5, 16.0], g=G)
    np.testing.assert_allclose(ts * 1e3, [70.9, 47.4], atol=0.05)  # printed to 0.1 ms


def test_edge_cases_never_stop_and_rest():
    assert z_stop_linear(0.2, 1.0, 0.0, 0.5, 3.0, g=G) == math.inf  # f0 < m g, k = 0
    assert t_stop_linear(0.2, 1.0, 0.0, 0.5, 3.0, g=G) == math.inf
    assert z_stop_linear(0.2, 0.2 * G, 0.0, 0.5, 3.0, g=G) == math.inf  # f0 = m g: exp. decay
    assert z_stop_linear(0.2, 1.0, 0.0, 0.0, 3.0, g=G) == math.inf  # no drag, f0 < m g
    for k, b in [(0.0, 0.0), (30.0, 0.0), (0.0, 0.5), (30.0, 0.5)]:
        assert z_stop_linear(0.2, 2.65, k, b, 0.0, g=G) == 0.0  # f0 > m g holds it at rest
        assert t_stop_linear(0.2, 2.65, k, b, 0.0, g=G) == 0.0
    # b = 0 quadratic: K0 - (f0 - m g) z - k z^2/2 = 0, written out here
    m, f0, k, v0 = 0.5, 2.0, 50.0, 3.0
    A = f0 - m * G
    z_quad = (-A + math.sqrt(A * A + k * m * v0**2)) / k
    assert z_stop_linear(m, f0, k, 0.0, v0, g=G) == pytest.approx(z_quad, rel=1e-13)
    # terminal speed: k = 0, f0 < m g, t(z) -> z / v_t deep down
    m, f0, b = 0.2, 1.0, 0.5
    vt = math.sqrt((m * G - f0) / b)
    zz = 5.0
    t_ode = ode_time_to(m, lambda z: f0, lambda z: b, G, 3.0, zz)
    assert t_linear(m, f0, 0.0, b, 3.0, zz, g=G) == pytest.approx(t_ode, rel=1e-6)
    assert t_ode == pytest.approx(zz / vt, rel=0.05)
    # f0 = m g exactly: v = v0 exp(-b z/m), never stops
    t_ode = ode_time_to(m, lambda z: m * G, lambda z: b, G, 3.0, 1.0)
    assert t_linear(m, m * G, 0.0, b, 3.0, 1.0, g=G) == pytest.approx(t_ode, rel=1e-6)


def test_vectorised_shapes_and_scalars():
    v0 = np.linspace(0, 6, 7)
    assert isinstance(z_stop_linear(0.2, 2.65, 30, 0.5, 3.0), float)
    assert z_stop_linear(0.2, 2.65, 30, 0.5, v0).shape == (7,)
    assert t_stop_linear(0.2, 2.65, 30, 0.5, v0).shape == (7,)
    assert K_linear(0.2, 2.65, 30, 0.5, v0[:, None], np.linspace(0, 0.1, 5)).shape == (7, 5)
    law = PonceletLaw.linear(0.2, 2.65, 30, 0.5)
    assert np.asarray(law.K(np.linspace(0, 0.3, 4), 3.0)).shape == (4,)
    assert law.K(1.0, 3.0) == 0.0  # beyond z_stop the intruder is at rest


def test_general_law_callables_and_tables_match_closed_forms():
    m, f0, k, b = 0.2, 2.65, 30.0, 0.5
    v0 = np.array([0.0, 1.0, 3.0, 6.0])
    zt = np.linspace(0, 2.0, 11)
    law_c = PonceletLaw(m, f=lambda z: f0 + k * z, h=lambda z: b + 0 * z)
    law_t = PonceletLaw(m, f=(zt, f0 + k * zt), h=(zt, np.full_like(zt, b)))  # exact: linear
    law_s = PonceletLaw(m, f=lambda z: f0 + k * z, h=lambda z: b)  # a scalar-only callable h
    zs_ref = z_stop_linear(m, f0, k, b, v0)
    ts_ref = t_stop_linear(m, f0, k, b, v0)
    for law in (law_c, law_t, law_s):
        assert not law.is_linear
        # quadrature with rtol 1e-11 and 96-point Gauss-Legendre: agree to 1e-7
        np.testing.assert_allclose(law.z_stop(v0), zs_ref, rtol=1e-7, atol=1e-12)
        np.testing.assert_allclose(law.t_stop(v0), ts_ref, rtol=1e-7, atol=1e-12)
        zq = np.array([0.02, 0.1, 0.15])
        np.testing.assert_allclose(law.K(zq, 3.0), K_linear(m, f0, k, b, 3.0, zq), rtol=1e-7)
        np.testing.assert_allclose(law.t(zq, 3.0), t_linear(m, f0, k, b, 3.0, zq), rtol=1e-7)


def test_general_law_with_surface_transient_matches_ode():
    m, f0, k, b = 0.2, 2.65, 30.0, 0.5
    f = lambda z: f0 + k * z  # noqa: E731
    h = lambda z: b * (1 - 0.6 * np.exp(-z / 0.02))  # noqa: E731
    law = PonceletLaw(m, f=f, h=h)
    for v0 in (1.0, 4.0):
        z_ref, t_ref = ode_stop(m, f, h, G, v0)
        assert law.z_stop(v0) == pytest.approx(z_ref, rel=1e-6)
        assert law.t_stop(v0) == pytest.approx(t_ref, rel=1e-6)
        zq = z_ref * np.array([0.2, 0.6, 0.9])
        K_ref = ode_K(m, f, h, G, 0.5 * m * v0**2, zq)
        np.testing.assert_allclose(law.K(zq, v0), K_ref, atol=1e-6 * 0.5 * m * v0**2)
    # exact solution of the K-equation (docs/theory.md item 3) by independent nested quadrature
    from scipy.integrate import quad

    Gf = lambda z: 2 / m * quad(h, 0, z, epsabs=1e-14)[0]  # noqa: E731
    z1, K0 = 0.05, 0.9
    integral = quad(lambda zp: (m * G - f(zp)) * math.exp(Gf(zp)), 0, z1, epsabs=1e-14)[0]
    K_exact = math.exp(-Gf(z1)) * (K0 + integral)
    assert law.K(z1, math.sqrt(2 * K0 / m)) == pytest.approx(K_exact, rel=1e-8)


def test_never_stopping_general_law_returns_inf():
    law = PonceletLaw(0.2, f=lambda z: 1.0 + 0 * z, h=0.5, z_max=50.0)  # f < m g: terminal speed
    assert law.z_stop(2.0) == math.inf
    assert law.t_stop(2.0) == math.inf


def test_trajectory_rest_and_rebound_safe_continue():
    m, f0, k, b = 0.2, 2.65, 30.0, 0.5
    law = PonceletLaw.linear(m, f0, k, b)
    v0 = 3.0
    zs, ts = law.z_stop(v0), law.t_stop(v0)
    tr = law.trajectory(v0, t_max=2 * ts, n=2001)
    assert tr["z"][0] == 0 and tr.v[0] == v0
    after = tr.t > ts * 1.0001
    np.testing.assert_allclose(tr.z[after], zs, rtol=1e-8)  # at rest at z_stop
    assert np.all(tr.v[after] == 0) and np.all(tr.a[after] == 0)
    before = tr.t < ts
    np.testing.assert_allclose(tr.t[before][1:50],
                               [ode_time_to(m, lambda z: f0 + k * z, lambda z: b, G, v0, z)
                                for z in tr.z[before][1:50]], rtol=1e-7)
    # "continue": f(z_stop) > m g pushes it back up; with the drag -h v|v| the mechanical energy
    # E = K + U, U(z) = int_0^z (f - m g) dz', must never increase (dE/dt = -h |v|^3)
    tc = law.trajectory(v0, t_max=3 * ts, n=3001, after_stop="continue")
    assert tc.z[-1] < zs and np.min(tc.v) < 0  # it rebounds
    inside = tc.z >= 0
    U = (f0 - m * G) * tc.z + 0.5 * k * tc.z**2
    E = 0.5 * m * tc.v**2 + U
    assert np.all(np.diff(E[inside]) <= 1e-9 * E[0])
    # default t_max is t_stop; never-stopping laws need t_max
    assert law.trajectory(v0).t[-1] == pytest.approx(ts)
    with pytest.raises(InputError, match="t_max"):
        PonceletLaw.linear(m, 1.0, 0.0, b).trajectory(3.0)


def test_bad_parameters_raise_input_error():
    with pytest.raises(InputError, match="m"):
        z_stop_linear(-1.0, 1, 1, 1, 1.0)
    with pytest.raises(InputError, match="b"):
        PonceletLaw.linear(0.2, 1.0, 0.0, -0.5)
    with pytest.raises(InputError, match="k"):
        z_stop_linear(0.2, 1.0, -3.0, 0.5, 1.0)
    with pytest.raises(InputError, match="v0"):
        z_stop_linear(0.2, 1.0, 3.0, 0.5, [1.0, np.nan])
    with pytest.raises(InputError, match="increasing"):
        PonceletLaw(0.2, f=([0, 1, 0.5], [1, 2, 3]), h=0.5)
    with pytest.raises(InputError, match="h"):
        PonceletLaw(0.2, f=1.0, h=-1.0)
