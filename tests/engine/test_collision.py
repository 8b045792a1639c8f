"""Binary collisions simulated by the engine against the analytic contact laws.

Sources of error, all first order in dt unless stated: the damping force uses the half-kicked
velocity (it lags the true velocity by ~dt/2, which rescales gamma by ~(1 + gamma dt/2)), the
contact starts and ends inside a step, and the outgoing velocity is read at the end of the step
in which the overlap crosses zero. Measured at dt = 2e-4: |error| < 1e-3 for every case below,
so 0.5 % (the issue's tolerance) leaves a margin of 5. Undamped collisions are time reversible
and the Verlet duration error is O(dt^2) (measured < 1e-6 at dt = 2e-3 against the 1 % asked).
"""

from __future__ import annotations

import math

import pytest
from scipy.special import gamma as G

from granimpact.config import ContactConfig
from granimpact.dem import binary_collision

K = math.pi**2 / 2  # DEM stiffness (two mean grains collide for exactly tau_c)
M_EFF = 0.5         # two grains of diameter d and mass m
DT_DAMPED = 2e-4


def linear_analytic(e: float, damping: str) -> tuple[float, float]:
    """(restitution, duration) of x'' + gamma x' + w0^2 x = 0 for two mean grains, computed
    from the damping rate's formula (docs/theory.md section 1.7), independently of contact.py."""
    L = -math.log(e)
    w0 = math.sqrt(K / M_EFF)  # = pi
    gamma = -2 * math.log(e) if damping == "paper" else 2 * L * w0 / math.sqrt(math.pi**2 + L**2)
    wd = math.sqrt(w0**2 - gamma**2 / 4)
    return math.exp(-gamma * math.pi / (2 * wd)), math.pi / wd


def power_law_duration(alpha: float, v: float, k: float = K, m_eff: float = M_EFF) -> float:
    """t_c = 2 (delta_m / v) int_0^1 (1 - u^(a+1))^(-1/2) du for f = k x^alpha (docs/theory.md 1.5);
    the integral is B(1/p, 1/2)/p, p = alpha + 1, written with gamma functions."""
    p = alpha + 1
    integral = G(1 / p) * G(0.5) / G(1 / p + 0.5) / p
    delta_m = (p * m_eff * v**2 / (2 * k)) ** (1 / p)
    return 2 * delta_m / v * integral


def test_integral_formula_matches_theory_doc():
    # docs/theory.md: C(1) = pi^(3/2)/(2 sqrt 2) means t_c = pi sqrt(m_eff/k) for the linear spring
    assert power_law_duration(1.0, 0.3) == pytest.approx(math.pi * math.sqrt(M_EFF / K), rel=1e-12)
    p = 2.4
    assert G(1 / p) * G(0.5) / G(1 / p + 0.5) / p == pytest.approx(
        math.sqrt(math.pi) * G(1 + 1 / p) / G(0.5 + 1 / p), rel=1e-12)


@pytest.mark.parametrize("e", [0.9, 0.5, 0.1])
def test_head_on_linear_exact_damping(e):
    cfg = ContactConfig(damping="exact", grain=dict(e=e, mu=0.0))
    r = binary_collision(cfg, "grain", speed=0.1, angle=0.0, dt=DT_DAMPED)
    e_th, t_th = linear_analytic(e, "exact")
    assert e_th == pytest.approx(e, rel=1e-12)
    assert r["separated"]
    assert r["restitution"] == pytest.approx(e, rel=5e-3)
    assert r["duration"] == pytest.approx(t_th, rel=5e-3)


@pytest.mark.parametrize("e", [0.9, 0.5, 0.1])
def test_head_on_linear_paper_damping(e):
    cfg = ContactConfig(damping="paper", grain=dict(e=e, mu=0.0))
    r = binary_collision(cfg, "grain", speed=0.1, angle=0.0, dt=DT_DAMPED)
    L = -math.log(e)
    e_actual = math.exp(-L / math.sqrt(1 - L**2 / math.pi**2))
    assert linear_analytic(e, "paper")[0] == pytest.approx(e_actual, rel=1e-12)
    # the values tabulated in docs/theory.md section 1.7
    assert round(e_actual, 3) == {0.9: 0.900, 0.5: 0.491, 0.1: 0.034}[e]
    assert r["restitution"] == pytest.approx(e_actual, rel=5e-3)
    assert r["duration"] == pytest.approx(linear_analytic(e, "paper")[1], rel=5e-3)


