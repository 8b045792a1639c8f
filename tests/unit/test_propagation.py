"""Force-propagation theory (docs/theory.md 1.5, 1.7): C(alpha), t_c, v_f, M', material -> DEM.

Expected values come from docs/theory.md's printed numbers, from closed forms, or from direct
integration of the collision ODE with scipy's solve_ivp (independent of the code's Gamma-function
formula).
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from granimpact.errors import InputError
from granimpact.models import propagation as prop

# ODE tolerance: DOP853 with rtol 1e-11 reproduces the exact linear time pi sqrt(mu/K) to
# ~1e-12 relative; comparing at 1e-7 leaves a wide margin for the stiffer alpha > 1 cases.
ODE_RTOL = 1e-7


def ode_collision_time(K, alpha, mu, v):
    """Duration of mu x'' = -K x^alpha, x(0) = 0, x'(0) = v, until x returns to 0."""
    x_m = ((alpha + 1) * mu * v**2 / (2 * K)) ** (1 / (alpha + 1))

    def rhs(t, y):
        return [y[1], -K * max(y[0], 0.0) ** alpha / mu]

    def back(t, y):
        return y[0]

    back.terminal, back.direction = True, -1
    t_scale = x_m / v
    sol = solve_ivp(rhs, [0, 50 * t_scale], [0.0, v], events=back, rtol=1e-11,
                    atol=1e-13 * x_m, method="DOP853", first_step=1e-6 * t_scale)
    # the event at t = 0 is excluded by direction=-1 (x' > 0 there)
    return float(sol.t_events[0][0])


def test_C_linear_is_exact():
    # docs/theory.md: C(1) = pi^(3/2)/(2 sqrt 2), the linear spring t_c = pi sqrt(mu/K)
    assert prop.C(1.0) == pytest.approx(math.pi**1.5 / (2 * math.sqrt(2)), rel=1e-14)


@pytest.mark.parametrize(
    "alpha, convention, expected",
    [(1.4, "a", 2.176), (1.5, "a", 2.214), (1.4, "b", 2.905), (1.4, "c", 3.260), (1.4, "d", 4.352)],
)
def test_C_table_of_theory_doc(alpha, convention, expected):
    # docs/theory.md prints 4 significant figures: half a unit of the last digit is 5e-4
    assert prop.C(alpha, convention) == pytest.approx(expected, abs=5e-4)


SI = dict(E=23e6, rho=1200.0, d=6e-3, w=3e-3)


@pytest.mark.parametrize("alpha", [1.0, 1.4, 1.5, 2.0])
@pytest.mark.parametrize("convention", ["a", "b", "c", "d"])
def test_C_against_direct_integration(alpha, convention):
    # Physical definitions of the conventions (docs/theory.md 1.5): two disks of mass m_g with
    # f = K delta^alpha, K = E* w d^(1-alpha); (b) effective mass m_g; (c) K_eff = K / 2^alpha.
    m_g = SI["rho"] * math.pi * SI["d"] ** 2 * SI["w"] / 4
    K = SI["E"] * SI["w"] * SI["d"] ** (1 - alpha)
    mu = m_g if convention in "bd" else m_g / 2
    K_eff = K / 2**alpha if convention in "cd" else K
    v0 = 4.0
    t_ode = ode_collision_time(K_eff, alpha, mu, v0)
    vb = math.sqrt(SI["E"] / SI["rho"])
    C_ode = t_ode / (SI["d"] * v0 ** ((1 - alpha) / (1 + alpha)) * vb ** (-2 / (alpha + 1)))
    assert prop.C(alpha, convention) == pytest.approx(C_ode, rel=ODE_RTOL)
    assert prop.t_c(alpha, v0, vb, SI["d"], convention) == pytest.approx(t_ode, rel=ODE_RTOL)


@pytest.mark.parametrize("alpha", [1.0, 1.4, 1.5, 2.5])
def test_collision_time_against_ode(alpha):
    for k, mu, v in [(4.93, 0.5, 0.3), (120.0, 0.99, 1.7), (1e4, 50.0, 0.05)]:
        assert prop.collision_time(k, alpha, mu, v) == pytest.approx(
            ode_collision_time(k, alpha, mu, v), rel=ODE_RTOL
        )


