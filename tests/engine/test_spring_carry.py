"""The ``rotate`` spring, stored as its component along the tangent, against the vector
algorithm of LAMMPS's ``granular`` style; and its conversions to and from vectors (contact
history, a change of the carry, checkpoints of the former vector form)."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from granimpact.config import ContactConfig
from granimpact.dem import Simulation, State
from granimpact.dem.contact import (GRAIN, P_CLAMP, P_DAMP, P_K, P_KT, P_MU, ContactTable,
                                    contact_force, law_flags)

from reference_dem import lattice_system

CFG = ContactConfig(grain=dict(e=0.5, mu=0.5, kt_ratio=0.8), wall=dict(e=0.1, mu=0.9, kt_ratio=0.8))
FIELDS = ("pos", "vel", "omega", "force", "torque")


def _vector_rotate_step(xi, n, vt, dt, kt, eta_t, fcap):
    """One step of the vector spring as LAMMPS's granular style carries it (written from its
    description, not from the package): drop the normal component, rescale to the old length,
    add v_t dt; trial force -k_t xi - eta_t v_t; above fcap, scale the force down and reset
    xi = -(F + eta_t v_t) / k_t. Returns (force, xi)."""
    old = np.linalg.norm(xi)
    xi = xi - np.dot(xi, n) * n
    new = np.linalg.norm(xi)
    if new > 0.0:
        xi = xi * (old / new)
    xi = xi + vt * dt
    f = -kt * xi - eta_t * vt
    if np.linalg.norm(f) > fcap:
        f = f * (fcap / np.linalg.norm(f))
        xi = -(f + eta_t * vt) / kt
    return f, xi


def test_line_spring_is_the_rotated_vector_spring():
    """A pair that rolls round, slides and sticks over 400 steps: the law's force and spring
    (component s along t) against the vector algorithm, step by step."""
    prm = ContactTable(CFG.with_model(1)).rows
    row = 3 * GRAIN + GRAIN
    dt, ri, rj, m_eff = 0.02, 0.5, 0.45, 0.25
    k, kt, mu = prm[row, P_K], prm[row, P_KT], prm[row, P_MU]
    eta_n = prm[row, P_DAMP] * m_eff  # the linear law's mass-velocity dashpot
    eta_t = 0.5 * eta_n
    law = law_flags(prm)
    rng = np.random.default_rng(7)
    angle, s, xi = 0.3, 0.0, np.zeros(2)
    sliding = 0
    for step in range(400):
        angle += rng.uniform(-0.05, 0.05)  # the pair turns by up to 3 degrees a step
        n = np.array([math.cos(angle), math.sin(angle)])
        t = np.array([-n[1], n[0]])
        r = ri + rj - rng.uniform(0.005, 0.02)
        v = rng.normal(0.0, 0.3 if step % 50 < 10 else 0.01, 2)  # bursts that slide
        wi, wj = rng.normal(0.0, 0.2, 2)
        hit, fx, fy, fn, ft, s, s1, _, _ = contact_force(
            r * n[0], r * n[1], ri, rj, v[0], v[1], wi, wj, m_eff, s, 0.0, dt, prm, row, law)
        assert hit and s1 == 0.0
        cv = v + (ri * wi + rj * wj) * np.array([n[1], -n[0]])
        vn = np.dot(cv, n)
        fn_ref = k * (ri + rj - r) - eta_n * vn
        if prm[row, P_CLAMP] != 0.0:
            fn_ref = max(fn_ref, 0.0)
        f_ref, xi = _vector_rotate_step(xi, n, cv - vn * n, dt, kt, eta_t, mu * abs(fn_ref))
        sliding += abs(np.linalg.norm(f_ref) - mu * abs(fn_ref)) < 1e-12 * abs(fn_ref)
        # round-off only: the two forms differ by a few ulp per step (the reference's
        # rescale), and a sliding step resets both from the same capped force
        scale = max(abs(fn_ref), 1e-3)
        assert fn == pytest.approx(fn_ref, abs=1e-12 * scale)
        assert np.allclose([fx, fy], fn_ref * n + f_ref, rtol=0.0, atol=1e-11 * scale)
        assert np.allclose(s * t, xi, rtol=0.0, atol=1e-11 * max(np.linalg.norm(xi), 1e-6))
    assert 20 < sliding < 380  # both regimes were exercised


def _state():
    return State(**lattice_system(n=150, width=14.0, seed=4, vscale=0.2, y0=1.0))


def _settled(contact=CFG):
    sim = Simulation(_state(), contact, dt=0.02, gravity=0.02, threads=1)
    sim.run(600)
    assert np.count_nonzero(sim.clist.spring[:, 0]) > 100  # springs to carry
    return sim


def _assert_close(a, b, tol):
    for f in FIELDS:
        x, y = getattr(a.state, f), getattr(b.state, f)
        assert np.abs(x - y).max() <= tol, f"{f} differs by {np.abs(x - y).max():.3g}"


def test_history_vectors_are_tangent_and_read_back():
    sim = _settled()
    h = sim.history()
    s = sim.state
    d = s.pos[h["i"]] - s.pos[h["j"]]
    d[:, 0] -= s.width * np.round(d[:, 0] / s.width)
    n = d / np.linalg.norm(d, axis=1)[:, None]
    length = np.linalg.norm(h["spring"], axis=1)
    assert len(h["i"]) > 100
    assert np.all(np.abs(np.einsum("ij,ij->i", h["spring"], n)) <= 1e-12 * length)
    # the vector is the spring of i relative to j, so the force it stores on i, -k_t xi,
    # has the sign of F_t along t = (-n_y, n_x) (`contacts`' own normals); the dashpot and
    # the bed's remaining motion flip it for a few pairs (84 % agree here; 16 % if reversed)
    ct = sim.contacts()
    tan = {(i, j): (ft, np.array([-ny, nx]))
           for i, j, ft, nx, ny in zip(ct["i"], ct["j"], ct["ft"], ct["nx"], ct["ny"])}
    agree = [np.sign(-sp @ tan[(i, j)][1]) == np.sign(tan[(i, j)][0])
             for i, j, sp in zip(h["i"], h["j"], h["spring"]) if (i, j) in tan]
    assert len(agree) > 80 and np.mean(agree) > 0.7
    # the stuck pairs (|F_t| well below mu F_n; mu >= 0.5 for every pair here)
    stuck = {(i, j): ft for i, j, fn, ft in zip(ct["i"], ct["j"], ct["fn"], ct["ft"])
             if 0.0 < abs(ft) < 0.9 * 0.5 * fn}
    # a simulation started from the state and this history has the same springs: its first
    # force pass takes no time (dt = 0), so only the pairs at the Coulomb limit, whose springs
    # that pass resets from the present velocities, may change
    twin = Simulation(copy.deepcopy(s), CFG, dt=0.02, gravity=0.02, threads=1, history=h)
    assert twin.history_dropped == 0
    back = {(i, j): sp for i, j, sp in zip(*twin.history().values())}
    checked = 0
    for i, j, sp in zip(h["i"], h["j"], h["spring"]):
        if (i, j) in stuck and (j, i) not in stuck:
            assert np.allclose(back[(i, j)], sp, rtol=0.0, atol=4e-16 * np.linalg.norm(sp))
            checked += 1
    assert checked > 50


def test_a_change_of_the_carry_keeps_the_springs():
    sim = _settled()
    before = sim.spring_vectors()
    sim.set_contact(CFG.model_copy(update={"spring": "project"}))
    assert np.count_nonzero(sim.clist.spring[:, 1]) > 100  # now stored as vectors
    assert np.allclose(sim.spring_vectors(), before, rtol=0.0, atol=1e-16)
    sim.set_contact(CFG)
    assert not sim.clist.spring[:, 1].any()
    assert np.allclose(sim.spring_vectors(), before, rtol=0.0, atol=1e-16)


def test_a_checkpoint_of_vector_springs_is_read():
    sim = _settled()
    arrays = sim.checkpoint_arrays()
    assert arrays["spring_form"] == 2
    old = dict(arrays, spring=sim.spring_vectors())  # as a former granimpact wrote it
    del old["spring_form"]
    twin = Simulation(_state(), CFG, dt=0.02, gravity=0.02, threads=1)
    twin.restore(old)
    assert np.allclose(twin.clist.spring, sim.clist.spring, rtol=1e-14, atol=0.0)
    same = Simulation(_state(), CFG, dt=0.02, gravity=0.02, threads=1)
    same.restore(arrays)
    for s in (sim, twin, same):
        s.run(300)
    _assert_close(sim, same, 0.0)  # this version's checkpoint: bit for bit
    _assert_close(sim, twin, 1e-10)
