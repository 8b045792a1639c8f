"""Preload control (dem/preload.py): a bed settled at the default gravity, relaxed to a
fraction of it, carries that fraction of its weight on the bottom wall; impacts run at that
gravity and record it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granimpact.config import ImpactConfig, apply_params, config_hash
from granimpact.dem import prepare_bed
from granimpact.dem.preload import gravity_schedule
from granimpact.dem.simulation import Simulation
from granimpact.errors import InputError
from granimpact.kinds import GRAIN, WALL
from granimpact._util.provenance import ENGINE_VERSION

SMALL = dict(bed=dict(n=300, width=20.0, height=20.0, settle_ke=1e-6, relax_time=20.0),
             intruder=dict(diameter=4.0), run=dict(threads=1))


def _cfg(**params) -> ImpactConfig:
    return apply_params(ImpactConfig.model_validate(SMALL), params)


def test_schedule_is_linear_then_constant():
    g0 = 2.0
    assert gravity_schedule(0.0, g0, 0.1, 100.0) == pytest.approx(2.0)
    assert gravity_schedule(50.0, g0, 0.1, 100.0) == pytest.approx(1.1)   # halfway: (1+0.1)/2
    assert gravity_schedule(100.0, g0, 0.1, 100.0) == pytest.approx(0.2)
    assert gravity_schedule(1e4, g0, 0.1, 100.0) == pytest.approx(0.2)


def test_config_range_and_bed_key():
    for bad in (0.0, -0.1, 1.5, math.nan):
        with pytest.raises(InputError, match="gravity_after"):
            _cfg(**{"bed.gravity_after": bad})
    with pytest.raises(InputError, match="gravity_ramp"):
        _cfg(**{"bed.gravity_ramp": 0.0})
    plain = _cfg()
    # default beds keep the key they had before the gravity fields existed
    old = config_hash({"bed": plain.bed.model_dump(exclude={"gravity_after", "gravity_ramp",
                                                              "method", "compact_dt",
                                                              "compact_damp_dt"}),
                       "contact": plain.contact.model_dump(exclude={"intruder"}),
                       "dt": plain.run.dt, "skin": plain.run.skin, "engine": ENGINE_VERSION})
    assert plain.bed_key() == old
    low = _cfg(**{"bed.gravity_after": 0.1})
    assert low.bed_key() != plain.bed_key()
    assert _cfg(**{"bed.gravity_after": 0.1, "bed.gravity_ramp": 50.0}).bed_key() != low.bed_key()
    assert low.gravity == pytest.approx(0.1 * plain.contact.gravity)


def _bottom_wall_load(bed, gravity) -> float:
    """Upward force of the bottom wall particles on the grains (contact forces only)."""
    s = bed.state
    sim = Simulation(s, bed.contact, dt=0.02, gravity=gravity, threads=1)
    c = sim.contacts()
    bottom = (s.kind == WALL) & (s.pos[:, 1] < 1.0)
    # force on body i is +f, on j is -f; sum what the bottom wall gives the grains
    up = np.where(bottom[c["j"]] & (s.kind[c["i"]] == GRAIN), c["fy"], 0.0).sum()
    up += np.where(bottom[c["i"]] & (s.kind[c["j"]] == GRAIN), -c["fy"], 0.0).sum()
    return float(up)


@pytest.mark.slow
def test_relaxed_bed_carries_the_scaled_weight(tmp_path):
    base = _cfg()
    low = _cfg(**{"bed.gravity_after": 0.1, "bed.gravity_ramp": 50.0})
    bed0 = prepare_bed(base, cache_dir=tmp_path, threads=1)
    bed = prepare_bed(low, cache_dir=tmp_path, threads=1)
    g = bed.state.kind == GRAIN
    weight = float(bed.state.mass[g].sum())
    # statics of a bed at rest: the bottom wall carries the whole weight (side walls are
    # periodic, the top wall is 40 d away). 5 %: the residual creep of a packing with
    # kinetic friction only (k_t = 0) leaves unbalanced forces of a few % of the weight
    assert _bottom_wall_load(bed0, base.contact.gravity) == pytest.approx(
        weight * base.contact.gravity, rel=0.05)
    assert _bottom_wall_load(bed, low.gravity) == pytest.approx(weight * low.gravity, rel=0.05)
    st = bed.stats
    assert st["gravity_scale"] == 0.1 and st["settled_key"] == bed0.key
    assert st["ke_quenched"] < low.bed.settle_ke
    # the relaxed bed keeps the settled packing (the contacts only unload)
    assert st["packing_fraction"] == pytest.approx(bed0.stats["packing_fraction"], abs=0.01)
    assert st["coordination"] > 3
    # cached: the second call loads the same bed
    again = prepare_bed(low, cache_dir=tmp_path, threads=1)
    assert np.array_equal(again.state.pos, bed.state.pos)


@pytest.mark.slow
def test_impact_runs_at_the_scaled_gravity(tmp_path):
    from granimpact.dem.impact import run_impact
    from granimpact.io.runfile import load_run

    low = _cfg(**{"bed.gravity_after": 0.1, "bed.gravity_ramp": 50.0, "intruder.gap": 2.0,
                  "intruder.v0": 0.0, "run.t_max": 2.0, "run.t_contact_max": 200.0,
                  "run.snapshot_every": 1.0})
    res = run_impact(low, tmp_path / "run.h5", cache_dir=tmp_path, threads=1)
    assert res.summary["gravity"] == pytest.approx(0.1 * low.contact.gravity, rel=1e-12)
    assert res.summary["gravity_scale"] == 0.1
    # the intruder falls freely from rest through the 2 d gap at the scaled gravity:
    # contact after t = sqrt(2 gap / g) (its own weight is scaled with the grains')
    g = low.gravity
    t_fall = math.sqrt(2 * 2.0 / g)
    assert res.summary["t_contact"] == pytest.approx(t_fall, rel=0.02)
    run = load_run(tmp_path / "run.h5")
    assert run.config["bed"]["gravity_after"] == 0.1
