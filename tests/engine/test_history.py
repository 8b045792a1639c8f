"""Contact history that survives: bed files with springs, carry by pair of body ids across an
appended body, and the rebuild guard with a fixed rebuild period."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

import granimpact as gi
from granimpact.config import ContactConfig
from granimpact.dem import Simulation, State
from granimpact.dem.bed import Bed, prepare_bed
from granimpact.dem.neighbors import NeighborSearch, pair_history, place_history
from granimpact.io.bedfile import read_bed
from granimpact.kinds import GRAIN, INTRUDER, WALL

from reference_dem import lattice_system


# -- carry by body-id pairs ------------------------------------------------------------------
def test_springs_are_carried_by_pair_ids_when_a_body_is_appended():
    s = State(**lattice_system(n=120, width=12.0, seed=1, vscale=0.0))
    search = NeighborSearch(0.3, 1.0, big_radius=1.5)
    old = search.build(s)
    rng = np.random.default_rng(0)
    old.spring[:] = rng.normal(size=old.spring.shape)  # a distinct spring in every slot
    before = pair_history(old, old.spring)
    s.append(pos=(6.0, s.pos[:, 1].max() + 0.5), vel=(0, 0), omega=0.0, radius=2.0, mass=16.0,
             kind=INTRUDER)
    new = search.build(s, old)
    after = pair_history(new, new.spring)
    old_pairs = {(i, j): sp for i, j, sp in zip(before["i"], before["j"], before["spring"])}
    new_pairs = {(i, j): sp for i, j, sp in zip(after["i"], after["j"], after["spring"])}
    # every old pair keeps its spring bit for bit; pairs with the new body start at zero
    assert set(old_pairs) <= set(new_pairs) or set(old_pairs) == set(new_pairs)
    for p, sp in old_pairs.items():
        assert np.array_equal(new_pairs[p], sp)
    first = new.first()
    assert np.all(new.spring[(new.j == s.n - 1) | (first == s.n - 1)] == 0.0)


def test_history_placed_into_a_fresh_list_and_bad_history_refused():
    s = State(**lattice_system(n=60, width=8.0, seed=3, vscale=0.0))
    search = NeighborSearch(0.3, 1.0, big_radius=1.5)
    a = search.build(s)
    a.spring[:] = np.arange(a.spring.size, dtype=float).reshape(a.spring.shape)
    h = pair_history(a, a.spring)
    b = search.build(s)  # no history
    vector = (np.zeros(b.n_pairs, bool), np.zeros((b.n_pairs, 2)))  # every slot a vector
    assert place_history(b, h, *vector) == 0
    assert np.array_equal(a.spring, b.spring)
    far = {"i": np.array([0]), "j": np.array([s.n - 1]), "spring": np.ones((1, 2))}
    assert place_history(b, far, *vector) == 1  # not neighbours: reported, not placed
    with pytest.raises(ValueError, match="i < j"):
        place_history(b, {"i": np.array([3]), "j": np.array([2]), "spring": np.ones((1, 2))},
                      *vector)
    # a slot that stores its spring along a tangent takes the vector's component along it:
    # odd slots with t = (0.6, 0.8), whose component of (2k, 2k + 1) is 1.2 (2k) + 0.8 (2k + 1)
    line = np.arange(b.n_pairs) % 2 == 1
    tangent = np.zeros((b.n_pairs, 2))
    tangent[line] = (0.6, 0.8)
    c = search.build(s)
    assert place_history(c, h, line, tangent) == 0
    assert np.array_equal(c.spring[~line], a.spring[~line])
    assert np.allclose(c.spring[line, 0], 0.6 * a.spring[line, 0] + 0.8 * a.spring[line, 1],
                       rtol=1e-15)
    assert not c.spring[line, 1].any()


# -- bed files -------------------------------------------------------------------------------
#: settled with its own friction, down to 1e-10 m d^2/tau_c^2 per grain: a bed settled only to
#: the default 1e-8 still creeps at ~1e-4 d/tau_c (sqrt(2 KE)), i.e. ~1e-2 d per 100 tau_c,
#: springs or not, which would hide what the springs do
MODEL1 = dict(bed=dict(n=200, width=14.0, height=16.0, settle_mu=None, settle_ke=1e-10,
                       relax_time=100.0, top_gap=10.0),
              intruder=dict(diameter=4.0),  # only the bed is used; it must fit below the top wall
              run=dict(threads=1))


def _model1_cfg():
    cfg = gi.ImpactConfig.model_validate(MODEL1)
    return cfg.model_copy(update={"contact": cfg.contact.with_model(1)})


@pytest.fixture(scope="module")
def model1_bed(tmp_path_factory):
    cfg = _model1_cfg()
    cache = tmp_path_factory.mktemp("beds")
    prepare_bed(cfg, cache_dir=cache, threads=1)
    (path,) = cache.glob("bed-*.h5")
    return cfg, path


def _leave_alone(bed: Bed, cfg, history, t=100.0):
    """Max grain displacement (d) and kinetic energy per grain (m d^2/tau_c^2), the largest
    over time, of the bed
    left alone for ``t`` tau_c (intruder 30 d above the surface, at rest, falling freely)."""
    s = bed.state.copy()
    g = s.kind == GRAIN
    top = s.pos[g, 1].max()
    s.append(pos=(0.5 * s.width, top + 30.0), vel=(0, 0), omega=0.0, radius=2.0, mass=16.0,
             kind=INTRUDER)
    sim = Simulation(s, cfg.contact, dt=cfg.run.dt, skin=cfg.run.skin, threads=1,
                     history=history)
    g = s.kind == GRAIN
    x0 = s.pos[g].copy()
    ke, moved = [], []
    for _ in range(int(round(t / 5.0))):  # sampled every 5 tau_c
        sim.run(int(round(5.0 / cfg.run.dt)))
        ke.append(0.5 * np.sum(s.mass[g] * np.sum(s.vel[g] ** 2, axis=1)) / g.sum())
        d = s.pos[g] - x0
        d[:, 0] -= s.width * np.round(d[:, 0] / s.width)
        moved.append(np.hypot(*d.T).max())
    # the intruder must not have reached the bed (free fall of 0.5 g t^2 < 30 d)
    assert s.pos[-1, 1] - 2.0 > top + 1.0
    return float(max(moved)), float(max(ke))


@pytest.mark.slow
def test_frictional_bed_with_its_springs_stays_put(model1_bed):
    cfg, path = model1_bed
    bed = Bed.load(path)
    assert bed.history is not None and len(bed.history["i"]) > 100
    assert read_bed(path)["version"] == 2
    moved, ke = _leave_alone(bed, cfg, bed.history)
    moved0, ke0 = _leave_alone(bed, cfg, None)  # the same bed with its springs dropped
    print(f"with springs: max displacement {moved:.3g} d, max KE/grain {ke:.3g}; "
          f"without: {moved0:.3g} d, {ke0:.3g}")
    # limit 1e-3 d in 100 tau_c (measured at most 6.6e-4 d); KE at rest level: within 10x the
    # settling criterion 1e-10 (measured max 1.3e-10)
    assert moved < 1e-3
    assert ke < 10 * cfg.bed.settle_ke
    # without its springs the same bed slides (measured 0.05 d, KE up to 3e-7): the test
    # tells the two apart by more than 10x in displacement and 100x in energy
    assert moved0 > 1e-2 and ke0 > 100 * ke


def test_old_bed_file_without_springs_is_read_and_a_frictional_one_flagged(tmp_path):
    """Version-2 files round-trip the history; a version-1 file is read without one, and a
    frictional bed read so is flagged (`needs_history`: prepare_bed settles it again)."""
    from granimpact.config import BedConfig

    rng = np.random.default_rng(0)
    n = 5
    state = State(pos=rng.random((n, 2)) * 5, vel=np.zeros((n, 2)), omega=np.zeros(n),
                  radius=np.full(n, 0.5), mass=np.ones(n), kind=np.zeros(n, np.int8), width=5.0)
    bed_cfg = BedConfig(n=5, width=5.0, height=5.0)
    hist = {"i": np.array([0, 1], np.int32), "j": np.array([2, 4], np.int32),
            "spring": np.array([[1e-3, -2e-3], [3e-4, 0.0]])}
    for model, needs in ((1, True), (2, False)):
        contact = ContactConfig().with_model(model)
        p = Bed(state, bed_cfg, contact, {"surface_height": 1.0}, "k", hist).save(
            tmp_path / f"m{model}.h5")
        back = Bed.load(p)
        for k in ("i", "j", "spring"):
            assert np.array_equal(back.history[k], hist[k])
        with h5py.File(p, "r+") as f:  # make it a version-1 file: no contact list
            del f["contacts"]
            f.attrs["version"] = 1
        old = Bed.load(p)
        assert old.history is None and old.needs_history is needs
        assert np.array_equal(old.state.pos, state.pos)


# -- no missed contacts ------------------------------------------------------------------------
def test_fixed_rebuild_period_still_rebuilds_when_a_body_moved_too_far():
    """A grain at 1 d/tau_c aimed at a resting one 2 d away (farther than the 0.3 d skin, so
    the pair is not in the first list). With rebuild_every = 1000 and the old policy (rebuild
    only every 1000 steps) they pass through each other within 250 steps; now the
    displacement test forces a rebuild and they collide (elastic, equal masses: the velocities
    are exchanged, to O(dt^2))."""
    c = ContactConfig(grain=dict(e=1.0, mu=0.0, kt_ratio=0.0))
    s = State(pos=[[2.0, 5.0], [5.0, 5.0]], vel=[[1.0, 0.0], [0.0, 0.0]], omega=[0.0, 0.0],
              radius=[0.5, 0.5], mass=[1.0, 1.0], kind=[GRAIN, GRAIN], width=20.0)
    sim = Simulation(s, c, dt=0.02, gravity=0.0, skin=0.3, rebuild_every=1000, threads=1)
    assert sim.clist.n_pairs == 0
    sim.run(250)  # contact starts at t = 2, lasts ~1 tau_c
    assert s.vel[1, 0] == pytest.approx(1.0, abs=1e-2)
    assert s.vel[0, 0] == pytest.approx(0.0, abs=1e-2)
    assert s.pos[0, 0] < s.pos[1, 0]  # not passed through
    assert 1 < sim.clist.builds < 1000
