"""A tiny impact end to end: run file, CSV, first-contact origin, determinism and blow-ups."""

from __future__ import annotations

import json
import math

import h5py
import numpy as np
import pytest
from conftest import tiny_config

from granimpact.config import ImpactConfig
from granimpact.dem import prepare_bed, run_impact
from granimpact.io.runfile import load_run
from granimpact.io.runfile import SERIES_COLUMNS
from granimpact.errors import SimulationBlowup

TIMING_KEYS = {"wall_s", "particle_steps_per_s"}
config = tiny_config  # the shared tiny impact (tests/conftest.py)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    path = tmp_path_factory.mktemp("beds")
    prepare_bed(config(), cache_dir=path, threads=1)  # shared by the tests of this module
    return path


@pytest.fixture(scope="module")
def first_run(cache, tmp_path_factory):
    out = tmp_path_factory.mktemp("run1") / "r.h5"
    result = run_impact(config(), out=out, cache_dir=cache)
    return result, out


def test_run_file_contents(first_run, cache):
    result, out = first_run
    cfg = config()
    assert sorted(p.name for p in out.parent.iterdir()) == ["r.csv", "r.h5"]  # no temp files
    assert [p.name for p in cache.iterdir()] == [f"bed-{cfg.bed_key()}.h5"]
    run = load_run(out)
    assert list(run.series.columns) == list(SERIES_COLUMNS)
    assert run.summary["status"] == "ok" and run.summary["contacted"]
    assert run.intruder_diameter == 4.0
    assert run.dt == cfg.run.dt
    assert run.n_snapshots >= 3
    snap = run.snapshot(run.n_snapshots - 1)
    assert snap.pos.shape == (len(run.radius), 2)
    assert snap.intruder_index == len(run.radius) - 1
    # the CSV holds the same series (written with 10 significant digits)
    import pandas as pd
    csv = pd.read_csv(out.with_suffix(".csv"))
    assert list(csv.columns) == list(SERIES_COLUMNS)
    np.testing.assert_allclose(csv.to_numpy(), run.series.to_numpy(), rtol=1e-9, atol=1e-12)


def test_depth_origin_and_stopping(first_run):
    result, out = first_run
    run = load_run(out)
    s = run.series
    dt, v0 = run.dt, run.config["intruder"]["v0"]
    # z = 0 is the depth of the lower edge when the first contact force appears
    k = int(np.argmin(np.abs(s["t"])))
    assert abs(s["t"][k]) < 1e-9
    assert abs(s["z"][k]) <= v0 * dt
    # before contact the intruder is in free flight above the surface (z < 0, z rises at v0)
    pre = s["t"] < -1e-9
    assert pre.any() and np.all(s["z"][pre] < 0)
    gap = run.config["intruder"]["gap"]
    assert s["z"][0] == pytest.approx(-gap, abs=v0 * dt)
    sm = run.summary
    assert 0 < sm["z_stop"] <= sm["z_max"] + 1e-12
    assert 0 < sm["t_stop"] <= cfg_t_max(run) + dt
    assert s["t"].iloc[-1] == pytest.approx(cfg_t_max(run), abs=2 * dt)
    assert sm["t_contact"] == pytest.approx(gap / v0, abs=2 * dt)


def cfg_t_max(run):
    return run.config["run"]["t_max"]


def test_snapshot_times_are_relative_to_first_contact(first_run):
    """runfile.md: snapshot attribute t is the time since first contact. The launch snapshot is
    taken gap/v0 before contact, so its t should be -t_contact (not 0)."""
    _, out = first_run
    run = load_run(out)
    assert run.snapshot_times[0] == pytest.approx(-run.summary["t_contact"], abs=1e-9)


def _contents(path):
    """Every dataset (bytes) and attribute of an HDF5 file, keyed by path."""
    out = {}

    def visit(name, obj):
        for k, v in obj.attrs.items():
            out[f"{name}@{k}"] = v
        if isinstance(obj, h5py.Dataset):
            out[name] = obj[()]

    with h5py.File(path, "r") as f:
        for k, v in f.attrs.items():
            out[f"@{k}"] = v
        f.visititems(visit)
    return out


def _differences(a, b, skip=("@created", "@timing")):
    keys = sorted(set(a) | set(b))
    bad = []
    for k in keys:
        if k in skip:
            continue
        if k not in a or k not in b:
            bad.append(k)
            continue
        x, y = a[k], b[k]
        same = (np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y)
        if not same:
            bad.append(k)
    return bad


