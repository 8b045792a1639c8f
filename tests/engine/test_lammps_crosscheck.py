"""Cross-code check: granimpact and LAMMPS ``pair_style granular`` integrate the same bed.

A small settled bed (300 grains on a row of fixed wall particles, periodic in x) with an
intruder striking it is written to a LAMMPS data file; both codes run 2000 steps of dt = 0.02
tau_c (40 tau_c, the intruder penetrates about 2 d) with the default conventions, and every
body's position is compared. LAMMPS is an independent implementation of the law, so this
catches mistakes that the engine and a reference written from the same notes would share.

Tolerance 1e-9 d. The two codes round differently (operation order, the density-to-mass
conversion, where x is wrapped), so they differ by round-off from the first step, and the
packing is mildly chaotic: moving one grain by 1e-12 d in granimpact alone changes positions
after these 2000 steps by up to 1.4e-10 d (model 1) and 1.4e-11 d (model 2), a growth of 15
to 140x. The observed code-to-code difference is 4e-11 d (model 1) and 3e-12 d (model 2).
1e-9 d leaves a factor 25 over that, while any change of the law (tangential damping, k_t,
the spring carry, the sliding reset, the disk inertia, the lever arm) moves bodies by 1e-3
d or more, which `test_a_changed_convention_is_caught` checks for the faults that can be
injected without editing the engine.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("lammps")

sys.path.insert(0, str(Path(__file__).parent))
import lammps_case as lc  # noqa: E402

from granimpact.config import ContactConfig  # noqa: E402
from granimpact.dem.contact import P_KT  # noqa: E402
from granimpact.dem.simulation import Simulation  # noqa: E402

STEPS = 2000
TOL = 1e-9  # d, see the module docstring


_CASES: dict = {}


def _case(model, tmp_path_factory):
    """The bed, its contact law and the LAMMPS frames of friction model 1 or 2 (computed once)."""
    if model not in _CASES:
        contact = ContactConfig().with_model(model)
        s0 = lc.settled_bed(contact)
        frames = lc.run_lammps(s0, contact, STEPS, tmp_path_factory.mktemp(f"lmp{model}"))
        _CASES[model] = (model, contact, s0, frames)
    return _CASES[model]


@pytest.fixture(params=[1, 2], ids=["model1", "model2"])
def case(request, tmp_path_factory):
    return _case(request.param, tmp_path_factory)


def test_lammps_reads_the_same_bodies(case):
    _, _, s0, frames = case
    f0 = frames[0]
    idx = f0["id"].astype(int) - 1
    assert lc.max_position_difference(s0, f0)[0] == 0.0
    # masses through the density column: within a few ulps
    np.testing.assert_allclose(f0["mass"], s0.mass[idx], rtol=1e-14)


def test_trajectories_agree(case):
    model, contact, s0, frames = case
    s = lc.run_granimpact(s0, contact, STEPS)
    diff, body = lc.max_position_difference(s, frames[STEPS])
    # the intruder really went into the bed and the grains moved (not a trivial agreement)
    assert s0.pos[-1, 1] - s.pos[-1, 1] > 1.5
    assert diff < TOL, f"model {model}: body {body} differs by {diff:.3g} d"


def _run_faulty(s0, contact, fault):
    s = s0.copy()
    if fault in ("spring", "lever_arm", "slide_reset"):
        contact = contact.model_copy(update={
            "spring": {"spring": "project"}, "lever_arm": {"lever_arm": "radius"},
            "slide_reset": {"slide_reset": "elastic"}}[fault])
    sim = Simulation(s, contact, dt=lc.DT, skin=0.3, skin_big=1.0, threads=1)
    if fault == "k_t":
        sim.table.params[..., P_KT] *= 2.0
    if fault == "sphere_inertia":  # m d^2 / 10 instead of the disk's m d^2 / 8
        sim.inv_inertia = sim.inv_inertia * 1.25
    sim.run(STEPS)
    return s


# model 2 has no tangential spring: the spring carry, the reset and k_t cannot change it
FAULTS = [(1, f) for f in ("spring", "lever_arm", "slide_reset", "k_t", "sphere_inertia")] + [
    (2, "lever_arm"), (2, "sphere_inertia")]


@pytest.mark.parametrize("model,fault", FAULTS)
def test_a_changed_convention_is_caught(model, fault, tmp_path_factory):
    _, contact, s0, frames = _case(model, tmp_path_factory)
    s = _run_faulty(s0, contact, fault)
    diff, _ = lc.max_position_difference(s, frames[STEPS])
    assert diff > 1e3 * TOL


@pytest.mark.parametrize("model", [1, 2])
def test_exact_pair_damping_and_clamp_agree(model, tmp_path):
    # 'exact_pair' is LAMMPS's coeff_restitution damping for hooke and the clamp its
    # limit_damping; measured differences 1.8e-10 d (model 1) and 1.1e-10 d (model 2): the
    # clamp makes contacts switch on and off, which amplifies round-off more
    contact = ContactConfig(damping="exact_pair", clamp_damping=True).with_model(model)
    s0 = lc.settled_bed(contact)
    frames = lc.run_lammps(s0, contact, STEPS, tmp_path)
    s = lc.run_granimpact(s0, contact, STEPS)
    diff, body = lc.max_position_difference(s, frames[STEPS])
    assert diff < TOL, f"model {model}: body {body} differs by {diff:.3g} d"
