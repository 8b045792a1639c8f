"""Restart: a run killed with SIGKILL after a checkpoint, resumed, gives the same run file bit
for bit as an uninterrupted run; a snapshot seeds a new run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import tiny_config

from granimpact.dem import prepare_bed, run_impact
from granimpact.io.checkpoint import checkpoint_path, spool_path
from granimpact.io.runfile import load_run

SRC = str(Path(__file__).resolve().parents[2] / "src")
VOLATILE = {"created", "timing", "provenance"}  # wall-clock and machine attributes

# Model 1 (tangential springs), checkpoints every 3.7 tau_c (not aligned with the 5 tau_c
# chunks between progress calls nor with the 10 tau_c snapshots).
def config(shape: str = "disk"):
    intruder = {"shape": "triangle", "slope": 1.0, "theta0": 0.05} if shape != "disk" else {}
    cfg = tiny_config(run={"checkpoint_every": 3.7, "t_max": 30.0}, intruder=intruder)
    return cfg.model_copy(update={"contact": cfg.contact.with_model(1)})


KILLED = """
import sys, time
from pathlib import Path
from granimpact.config import ImpactConfig
from granimpact.dem import run_impact
from granimpact.io.checkpoint import checkpoint_path
cfg = ImpactConfig.model_validate_json(Path(sys.argv[1]).read_text())
out, marker = Path(sys.argv[2]), Path(sys.argv[3])
def progress(f):
    # past the middle of the run, with a checkpoint on disk: tell the test, and wait to be killed
    if f > 0.5 and checkpoint_path(out).exists():
        marker.write_text("ready")
        time.sleep(600)
run_impact(cfg, out=out, cache_dir=sys.argv[4], progress=progress)
"""


def _env():
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.setdefault("NUMBA_NUM_THREADS", "1")
    return env


def _contents(path: Path) -> dict:
    """Every dataset (bytes and dtype) and every attribute but the volatile ones."""
    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            for k, v in obj.attrs.items():
                if not (name == "" and k in VOLATILE):
                    out[f"{name}@{k}"] = v
            if isinstance(obj, h5py.Dataset):
                a = obj[()]
                out[name] = (a.dtype.str, a.shape, a.tobytes())
        visit("", f)
        f.visititems(visit)
    return out


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    path = tmp_path_factory.mktemp("beds")
    prepare_bed(config(), cache_dir=path, threads=1)
    return path


@pytest.mark.slow
@pytest.mark.parametrize("shape", ["disk", "triangle"])  # a shaped intruder is rebuilt from its config
def test_killed_run_resumes_bit_identical(cache, tmp_path, shape):
    cfg = config(shape)
    cfg_file = tmp_path / "cfg.json"
    cfg_file.write_text(cfg.model_dump_json())
    out, marker = tmp_path / "killed" / "r.h5", tmp_path / "ready"
    proc = subprocess.Popen([sys.executable, "-c", KILLED, str(cfg_file), str(out), str(marker),
                             str(cache)], env=_env())
    try:
        deadline = time.monotonic() + 300
        while not marker.exists():
            assert proc.poll() is None, "the run ended before it could be killed"
            assert time.monotonic() < deadline, "no checkpoint within 300 s"
            time.sleep(0.1)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not out.exists() and checkpoint_path(out).exists()
    # the run file was a temporary when the process died: it is left behind, half-written
    assert list(out.parent.glob(".r.h5.*.tmp"))

    # resume through the command line
    cli = [sys.executable, "-c", "from granimpact.cli import main; main()"]
    done = subprocess.run(cli + ["impact", "--resume", str(out), "--json"], env=_env(),
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["out"] == str(out)
    assert sorted(p.name for p in out.parent.iterdir()) == ["r.csv", "r.h5"]  # nothing left over

    ref = tmp_path / "ref" / "r.h5"
    run_impact(cfg, out=ref, cache_dir=cache)
    a, b = _contents(ref), _contents(out)
    assert a.keys() == b.keys()
    differ = [k for k in a if not (a[k] == b[k] if not isinstance(a[k], np.ndarray)
                                   else np.array_equal(a[k], b[k]))]
    assert differ == []
    # the springs mattered: model 1 with contacts (a zero spring everywhere would hide a loss)
    assert load_run(ref).snapshot(1).contacts["ft"].any()
    assert (ref.with_suffix(".csv").read_bytes() == out.with_suffix(".csv").read_bytes())


def test_resume_refuses_without_checkpoint(tmp_path):
    from granimpact.errors import InputError

    with pytest.raises(InputError, match="no checkpoint"):
        run_impact(resume=tmp_path / "nothing.h5")


def test_snapshot_seeds_a_new_run(cache, tmp_path):
    cfg = tiny_config(run={"t_max": 12.0})
    src = tmp_path / "src.h5"
    run_impact(cfg, out=src, cache_dir=cache)
    run = load_run(src)
    k = 1
    snap = run.snapshot(k)
    assert snap.t > 0  # after contact: the seeded run keeps the source's time and depth origin
    res = run_impact(cfg, out=tmp_path / "seeded.h5", start_from=(src, k))
    assert res.summary["seeded_from"].endswith(f"#snapshot{k}")
    first = res.series.iloc[0]
    i = snap.intruder_index
    # the first row is the snapshot itself: same time (from contact), position and velocity
    assert first["t"] == pytest.approx(snap.t, abs=1e-9)
    assert (first["x"], first["y"]) == (snap.pos[i, 0], snap.pos[i, 1])
    assert (first["vx"], first["vy"]) == (snap.vel[i, 0], snap.vel[i, 1])
    # depth continues from the source's: same z at that time within the series interpolation
    z_src = np.interp(snap.t, run.series["t"], run.series["z"])
    assert first["z"] == pytest.approx(z_src, abs=1e-9)
    assert not spool_path(tmp_path / "seeded.h5").exists()
