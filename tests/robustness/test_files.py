"""Corruption suite and file commit rules: truncated, garbled and swapped run files, bed
cache entries and checkpoints give a clean InputError or a rebuild; a run's files are
committed in an order where the run file comes last; stale temporaries and the sweep lock."""

from __future__ import annotations

import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

from granimpact.config import ImpactConfig
from granimpact.errors import InputError

from cli_fixture import cli  # noqa: F401  (fixture)

#: 60 grains, settled loosely (a second or two), and a 2 tau_c impact.
SMALL = dict(bed=dict(n=60, width=12.0, height=10.0, settle_ke=1e-4, relax_time=1.0,
                      max_settle_time=60.0, settle_drag=0.5),
             intruder=dict(diameter=3.0), run=dict(t_max=2.0, threads=1, snapshot_every=0.5))
PROBES = {"run_file": 0, "bed_cache": 0, "checkpoint": 0}


def small(**sections) -> ImpactConfig:
    from conftest import config_from

    return config_from(SMALL, **sections)


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """A cache with the small bed, a run file and a checkpoint file."""
    from granimpact.dem.bed import prepare_bed
    from granimpact.dem.impact import run_impact
    from granimpact.io.checkpoint import write_checkpoint

    root = tmp_path_factory.mktemp("made")
    bed = prepare_bed(small(), cache_dir=root / "cache", threads=1)
    run_impact(small(), out=root / "run.h5", bed=bed)
    write_checkpoint(root / "ck.h5", {"pos": bed.state.pos, "time": 1.0}, small().model_dump_json())
    return root, bed


def _garbled(src, dst, rng, n=8):
    data = bytearray(src.read_bytes())
    for _ in range(n):
        k = int(rng.integers(0, len(data)))
        data[k] = int(rng.integers(0, 256))
    dst.write_bytes(bytes(data))


def _variants(src, tmp, rng, foreign):
    """Truncated at several points, garbled at random bytes, swapped for foreign files."""
    size = src.stat().st_size
    for i, frac in enumerate((0.0, 0.01, 0.1, 0.5, 0.9, 0.999)):
        p = tmp / f"trunc{i}.h5"
        p.write_bytes(src.read_bytes()[: int(size * frac)])
        yield p
    for i in range(12):
        p = tmp / f"garble{i}.h5"
        _garbled(src, p, rng, n=int(rng.integers(1, 64)))
        yield p
    for i, f in enumerate(foreign):
        p = tmp / f"swap{i}.h5"
        p.write_bytes(f.read_bytes())
        yield p
    d = tmp / "adir.h5"
    d.mkdir()
    yield d


def test_damaged_run_files_give_input_error(made, tmp_path):
    from granimpact.io.runfile import load_run

    root, bed = made
    rng = np.random.default_rng(11)
    foreign = [root / "ck.h5", root / "run.csv", next((root / "cache").glob("bed-*.h5"))]
    for p in _variants(root / "run.h5", tmp_path, rng, foreign):
        PROBES["run_file"] += 1
        try:
            run = load_run(p)
            for k in range(run.n_snapshots):
                run.snapshot(k)
        except InputError as exc:
            assert str(p) in str(exc)
        # anything else (KeyError, OSError, JSONDecodeError) fails the test


def test_analyze_commands_on_damaged_snapshots(made, tmp_path, cli):
    root, _ = made
    rng = np.random.default_rng(5)
    codes = set()
    for i in range(6):
        p = tmp_path / f"g{i}.h5"
        _garbled(root / "run.h5", p, rng, n=200)
        for cmd in ("spacetime", "participation"):
            PROBES["run_file"] += 1
            r = cli("analyze", cmd, p, "--json")
            assert r.code in (0, 2), (cmd, r.code, r.err)
            assert "Traceback" not in r.err
            codes.add(r.code)
    assert 2 in codes  # the garbling did hit data


def test_checkpoint_damage_gives_input_error(made, tmp_path):
    from granimpact.io.checkpoint import read_checkpoint

    root, _ = made
    rng = np.random.default_rng(3)
    for p in _variants(root / "ck.h5", tmp_path, rng, [root / "run.h5"]):
        PROBES["checkpoint"] += 1
        try:
            read_checkpoint(p)
        except InputError:
            pass


# -- the bed cache ------------------------------------------------------------------------
def _entry(cache):
    (p,) = [q for q in cache.glob("bed-*.h5")]
    return p


@pytest.mark.parametrize("damage", ["other_bed", "truncate", "garble", "nan", "short", "directory",
                                    "foreign", "wrong_key", "version"])
def test_bad_cache_entry_is_rebuilt(made, tmp_path, damage):
    """A cache entry that is not the requested bed is rebuilt, reported as not cached, and
    the rebuilt entry is then used (cached)."""
    import shutil

    from granimpact.dem.bed import prepare_bed

    PROBES["bed_cache"] += 1
    root, good = made
    cache = tmp_path / "cache"
    shutil.copytree(root / "cache", cache)
    entry = _entry(cache)
    if damage == "other_bed":  # a valid bed of another config under this key's name
        other = prepare_bed(small(bed={"n": 3}), cache_dir=tmp_path / "other", threads=1)
        os.replace(_entry(tmp_path / "other"), entry)
        assert other.state.n < good.state.n
    elif damage == "truncate":
        entry.write_bytes(entry.read_bytes()[:4000])
    elif damage == "garble":
        _garbled(entry, entry, np.random.default_rng(2), n=400)
    elif damage in ("nan", "short", "wrong_key", "version"):
        with h5py.File(entry, "r+") as f:
            if damage == "nan":
                pos = f["pos"][()]
                pos[3, 1] = np.nan
                f["pos"][...] = pos
            elif damage == "short":
                r = f["radius"][()][:-2]
                del f["radius"]
                f["radius"] = r
            elif damage == "wrong_key":
                f.attrs["key"] = "0" * 16
            else:
                f.attrs["version"] = 99
    elif damage == "directory":
        entry.unlink()
        entry.mkdir()
        (entry / "junk").write_text("x")
    elif damage == "foreign":
        entry.write_bytes((root / "run.h5").read_bytes())
    with pytest.warns(RuntimeWarning):
        bed = prepare_bed(small(), cache_dir=cache, threads=1)
    assert not bed.cached
    assert bed.state.n == good.state.n
    np.testing.assert_array_equal(bed.state.pos, good.state.pos)  # same seed, same bed
    again = prepare_bed(small(), cache_dir=cache, threads=1)
    assert again.cached and again.state.n == good.state.n


