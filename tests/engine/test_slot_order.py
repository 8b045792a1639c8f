"""The order in which the force pass runs the disk slots (`kernels.disk_order`).

The order is a speed device: touching pairs grouped ahead of the listed pairs that do not
touch, block by block. Each slot writes only its own loads and spring, so any order of the
disk slots must give the same bits; and every disk slot must be run exactly once.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from granimpact.config import ContactConfig
from granimpact.dem import kernels
from granimpact.dem.simulation import Simulation
from granimpact.dem.state import State


def _sim(model: int, n: int = 3000, seed: int = 4) -> Simulation:
    """A dense random bed with a few thousand slots (several order blocks), mid-motion."""
    rng = np.random.default_rng(seed)
    side = np.sqrt(n) * 0.9  # packed closely enough that most listed pairs overlap
    pos = np.column_stack([rng.uniform(0, side, n), rng.uniform(0, side, n)])
    s = State(pos=pos, vel=rng.normal(0, 0.1, (n, 2)), omega=rng.normal(0, 0.1, n),
              radius=rng.uniform(0.4, 0.6, n), mass=np.ones(n), kind=np.zeros(n, np.int8),
              width=side)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = Simulation(s, ContactConfig().with_model(model), dt=0.005, gravity=0.0,
                         threads=1)
    sim.run(10)
    return sim


def _touching(sim: Simulation) -> np.ndarray:
    """Which slots overlap now, from plain numpy geometry."""
    s, c = sim._s, sim.clist
    d = s.pos[sim.pi] - s.pos[c.j]
    d[:, 0] -= s.width * np.round(d[:, 0] / s.width)
    return np.hypot(d[:, 0], d[:, 1]) < s.radius[sim.pi] + s.radius[c.j]


def test_order_runs_each_disk_slot_once_touching_first_in_each_block():
    sim = _sim(1)
    order = kernels.disk_order(sim._s.pos, sim._s.radius, sim.pi, sim.clist.j, sim.prow,
                               sim._s.width)
    n = sim.clist.n_pairs
    assert n > 3 * kernels.ORDER_BLOCK  # several blocks, and a partial last one
    assert np.array_equal(np.sort(order), np.arange(n))  # disks only: all slots, once
    touch = _touching(sim)
    assert 0.2 < touch.mean() < 0.95  # both groups are well filled
    block = order // kernels.ORDER_BLOCK
    assert np.all(np.diff(block) >= 0)  # block by block
    for b in np.unique(block):
        run = order[block == b]
        t = touch[run]
        k = np.count_nonzero(t)
        assert t[:k].all() and not t[k:].any()  # the touching pairs first
        assert np.all(np.diff(run[:k]) > 0) and np.all(np.diff(run[k:]) > 0)


@pytest.mark.parametrize("model", [1, 2])
def test_any_order_of_the_disk_slots_gives_the_same_bits(model):
    sim = _sim(model)
    c, st = sim.clist, sim._s
    rng = np.random.default_rng(0)
    orders = [np.arange(c.n_pairs, dtype=np.int32), sim.order, sim.order[::-1].copy(),
              rng.permutation(c.n_pairs).astype(np.int32)]
    out = []
    for order in orders:
        spring, fpair = c.spring.copy(), np.zeros_like(c.fpair)
        epair, loads = np.zeros_like(sim.epair), np.full_like(sim.loads, np.nan)
        kernels.pair_forces(st.pos, st.vel, st.omega, st.radius, sim.pi, c.j, sim.prow,
                            spring, fpair, epair, sim.table.rows, st.width, sim.dt, True,
                            st.theta, *sim._shape_args, loads, sim.law, True, sim.sslots,
                            sim.m_eff, order)
        out.append((spring, fpair, epair, loads))
    assert not np.isnan(out[0][3]).any()  # every load slot written
    assert np.count_nonzero(out[0][1][:, 2]) > 1000  # many contacts
    for other in out[1:]:
        for a, b in zip(out[0], other):
            assert np.array_equal(a, b)
