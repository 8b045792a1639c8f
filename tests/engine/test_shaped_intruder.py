"""Shaped (spheropolygon) intruders in the engine: binary collisions against analytic
solutions, spring continuity over a vertex, conservation laws, and the disk limit.

Bodies are built directly as `State`s so that each test isolates one piece of physics; the
impact-level tests (64-gon vs disk, symmetry) are in test_shaped_impact.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from granimpact.config import ContactConfig, PairParams
from granimpact.dem.simulation import Simulation
from granimpact.dem.spheropolygon import Spheropolygon
from granimpact.dem.state import State
from granimpact.kinds import GRAIN, INTRUDER, WALL

HEAVY = 1e12  # m: a body this heavy is a fixed wall for a mean grain (m_eff = 1 - 1e-12)


def contact(e=0.5, mu=0.0, kt_ratio=0.0, **kw) -> ContactConfig:
    p = PairParams(e=e, mu=mu, kt_ratio=kt_ratio)
    return ContactConfig(grain=p, intruder=p, wall=p, **kw)


def state_with(body: Spheropolygon | None, pos_b, grains, width=200.0, mass_b=HEAVY,
               radius_b=1.0, theta_b=0.0, omega_b=0.0, vel_b=(0.0, 0.0), kind_b=INTRUDER) -> State:
    """Grains (list of (x, y, vx, vy, r)) then one intruder (a shape, or a disk of radius_b)."""
    g = np.asarray(grains, float).reshape(-1, 5)
    s = State(pos=g[:, :2], vel=g[:, 2:4], omega=np.zeros(len(g)), radius=g[:, 4],
              mass=(2 * g[:, 4]) ** 2, kind=np.full(len(g), GRAIN), width=width)
    s.append(pos=pos_b, vel=vel_b, omega=omega_b, radius=radius_b, mass=mass_b, kind=kind_b,
             shape=body, theta=theta_b)
    return s


def analytic_linear(e: float, k: float, m_eff: float) -> tuple[float, float]:
    """Restitution and duration of x'' + gamma x' + (k/m) x = 0, gamma = -2 ln e (the paper's
    mass-velocity dashpot, unclamped): e_true = exp(-gamma T / 2), T = pi / w_d."""
    gamma = -2.0 * math.log(e)
    wd = math.sqrt(k / m_eff - 0.25 * gamma * gamma)
    T = math.pi / wd
    return math.exp(-0.5 * gamma * T), T


def collide(s: State, cfg: ContactConfig, overlap, dt=5e-4, t_max=20.0):
    """Run until the grain (body 0) leaves; returns (vel before, vel after, duration) with the
    duration from the zero crossings of ``overlap(state)`` (linear interpolation)."""
    sim = Simulation(s, cfg, dt=dt, gravity=0.0, skin=0.2, skin_big=0.5, threads=1,
                     check_every=0)
    v_before = s.vel[0].copy()
    prev, t_in, t_out = overlap(s), None, None
    for _ in range(int(t_max / dt)):
        t0 = s.time
        sim.run(1)
        x = overlap(s)
        if t_in is None and x > 0 >= prev:
            t_in = t0 + dt * (-prev) / (x - prev)
        if t_in is not None and x <= 0 < prev:
            t_out = t0 + dt * prev / (prev - x)
            break
        prev = x
    assert t_in is not None and t_out is not None, "no complete collision"
    return v_before, s.vel[0].copy(), t_out - t_in, sim


SQUARE = Spheropolygon.rectangle(8.0, 8.0, rounding=0.0, mass=HEAVY)


def test_head_on_edge_matches_analytic_disk_wall():
    """A grain falling head on onto the flat top edge of a heavy square: the engine's
    restitution and duration equal the analytic linear spring-dashpot (within 0.5 %; with
    dt = T/4400 the Verlet error is ~ (w dt)^2 ~ 1e-7, the zero-crossing interpolation error
    ~ dt^2 w^2 / 8 of T)."""
    cfg = contact(e=0.5)
    top = 4.0
    s = state_with(SQUARE, (100.0, 0.0), [(100.3, top + 0.5 + 1e-3, 0.0, -0.2, 0.5)])
    vb, va, T, _ = collide(s, cfg, lambda s: 0.5 - (s.pos[0, 1] - top))
    e_ref, T_ref = analytic_linear(0.5, cfg.stiffness, 1.0 / (1.0 + 1.0 / HEAVY))
    assert abs(-va[1] / vb[1] / e_ref - 1) < 5e-3
    assert abs(T / T_ref - 1) < 5e-3
    assert abs(va[0]) < 1e-12  # head on: no tangential motion


def test_rounded_vertex_matches_disk_of_the_rounding_radius():
    """An oblique, frictional hit on a rounded corner of radius 0.6 d gives the same outgoing
    grain velocity and spin as the same hit on a disk of radius 0.6 d at the corner's centre
    (the disk path of the engine is an independent code path; the two agree to round-off)."""
    cfg = contact(e=0.7, mu=0.3, kt_ratio=0.8)
    rr = 0.6
    body = Spheropolygon.rectangle(6.0, 6.0, rounding=rr, mass=HEAVY)
    corner = np.array([3.0 - rr, 3.0 - rr])  # top-right corner centre, body frame
    gx, gy = corner + (rr + 0.5 + 1e-3) * np.array([math.cos(0.7), math.sin(0.7)])
    vg = (-0.15, -0.1)
    s_poly = state_with(body, (0.0, 0.0), [(100 + gx, gy, *vg, 0.5)])
    s_poly.pos[-1] = (100.0, 0.0)
    s_disk = state_with(None, (100 + corner[0], corner[1]), [(100 + gx, gy, *vg, 0.5)],
                        radius_b=rr)

    def gap(c):
        return lambda s: rr + 0.5 - math.hypot(*(s.pos[0] - (np.array([100.0, 0.0]) + c)))

    _, va_p, T_p, _ = collide(s_poly, cfg, gap(corner))
    _, va_d, T_d, _ = collide(s_disk, cfg, gap(corner))
    assert np.allclose(va_p, va_d, rtol=1e-9, atol=1e-12)
    assert s_poly.omega[0] == pytest.approx(s_disk.omega[0], rel=1e-9, abs=1e-12)
    assert T_p == pytest.approx(T_d, rel=1e-9)


def test_spring_continuous_from_edge_over_vertex():
    """A grain pressed onto the top edge of a fixed rectangle (kind wall) by gravity and
    sliding (held from rolling) with friction crosses the rounded corner: the pair keeps its slot and spring, so the
    tangential force has no jump at the edge -> vertex switch (a reset spring would drop it
    to 0, a jump of |ft|)."""
    cfg = contact(e=0.5, mu=0.5, kt_ratio=0.8)
    body = Spheropolygon.rectangle(6.0, 6.0, rounding=0.5, mass=HEAVY)
    s = state_with(body, (100.0, 0.0), [(102.2, 3.5 - 0.01, 0.05, 0.0, 0.5)], kind_b=WALL)
    sim = Simulation(s, cfg, dt=2e-3, gravity=0.05, skin=0.2, skin_big=0.5, threads=1,
                     check_every=0)
    sim.constrain(0, fixed_rotation=True)  # no rolling: the grain slides, |ft| = mu fn
    ft, feat = [], []
    for _ in range(30000):
        sim.run(1)
        s.vel[0, 0] = max(s.vel[0, 0], 0.05)  # keep it sliding to the right
        ct = sim.contacts()
        if len(ct["i"]) == 0:
            break
        ft.append(ct["ft"][0])
        feat.append(ct["feature"][0])
    ft, feat = np.array(ft), np.array(feat)
    switch = np.flatnonzero(np.diff(feat) != 0)
    assert switch.size >= 1 and feat[0] == 2 and feat[switch[0] + 1] == 4 + 2, \
        "the grain should go from edge 2 (top) onto vertex 2 (top-right corner)"
    k = switch[0]
    jump = abs(ft[k + 1] - ft[k])
    # on the corner ft = mu fn changes smoothly as n turns away from gravity: the step at the
    # switch is no larger than the steps just after it, and far below |ft| (a spring reset
    # would change ft by O(|ft|) in that step)
    after = np.max(np.abs(np.diff(ft[k + 1:k + 201])))
    assert abs(ft[k]) > 1e-3  # a real tangential force is carried over
    assert jump <= 3 * after
    assert jump < 1e-3 * abs(ft[k])


def _triangle_among_grains(seed=0, shape=True, mu=0.0, e=1.0, kt_ratio=0.0):
    rng = np.random.default_rng(seed)
    grains = []
    while len(grains) < 40:
        x, y = rng.uniform(-9, 9, 2)
        if math.hypot(x, y) < 6.5 or any(math.hypot(x - g[0], y - g[1]) < 1.05 for g in grains):
            continue
        v = -0.3 * np.array([x, y]) / math.hypot(x, y) + rng.normal(0, 0.05, 2)
        grains.append((x, y, v[0], v[1], 0.5))
    g = np.array(grains)
    g[:, 0] += 100.0
    body = Spheropolygon.triangle(1.0, 8.0, tail=2.0, tip_radius=0.3) if shape else None
    s = state_with(body, (100.0, 0.0), g, mass_b=40.0, radius_b=4.0, omega_b=0.05,
                   vel_b=(0.02, -0.01))
    return s, contact(e=e, mu=mu, kt_ratio=kt_ratio, damping="exact_pair")


def _energy(s, sim):
    I = s.moment_of_inertia()
    return 0.5 * np.sum(s.mass * np.sum(s.vel**2, axis=1) + I * s.omega**2) + np.sum(sim.epair)


@pytest.mark.parametrize("shape", [True, False], ids=["triangle", "disk"])
def test_energy_conserved_elastic_frictionless(shape):
    """e = 1, mu = 0, no gravity: a spinning triangle (or a disk) hit by 40 grains keeps its
    total energy (kinetic + rotational + elastic) within 5e-5 relative over 40 tau_c at dt =
    0.01 (velocity Verlet: bounded error ~ (w dt)^2 / 8 ~ 6e-5 of the energy in contact, a
    fraction of the total, no drift; measured 1.6e-5 triangle, 1.1e-5 disk); the bound is the
    same for both bodies."""
    s, cfg = _triangle_among_grains(shape=shape)
    sim = Simulation(s, cfg, dt=0.01, gravity=0.0, skin=0.3, skin_big=1.0, threads=1)
    sim._forces(True, spring_dt=0.0)
    e0 = _energy(s, sim)
    worst, hits = 0.0, 0
    for _ in range(40):
        sim.run(100)
        sim._forces(True, spring_dt=0.0)
        worst = max(worst, abs(_energy(s, sim) / e0 - 1))
        hits += int(np.count_nonzero(sim.clist.fpair[:, 2]))
    assert hits > 0
    assert worst < 5e-5, worst


def test_momentum_and_angular_momentum_conserved_with_friction():
    """Dissipative, frictional contacts (e = 0.5, mu = 0.5, k_t = 0.8 k): total momentum and
    angular momentum about the centre of mass (orbital + spins) are conserved to round-off,
    because both members of every pair take their torque about the same contact point."""
    s, cfg = _triangle_among_grains(mu=0.5, e=0.5, kt_ratio=0.8)
    sim = Simulation(s, cfg, dt=0.01, gravity=0.0, skin=0.3, skin_big=1.0, threads=1)

    def moments():
        I = s.moment_of_inertia()
        m = s.mass
        p = (m[:, None] * s.vel).sum(axis=0)
        com = (m[:, None] * s.pos).sum(axis=0) / m.sum()
        r = s.pos - com
        L = np.sum(m * (r[:, 0] * s.vel[:, 1] - r[:, 1] * s.vel[:, 0]) + I * s.omega)
        return p, L

    p0, L0 = moments()
    scale_p = np.sum(s.mass * np.hypot(*s.vel.T))
    scale_L = np.sum(s.mass * 10.0 * np.hypot(*s.vel.T))
    torque_seen = 0.0
    for _ in range(20):
        sim.run(100)
        torque_seen = max(torque_seen, abs(s.torque[-1]))
        p, L = moments()
        assert np.all(np.abs(p - p0) < 1e-12 * scale_p)
        assert abs(L - L0) < 1e-11 * scale_L
    assert torque_seen > 0  # the contacts did torque the triangle


def test_rotation_alone_triggers_rebuilds_and_no_grain_is_missed():
    """A slender paddle (16 x 1 d, held spinning at 0.2 rad/tau_c, not translating) sweeps
    into grains that were far outside its neighbour cut at the last build: the rebuild test
    counts |dx| + R_bound |dtheta|, so each grain gets a slot in time, is struck and pushed,
    and no overlap grows beyond a normal contact's (a rebuild test blind to rotation would
    let the paddle pass through them with no force)."""
    cfg = contact(e=0.5)
    paddle = Spheropolygon.rectangle(16.0, 1.0, rounding=0.0, mass=HEAVY)
    angles = np.radians([40.0, 80.0, 130.0])
    grains = [(100 + 6.0 * math.cos(a), 6.0 * math.sin(a), 0.0, 0.0, 0.5) for a in angles]
    s = state_with(paddle, (100.0, 0.0), grains, omega_b=0.2)
    sim = Simulation(s, cfg, dt=0.005, gravity=0.0, skin=0.2, skin_big=0.5, threads=1,
                     check_every=0)
    sim.constrain(s.n - 1, fixed_rotation=True)
    assert sim.clist.n_pairs == 0  # nothing near the paddle at the start
    worst = 0.0
    for _ in range(int(1.0 / 0.2 * math.radians(140) / 0.005)):  # turn by 140 degrees
        sim.run(1)
        ct = sim.contacts()
        if len(ct["overlap"]):
            worst = max(worst, float(ct["overlap"].max()))
    assert sim.clist.builds > 3
    assert np.all(np.hypot(*s.vel[:3].T) > 0.1)  # all three were struck (tip speed 1.2)
    v_tip = 0.2 * 6.5  # d/tau_c at the grains' radius plus their own
    assert 0.0 < worst < v_tip / math.sqrt(cfg.stiffness)