def test_cli_bed_reports_cached_truthfully(made, tmp_path, cli):
    import json
    import shutil

    root, _ = made
    cache = tmp_path / "cache"
    shutil.copytree(root / "cache", cache)
    args = ["bed", "--n", "60", "--width", "12", "--height", "10", "--cache-dir", cache, "--json"]
    cfgfile = tmp_path / "c.toml"
    cfgfile.write_text(small().to_toml())
    r = cli("bed", "--config", cfgfile, "--cache-dir", cache, "--json")
    assert r.code == 0, r.err
    assert json.loads(r.out)["cached"] is True
    _garbled(_entry(cache), _entry(cache), np.random.default_rng(1), n=400)
    r = cli("bed", "--config", cfgfile, "--cache-dir", cache, "--json")
    assert r.code == 0, r.err
    assert json.loads(r.out)["cached"] is False
    del args


# -- commit order ---------------------------------------------------------------------------
def test_run_file_is_renamed_last_and_checkpoint_removed_after(made, tmp_path, monkeypatch):
    """A kill between the CSV's and the run file's rename leaves no run file (the run is
    not done), never a new run file next to an old CSV."""
    import granimpact.fileio as fileio
    from granimpact.dem.impact import run_impact

    _, bed = made
    order = []
    real = os.replace

    def spy(src, dst):
        order.append(os.path.basename(dst))
        return real(src, dst)

    monkeypatch.setattr(fileio.os, "replace", spy)
    run_impact(small(), out=tmp_path / "r.h5", bed=bed)
    assert order[-2:] == ["r.csv", "r.h5"], order

    # the same run again, killed (an exception standing in for SIGKILL) at the last rename
    def killed(src, dst):
        if str(dst).endswith("r.h5"):
            raise KeyboardInterrupt
        return real(src, dst)

    monkeypatch.setattr(fileio.os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        run_impact(small(intruder={"v0": 0.3}), out=tmp_path / "r.h5", bed=bed)
    assert not (tmp_path / "r.h5").exists()  # the old run file went before the new CSV
    from granimpact.sweep.store import run_state

    assert run_state(tmp_path, "r")[0] == "pending"


def test_stale_temporaries_cleaned_by_owner_and_age(tmp_path):
    import time

    from granimpact.fileio import _host, remove_stale_temporaries

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    live = os.getpid()
    files = {
        "dead": tmp_path / f".a.h5.{_host()}-p{dead.pid}-x1.tmp",
        "live": tmp_path / f".b.h5.{_host()}-p{live}-x2.tmp",
        "remote_old": tmp_path / ".c.h5.otherhost-p1-x3.tmp",
        "remote_new": tmp_path / ".d.h5.otherhost-p1-x4.tmp",
        "remote_old_locked": tmp_path / ".e.h5.otherhost-p1-x5.tmp",
    }
    for p in files.values():
        p.write_bytes(b"")
    files["remote_old_locked"].unlink()
    writer = h5py.File(files["remote_old_locked"], "w")  # HDF5 holds a lock while writing
    old = time.time() - 7200
    for k in ("remote_old", "remote_old_locked"):
        os.utime(files[k], (old, old))
    try:
        n = remove_stale_temporaries(tmp_path, older_than_s=3600)
        left = {k for k, p in files.items() if p.exists()}
    finally:
        writer.close()
    assert n == 2
    assert left == {"live", "remote_new", "remote_old_locked"}


def test_second_sweep_driver_is_refused(tmp_path):
    from granimpact.sweep import parse_spec, run_sweep
    from granimpact.sweep.store import sweep_lock

    spec = parse_spec({"bed": SMALL["bed"], "intruder": SMALL["intruder"], "run": SMALL["run"]})
    with sweep_lock(tmp_path / "sw"):
        with pytest.raises(InputError, match="in use by another driver"):
            run_sweep(spec, tmp_path / "sw", cache_dir=tmp_path / "cache")
    assert not list((tmp_path / "sw" / "runs").glob("*.h5"))


@pytest.mark.parametrize("opts,field", [({"threads": -3}, "threads"), ({"threads": "abc"}, "threads"),
                                        ({"workers": "x"}, "workers"), ({"workers": True}, "workers"),
                                        ({"base": "."}, "directory"), ({"retries": "abc"}, "retries"),
                                        ({"retries": 1.5}, "retries")])
def test_sweep_options_refused_before_anything_runs(tmp_path, opts, field):
    from granimpact.sweep import parse_spec

    with pytest.raises(InputError, match=field):
        parse_spec({"sweep": opts, "bed": SMALL["bed"]}, base_dir=tmp_path)
