"""Bodies kept in memory in a spatial order (``reorder``): the caller sees its own order.

The oracle is the same system run in its own order with ``reorder = "off"`` (the engine of the
other engine tests). A re-sorted run takes each body's force sum in another order, so the two
differ by round-off only: a few ulp per step, amplified by the pile's dynamics. Over the
short runs here that stays far below the tolerance of 1e-9 d (positions) used below, while a
mapping mistake (a wrong body, a spring or normal with the wrong sign, a pair of the wrong
bodies) shows up at order one of the compared quantity.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from granimpact.config import ContactConfig
from granimpact.dem import Simulation, State
from granimpact.dem import simulation as simulation_mod
from granimpact.dem.neighbors import NeighborSearch, pair_index_span

from reference_dem import lattice_system

# frictional with a tangential spring, so that springs (and their signs) matter
CFG = ContactConfig(grain=dict(e=0.5, mu=0.5, kt_ratio=0.8), wall=dict(e=0.1, mu=0.9, kt_ratio=0.8))
FIELDS = ("pos", "vel", "omega", "theta", "force", "torque")
TOL = 1e-9  # d, d/tau_c, ...: round-off of the sums only (see the module docstring)


def pile(n=2000, width=40.0):
    s = State(**lattice_system(n=n, width=width, seed=2, vscale=0.1))
    top = s.pos[:, 1].max()
    s.append(pos=(0.5 * width, top + 3.0), vel=(0.0, -0.5), omega=0.0, radius=2.0, mass=16.0,
             kind=2)
    return s


def sim_of(state, reorder, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the accuracy-bound notice
        return Simulation(state, CFG, dt=0.02, gravity=0.02, threads=1, reorder=reorder, **kw)


@pytest.fixture(scope="module")
def shuffle():
    rng = np.random.default_rng(5)
    s = pile()
    order = rng.permutation(s.n)
    return order


@pytest.fixture(scope="module")
def reference():
    """The pile in its own order, 300 steps: state, contacts and springs after 150 and 300."""
    sim = sim_of(pile(), "off")
    out = []
    for _ in range(2):
        sim.run(150)
        out.append({"state": {k: getattr(sim.state, k).copy() for k in FIELDS},
                    "contacts": sim.contacts(), "history": sim.history()})
    return out


def _by_pair(d, keys):
    return {(int(a), int(b)): tuple(d[k][m] for k in keys)
            for m, (a, b) in enumerate(zip(d["i"], d["j"]))}


def assert_matches(sim, ref, order):
    """``sim`` (run on the bodies ``order`` of the reference) against the reference."""
    inv = np.empty_like(order)
    inv[order] = np.arange(len(order))  # reference index of body k is order[k]
    for k in FIELDS:
        np.testing.assert_allclose(getattr(sim.state, k), ref["state"][k][order], rtol=0,
                                   atol=TOL, err_msg=k)
    # contacts and springs in body ids (of the permuted state), i < j; mapped to the
    # reference's ids a pair may come the other way round: its normal, its force on i and
    # (a disk pair) its spring change sign
    ct, h = sim.contacts(), sim.history()
    assert np.all(ct["i"] < ct["j"]) and np.all(h["i"] < h["j"])
    assert np.all(np.diff(ct["i"].astype(np.int64) * len(order) + ct["j"]) > 0)  # sorted
    rc = _by_pair(ref["contacts"], ("fn", "ft", "nx", "ny", "fx", "fy"))
    got = _by_pair(ct, ("fn", "ft", "nx", "ny", "fx", "fy"))
    assert len(got) == len(rc)
    for (a, b), v in got.items():
        ra, rb = order[a], order[b]
        sgn = 1.0 if ra < rb else -1.0
        w = rc[(min(ra, rb), max(ra, rb))]
        np.testing.assert_allclose(v, (w[0], w[1], sgn * w[2], sgn * w[3], sgn * w[4],
                                       sgn * w[5]), rtol=0, atol=1e-7)  # forces ~ k x ~ 1e1
    rh = {(int(a), int(b)): s for a, b, s in zip(ref["history"]["i"], ref["history"]["j"],
                                               ref["history"]["spring"])}
    assert len(h["i"]) == len(rh) > 100
    for a, b, sp in zip(h["i"], h["j"], h["spring"]):
        ra, rb = order[a], order[b]
        sgn = 1.0 if ra < rb else -1.0
        np.testing.assert_allclose(sp, sgn * rh[(min(ra, rb), max(ra, rb))], rtol=0, atol=TOL)


def test_scattered_bodies_are_sorted_in_memory_and_the_caller_keeps_its_order(reference, shuffle):
    state = pile().take(shuffle)
    assert pair_index_span(NeighborSearch().build(state)) > 0.2 * state.n
    sim = sim_of(state, "on")
    assert sim.sorts == 1 and sim.state is state  # the caller's object, in its order
    assert pair_index_span(sim.clist) < 100  # neighbours near in memory
    for ref in reference:
        sim.run(150)
        assert_matches(sim, ref, shuffle)
    # the caller's state object itself holds the latest step
    np.testing.assert_allclose(state.pos, reference[1]["state"]["pos"][shuffle], atol=TOL, rtol=0)


def test_a_resort_in_mid_run_carries_springs_and_forces(reference, shuffle):
    sim = sim_of(pile().take(shuffle), "off")
    assert sim.sorts == 0
    sim.run(150)
    assert_matches(sim, reference[0], shuffle)  # the given (scattered) order: the same run
    sim.reorder = "on"
    sim._sort_due = True  # as after a rebuild that found the order scattered
    sim.run(150)
    assert sim.sorts == 1
    assert_matches(sim, reference[1], shuffle)


def test_resort_is_triggered_by_rebuilds(monkeypatch, shuffle):
    monkeypatch.setattr(simulation_mod, "ORDER_CHECK_BUILDS", 1)
    sim = sim_of(pile().take(shuffle), "off")
    sim.reorder = "on"  # from now on the rebuilds check the order
    sim.run(300)
    assert sim.sorts == 1 and pair_index_span(sim.clist) < 100


def test_auto_sorts_large_states_only_and_off_warns(monkeypatch, shuffle):
    state = pile().take(shuffle)
    assert sim_of(state, "auto").sorts == 0  # 2,000 bodies: below ORDER_CHECK_BODIES
    monkeypatch.setattr(simulation_mod, "ORDER_CHECK_BODIES", 1000)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert sim_of(pile().take(shuffle), "auto").sorts == 1
        ordered = sim_of(pile(), "auto")
    assert ordered.sorts == 0 and ordered.tag is None  # already in order: nothing to do
    assert not [w for w in caught if "spatial order" in str(w.message)]
    with pytest.warns(RuntimeWarning, match="spatial order"):
        assert Simulation(pile().take(shuffle), CFG, dt=0.02, gravity=0.02, threads=1,
                          reorder="off").sorts == 0
    with pytest.raises(Exception, match="run.reorder"):
        Simulation(pile(), CFG, dt=0.02, gravity=0.02, reorder="sometimes")


def test_resorted_checkpoint_restarts_bit_identically(shuffle):
    state = pile().take(shuffle)
    sim = sim_of(state, "on")
    sim.run(100)
    arrays = sim.checkpoint_arrays()
    assert "tag" in arrays
    sim.run(100)
    # a new simulation of the checkpoint's state (in body-id order) picks its own order when
    # made; restoring puts the checkpoint's back, and the run goes on to the bit
    fresh = State(**{f.name: (np.copy(v) if isinstance(v := arrays[f.name], np.ndarray)
                              else v) for f in dataclasses.fields(State) if f.name != "shapes"})
    again = sim_of(fresh, "on")
    again.restore(arrays)
    again.run(100)
    for k in FIELDS:
        assert np.array_equal(getattr(again.state, k), getattr(sim.state, k)), k
    assert again.steps == sim.steps and again.sorts == sim.sorts == 1


def test_constrain_and_append_use_body_ids(shuffle):
    """Index arguments are body ids: holding the intruder (the last body) still holds it after
    a re-sort moved it in memory, and a body appended later is the next id."""
    last = len(shuffle) - 1  # the intruder, appended last
    state = pile().take(np.concatenate([shuffle[shuffle != last], [last]]))
    assert state.kind[last] == 2
    sim = sim_of(state, "on")
    assert sim.sorts == 1 and sim._mem(last) != last
    sim.constrain(last, fixed_x=True, fixed_rotation=True)
    sim.state.vel[last] = (0.1, -0.5)
    sim.state.omega[last] = 0.3
    sim.run(100)
    assert sim.state.vel[last, 0] == 0.1 and sim.state.omega[last] == 0.3
    y = float(sim.state.pos[:, 1].max()) + 5.0
    idx = sim.state.append(pos=(3.0, y), vel=(0.0, 0.0), omega=0.0, radius=0.5, mass=1.0, kind=0)
    sim.refresh()
    sim.run(50)
    # the appended grain falls freely: y(t) = y0 - g t^2 / 2 to round-off (velocity Verlet is
    # exact for a constant force)
    t = 50 * 0.02
    assert abs(sim.state.pos[idx, 1] - (y - 0.5 * 0.02 * t * t)) < 1e-12
    assert sim.state.vel[last, 0] == 0.1


def test_impact_on_a_shuffled_bed_matches_the_ordered_bed(tiny_bed, monkeypatch, tmp_path):
    """`run_impact` end to end: the intruder's record (read from the kernels at its memory
    position) and the run file's snapshots (in body ids) of a re-sorted run on a shuffled copy
    of the bed agree with the run on the bed in its own order."""
    from conftest import tiny_config

    from granimpact.dem import run_impact
    from granimpact.io.runfile import load_run

    monkeypatch.setattr(simulation_mod, "ORDER_SPAN_MIN", 10)  # a 300-grain bed counts
    order = np.random.default_rng(3).permutation(tiny_bed.state.n)
    inv = np.empty_like(order)
    inv[order] = np.arange(len(order))
    h = tiny_bed.history
    i, j, sp = inv[h["i"]], inv[h["j"]], np.array(h["spring"])
    flip = i > j
    sp[flip] *= -1.0  # the spring of i relative to j (all bed pairs are disk pairs)
    shuffled = dataclasses.replace(tiny_bed, state=tiny_bed.state.take(order), history={
        "i": np.minimum(i, j).astype(np.int32), "j": np.maximum(i, j).astype(np.int32),
        "spring": sp})
    runs = {}
    for name, bed, mode in (("given", tiny_bed, "off"), ("sorted", shuffled, "on")):
        cfg = tiny_config(run={"t_max": 10.0, "reorder": mode})
        res = run_impact(cfg, out=tmp_path / f"{name}.h5", bed=bed, csv=False)
        runs[name] = (res, load_run(tmp_path / f"{name}.h5"))
    (ra, a), (rb, b) = runs["given"], runs["sorted"]
    assert ra.summary["steps"] == rb.summary["steps"]
    assert ra.summary["memory_sorts"] == 0 and rb.summary["memory_sorts"] >= 1
    # ~1500 steps of an impact: the force on the intruder is a sum of many contacts, and
    # round-off grows with the bed's chaotic dynamics; 1e-6 (in d, d/tau_c, m d/tau_c^2 of
    # forces up to ~1e2) is still far below any mapping mistake (a wrong body: order one)
    for col in ("y", "vy", "fy"):
        np.testing.assert_allclose(b.series[col], a.series[col], rtol=0, atol=1e-6, err_msg=col)
    assert a.n_snapshots == b.n_snapshots >= 2
    n_bed = len(order)
    full = np.concatenate([order, np.arange(n_bed, len(a.radius))])  # the intruder stays last
    np.testing.assert_array_equal(b.radius, a.radius[full])
    for k in range(a.n_snapshots):
        sa, sb = a.snapshot(k), b.snapshot(k)
        np.testing.assert_allclose(sb.pos, sa.pos[full], rtol=0, atol=1e-6)
        assert sb.intruder_index == len(b.radius) - 1


def test_resorted_run_is_bit_identical_for_any_thread_count(shuffle):
    runs = []
    for threads in (1, 2):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            sim = Simulation(pile().take(shuffle), CFG, dt=0.02, gravity=0.02,
                             threads=threads, reorder="on")
        sim.run(200)
        assert sim.sorts == 1
        runs.append({k: getattr(sim.state, k).copy() for k in FIELDS})
    for k in FIELDS:
        assert np.array_equal(runs[0][k], runs[1][k]), k
