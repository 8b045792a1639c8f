"""Provenance records in run and bed files, the engine salt of the bed key, --version."""

from __future__ import annotations

import json
import platform
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import h5py
import numpy as np

try:  # the run-file module's home after the package layout change, else before it
    from granimpact.io.runfile import SERIES_COLUMNS, RunWriter
except ImportError:
    from granimpact.io.runfile import SERIES_COLUMNS, RunWriter

import granimpact.config as config_module
from granimpact.config import ImpactConfig
from granimpact.dem.bed import Bed
from granimpact.dem.state import State

KEYS = {"granimpact", "engine_version", "git_commit", "python", "numpy", "numba", "h5py",
        "hdf5", "scipy", "platform", "machine", "threads"}
PYPROJECT = next(p / "pyproject.toml" for p in Path(__file__).resolve().parents
                 if (p / "pyproject.toml").exists())


def _check(prov: dict) -> None:
    import numba
    import scipy

    assert set(prov) == KEYS
    assert prov["granimpact"] == tomllib.loads(PYPROJECT.read_text())["project"]["version"]
    assert prov["python"] == platform.python_version()
    assert (prov["numpy"], prov["numba"], prov["h5py"], prov["scipy"]) == (
        np.__version__, numba.__version__, h5py.__version__, scipy.__version__)
    assert prov["machine"] == platform.machine() and prov["threads"] >= 1
    commit = prov["git_commit"]
    assert commit is None or re.fullmatch(r"[0-9a-f]{40}(\+dirty)?", commit)


def test_run_file_records_provenance(tmp_path):
    path = tmp_path / "r.h5"
    w = RunWriter(path, {}, {}, np.ones(2), np.ones(2), np.array([0, 2]), {"width": 5.0})
    w.snapshot(0.0, 0, np.zeros((2, 2)), np.zeros((2, 2)), np.zeros(2), np.zeros(2),
               np.zeros((2, 3)), {k: np.zeros(0) for k in ("i", "j", "fn", "ft", "nx", "ny", "cx", "cy")})
    w.close({c: np.zeros(1) for c in SERIES_COLUMNS}, {}, csv=False)
    with h5py.File(path, "r") as f:
        _check(json.loads(f.attrs["provenance"]))


def test_git_commit_matches_the_checkout():
    """Run from a git checkout (as in development and CI), the commit is git's HEAD."""
    from granimpact._util.provenance import git_commit

    src = Path(config_module.__file__).resolve().parent
    head = subprocess.run(["git", "-C", str(src), "rev-parse", "HEAD"], capture_output=True,
                          text=True)
    top = subprocess.run(["git", "-C", str(src), "rev-parse", "--show-toplevel"],
                         capture_output=True, text=True)
    if head.returncode or Path(top.stdout.strip()) / "src" / "granimpact" != src:
        assert git_commit() is None
    else:
        assert git_commit().split("+")[0] == head.stdout.strip()


def test_bed_file_records_provenance(tmp_path):
    cfg = ImpactConfig()
    state = State(pos=np.zeros((1, 2)), vel=np.zeros((1, 2)), omega=np.zeros(1),
                  radius=np.ones(1), mass=np.ones(1), kind=np.zeros(1), width=10.0)
    path = Bed(state, cfg.bed, cfg.contact, {"surface_height": 1.0}, "k").save(tmp_path / "b.h5")
    with h5py.File(path, "r") as f:
        _check(json.loads(f.attrs["provenance"]))


def test_bed_key_depends_on_the_engine_version(monkeypatch):
    cfg = ImpactConfig()
    key = cfg.bed_key()
    monkeypatch.setattr(config_module, "ENGINE_VERSION", "a later engine")
    assert cfg.bed_key() != key


def test_version_flag():
    r = subprocess.run([sys.executable, "-c", "from granimpact.cli import main; main()",
                        "--version"], capture_output=True, text=True, timeout=120)
    version = tomllib.loads(PYPROJECT.read_text())["project"]["version"]
    assert r.returncode == 0 and r.stdout.strip() == f"granimpact {version}"
