"""Conservation laws of the elastic, frictionless engine (e = 1, mu = 0, no gravity).

Energy. Velocity Verlet is symplectic, but the linear contact force k x for x > 0 has a kink at
x = 0, so every contact opening and closing inside a step leaves an energy error of order
(w0 dt)^2 / 12 of that collision's energy (w0 = sqrt(k/m_eff) = 2.2-3.9 per tau_c here, i.e.
~1e-4 at dt = 0.02). A 1-D Verlet oscillator with the same kinked force reproduces the engine's
binary-collision energy errors exactly (-1.67e-4 mean for grain-wall, -9e-6 for grain-grain at
dt = 0.02), so this is the integrator, not a bug. Accumulated over the ~1e4 collisions of
10^4 steps of a dense gas, the total energy wanders by 2.2e-4 to 4.3e-4 at dt = 0.02 (five
seeds) and by 1.5e-5 to 2.2e-5 at dt = 0.005 over the same 200 tau_c: second order (ratio
10-26, 16 expected). The issue's 1e-4 at dt = 0.02 is therefore not reachable for this force
law; we check 1e-3 at dt = 0.02, 1e-4 at dt = 0.005 and the second-order convergence.
"""

from __future__ import annotations

import numpy as np
import pytest

from granimpact.config import ContactConfig
from granimpact.dem import Simulation, State
from granimpact.dem.writers import Callback

ELASTIC = ContactConfig(grain=dict(e=1.0, mu=0.0), wall=dict(e=1.0, mu=0.0))
T_TOTAL = 200.0  # tau_c: 10^4 steps of 0.02


def dense_gas(n=300, width=20.0, seed=3, v=0.1, walls=True, gap=0.05):
    """n grains (d in [0.8, 1.2]) on a hexagonal lattice of spacing 1.25 (packing ~0.58), random
    velocities (rms v per component, zero total momentum) and spins; optionally between a bottom
    and a top row of fixed wall particles."""
    rng = np.random.default_rng(seed)
    nx = int(width / (1.2 + gap))
    sp = width / nx
    diam = 0.8 + 0.4 * rng.random(n)
    rows, cols = np.divmod(np.arange(n), nx)
    g = np.column_stack([((cols + 0.5 * (rows % 2) + 0.25) * sp) % width,
                         1.2 + gap + rows * sp * np.sqrt(3) / 2])
    pos, radius, kind = [g], [0.5 * diam], [np.zeros(n, int)]
    if walls:
        top = g[:, 1].max() + 1.2 + gap
        nw = int(width)
        xs = (np.arange(nw) + 0.5) * width / nw
        pos += [np.column_stack([xs, np.zeros(nw)]), np.column_stack([xs, np.full(nw, top)])]
        radius.append(np.full(2 * nw, 0.5))
        kind.append(np.ones(2 * nw, int))
    pos, radius, kind = np.vstack(pos), np.concatenate(radius), np.concatenate(kind)
    vel = np.zeros_like(pos)
    vel[:n] = v * rng.standard_normal((n, 2))
    vel[:n] -= vel[:n].mean(axis=0)
    omega = np.zeros(len(radius))
    omega[:n] = 0.1 * v * rng.standard_normal(n)
    return State(pos, vel, omega, radius, (2 * radius) ** 2, kind, width)


def energy_history(dt, seed=3, walls=True, every_time=0.2):
    sim = Simulation(dense_gas(seed=seed, walls=walls), ELASTIC, dt=dt, gravity=0.0, threads=1)
    energies = []

    def record(s):
        e = s.energies()
        energies.append(e["e_kin"] + e["e_el"] + e["e_pot"])

    record(sim)
    sim.run(int(round(T_TOTAL / dt)), [Callback(record, max(1, int(round(every_time / dt))))])
    e = np.array(energies)
    return float(np.max(np.abs(e / e[0] - 1))), sim


def test_energy_drift_at_dt_002():
    drift, sim = energy_history(0.02)
    assert sim.steps == 10_000
    assert len(sim.contacts()["i"]) > 50  # a dense, colliding gas
    assert drift < 1e-3, f"relative energy drift {drift:.3g} over 10^4 steps"


