"""Kill suite: ``kill -9`` an impact and a sweep driver at random points, restart, and check
that nothing is lost or duplicated, no partial file is taken for finished, and the results
equal an uninterrupted run's (bit for bit: same config, seed and machine)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from test_files import SMALL, small

pytestmark = pytest.mark.slow
PROBES = {"impact_kills": 0, "sweep_kills": 0}
CLI = [sys.executable, "-c", "from granimpact.cli import main; main()"]


def _env():
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    src = os.path.join(os.path.dirname(__file__), "..", "..", "src")
    env["PYTHONPATH"] = os.path.abspath(src) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _start(args, cwd):
    return subprocess.Popen([*CLI, *map(str, args)], cwd=cwd, env=_env(), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _kill_after(proc, delay):
    try:
        proc.wait(timeout=delay)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)  # the whole job, as a batch system would
        proc.wait()


def _series(path):
    from granimpact.io.runfile import load_run

    return load_run(path).series


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    from granimpact.dem.bed import prepare_bed

    root = tmp_path_factory.mktemp("kill")
    cfg = small(run={"t_max": 40.0, "snapshot_every": 2.0})
    prepare_bed(cfg, cache_dir=root / "cache", threads=1)
    (root / "c.toml").write_text(cfg.to_toml())
    t0 = time.monotonic()
    ref = _start(["impact", "--config", root / "c.toml", "--cache-dir", root / "cache",
                  "--out", root / "ref", "--name", "r"], root)
    assert ref.wait(timeout=300) == 0, ref.stderr.read().decode()
    return root, time.monotonic() - t0


@pytest.mark.parametrize("seed", range(4))
def test_killed_impact_restarts_to_the_same_result(setup, tmp_path, seed):
    root, wall = setup
    rng = np.random.default_rng(seed)
    args = ["impact", "--config", root / "c.toml", "--cache-dir", root / "cache", "--out",
            tmp_path, "--name", "r"]
    PROBES["impact_kills"] += 1
    _kill_after(_start(args, tmp_path), float(rng.uniform(0.2, 1.1 * wall)))
    ref = _series(root / "ref" / "r.h5")
    if (tmp_path / "r.h5").exists():  # killed after the commit: must be whole and right
        pd.testing.assert_frame_equal(_series(tmp_path / "r.h5"), ref)
        pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "r.csv"),
                                      pd.read_csv(root / "ref" / "r.csv"))
    p = _start(args, tmp_path)
    assert p.wait(timeout=300) == 0, p.stderr.read().decode()
    pd.testing.assert_frame_equal(_series(tmp_path / "r.h5"), ref)
    csv = pd.read_csv(tmp_path / "r.csv")
    ref_csv = pd.read_csv(root / "ref" / "r.csv")
    pd.testing.assert_frame_equal(csv, ref_csv)
    assert not list(tmp_path.glob(".*.tmp"))  # the killed run's temporaries are gone
    assert not (tmp_path / "r.checkpoint.h5").exists()


SWEEP = """[sweep]
name = "k"
[bed]
n = 60
width = 12.0
height = 10.0
settle_ke = 1e-4
relax_time = 1.0
max_settle_time = 60.0
settle_drag = 0.5
[intruder]
diameter = 3.0
[run]
t_max = 15.0
threads = 1
snapshot_every = 1.0
[grid]
"intruder.v0" = [0.2, 0.4, 0.6, 0.8]
"""


def _sweep(root, out):
    return ["sweep", root / "s.toml", "--out", out, "--workers", "1", "--threads", "1",
            "--cache-dir", root / "cache"]


@pytest.fixture(scope="module")
def sweep_ref(setup):
    root, _ = setup
    (root / "s.toml").write_text(SWEEP)
    t0 = time.monotonic()
    p = _start(_sweep(root, root / "sref"), root)
    assert p.wait(timeout=400) == 0, p.stderr.read().decode()
    return root, time.monotonic() - t0


@pytest.mark.parametrize("seed", range(2))
def test_killed_sweep_driver_resumes_without_loss_or_duplicates(sweep_ref, tmp_path, seed):
    root, wall = sweep_ref
    rng = np.random.default_rng(100 + seed)
    out = tmp_path / "sw"
    PROBES["sweep_kills"] += 1
    _kill_after(_start(_sweep(root, out), tmp_path), float(rng.uniform(1.0, wall)))
    runs = out / "runs"
    ref = pd.read_parquet(root / "sref" / "results.parquet").set_index("run_id")
    if runs.exists():
        for h5 in runs.glob("*.h5"):  # whatever carries the final name is whole and right
            if h5.name.endswith(".checkpoint.h5"):  # a killed run's checkpoint, kept for resume
                continue
            pd.testing.assert_frame_equal(_series(h5), _series(root / "sref" / "runs" / h5.name))
    p = _start(_sweep(root, out), tmp_path)  # the lock died with the killed driver
    assert p.wait(timeout=400) == 0, p.stderr.read().decode()
    res = pd.read_parquet(out / "results.parquet").set_index("run_id")
    assert res.index.is_unique and sorted(res.index) == sorted(ref.index)
    assert (res["status"] == "ok").all()
    for rid in ref.index:
        pd.testing.assert_frame_equal(_series(runs / f"{rid}.h5"),
                                      _series(root / "sref" / "runs" / f"{rid}.h5"))
        pd.testing.assert_frame_equal(pd.read_csv(runs / f"{rid}.csv"),
                                      pd.read_csv(root / "sref" / "runs" / f"{rid}.csv"))
    assert not list(runs.glob(".*.tmp"))
