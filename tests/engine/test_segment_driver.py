"""The segment driver (many steps per kernel call) against the one-step-at-a-time driver.

`Simulation.run` steps without returning to Python between the firings of writers and stops
that need the whole state; the writers and stops that read only the intruder's row get rows
recorded in the kernels, and a stop inside a segment makes the segment run again up to that
step. The per-step driver (every trigger asked on every step, each kernel called on its own)
is the reference: the two must agree to the bit, and the triggers' look-ahead (`peek`) must
name exactly the steps on which calling them step by step fires.
"""

from __future__ import annotations

import numpy as np
import pytest

import granimpact as gi
from granimpact.dem import simulation
from granimpact.dem.writers import Periodic, TimeInterval


def _firings(trigger, n, time_of):
    return [s for s in range(1, n + 1) if trigger(s, time_of(s))]


@pytest.mark.parametrize("dt, t0", [(0.02, 0.0), (0.013, 7.31), (0.1, -3.0)])
@pytest.mark.parametrize("period", [1, 3, 7])
@pytest.mark.parametrize("interval", [0.05, 0.3, 1.0])
def test_peek_names_the_steps_a_trigger_fires_on(dt, t0, period, interval):
    def time_of(s):  # as Simulation: t_start + steps * dt
        return t0 + s * dt

    n = 400
    calls = TimeInterval(interval, Periodic(period), start=t0 + 0.5)
    expected = _firings(calls, n, time_of)
    ahead = TimeInterval(interval, Periodic(period), start=t0 + 0.5)
    got, s = [], 1
    while True:
        s = ahead.peek(s, time_of)
        if s > n:
            break
        assert ahead(s, time_of(s)), "peek named a step on which the trigger does not fire"
        got.append(s)
        s += 1
    assert got == expected and len(got) > 2
    assert _firings(Periodic(period), 50, time_of) == [
        Periodic(period).peek(s, time_of) for s in range(1, 51)
        if Periodic(period).peek(s, time_of) == s]


def _small(**run):
    cfg = gi.ImpactConfig.model_validate(dict(
        bed=dict(n=300, width=20.0, height=20.0, settle_ke=1e-6, relax_time=20.0),
        intruder=dict(diameter=4.0),
        run={**dict(t_max=30.0, threads=1, snapshot_every=7.0, checkpoint_every=11.0), **run}))
    return cfg


def _both(cfg, tmp_path, monkeypatch):
    bed = gi.prepare_bed(cfg, cache_dir=tmp_path / "beds", threads=1)
    fused = gi.run_impact(cfg, out=tmp_path / "fused.h5", bed=bed)
    with monkeypatch.context() as m:
        m.setattr(simulation._RowPlan, "of", classmethod(lambda cls, w, s: None))
        each = gi.run_impact(cfg, out=tmp_path / "each.h5", bed=bed)
    return fused, each


def _same_runs(a, b):
    assert a.stop_reason == b.stop_reason
    assert a.series.columns.tolist() == b.series.columns.tolist()
    assert np.array_equal(a.series.to_numpy(), b.series.to_numpy(), equal_nan=True)
    ra, rb = gi.load_run(a.path), gi.load_run(b.path)
    assert ra.n_snapshots == rb.n_snapshots
    for k in range(ra.n_snapshots):
        sa, sb = ra.snapshot(k), rb.snapshot(k)
        assert sa.t == sb.t
        assert np.array_equal(sa.pos, sb.pos) and np.array_equal(sa.vel, sb.vel)


@pytest.mark.parametrize("model", [1, 2])
def test_segment_driver_is_the_per_step_driver(model, tmp_path, monkeypatch):
    cfg = _small()
    cfg = cfg.model_copy(update={"contact": cfg.contact.with_model(model)})
    fused, each = _both(cfg, tmp_path, monkeypatch)
    assert fused.stop_reason == "t_max"
    _same_runs(fused, each)


def test_a_stop_inside_a_segment_replays_to_its_step(tmp_path, monkeypatch):
    # at rest after a short time: the rest stop fires on a step inside a segment (segments end
    # on the health checks every 100 steps), so the segment is run again up to it
    cfg = _small(stop_at_rest=True, rest_speed=0.05, rest_time=1.3, t_max=200.0)
    fused, each = _both(cfg, tmp_path, monkeypatch)
    assert fused.stop_reason == "rest"
    assert fused.summary["steps"] % 100 != 0  # it did stop inside a segment
    _same_runs(fused, each)


def test_shaped_intruder_rows_carry_the_region_forces(tmp_path, monkeypatch):
    cfg = _small(record_every=3)
    cfg = cfg.model_copy(update={"intruder": cfg.intruder.model_copy(update=dict(
        shape="triangle", width=4.0, slope=1.0, tip_radius=0.2, theta0=0.05))})
    fused, each = _both(cfg, tmp_path, monkeypatch)
    regions = [c for c in fused.series.columns if c.startswith("fx_")]
    assert regions and np.any(fused.series[regions].to_numpy() != 0.0)
    _same_runs(fused, each)