def test_energy_drift_is_second_order_in_dt():
    coarse, _ = energy_history(0.02, seed=4)
    fine, _ = energy_history(0.005, seed=4)
    assert fine < 1e-4, f"relative energy drift {fine:.3g} at dt = 0.005"
    assert coarse / fine > 5, f"drift {coarse:.3g} (dt 0.02) vs {fine:.3g} (dt 0.005)"


@pytest.mark.parametrize("friction", [False, True], ids=["frictionless", "frictional"])
def test_momentum_conserved_without_walls(friction):
    """Periodic in x, free in y, no gravity, no walls: only pair forces act, and they are
    antisymmetric, so the total momentum stays at its initial value (0) up to round-off
    (|p - p0| <= 2.5e-14 measured against a momentum scale sum m|v| = 49). The frictional case (mu = 0.5,
    k_t = 0.8 k_n, e = 0.5) also checks the tangential forces."""
    cfg = ELASTIC if not friction else ContactConfig(grain=dict(e=0.5, mu=0.5, kt_ratio=0.8))
    state = dense_gas(walls=False)
    sim = Simulation(state, cfg, dt=0.02, gravity=0.0, threads=1)
    p0 = state.mass @ state.vel
    scale = float(state.mass @ np.abs(state.vel).sum(axis=1))
    worst = [0.0]

    def check(s):
        p = s.state.mass @ s.state.vel
        worst[0] = max(worst[0], float(np.abs(p - p0).max()))

    sim.run(10_000, [Callback(check, 10)])
    assert worst[0] < 1e-13 * scale, f"momentum changed by {worst[0]:.3g}"


def test_wall_rows_do_exert_x_forces_without_friction():
    """Walls are rows of disks: a frictionless grain-wall contact is along the line of centres,
    which is not vertical, so x-momentum is *not* conserved with walls even at mu = 0."""
    state = dense_gas()
    sim = Simulation(state, ELASTIC, dt=0.02, gravity=0.0, threads=1)
    g = state.kind == 0
    px0 = float(state.mass[g] @ state.vel[g, 0])
    sim.run(2000)
    assert abs(float(state.mass[g] @ state.vel[g, 0]) - px0) > 1e-6


def test_energies_are_the_sums_over_bodies_and_overlaps():
    # the engine sums the energies in blocks of 1024 bodies and in interleaved lanes; here
    # they are recomputed from the definitions with numpy, over every pair by brute force:
    # 2500 bodies (blocks and a remainder), walls (no energy of their own), overlaps across
    # the periodic edge. Sums of a few thousand positive terms agree to ~n eps = 1e-12.
    rng = np.random.default_rng(11)
    n, width, g = 2500, 70.0, 0.3
    pos = rng.random((n, 2)) * [width, 70.0]
    radius = 0.4 + 0.2 * rng.random(n)
    kind = np.where(rng.random(n) < 0.05, 1, 0)
    vel = rng.normal(0, 0.3, (n, 2))
    omega = rng.normal(0, 0.3, n)
    mass = (2 * radius) ** 2
    s = State(pos, vel, omega, radius, mass, kind, width)
    sim = Simulation(s, ELASTIC, dt=0.01, gravity=g, threads=2)
    e = sim.energies()
    mob = kind == 0
    inertia = 0.5 * mass * radius**2  # a uniform disk
    e_kin = np.sum((0.5 * mass * (vel**2).sum(axis=1) + 0.5 * inertia * omega**2)[mob])
    e_pot = np.sum((mass * g * pos[:, 1])[mob])
    dx = pos[:, None, 0] - pos[None, :, 0]
    dx -= width * np.round(dx / width)
    dist = np.hypot(dx, pos[:, None, 1] - pos[None, :, 1])
    x = radius[:, None] + radius[None, :] - dist
    both_walls = (kind[:, None] == 1) & (kind[None, :] == 1)
    touch = np.triu(x > 0, 1) & ~both_walls
    e_el = np.sum(0.5 * ELASTIC.stiffness * x[touch] ** 2)
    assert touch.sum() > 500
    for got, want in ((e["e_kin"], e_kin), (e["e_pot"], e_pot), (e["e_el"], e_el)):
        assert got == pytest.approx(want, rel=1e-12)