@pytest.fixture(scope="module")
def second_run(cache, tmp_path_factory):
    out = tmp_path_factory.mktemp("run2") / "r.h5"
    run_impact(config(), out=out, cache_dir=cache)
    return out


def test_rerun_gives_identical_physics(first_run, second_run):
    """Everything except `created` and the wall-clock attribute `timing` is bit-identical
    between two runs of one config (the summary holds no wall-clock numbers)."""
    a, b = _contents(first_run[1]), _contents(second_run)
    sa, sb = json.loads(a.pop("@summary")), json.loads(b.pop("@summary"))
    assert _differences(a, b) == []
    def same(x, y):  # NaN (e.g. z_rest of a run that never rests) equals NaN here
        return x == y or (isinstance(x, float) and isinstance(y, float) and x != x and y != y)

    assert {k for k in sa if not same(sa[k], sb[k])} <= TIMING_KEYS
    csv_a = first_run[1].with_suffix(".csv").read_bytes()
    assert csv_a == second_run.with_suffix(".csv").read_bytes()


# -- blow-ups -------------------------------------------------------------------------------
@pytest.fixture
def no_setup_check(monkeypatch):
    """The blow-up configs below are refused by the set-up check (`dem.checks`) before they
    start; these tests are about what happens when a run does blow up, so it is skipped."""
    monkeypatch.setattr("granimpact.dem.checks.check_setup", lambda cfg, intruder=True: None)


def blowup_config(**run):
    # the intruder moves 2 d per step (v0 = 20, dt = 0.1): it lands deep inside the grains
    return config(intruder=dict(v0=20.0, mass=1000.0, gap=float(run.pop("gap", 0.05))),
                  run=dict(dt=0.1, **run))


def test_blowup_raises_and_writes_no_run_file(cache, tmp_path, no_setup_check):
    cfg = blowup_config()
    bed = prepare_bed(config(), cache_dir=cache)  # the settled bed, run at dt = 0.1
    with pytest.raises(SimulationBlowup, match="overlap"):
        run_impact(cfg, out=tmp_path / "r.h5", bed=bed)
    # nothing with the final name and no temporary; at most the launch checkpoint
    assert {p.name for p in tmp_path.iterdir()} <= {"r.checkpoint.h5"}


def test_blowup_after_a_checkpoint_keeps_it(cache, tmp_path, no_setup_check):
    # 10 d of free flight (5 steps) with a checkpoint every step, then the blow-up
    cfg = blowup_config(gap=10.0, checkpoint_every=0.1)
    bed = prepare_bed(config(), cache_dir=cache)
    with pytest.raises(SimulationBlowup, match="checkpoint"):
        run_impact(cfg, out=tmp_path / "r.h5", bed=bed)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["r.checkpoint.h5"]
    with h5py.File(tmp_path / "r.checkpoint.h5", "r") as f:
        assert f.attrs["format"] == "granimpact-checkpoint"
        g = f["checkpoint"]
        assert g["pos"].shape == (bed.state.n + 1, 2)
        assert np.all(np.isfinite(g["pos"][()]))
        assert 0 < g.attrs["time"] < cfg.intruder.gap / cfg.intruder.v0 + 2 * cfg.run.dt
        assert not math.isnan(g.attrs["time"])


def test_stop_at_rest_ends_the_run_early(cache):
    """With run.stop_at_rest the run ends once the intruder has been slower than rest_speed for
    rest_time: before t_max, and with the last rest_time of the series all below rest_speed."""
    cfg = config(intruder=dict(v0=0.2),
                 run=dict(t_max=400.0, stop_at_rest=True, rest_speed=2e-3, rest_time=10.0))
    res = run_impact(cfg, out=None, cache_dir=cache)
    s = res.series
    assert s["t"].iloc[-1] < 400.0 - 1.0
    tail = s[s["t"] >= s["t"].iloc[-1] - cfg.run.rest_time + 1e-9]
    speed = np.hypot(tail["vx"], tail["vy"])
    assert speed.max() < cfg.run.rest_speed
    # and just before that window it was not at rest for rest_time yet (it stopped on time)
    assert s["t"].iloc[-1] - s["t"][np.hypot(s["vx"], s["vy"]) >= cfg.run.rest_speed].iloc[-1] \
        == pytest.approx(cfg.run.rest_time, abs=2 * cfg.run.dt)
