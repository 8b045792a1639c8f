"""Engine physics of the tangential law against analytic results: rolling, angular momentum,
the stuck-contact oscillation, energy with persistent friction, restitution per pair kind.

A flat floor is a fixed wall body of radius R = 1e6 d (its slope after the few d a disk moves
here is ~1e-6; at y ~ -1e6 positions still resolve 1e-10 d)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granimpact.config import ContactConfig
from granimpact.dem.collision import pair_survey
from granimpact.dem.contact import GRAIN, WALL
from granimpact.dem.simulation import Simulation
from granimpact.dem.writers import Callback
from granimpact.dem.state import State

R_FLOOR = 1e6
WIDTH = 100.0


def disk_on_floor(contact, g, vx=0.0, x0=50.0):
    """A mean grain (d = 1, m = 1) resting at its equilibrium overlap m g / k on the floor."""
    x_eq = g / contact.stiffness
    pos = [[x0, -R_FLOOR], [x0, 0.5 - x_eq]]
    s = State(pos=pos, vel=[[0.0, 0.0], [vx, 0.0]], omega=[0.0, 0.0], radius=[R_FLOOR, 0.5],
              mass=[1.0, 1.0], kind=[WALL, GRAIN], width=WIDTH)
    return s, x_eq


@pytest.mark.parametrize("kt_ratio", [0.0, 0.8], ids=["model2", "model1"])
def test_sliding_disk_ends_rolling_at_two_thirds(kt_ratio):
    # m dv/dt = F_t, I dw/dt = -(r - x/2) F_t with I = m r^2/2, until v = r w (rolling):
    # v_final = v0 / (1 + m r (r - x/2) / I) = v0 * 2(1 - eps) / (1 + 2(1 - eps)),
    # eps = x / (2r) (0.2 %) from the contact-point lever arm; 2/3 for eps = 0
    g, v0 = 0.01, 0.1
    wall = dict(e=0.5, mu=0.3, kt_ratio=kt_ratio)
    c = ContactConfig(grain=wall, wall=wall)
    s, x_eq = disk_on_floor(c, g, vx=v0)
    sim = Simulation(s, c, dt=0.005, gravity=g, skin=0.2, skin_big=0.5, threads=1)
    sim.run(int(20.0 / 0.005))  # slip ends after (v0/3) / (mu g) = 11 tau_c
    eps = x_eq / 1.0
    expect = v0 * 2 * (1 - eps) / (1 + 2 * (1 - eps))
    # residual: the tangential mode's ring-down (model 1), dt, the floor's slope: < 1e-4
    assert s.vel[1, 0] == pytest.approx(expect, rel=2e-4)
    assert s.vel[1, 0] == pytest.approx(2 * v0 / 3, rel=3e-3)
    assert s.omega[1] * 0.5 == pytest.approx(-s.vel[1, 0], rel=1e-3)  # rolling: v = -r w


def test_stuck_contact_oscillates_with_the_rotational_effective_mass():
    # undamped (e = 1), never sliding (mu = 10): the contact point s = x - r theta obeys
    # s'' = -k_t s (1/m + r (r - x/2) / I), period 2 pi / sqrt(k_t (1 + 2 (1 - x/(2r))) / m)
    g = 0.01
    one = dict(e=1.0, mu=10.0, kt_ratio=0.8)
    c = ContactConfig(grain=one, wall=one)
    s, x_eq = disk_on_floor(c, g, vx=1e-4)
    dt = 0.002
    sim = Simulation(s, c, dt=dt, gravity=g, skin=0.2, skin_big=0.5, threads=1)
    t, v = [], []

    def rec(sim_):
        t.append(sim_.state.time)
        v.append(sim_.state.vel[1, 0])

    sim.run(int(12.0 / dt), writers=[Callback(rec, 1)])
    t, v = np.array(t), np.array(v)
    v -= v.mean()  # the stuck disk also rolls on at a constant 2/3 of its initial speed
    up = np.flatnonzero((v[:-1] < 0) & (v[1:] >= 0))
    tz = t[up] - v[up] * dt / (v[up + 1] - v[up])  # interpolated upward zero crossings
    period = np.mean(np.diff(tz))
    kt = 0.8 * c.stiffness
    expect = 2 * math.pi / math.sqrt(kt * (1 + 2 * (1 - x_eq)))
    # Verlet's period error (w dt)^2 / 24 = 2e-6; the interpolation of crossings ~1e-5
    assert len(tz) >= 5
    assert period == pytest.approx(expect, rel=2e-4)
    # a sphere's inertia (2/5 m r^2) or no rotation at all would be 5-20 % off
    assert abs(period - 2 * math.pi / math.sqrt(kt * 3.5)) > 0.03 * expect


def _cluster(n=40, seed=5):
    """n grains on a jittered lattice, overlapping a little, with random velocities and
    spins, far from any boundary (box 1000 d wide, no gravity, no walls)."""
    rng = np.random.default_rng(seed)
    side = int(math.ceil(math.sqrt(n)))
    ij = np.array([(i, j) for i in range(side) for j in range(side)][:n], float)
    pos = 500.0 + 0.95 * ij + rng.uniform(-0.02, 0.02, (n, 2))
    d = rng.uniform(0.9, 1.1, n)
    vel = rng.normal(0, 0.02, (n, 2)) - 0.01 * (ij - ij.mean(0))  # squeezed together
    return State(pos=pos, vel=vel, omega=rng.normal(0, 0.05, n), radius=d / 2, mass=d**2,
                 kind=np.zeros(n, int), width=1000.0)


def _angular_momentum(s, sim):
    r = s.pos - 500.0  # about a fixed point
    orb = np.sum(s.mass * (r[:, 0] * s.vel[:, 1] - r[:, 1] * s.vel[:, 0]))
    return orb + np.sum(s.omega / sim.inv_inertia)


@pytest.mark.parametrize("lever", ["contact_point", "radius"])
def test_angular_momentum_of_a_frictional_cluster(lever):
    c = ContactConfig(lever_arm=lever).with_model(1)
    s = _cluster()
    sim = Simulation(s, c, dt=0.01, gravity=0.0, skin=0.3, threads=1)
    l0 = _angular_momentum(s, sim)
    scale = np.sum(s.mass * np.hypot(*(s.pos - 500.0).T) * np.hypot(*s.vel.T))
    sim.run(3000)
    drift = abs(_angular_momentum(s, sim) - l0) / scale
    if lever == "contact_point":
        # torques -(r_i - x/2) n x F_t on both bodies cancel the orbital torque exactly:
        # what is left is round-off accumulated over 3000 steps (measured 4e-12)
        assert drift < 1e-10
    else:
        # the radius lever arm leaves -x n x F_t per contact (measured 9e-4)
        assert drift > 1e-5


def _column_energy_error(lever, dt):
    """Largest |E(t) - E(0)| over 30 tau_c (sampled every 0.04 tau_c) of a column of three
    grains on the floor under gravity: e = 1 (no damping), mu = 10 (no sliding), k_t = 0.8 k,
    small random velocities and spins, so all three contacts stay closed with loaded springs."""
    g = 0.01
    one = dict(e=1.0, mu=10.0, kt_ratio=0.8)
    c = ContactConfig(grain=one, wall=one, lever_arm=lever)
    rng = np.random.default_rng(2)
    ys = [0.5 - 3 * g / c.stiffness, 1.5 - 5 * g / c.stiffness, 2.5 - 6 * g / c.stiffness]
    pos = [[50.0, -R_FLOOR]] + [[50.0 + 0.01 * k, y] for k, y in enumerate(ys)]
    vel = [[0.0, 0.0]] + list(rng.normal(0, 2e-4, (3, 2)))
    s = State(pos=pos, vel=vel, omega=[0.0] + list(rng.normal(0, 4e-4, 3)),
              radius=[R_FLOOR, 0.5, 0.5, 0.5], mass=[1.0] * 4, kind=[WALL] + [GRAIN] * 3,
              width=WIDTH)
    sim = Simulation(s, c, dt=dt, gravity=g, skin=0.2, skin_big=0.5, threads=1)
    e = []

    def rec(sim_):
        en = sim_.energies()
        e.append(en["e_kin"] + en["e_pot"] + en["e_el"])
        assert len(sim_.contacts()["i"]) == 3  # persistent contacts

    sim.run(int(round(30.0 / dt)), writers=[Callback(rec, int(round(0.04 / dt)))])
    dev = np.abs(np.array(e) - e[0])
    return dev


def test_energy_with_persistent_friction_is_bounded_and_falls_as_dt_squared():
    # with the radius lever arm the torque arm matches the arm of the contact-point velocity
    # (r w), so the law is conservative and velocity Verlet's error is O(dt^2) and bounded
    d1 = _column_energy_error("radius", 0.02)
    d2 = _column_energy_error("radius", 0.01)
    assert 3.3 < d1.max() / d2.max() < 4.8  # measured 4.1; dt^2 gives 4
    half = len(d2) // 2
    assert d2[half:].max() < 2.0 * d2[:half].max()  # no drift
    assert d2.max() < 1e-3 * 2.2e-7  # 1e-3 of the initial kinetic energy
    # the default contact-point arm r - x/2 (LAMMPS's choice, with the velocity still taken
    # at r w) does work x/2 F_t (w_i + w_j) that no potential stores: an error that does not
    # fall with dt (here 1.2e-7, half the kinetic energy, against 7e-11)
    c1 = _column_energy_error("contact_point", 0.02)
    c2 = _column_energy_error("contact_point", 0.01)
    assert c2.max() > 100 * d2.max()
    assert c1.max() / c2.max() < 1.5


def test_exact_pair_damping_gives_every_pair_its_restitution():
    # 'exact_pair' eta = c(e) sqrt(m_eff k) removes the pair mass from the collision equation;
    # dt = 0.001 leaves a discretisation error of ~0.1 % (e converges linearly in dt)
    rows = pair_survey(ContactConfig(damping="exact_pair"), dt=0.001)
    assert len(rows) == 5
    for r in rows:
        assert r["restitution"] == pytest.approx(r["requested_e"], rel=5e-3), r["case"]
    # while the paper's rate misses it by pair mass: smallest, largest and intruder pairs
    paper = {r["case"]: r["restitution"] for r in pair_survey(ContactConfig(), dt=0.001)}
    assert paper["grain-grain smallest"] > 0.55 and paper["grain-grain largest"] < 0.44
    assert paper["grain-intruder"] < 0.37 and paper["grain-wall"] < 0.01


@pytest.mark.parametrize("angle", [0.0, 90.0, 45.0, 150.0])
def test_contacts_and_stress_of_a_squeezed_row(angle):
    # three grains of radius r at rest in a straight row along n = (cos a, sin a), each pair
    # overlapping by x: every contact carries the spring force F = k x along n (no velocity,
    # so no damping and no tangential force), at the middle of the overlap; the middle grain
    # feels F from each side at the lever b = r - x/2, so its Love-Weber stress is
    # 2 b F n n^T / (pi r^2) (compression positive) and its load 2 F; the outer grains' are
    # half of that
    r, x = 0.5, 0.01
    a = math.radians(angle)
    n = np.array([math.cos(a), math.sin(a)])
    c = ContactConfig()
    centre = np.array([50.0, 50.0])
    pos = [centre + k * (2 * r - x) * n for k in (-1, 0, 1)]
    s = State(pos=pos, vel=np.zeros((3, 2)), omega=np.zeros(3), radius=[r] * 3,
              mass=[1.0] * 3, kind=[GRAIN] * 3, width=WIDTH)
    sim = Simulation(s, c, dt=0.005, gravity=0.0, skin=0.2, threads=1)
    ct = sim.contacts()  # the forces of the initial state, at rest
    F = c.stiffness * x
    assert sorted(zip(ct["i"].tolist(), ct["j"].tolist())) == [(0, 1), (1, 2)]
    # at rest the law is the bare spring: round-off only
    np.testing.assert_allclose(ct["fn"], F, rtol=1e-9)
    np.testing.assert_allclose(np.abs(ct["ft"]), 0.0, atol=1e-12)
    # normal from j to i: from the later grain of the row to the earlier one, -n
    np.testing.assert_allclose(np.column_stack([ct["nx"], ct["ny"]]), [-n, -n], atol=1e-9)
    # positions near 50 d carry ~1e-14 d of round-off, the overlap 1e-12 of itself
    np.testing.assert_allclose(ct["overlap"], x, rtol=1e-9)
    mid = [centre + h * (2 * r - x) * n for h in (-0.5, 0.5)]  # the middles of the overlaps
    np.testing.assert_allclose(np.column_stack([ct["cx"], ct["cy"]]), mid, atol=1e-12)
    load, stress = sim.body_loads(ct)
    np.testing.assert_allclose(load, [F, 2 * F, F], rtol=1e-9)
    nn = np.array([n[0] * n[0], n[1] * n[1], n[0] * n[1]])
    want = 2 * (r - x / 2) * F / (math.pi * r * r) * nn
    scale = np.abs(want).max()
    np.testing.assert_allclose(stress[1], want, rtol=1e-9, atol=1e-12 * scale)
    np.testing.assert_allclose(stress[0], want / 2, rtol=1e-9, atol=1e-12 * scale)
    np.testing.assert_allclose(stress[2], want / 2, rtol=1e-9, atol=1e-12 * scale)
