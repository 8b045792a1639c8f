"""A 1-D chain of grains struck at one end: the engine's front speed against d/t_c (issue 6).

Setup: N = 60 equal grains (diameter d = 1, mass m = 1) in a straight line, touching with zero
overlap, in a periodic box four times longer than the chain (so the chain never meets its own
image), no gravity, e = 1 (no damping), mu = 0. Grain 0 moves at v0 toward grain 1. The front
is the peak of the contact force travelling down the chain: for every bond n (grains n, n+1)
the arrival time is the time of its largest force (parabola through the three samples around
it), and a least-squares line t_n = t0 + n d / v_f over bonds 10..48 gives v_f. The first
bonds are left out because the pulse is still forming there, the last ones because of the
reflection at the free end.

Theory (docs/theory.md section 1.5, `granimpact.models.propagation`): t_c is the duration of a binary
collision of two grains (reduced mass m/2) at relative speed v0, `collision_time(k, alpha, 1/2,
v0)`.

* alpha = 1: t_c = pi sqrt(m/(2k)) for every v0 (= tau_c for k = pi^2/2), and the long-wave
  sound speed of the chain is c = d sqrt(k/m) = (pi/sqrt 2) d/t_c = 2.221 d/t_c. The chain is
  dispersive: the largest group velocity is c, and the leading edge of a struck harmonic chain
  is an Airy front. The strain of bond n follows J_{2n+1}(2 w0 t) (w0 = sqrt(k/m)), whose first
  maximum lies at 2 w0 t = nu + 0.8086 nu^(1/3), nu = 2n + 1 (Abramowitz & Stegun 9.5.14). So
  the peak lags n/c by a growing amount and a straight-line fit over bonds 10..48 gives
  v_f = 0.9815 c (computed in `test_airy_lag_of_the_linear_chain` from the asymptotic formula;
  the exact Bessel maxima give 0.9816 c). Contacts cannot pull, so behind the leading lobe
  the grains separate where the harmonic chain would be in tension; measured with an
  independent ODE integration this slows the fitted peak by another 1.0 %, to 0.9715 c. The
  test asks for 0.95 c < v_f < c: the upper bound is the largest group velocity, the lower one
  leaves 1 % below the dispersion-plus-unilateral value. Because the chain is linear, v_f is
  exactly independent of v0 (forces scale with v0), checked at v0 = 0.1 and 1.
* alpha = 1.4: an uncompressed power-law chain has no length or speed scale of its own. With
  x = A x', t = T t', T^2 = m A^(1 - alpha)/k, the equations of motion for the overlaps are the
  same for every v0, so the pulse (a Nesterenko solitary wave) travels a fixed number of grains
  per t_c, t_c being proportional to T: v_f t_c/d is the same at every v0. This is the
  (alpha - 1)/(alpha + 1) scaling v_f ~ d/t_c ~ v0^(1/6) of the paper. It is checked at
  v0 = 0.1 and 1 (a factor 10; t_c changes by 10^(1/6) = 1.47) within 3 % (the issue's
  tolerance); both runs use the same dt = t_c(v0 = 1)/100, so that the check is not the trivial
  invariance of a discretisation scaled with t_c. The value of v_f t_c/d (2.063 in the
  convention 'a' of t_c) has no closed form; it is compared with an independent integration
  of the same chain equations by scipy (DOP853, rtol 1e-10) within 0.5 %.

Measured: alpha = 1 (dt = t_c/100): v_f t_c/d = 2.1583 (0.9716 c) at v0 = 0.1 and at 1;
alpha = 1.4 (dt = t_c(v0 = 1)/100 for both): 2.0628 at v0 = 0.1 and at 1 (relative difference
1e-5); the scipy reference gives 2.1582 (v0 = 0.3) and 2.0628 (v0 = 0.5).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from granimpact.config import ContactConfig
from granimpact.dem import Simulation, State
from granimpact.dem.writers import Callback
from granimpact.models.propagation import C, collision_time

N = 60                 # grains in the chain
K = math.pi**2 / 2     # DEM stiffness: a linear contact of two grains lasts exactly tau_c
FIT = (10, 48)         # bonds used in the front fit
DURATION = 40.0        # simulated time, in t_c: the pulse reaches bond 48 by ~25 t_c


def strike_chain(alpha: float, v0: float, dt: float, duration: float, k: float = K):
    """Engine run: time samples (every step) and the normal force of every bond n (n, n+1)."""
    cfg = ContactConfig(alpha=alpha, stiffness=k, grain=dict(e=1.0, mu=0.0, kt_ratio=0.0))
    x = 5.0 + np.arange(N, dtype=float)  # centres 1 d apart: touching, zero overlap
    pos = np.column_stack([x, np.full(N, 5.0)])
    vel = np.zeros((N, 2))
    vel[0, 0] = v0
    state = State(pos=pos, vel=vel, omega=np.zeros(N), radius=np.full(N, 0.5),
                  mass=np.ones(N), kind=np.zeros(N, np.int8), width=4.0 * N)
    sim = Simulation(state, cfg, dt=dt, gravity=0.0, skin=0.3, skin_big=0.3, threads=1,
                     check_every=0)
    times, forces = [], []

    def record(s):
        c = s.contacts()
        f = np.zeros(N - 1)
        bond = c["j"] == c["i"] + 1
        f[c["i"][bond]] = c["fn"][bond]
        times.append(s.state.time)
        forces.append(f)

    record(sim)
    sim.run(int(round(duration / dt)), [Callback(record, 1)])
    return np.array(times), np.array(forces)


def reference_chain(alpha: float, v0: float, dt: float, duration: float, k: float = K):
    """The same chain integrated by scipy, independently of the engine: unilateral bond force
    k max(overlap, 0)^alpha, grain accelerations from the two neighbouring bonds."""
    def rhs(t, y):
        x, v = y[:N], y[N:]
        f = k * np.maximum(1.0 - np.diff(x), 0.0) ** alpha
        a = np.zeros(N)
        a[:-1] -= f
        a[1:] += f
        return np.concatenate([v, a])

    y0 = np.zeros(2 * N)
    y0[:N] = np.arange(N)
    y0[N] = v0
    t = np.arange(0.0, duration, dt)
    sol = solve_ivp(rhs, (0.0, duration), y0, method="DOP853", t_eval=t, rtol=1e-10, atol=1e-12)
    assert sol.success
    x = sol.y[:N].T
    return t, k * np.maximum(1.0 - np.diff(x, axis=1), 0.0) ** alpha


def front_speed(t, forces, fit=FIT) -> float:
    """v_f (bonds per unit time, d = 1) from the force-peak arrival time of each bond."""
    arrival = np.empty(forces.shape[1])
    for n in range(forces.shape[1]):
        kk = int(np.argmax(forces[:, n]))
        kk = min(max(kk, 1), len(t) - 2)
        y = forces[kk - 1:kk + 2, n]
        curv = y[0] - 2 * y[1] + y[2]
        shift = 0.5 * (y[0] - y[2]) / curv if curv < 0 else 0.0
        arrival[n] = t[kk] + shift * (t[kk + 1] - t[kk])
    n = np.arange(fit[0], fit[1] + 1)
    slope = np.polyfit(n, arrival[n], 1)[0]
    return 1.0 / slope


def test_airy_lag_of_the_linear_chain():
    """The dispersion bias quoted in the module docstring, from the Bessel asymptotics alone."""
    w0 = math.sqrt(K)  # m = 1
    n = np.arange(FIT[0], FIT[1] + 1)
    nu = 2 * n + 1.0
    t_peak = (nu + 0.8086 * nu ** (1 / 3)) / (2 * w0)
    v = 1.0 / np.polyfit(n, t_peak, 1)[0]
    assert v / w0 == pytest.approx(0.9815, abs=5e-4)


def test_linear_chain_front_speed():
    alpha = 1.0
    c = math.sqrt(K / 1.0)  # d sqrt(k/m), d = 1
    ratios = []
    for v0 in (0.1, 1.0):
        tc = collision_time(K, alpha, 0.5, v0)
        # t_c = pi sqrt(m_eff/k) = tau_c for k = pi^2/2, and C(1) = pi^1.5/(2 sqrt 2) (docs/theory.md)
        assert tc == pytest.approx(1.0, rel=1e-12)
        assert C(1.0) == pytest.approx(math.pi**1.5 / (2 * math.sqrt(2)), rel=1e-12)
        t, f = strike_chain(alpha, v0, dt=tc / 100, duration=DURATION * tc)
        vf = front_speed(t, f)
        ratios.append(vf * tc)  # v_f / (d/t_c)
        assert 0.95 * c < vf < c, f"v0 = {v0}: v_f = {vf:.4f}, c = {c:.4f}"
    # c t_c/d = (pi/sqrt 2) * 1 = 2.221; the measured peak speed ~0.971 of it
    assert c * 1.0 == pytest.approx(math.pi / math.sqrt(2), rel=1e-12)
    assert ratios[0] == pytest.approx(ratios[1], rel=1e-6)  # linear: independent of v0


def test_linear_chain_matches_reference_integration():
    tc = 1.0
    t, f = strike_chain(1.0, 0.3, dt=tc / 100, duration=DURATION)
    tr, fr = reference_chain(1.0, 0.3, dt=tc / 100, duration=DURATION)
    # Verlet at dt = t_c/100 has a phase error ~ (w dt)^2/24 ~ 1e-4; peak timing to dt/10
    assert front_speed(t, f) == pytest.approx(front_speed(tr, fr), rel=5e-3)


@pytest.mark.slow  # settles a bed or runs thousands of steps (seconds)
def test_nonlinear_chain_front_scales_as_d_over_t_c():
    alpha = 1.4
    speeds = (0.1, 1.0)
    tcs = [collision_time(K, alpha, 0.5, v) for v in speeds]
    # t_c ~ v0^((1-alpha)/(1+alpha)) = v0^(-1/6) (docs/theory.md 1.5)
    assert tcs[0] / tcs[1] == pytest.approx(10 ** (1 / 6), rel=1e-12)
    dt = min(tcs) / 100
    vf = []
    for v0, tc in zip(speeds, tcs):
        t, f = strike_chain(alpha, v0, dt=dt, duration=DURATION * tc)
        vf.append(front_speed(t, f))
    scaled = [v * tc for v, tc in zip(vf, tcs)]  # v_f / (d/t_c)
    assert scaled[0] == pytest.approx(scaled[1], rel=0.03)
    # equivalently v_f(1)/v_f(0.1) = 10^((alpha-1)/(alpha+1)) = 10^(1/6) = 1.468
    assert vf[1] / vf[0] == pytest.approx(10 ** (1 / 6), rel=0.03)
    # an O(1) number of grains per collision time, as for the linear chain
    assert 1.0 < scaled[0] < 3.0


def test_nonlinear_chain_matches_reference_integration():
    alpha, v0 = 1.4, 0.5
    tc = collision_time(K, alpha, 0.5, v0)
    t, f = strike_chain(alpha, v0, dt=tc / 100, duration=DURATION * tc)
    tr, fr = reference_chain(alpha, v0, dt=tc / 100, duration=DURATION * tc)
    ref = front_speed(tr, fr) * tc
    assert front_speed(t, f) * tc == pytest.approx(ref, rel=5e-3)
    assert ref == pytest.approx(2.063, rel=2e-3)  # the value quoted in the docstring
