"""Neighbour lists, output and threading must not change the trajectory.

A pair that is in the list but not touching contributes exact zeros, and every body sums its
pair slots in partner order, so a different rebuild schedule, skin or thread count only adds
or removes +0.0 terms: the state is expected to be bit-identical (the issue allows 1e-12). The
system is a frictional pile (model 1, k_t = 0.8 k_n, so springs must survive every rebuild)
with a falling intruder of diameter 4 (the brute-force "big body" path of the search).
"""

from __future__ import annotations

import numpy as np
import pytest

from granimpact.config import ContactConfig
from granimpact.dem import Simulation, State
from granimpact.dem.writers import Callback

from reference_dem import lattice_system

CFG = ContactConfig(grain=dict(e=0.5, mu=0.5, kt_ratio=0.8), wall=dict(e=0.1, mu=0.9, kt_ratio=0.8))
NSTEPS = 1500
FIELDS = ("pos", "vel", "omega", "theta", "force", "torque")


def make_state():
    s = State(**lattice_system(n=200, width=16.0, seed=2, vscale=0.1))
    top = s.pos[:, 1].max()
    s.append(pos=(8.0, top + 3.0), vel=(0.0, -0.5), omega=0.0, radius=2.0, mass=16.0, kind=2)
    return s


def simulate(nsteps=NSTEPS, callback=None, every=0, chunks=1, **kw):
    kw.setdefault("threads", 1)
    sim = Simulation(make_state(), CFG, dt=0.02, gravity=0.02, **kw)
    for _ in range(chunks):
        sim.run(nsteps // chunks, [Callback(callback, every)] if callback else ())
    return sim


@pytest.fixture(scope="module")
def automatic():
    sim = simulate()
    # the run exercises what it should: many rebuilds, contacts carried over, the intruder in
    # contact, and static-friction springs present
    assert sim.clist.builds > 10
    ct = sim.contacts()
    assert len(ct["i"]) > 200
    assert np.any(sim.state.kind[ct["j"]] == 2) or np.any(sim.state.kind[ct["i"]] == 2)
    assert np.count_nonzero(np.hypot(*sim.clist.spring.T)) > 100
    return sim


def assert_same(a, b, exact=True):
    for f in FIELDS:
        x, y = getattr(a.state, f), getattr(b.state, f)
        if exact:
            assert np.array_equal(x, y), f"{f} differs by {np.abs(x - y).max():.3g}"
        else:
            assert np.abs(x - y).max() <= 1e-12, f"{f} differs by {np.abs(x - y).max():.3g}"


def test_rebuild_every_step(automatic):
    sim = simulate(rebuild_every=1)
    assert sim.clist.builds > NSTEPS
    assert_same(automatic, sim)


def test_rebuild_every_20_steps_with_large_skin(automatic):
    # skin 1 d: measured |v| < 0.85 d/tau_c, so in 20 steps (0.4 tau_c) a pair closes by < 0.7 d
    sim = simulate(rebuild_every=20, skin=1.0, skin_big=2.0)
    assert sim.clist.builds == NSTEPS // 20 + 1
    assert_same(automatic, sim)


def test_other_skins(automatic):
    assert_same(automatic, simulate(skin=0.1, skin_big=0.5))
    assert_same(automatic, simulate(skin=0.8, skin_big=3.0))


def test_output_in_callback_does_not_change_trajectory(automatic):
    seen = []

    def output(sim):
        ct = sim.contacts()
        load, stress = sim.body_loads(ct)
        e = sim.energies()
        seen.append((len(ct["i"]), float(load.sum()), e["e_el"]))

    sim = simulate(callback=output, every=1)
    assert len(seen) == NSTEPS
    assert_same(automatic, sim)


def test_chunked_run_and_threads(automatic):
    assert_same(automatic, simulate(chunks=15))
    assert_same(automatic, simulate(threads=2))


def test_scattered_body_order_is_detected(monkeypatch):
    """The lattice pile in its own (row) order has neighbours a few places apart in memory; a
    random permutation of the same bodies spreads them over ~0.29 N (the median of |i - j|
    for two independent uniform indices is (1 - 1/sqrt 2) N); a Simulation that keeps the
    given order warns about it (the re-sort itself: test_reorder)."""
    import granimpact.dem.simulation as simulation
    from granimpact.dem.neighbors import NeighborSearch, pair_index_span

    s = State(**lattice_system(n=2000, width=40.0, seed=2, vscale=0.0))
    shuffled = s.take(np.random.default_rng(0).permutation(s.n))
    ordered_span = pair_index_span(NeighborSearch().build(s))
    scattered_span = pair_index_span(NeighborSearch().build(shuffled))
    assert ordered_span <= 2 * 40  # within two rows of 40 d
    assert 0.2 * s.n < scattered_span < 0.4 * s.n
    monkeypatch.setattr(simulation, "ORDER_CHECK_BODIES", 1000)
    with pytest.warns(RuntimeWarning, match="spatial order"):
        Simulation(shuffled, CFG, dt=0.02, gravity=0.02, threads=1, reorder="off")
    import warnings
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        Simulation(s, CFG, dt=0.02, gravity=0.02, threads=1, reorder="off")
    assert not [w for w in caught if "spatial order" in str(w.message)]