@pytest.mark.parametrize("speed", [0.05, 0.5])
def test_power_law_elastic_duration(speed):
    cfg = ContactConfig(alpha=1.4, grain=dict(e=1.0, mu=0.0))
    r = binary_collision(cfg, "grain", speed=speed, angle=0.0, dt=2e-3)
    # O(dt^2) Verlet error on a contact lasting 1.4-2 tau_c; measured < 1e-6 relative
    assert r["duration"] == pytest.approx(power_law_duration(1.4, speed), rel=1e-2)
    assert r["restitution"] == pytest.approx(1.0, abs=1e-4)


def test_power_law_duration_scales_with_speed():
    """t_c ~ v^((1-alpha)/(1+alpha)) (docs/theory.md Eq. tc): a factor 10 in speed gives 10^(-1/6)."""
    cfg = ContactConfig(alpha=1.4, grain=dict(e=1.0, mu=0.0))
    t1 = binary_collision(cfg, "grain", speed=0.05, dt=2e-3)["duration"]
    t2 = binary_collision(cfg, "grain", speed=0.5, dt=2e-3)["duration"]
    assert t2 / t1 == pytest.approx(10 ** (-0.4 / 2.4), rel=1e-3)


@pytest.mark.parametrize("speed", [0.05, 0.5])
def test_power_law_scale_free_restitution(speed):
    cfg = ContactConfig(alpha=1.4, grain=dict(e=0.5, mu=0.0))
    r = binary_collision(cfg, "grain", speed=speed, angle=0.0, dt=2e-3)
    # damping calibrated once for all speeds; measured deviation < 1e-4 at dt = 2e-3
    assert r["restitution"] == pytest.approx(0.5, rel=1e-2)


# -- oblique collisions ---------------------------------------------------------------------
ANGLES = [0.2, 0.5, 0.8, 1.1, 1.4]
MUS = [0.1, 0.5, 0.9]


def frictional(mu, kt):
    return ContactConfig(grain=dict(e=0.5, mu=mu, kt_ratio=kt),
                         wall=dict(e=0.1, mu=mu, kt_ratio=kt))


@pytest.mark.parametrize("kt", [0.8, 0.0], ids=["model1", "model2"])
@pytest.mark.parametrize("pair", ["grain", "wall"])
def test_oblique_coulomb_bound_and_no_energy_gain(kt, pair):
    for mu in MUS:
        cfg = frictional(mu, kt)
        for angle in ANGLES + [1.5]:
            for spin in (0.0, 0.3, -0.3):
                r = binary_collision(cfg, pair, speed=0.1, angle=angle, dt=2e-3, omega=(spin, 0.0))
                where = f"mu={mu} angle={angle} spin={spin}"
                # |F_t| <= mu |F_n| holds at every step, so the impulses obey it to round-off
                assert r["impulse_tangential"] <= mu * r["impulse_normal_abs"] * (1 + 1e-9), where
                # friction and damping only dissipate (lowest margin measured: 1.2e-3 lost)
                assert r["energy_ratio"] <= 1 + 1e-9, where
                assert r["separated"], where


@pytest.mark.parametrize("kt", [0.8, 0.0], ids=["model1", "model2"])
@pytest.mark.parametrize("pair", ["grain", "wall"])
@pytest.mark.parametrize("angle", [1.4, 1.5])
def test_grazing_collision_slides_throughout(kt, pair, angle):
    """At grazing incidence the tangential contact velocity never reverses (tan(angle) well above
    3 mu (1 + e) for two equal disks), so the contact slides the whole time and the tangential
    impulse is exactly mu times the integral of |F_n| (measured equal to 2e-15)."""
    for mu in MUS:
        r = binary_collision(frictional(mu, kt), pair, speed=0.1, angle=angle, dt=2e-3)
        assert r["impulse_tangential"] == pytest.approx(mu * r["impulse_normal_abs"], rel=1e-2)


@pytest.mark.parametrize("kt", [0.8, 0.0], ids=["model1", "model2"])
def test_frictionless_oblique_keeps_tangential_velocity(kt):
    cfg = ContactConfig(grain=dict(e=1.0, mu=0.0, kt_ratio=kt))
    for angle in ANGLES:
        r = binary_collision(cfg, "grain", speed=0.1, angle=angle, dt=2e-3)
        assert r["impulse_tangential"] == 0.0
        # elastic, frictionless: energy conserved up to the O(dt^2) Verlet error
        assert r["energy_ratio"] == pytest.approx(1.0, abs=1e-5)
