"""Unit checks of the contact law's functions: zero overlap, damping calibration, dt bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granimpact.config import ContactConfig
from granimpact.dem.contact import (GRAIN, MODE_MASS_VELOCITY, MODE_SCALE_FREE, WALL, ContactTable,
                                    contact_force, scale_free_coefficient)
from granimpact.dem.contact.damping import normal_dashpot
from granimpact.dem.contact.normal import power_spring
from granimpact.dem.contact.timestep import stable_dt, timestep_bounds


@pytest.mark.parametrize("alpha", [1.0, 1.4, 1.5])
def test_no_nan_at_exactly_zero_overlap(alpha):
    # a pair passes the contact test r^2 < (ri + rj)^2 but sqrt can round r up to ri + rj:
    # the overlap is then exactly 0, where a stiffness written k_t x^alpha / x is 0/0
    k = 4.9
    fel, energy, xa1 = power_spring(0.0, k, alpha)
    assert (fel, energy) == (0.0, 0.0)
    assert xa1 == (1.0 if alpha == 1.0 else 0.0)
    for mode in (MODE_MASS_VELOCITY, MODE_SCALE_FREE):
        assert np.isfinite(normal_dashpot(mode, 0.7, 0.5, k, alpha, xa1))
    # and the whole law at the smallest positive overlap stays finite
    cfg = ContactConfig(alpha=alpha).with_model(1)
    prm, row = ContactTable(cfg).rows, 3 * GRAIN + GRAIN
    dx = 1.0 - 2.0**-52
    out = contact_force(dx, 0.0, 0.5, 0.5, -0.1, 0.05, 0.3, -0.2, 0.5, 0.01, 0.02, 0.02, prm, row)
    assert out[0] and all(np.isfinite(out[1:]))


def test_scale_free_coefficient_of_the_linear_law_is_the_closed_form():
    # the ODE root finding (alpha -> 1) and the closed form 2L/sqrt(pi^2 + L^2) agree
    for e in (0.1, 0.5, 0.9):
        L = -math.log(e)
        closed = 2 * L / math.sqrt(math.pi**2 + L**2)
        assert scale_free_coefficient(1.0, e) == pytest.approx(closed, rel=1e-12)
        assert scale_free_coefficient(1.0 + 1e-9, e) == pytest.approx(closed, rel=1e-6)


def test_stable_dt_of_an_undamped_oscillator_is_two_over_omega():
    # velocity Verlet on x'' = -w^2 x is stable for w dt <= 2 (textbook result)
    for w2 in (1.0, 4.0, 30.0):
        assert stable_dt(w2, 0.0) == pytest.approx(2.0 / math.sqrt(w2), rel=1e-5)
    # damping in the half-step velocity lowers the bound
    assert stable_dt(4.0, 1.0) < stable_dt(4.0, 0.0)


def test_tangential_rotational_mode_sets_the_bound_of_model_1():
    # undamped (e = 1): the stuck contact of two disks gives the contact point the mass
    # m_eff / 3 (1/m + r^2/I = 3/m per disk), so omega_t^2 = 3 k_t / m_eff
    one = dict(e=1.0, mu=0.5, kt_ratio=0.8)
    cfg = ContactConfig(grain=one, wall=one)
    m_eff = 0.32
    b = timestep_bounds(cfg, {"grain-grain": (GRAIN, GRAIN, m_eff), "grain-wall": (GRAIN, WALL, 0.64)})
    assert b.stability_mode == "grain-grain tangential-rotational"
    assert b.stability == pytest.approx(2.0 / math.sqrt(3 * 0.8 * cfg.stiffness / m_eff), rel=1e-5)
    assert b.stability < 2.0 / math.sqrt(cfg.stiffness / m_eff)  # the normal mode's bound


def _two_grains():
    from granimpact.dem.state import State

    return State(pos=[[1.0, 1.0], [2.5, 1.0]], vel=[[0.0, 0.0], [0.0, 0.0]], omega=[0.0, 0.0],
                 radius=[0.4, 0.4], mass=[0.64, 0.64], kind=[GRAIN, GRAIN], width=10.0)


def test_simulation_refuses_an_unstable_dt_and_warns_about_an_inaccurate_one():
    import warnings

    from granimpact.dem.simulation import Simulation
    from granimpact.errors import InputError

    c = ContactConfig(damping="exact_pair").with_model(1)
    b = timestep_bounds(c, {"grain-grain": (GRAIN, GRAIN, 0.32)})
    with pytest.raises(InputError, match=r"run\.dt = .* stability bound .*tangential"):
        Simulation(_two_grains(), c, dt=1.05 * b.stability, gravity=0.0, threads=1)
    with pytest.warns(RuntimeWarning, match=r"run\.dt = .* accuracy bound"):
        Simulation(_two_grains(), c, dt=min(0.95 * b.stability, 3 * b.accuracy), gravity=0.0,
                   threads=1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Simulation(_two_grains(), c, dt=0.9 * b.accuracy, gravity=0.0, threads=1)


def test_lammps_writer_refuses_conventions_lammps_does_not_have():
    from granimpact.errors import InputError
    from granimpact.interop.lammps import pair_lines

    lines = pair_lines(ContactConfig().with_model(1))
    assert lines[0] == "pair_style granular" and len(lines) == 7  # 6 type pairs
    assert all("linear_history" in ln and "mass_velocity" in ln for ln in lines[1:])
    for field, value in [("lever_arm", "radius"), ("spring", "project"),
                         ("slide_reset", "elastic"), ("alpha", 1.5)]:
        with pytest.raises(InputError, match=field):
            pair_lines(ContactConfig(**{field: value}))
