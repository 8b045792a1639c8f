"""The 'compact' bed preparation: a bed at rest with the settle method's statistics."""

import numpy as np
import pytest

from granimpact.config import ImpactConfig, apply_params
from granimpact.dem.bed import Bed, bed_path, prepare_bed
from granimpact.errors import InputError


def _cfg(method, n, width, height, **extra):
    return apply_params(ImpactConfig(), {"bed.n": n, "bed.width": width, "bed.height": height,
                                         "bed.method": method, **extra})


def test_compact_bed_at_rest_and_cached(tmp_path):
    cfg = _cfg("compact", 300, 20.0, 20.0)
    bed = prepare_bed(cfg, cache_dir=tmp_path, threads=1)
    s = bed.stats
    # at rest: the floor carries the weight (3 %, the preload's criterion) and the residual
    # kinetic energy is below the method's bound (100 x settle_ke)
    assert abs(s["wall_load_ratio"] - 1.0) < 0.03
    assert s["settled"] and s["ke_final"] < 100 * cfg.bed.settle_ke
    # a frictionless pile of these disks packs to 0.84-0.86 in the bulk; a 20 d wide bed's
    # slab holds ~150 grains, whose boundary cells move the estimate by ~0.02
    assert 0.82 < s["packing_fraction"] < 0.88
    # mass balance: the surface sits where the grains' area at that packing puts it, to
    # within a grain (the surface layer is looser than the bulk)
    g = bed.state.kind == 0
    area = float(np.sum(np.pi * bed.state.radius[g] ** 2))
    assert abs(s["surface_height"] - (0.5 + area / (s["packing_fraction"] * 20.0))) < 1.0
    assert s["coordination"] > 3.0  # a jammed frictionless packing: ~4 contacts per grain
    assert np.all(bed.state.vel == 0)
    again = prepare_bed(cfg, cache_dir=tmp_path, threads=1)
    assert again.cached and again.config.method == "compact"
    np.testing.assert_array_equal(again.state.pos, bed.state.pos)
    # the settle bed of the same fields is another cache entry
    assert bed_path(tmp_path, _cfg("settle", 300, 20.0, 20.0).bed_key()) != bed_path(
        tmp_path, cfg.bed_key())


def test_compact_bed_deterministic(tmp_path):
    cfg = _cfg("compact", 300, 20.0, 20.0)
    a = prepare_bed(cfg, use_cache=False, threads=1)
    b = prepare_bed(cfg, use_cache=False, threads=2)  # the same for any thread count
    np.testing.assert_array_equal(a.state.pos, b.state.pos)


def test_settle_bed_file_loads_as_settle(tmp_path):
    """A settle bed's file has no method field (as before); it loads as method 'settle'."""
    cfg = _cfg("compact", 300, 20.0, 20.0, **{"bed.relax_time": 5.0})
    bed = prepare_bed(cfg, use_cache=False, threads=1)
    bed.config = bed.config.model_copy(update={"method": "settle"})
    path = bed.save(tmp_path / "b.h5")
    assert Bed.load(path).config.method == "settle"


@pytest.mark.slow
def test_compact_matches_settle_statistics(tmp_path):
    """Both methods on the same 1500-grain bed (50 x 30 d): the settle bed is the reference.
    Tolerances: two independent packings of ~1000 bulk grains differ by ~0.005 in packing
    fraction and ~0.1 in coordination; the surface by a fraction of a grain."""
    new = prepare_bed(_cfg("compact", 1500, 50.0, 30.0), cache_dir=tmp_path, threads=0).stats
    old = prepare_bed(_cfg("settle", 1500, 50.0, 30.0), cache_dir=tmp_path, threads=0).stats
    assert abs(new["packing_fraction"] - old["packing_fraction"]) < 0.01
    assert abs(new["surface_height"] - old["surface_height"]) < 0.5
    assert abs(new["coordination"] - old["coordination"]) < 0.2
    assert new["steps"] < old["steps"] / 3


def test_frictionless_phases_do_not_depend_on_kt():
    """The compact method runs its frictionless phases with k_t = 0 even for model 1: with
    mu = 0 the Coulomb cap holds every tangential force at 0, so a spring cannot act. A
    300-grain pile falling with model 1's k_t and mu = 0 must move exactly (to the bit) as
    with k_t = 0, while its springs do fill (so k_t really enters the spring update)."""
    from granimpact.dem.bed import _frictionless
    from granimpact.dem.packing import placed_state
    from granimpact.dem.simulation import Simulation

    cfg = _cfg("compact", 300, 20.0, 20.0)
    start, _ = placed_state(cfg.bed)
    law1 = _frictionless(cfg.bed, cfg.contact.with_model(1))
    runs = []
    for law in (law1, law1.with_model(2)):
        sim = Simulation(start.copy(), law, dt=0.05, threads=1, drag=0.05)
        sim.run(1500)
        runs.append(sim)
    a, b = runs
    np.testing.assert_array_equal(a.state.pos, b.state.pos)
    np.testing.assert_array_equal(a.state.vel, b.state.vel)
    np.testing.assert_array_equal(a.state.omega, b.state.omega)
    assert np.count_nonzero(np.any(a.clist.spring, axis=1)) > 50 and not np.any(b.clist.spring)


def test_compact_damping_step_below_stability_of_light_grains():
    """With grains down to 0.25 d (polydispersity 0.75) the default damping step of 0.2 tau_c
    is above the stability bound of the lightest pairs: the phase takes a smaller step
    instead of failing, and the bed comes to rest."""
    from granimpact.dem.bed import _frictionless
    from granimpact.dem.simulation import Simulation

    cfg = _cfg("compact", 300, 20.0, 20.0, **{"bed.polydispersity": 0.75})
    bed = prepare_bed(cfg, use_cache=False, threads=1)
    s = bed.stats
    assert s["settled"] and s["damp_dt"] < 0.2
    # the scenario is real: the engine refuses this bed's pairs at 0.2 tau_c
    law = _frictionless(cfg.bed, cfg.contact).with_model(2)
    with pytest.raises(InputError, match="stability bound"):
        Simulation(bed.state.copy(), law, dt=0.2, threads=1)
    default = prepare_bed(_cfg("compact", 300, 20.0, 20.0), use_cache=False, threads=1).stats
    assert default["damp_dt"] == 0.2
    assert default["fall_dt"] == default["relax_dt"] == cfg.bed.compact_dt == 0.05


def test_compact_fall_and_relaxation_steps_below_stability_of_very_light_grains():
    """Grains down to 0.08 d (polydispersity 0.92) with static friction (model 1, k_t > 0):
    the stability bound of the lightest pairs is below the default 0.05 tau_c of the fall
    and relaxation, so those phases step more finely too, and the bed comes to rest; the
    engine refuses the material's law at 0.05 tau_c for these grains."""
    from granimpact.dem.simulation import Simulation

    cfg = _cfg("compact", 300, 20.0, 20.0, **{"bed.polydispersity": 0.92})
    cfg = cfg.model_copy(update={"contact": cfg.contact.with_model(1)})
    bed = prepare_bed(cfg, use_cache=False, threads=1)
    s = bed.stats
    assert s["settled"] and abs(s["wall_load_ratio"] - 1.0) < 0.03
    assert s["relax_dt"] < s["fall_dt"] < 0.05  # the tangential spring's mode is the stiffer
    with pytest.raises(InputError, match="stability bound"):
        Simulation(bed.state.copy(), cfg.contact, dt=0.05, threads=1)