def test_collision_time_vectorised_and_linear_dem_unit():
    # docs/theory.md 1.7: k = pi^2/2 and two mean grains (mu = 1/2) collide for exactly tau_c = 1
    v = np.array([0.05, 0.7, 1.0])
    np.testing.assert_allclose(prop.collision_time(math.pi**2 / 2, 1.0, 0.5, v), 1.0, rtol=1e-14)


def test_front_speed_exponent_and_scaling():
    assert prop.front_speed_exponent(1.4) == pytest.approx(1 / 6, rel=1e-14)  # docs/theory.md
    assert prop.front_speed_exponent(1.0) == 0.0
    # v_f / v_b ~ (v0/v_b)^(1/6): doubling v0 at fixed v_b multiplies v_f by 2^(1/6)
    vb = 100.0
    r = prop.front_speed_scaling(1.4, 2.0, vb) / prop.front_speed_scaling(1.4, 1.0, vb)
    assert r == pytest.approx(2 ** (1 / 6), rel=1e-12)


def test_m_prime_matches_paper_materials_with_convention_d():
    # docs/theory.md 1.5: convention (d) with rho = 1.2 g/cm^3 (assumed) reproduces
    # M' = 0.087 / 0.27 / 0.64 for the paper's E* = 360 / 23 / 3 MPa at v0 = 5 m/s.
    # Tolerance: half a unit of the last printed digit.
    for E, expected, tol in [(360e6, 0.087, 5e-4), (23e6, 0.27, 5e-3), (3e6, 0.64, 5e-3)]:
        vb = prop.v_b(E, 1200.0)
        mp = prop.m_prime_material(1.4, 5.0, vb, "d")
        assert mp == pytest.approx(expected, abs=tol)
        # the two routes to M' agree (M' = v0 t_c / d)
        d = 6e-3
        assert prop.m_prime(5.0, prop.t_c(1.4, 5.0, vb, d, "d"), d) == pytest.approx(mp, rel=1e-12)


def test_front_speed_hard_material_near_300_m_s():
    # docs/theory.md 1.5: v_f ~= 5.3 v0 / M'; the paper quotes "roughly 300 m/s" for the hard disks
    vb = prop.v_b(360e6, 1200.0)
    d = 4.3e-3
    vf = prop.front_speed_scaling(1.4, 5.0, vb, d, "d")
    assert vf == pytest.approx(5.3 * 5.0 / prop.m_prime_material(1.4, 5.0, vb, "d"), rel=1e-12)
    assert 250 < vf < 350  # "roughly 300 m/s"; docs/theory.md gets 265-305 depending on M' rounding


def test_material_to_dem_linear_reduces_to_pi2_over_2():
    # alpha = 1: f = E* w delta. With E* = k_n m g/(d w) the dimensional stiffness is the
    # paper's k = k_n m g / d, which is pi^2/2 in DEM units (docs/theory.md 1.7).
    d, w, rho, k_n, g = 4e-3, 3.2e-3, 1200.0, 4000.0, 9.81
    m = rho * math.pi * d**2 * w / 4
    E = k_n * m * g / (d * w)
    dem = prop.material_to_dem(E, rho, d, w, 1.0, k_n=k_n, g=g)
    assert dem.stiffness == pytest.approx(math.pi**2 / 2, rel=1e-12)
    assert dem.gravity == pytest.approx(math.pi**2 / (2 * k_n), rel=1e-14)
    assert dem.units.tau_c == pytest.approx(math.pi * math.sqrt(d / (2 * g * k_n)), rel=1e-14)


@pytest.mark.parametrize("alpha", [1.0, 1.4, 1.5])
def test_material_to_dem_collision_time_matches_si(alpha):
    # The same collision, integrated in SI and in DEM units, must last the same physical time.
    E, rho, d, w, v0 = 23e6, 1150.0, 6e-3, 3e-3, 4.0
    dem = prop.material_to_dem(E, rho, d, w, alpha)
    m_g = rho * math.pi * d**2 * w / 4
    t_si = ode_collision_time(E * w * d ** (1 - alpha), alpha, m_g / 2, v0)
    u = dem.units
    t_dem = ode_collision_time(dem.stiffness, alpha, 0.5, v0 / u.velocity)
    assert t_dem * u.tau_c == pytest.approx(t_si, rel=ODE_RTOL)
    # and the DEM sound speed is sqrt(E*/rho) in d/tau_c
    assert dem.v_b == pytest.approx(math.sqrt(E / rho) / u.velocity, rel=1e-12)
    assert dem.t_c(v0 / u.velocity) == pytest.approx(t_dem, rel=ODE_RTOL)
    # inverse conversion
    assert prop.dem_to_material(dem.stiffness, rho, d, w, alpha) == pytest.approx(E, rel=1e-12)


