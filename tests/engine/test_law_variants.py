"""The contact law compiled for a variant (`contact.law_flags`) against the general law.

A variant leaves out the branches its table never takes; it must give the same forces,
springs and energies as the general law (law bits 0, which reads every convention from the
row), up to the last bits that the compiler's fused multiply-adds may change: 1e-13 relative
is a few ulps per operation over the law's some thirty operations.
"""

from __future__ import annotations

import numpy as np
import pytest

from granimpact.config import ContactConfig
from granimpact.dem.contact import (GRAIN, INTRUDER, LAW_LINEAR_MV, LAW_NO_SPRING, WALL,
                                    ContactTable, contact_force, law_flags, law_of, law_tag)
from granimpact.dem.contact.law import LAW_BITS, LAW_CONTACT_LEVER, LAW_NO_CLAMP

REL = 1e-13


def test_law_tag_carries_every_combination():
    assert [law_of(law_tag(k)) for k in range(2**LAW_BITS)] == list(range(2**LAW_BITS))
    types = {tuple(a.dtype for a in law_tag(k)) for k in range(2**LAW_BITS)}
    assert len(types) == 2**LAW_BITS  # one argument type, so one compiled kernel, per law


@pytest.mark.parametrize("cfg,bits", [
    (ContactConfig().with_model(2), LAW_LINEAR_MV | LAW_NO_SPRING | LAW_CONTACT_LEVER
     | LAW_NO_CLAMP),
    (ContactConfig().with_model(1), LAW_LINEAR_MV | LAW_CONTACT_LEVER | LAW_NO_CLAMP),
    (ContactConfig(alpha=1.5).with_model(2), LAW_NO_SPRING | LAW_CONTACT_LEVER | LAW_NO_CLAMP),
    (ContactConfig(lever_arm="radius", clamp_damping=True).with_model(1), LAW_LINEAR_MV),
])
def test_flags_say_what_every_row_holds(cfg, bits):
    assert law_flags(ContactTable(cfg).rows) == bits


def _cases(seed=3, n=400):
    """Overlapping pairs: sticking and sliding, approaching and separating, some springs."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        ri, rj = rng.uniform(0.4, 0.6, 2)
        dist = (ri + rj) * rng.uniform(0.9, 0.999)
        a = rng.uniform(0, 2 * np.pi)
        yield (dist * np.cos(a), dist * np.sin(a), ri, rj, *rng.normal(0, 0.3, 2),
               *rng.normal(0, 0.5, 2), rng.uniform(0.3, 1.0), *rng.normal(0, 0.02, 2))


@pytest.mark.parametrize("cfg", [ContactConfig().with_model(2), ContactConfig().with_model(1),
                                 ContactConfig(alpha=1.5).with_model(1),
                                 ContactConfig(clamp_damping=True, spring="project",
                                               lever_arm="radius").with_model(1)])
def test_variant_gives_the_general_law(cfg):
    rows = ContactTable(cfg).rows
    law = law_flags(rows)
    assert law != 0
    n_slide = 0
    for row in (3 * GRAIN + GRAIN, 3 * GRAIN + WALL, 3 * GRAIN + INTRUDER):
        for case in _cases():
            general = contact_force(*case, 0.02, rows, row, 0)
            variant = contact_force(*case, 0.02, rows, row, law)
            assert general[0] and variant[0]
            a, b = np.array(general[1:]), np.array(variant[1:])
            scale = np.abs(a).max()
            assert np.all(np.abs(a - b) <= REL * scale), (row, case)
            n_slide += abs(general[4]) >= 0.999 * rows[row, 5] * abs(general[3])
    assert n_slide > 50  # the Coulomb branch was taken often enough to be compared


def test_compiled_variant_pass_matches_the_general_pass():
    # the kernel compiled with the law bits as a constant against the same kernel with none
    import warnings

    from granimpact.dem import kernels
    from granimpact.dem.simulation import Simulation
    from granimpact.dem.state import State

    rng = np.random.default_rng(1)
    n = 400
    pos = np.column_stack([rng.uniform(0, 20, n), rng.uniform(0, 20, n)])
    s = State(pos=pos, vel=rng.normal(0, 0.2, (n, 2)), omega=rng.normal(0, 0.2, n),
              radius=rng.uniform(0.4, 0.6, n), mass=np.ones(n), kind=np.zeros(n, np.int8),
              width=20.0)
    for model in (1, 2):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sim = Simulation(s.copy(), ContactConfig().with_model(model), dt=0.01, gravity=0.0,
                             threads=1)
        sim.run(20)
        c, st = sim.clist, sim._s
        out = []
        for law in (law_of(sim.law), 0):
            spring, fpair = c.spring.copy(), c.fpair.copy()
            epair, loads = sim.epair.copy(), sim.loads.copy()
            kernels.pair_forces(st.pos, st.vel, st.omega, st.radius, sim.pi, c.j,
                                sim.prow, spring, fpair, epair, sim.table.rows, st.width,
                                sim.dt, True, st.theta, *sim._shape_args, loads,
                                law_tag(law), True, sim.sslots, sim.m_eff,
                                sim.order)
            out.append((spring, fpair, epair, loads))
        assert np.count_nonzero(out[0][1][:, 2]) > n  # many contacts
        for a, b in zip(*out):
            assert np.allclose(a, b, rtol=REL, atol=REL * np.abs(b).max())


def test_branch_hint_keeps_the_condition():
    # `unlikely` only marks a branch for the compiler: both outcomes must come through, or
    # the Coulomb cap (which sits behind it) would never, or always, apply
    import numba as nb

    from granimpact.dem.contact.hints import unlikely

    @nb.njit
    def pick(x, limit):
        if unlikely(x > limit):
            return 1
        return 0

    assert [pick(x, 1.0) for x in (0.5, 1.0, 1.5, np.inf, np.nan)] == [0, 0, 1, 1, 0]
