"""Stop conditions come back from the driver, whatever the recording interval.

The old impact loop inferred a stop from the number of rows a chunk recorded; with
``record_every`` >= 126 at dt = 0.02 a chunk holds one row, a stop is invisible and the run
never ends. These tests fail (time out) on that logic.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import tiny_config

from granimpact.dem.impact import run_impact
from granimpact.dem.simulation import Simulation
from granimpact.dem.state import State
from granimpact.dem.writers import Callback, Periodic, StopWhen, TimeInterval


@pytest.mark.timeout(120)
@pytest.mark.parametrize("record_every", [126, 250])
def test_sparse_recording_still_stops_at_t_max(tiny_bed, record_every):
    cfg = tiny_config(run={"t_max": 4.0, "record_every": record_every, "snapshot_every": 100.0})
    res = run_impact(cfg, bed=tiny_bed)
    assert res.stop_reason == "t_max"
    t = res.to_frame()["t"].to_numpy()
    # the stop is decided on a recorded step: the last row is the first at or past t_max
    step = record_every * cfg.run.dt
    assert 4.0 - 0.5 * cfg.run.dt <= t[-1] < 4.0 + step
    assert t[-2] < 4.0 - 0.5 * cfg.run.dt


@pytest.mark.timeout(120)
def test_no_contact_timeout_stops(tiny_bed):
    # launched 10 d above the bed, slowly: no contact within t_contact_max = 2 tau_c
    cfg = tiny_config(intruder={"gap": 10.0, "v0": 0.01}, run={"t_contact_max": 2.0,
                                                                "record_every": 126})
    res = run_impact(cfg, bed=tiny_bed)
    assert res.stop_reason == "no_contact"
    assert not res.summary["contacted"]


def _two_free_disks():
    return State(pos=[[2.0, 5.0], [8.0, 5.0]], vel=[[0.1, 0.0], [0.0, 0.0]], omega=[0.0, 0.0],
                 radius=[0.5, 0.5], mass=[1.0, 1.0], kind=[0, 0], width=20.0)


def test_driver_returns_the_first_reason_and_fires_on_trigger_steps():
    from granimpact.config import ContactConfig

    sim = Simulation(_two_free_disks(), ContactConfig(), dt=0.01, gravity=0.0, threads=1)
    seen = []
    writers = [Callback(lambda s: seen.append(s.steps), 7)]
    stops = [StopWhen(lambda s: s.steps >= 30, 5, reason="enough")]
    assert sim.run(100, writers, stops) == "enough"
    assert sim.steps == 30          # first multiple of 5 at or past 30
    assert seen == [7, 14, 21, 28]
    assert sim.run(3) is None and sim.steps == 33  # no stop condition: all steps done


def test_time_interval_trigger():
    on = Periodic(2)
    trig = TimeInterval(0.05, on)
    fired = [k for k in range(0, 21) if trig(k, k * 0.01)]
    # every 0.05 tau_c, checked only on even steps
    assert fired == [0, 6, 10, 16, 20]
    np.testing.assert_allclose(trig.next, 0.25)