@pytest.mark.parametrize("alpha", [1.0, 1.4, 1.5])
@pytest.mark.parametrize("target", [0.05, 0.4, 1.2])
def test_stiffness_for_m_prime(alpha, target):
    v0 = 0.7
    k = prop.stiffness_for_m_prime(target, v0, alpha)
    # independent check: M' = v0 t_c / d with t_c the ODE duration of two mean DEM grains
    assert v0 * ode_collision_time(k, alpha, 0.5, v0) == pytest.approx(target, rel=ODE_RTOL)
    assert prop.m_prime_dem(k, alpha, v0) == pytest.approx(target, rel=1e-12)


def test_linear_dem_speed_equals_m_prime():
    # docs/theory.md 1.7: for the linear law with k = pi^2/2, M' equals the DEM speed
    for v0 in (0.05, 0.7, 1.0):
        assert prop.stiffness_for_m_prime(v0, v0, 1.0) == pytest.approx(math.pi**2 / 2, rel=1e-12)


@pytest.mark.parametrize(
    "call",
    [
        lambda: prop.C(1.4, "x"),
        lambda: prop.C(-1.0),
        lambda: prop.t_c(1.4, -1.0, 100.0, 1.0),
        lambda: prop.v_b(0.0, 1000.0),
        lambda: prop.collision_time(1.0, 1.4, 0.5, 0.0),
        lambda: prop.material_to_dem(1e6, 1000.0, 4e-3, -1.0, 1.4),
        lambda: prop.front_speed_scaling(1.4, 1.0, 1.0, prefactor=0.0),
    ],
)
def test_bad_input_raises_input_error(call):
    with pytest.raises(InputError):
        call()


def test_infer_convention_against_hand_values():
    """The paper's M' at v0 = 5 m/s from its E* (rho = 1200 kg/m^3 assumed), by hand:
    v_b = sqrt(E*/rho) = 547.72 (hard, 360 MPa), 138.44 (medium, 23 MPa), 50.00 m/s (soft,
    3 MPa); (v0/v_b)^(5/6) = 0.019968, 0.062817, 0.146780; the C each quoted M' (0.1, 0.3,
    0.6) needs is M'/(v0/v_b)^(5/6) = 5.0080, 4.7758, 4.0877, geometric mean 4.6068, nearest
    to C_d(1.4) = 2 C_a = 4.3519 (ln ratio 0.057; C_c = 3.260 is 0.35 away)."""
    from granimpact.models.propagation import infer_convention

    r = infer_convention()
    assert r.v_b["soft"] == pytest.approx(50.0, rel=1e-12)
    assert r.v_b["hard"] == pytest.approx(547.72, rel=1e-4)
    # hand values carry 5 digits
    assert r.c_fit["hard"] == pytest.approx(5.0080, rel=2e-4)
    assert r.c_fit["medium"] == pytest.approx(4.7758, rel=2e-4)
    assert r.c_fit["soft"] == pytest.approx(4.0877, rel=2e-4)
    assert r.c_best == pytest.approx(4.6068, rel=2e-4)
    assert r.convention == "d"
    assert r.m_prime["d"]["soft"] == pytest.approx(4.3519 * 0.146780, rel=2e-4)  # 0.639
    # C_fit ~ rho^(-1/2.4): d stays the nearest over the plausible densities 1.1-1.3 g/cm^3
    for rho in (1100.0, 1300.0):
        assert infer_convention(density=rho).convention == "d"
    # the density at which d is exact: 1200 (4.6068/4.3519)^2.4 = 1375.7 kg/m^3
    assert r.density_exact == pytest.approx(1375.7, rel=5e-4)
    # data that need convention a are recognised as such
    from granimpact.models.propagation import C, PAPER_MATERIALS, v_b
    mats = {m: {"E_star": d["E_star"], "m_prime": C(1.4, "a") * (5.0 / v_b(d["E_star"], 1200.0))
                ** (2 / 2.4)} for m, d in PAPER_MATERIALS.items()}
    assert infer_convention(mats).convention == "a"
    with pytest.raises(InputError):
        infer_convention({})
