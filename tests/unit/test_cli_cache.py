"""``granimpact cache list|clear|path`` over a folder of bed files."""

from __future__ import annotations

import json
import subprocess
import sys

import h5py
import numpy as np

from granimpact._util.provenance import ENGINE_VERSION
from granimpact.io.bedfile import write_bed


def cli(*args, env=None):
    return subprocess.run([sys.executable, "-c", "from granimpact.cli import main; main()", *args],
                          capture_output=True, text=True, timeout=120, env=env)


def run(*args, env=None):
    """In-process (fast) for the calls that succeed; exit codes of errors need `cli` (main)."""
    from typer.testing import CliRunner

    from granimpact.cli import app

    return CliRunner().invoke(app, list(args), env=env)


def _bed(folder, key, n):
    arrays = {"pos": np.zeros((n, 2)), "vel": np.zeros((n, 2)), "omega": np.zeros(n),
              "radius": np.full(n, 0.5), "mass": np.ones(n), "kind": np.zeros(n, np.int8)}
    return write_bed(folder / f"bed-{key}.h5", arrays, 10.0, {}, {}, {"grains": n}, key)


def test_list_clear_path(tmp_path):
    new = _bed(tmp_path, "aaaa", 7)
    old = _bed(tmp_path, "bbbb", 5)
    with h5py.File(old, "a") as f:  # a bed settled before provenance was recorded
        del f.attrs["provenance"]
    (tmp_path / "bed-broken.h5").write_bytes(b"not hdf5")
    (tmp_path / "notes.txt").write_text("not a bed")

    r = run("cache", "list", "--cache-dir", str(tmp_path), "--json")
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    beds = {b["key"]: b for b in s["beds"]}
    assert s["count"] == 3 and set(beds) == {"aaaa", "bbbb", None}
    assert beds["aaaa"]["grains"] == 7 and beds["aaaa"]["size"] == new.stat().st_size
    assert beds["aaaa"]["engine_version"] == ENGINE_VERSION and not beds["aaaa"]["stale"]
    assert beds["bbbb"]["engine_version"] is None and beds["bbbb"]["stale"]
    assert beds[None]["error"] and beds[None]["stale"]
    assert s["units"]["size"] == "bytes"

    r = cli("cache", "clear", "--cache-dir", str(tmp_path))
    assert r.returncode == 2 and "--yes" in r.stderr
    assert len(list(tmp_path.glob("bed-*.h5"))) == 3  # nothing removed

    r = run("cache", "clear", "--stale", "--yes", "--cache-dir", str(tmp_path), "--json")
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["removed"] == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bed-aaaa.h5", "notes.txt"]

    r = run("cache", "path", "--json", env={"GRANIMPACT_CACHE": str(tmp_path)})
    assert json.loads(r.stdout) == {"cache_dir": str(tmp_path), "exists": True}
