"""Depth measures of an impact: first contact on every step, z_rest, and the dt guard's
warning policy."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import granimpact as gi
from granimpact.config import BedConfig, ContactConfig
from granimpact.dem import Simulation, State
from granimpact.dem.bed import Bed
from granimpact.dem.contact import timestep
from granimpact.dem.impact import rest_depth
from granimpact.kinds import GRAIN, WALL


def _layer_bed(width=20.0) -> Bed:
    """One layer of unit grains resting on a row of wall particles (a bed in miniature)."""
    nw = int(width)
    xs = np.arange(nw) + 0.5
    pos = np.concatenate([np.column_stack([xs, np.full(nw, 1.0)]),
                          np.column_stack([xs, np.zeros(nw)])])
    n = len(pos)
    kind = np.array([GRAIN] * nw + [WALL] * nw, np.int8)
    state = State(pos=pos, vel=np.zeros((n, 2)), omega=np.zeros(n), radius=np.full(n, 0.5),
                  mass=np.ones(n), kind=kind, width=width)
    return Bed(state, BedConfig(n=nw, width=width, height=5.0), ContactConfig(),
               {"surface_height": 1.5}, "layer")


def test_first_contact_found_on_every_step_whatever_record_every_is():
    bed = _layer_bed()
    tc = {}
    for every in (1, 10):
        cfg = gi.ImpactConfig.model_validate(dict(
            bed=dict(n=20, width=20.0, height=5.0), intruder=dict(diameter=4.0, v0=0.7, gap=0.05),
            run=dict(t_max=2.0, record_every=every, threads=1)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            tc[every] = gi.run_impact(cfg, bed=bed).summary["t_contact"]
    dt = 0.02
    k = round(tc[1] / dt)
    # the case discriminates: contact falls between recorded steps of record_every = 10, where
    # detection on recorded steps only would have been up to 9 steps late
    assert k % 10 != 0
    assert tc[10] == pytest.approx(tc[1], abs=1e-9)  # the same step, not merely within dt
    # and it is the step the free flight predicts: gap 0.05 d at 0.7 d/tau_c (gravity adds
    # < 1e-4 d over 0.1 tau_c), first force on the first step with an overlap
    assert tc[1] == pytest.approx(math.ceil(0.05 / 0.7 / dt) * dt, abs=dt)


def test_rest_depth_on_a_synthetic_series():
    t = np.arange(-5.0, 200.0, 0.5)
    # sinks at 0.1 d/tau_c until t = 50, then creeps at 5e-4 (below rest_speed 1e-3) with one
    # burst at t = 80 (speed 0.01) that restarts the clock
    speed = np.where(t < 50, 0.1, 5e-4)
    speed[t == 80.0] = 0.01
    z = np.cumsum(speed) * 0.5
    t_rest, z_rest = rest_depth(t, speed, z, rest_speed=1e-3, rest_time=50.0)
    # the first stretch starts at 50 and breaks at 80 (30 < 50); the second starts at 80.5
    assert t_rest == pytest.approx(130.5)
    assert z_rest == pytest.approx(z[t == 130.5][0])
    # samples before first contact (t < 0) do not count, even when slow
    t2 = np.arange(-100.0, 20.0, 1.0)
    assert math.isnan(rest_depth(t2, np.zeros_like(t2), t2, 1e-3, 50.0)[1])


def test_rest_depth_nan_when_never_at_rest():
    t = np.linspace(0, 400, 2001)
    speed = 2e-3 + 1e-3 * np.sin(t)  # creeping just above rest_speed, forever
    t_rest, z_rest = rest_depth(t, speed, np.cumsum(speed), rest_speed=1e-3, rest_time=50.0)
    assert math.isnan(t_rest) and math.isnan(z_rest)


def _grains_and_wall():
    return State(pos=[[1.0, 3.0], [2.5, 3.0], [5.0, 0.0]], vel=np.zeros((3, 2)),
                 omega=np.zeros(3), radius=[0.4, 0.4, 0.5], mass=[0.64, 0.64, 1.0],
                 kind=[GRAIN, GRAIN, WALL], width=10.0)


def test_accuracy_warning_once_per_process_naming_pairs_and_a_dt(monkeypatch):
    monkeypatch.setattr(timestep, "_WARNED", set())
    c = ContactConfig()  # the paper's damping: the walls' e = 0.1 is out of reach
    b = timestep.timestep_bounds(c, timestep.pair_masses(_grains_and_wall()))
    assert b.unreachable == ["grain-wall"] and b.modes["grain-wall"]["restitution"] < 0.05
    assert b.accuracy_pair == "grain-grain"
    with pytest.warns(RuntimeWarning) as rec:
        Simulation(_grains_and_wall(), c, dt=0.02, gravity=0.0, threads=1)
    (w,) = rec
    msg = str(w.message)
    assert "grain-grain" in msg and "grain-wall" not in msg
    assert f"run.dt <= {b.modes['grain-grain']['accurate']:.3g}" in msg
    with warnings.catch_warnings():  # the same configuration again: no second warning
        warnings.simplefilter("error")
        Simulation(_grains_and_wall(), c, dt=0.02, gravity=0.0, threads=1)
    with pytest.warns(RuntimeWarning, match="grain-grain"):  # another dt: warned again
        Simulation(_grains_and_wall(), c, dt=0.03, gravity=0.0, threads=1)


def test_reachable_wall_pair_is_still_guarded(monkeypatch):
    """With exact_pair damping the wall reaches its e: it is guarded like any pair."""
    monkeypatch.setattr(timestep, "_WARNED", set())
    c = ContactConfig(damping="exact_pair")
    b = timestep.timestep_bounds(c, timestep.pair_masses(_grains_and_wall()))
    assert b.unreachable == []
    assert b.modes["grain-wall"]["restitution"] == pytest.approx(0.1, abs=2e-3)
