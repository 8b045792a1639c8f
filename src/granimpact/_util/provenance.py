"""Provenance: what produced a file (package, engine, libraries, machine).

`provenance()` is stored as the JSON attribute ``provenance`` of every run file and bed file.
`ENGINE_VERSION` salts the bed-cache key: bump it whenever a change to the DEM engine (contact
laws, integrator, bed preparation) changes the numbers it produces, so that beds settled by an
older engine are not silently reused.
"""

from __future__ import annotations

import functools
import platform
import subprocess
from pathlib import Path

from .._version import __version__

#: Salt of the bed-cache key; increase by one when the engine's results change.
ENGINE_VERSION = "3"

_PACKAGE_DIR = Path(__file__).resolve().parent.parent


@functools.lru_cache(maxsize=1)
def git_commit() -> str | None:
    """Commit of the git checkout the package runs from (with ``+dirty`` when the work tree
    has changes), or None when it does not run from a checkout of its own source (an installed
    copy, or no git)."""
    try:
        top = _git("rev-parse", "--show-toplevel")
        if top is None or Path(top).resolve() / "src" / "granimpact" != _PACKAGE_DIR:
            return None
        commit = _git("rev-parse", "HEAD")
        if commit is None:
            return None
        dirty = _git("status", "--porcelain", "--untracked-files=no")
        return commit + ("+dirty" if dirty else "")
    except OSError:
        return None


def _git(*args: str) -> str | None:
    try:
        res = subprocess.run(["git", "-C", str(_PACKAGE_DIR), *args], capture_output=True,
                             text=True, timeout=10, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return res.stdout.strip() if res.returncode == 0 else None


def provenance(threads: int | None = None) -> dict:
    """Versions and machine that produce a result.

    ``threads`` is the number of numba threads of the run; None reads the number numba uses
    now. Keys: granimpact, engine_version, git_commit (None outside a git checkout), python,
    numpy, numba, h5py, hdf5, scipy, platform, machine, threads.
    """
    import h5py
    import numba
    import numpy
    import scipy

    return {
        "granimpact": __version__,
        "engine_version": ENGINE_VERSION,
        "git_commit": git_commit(),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "numba": numba.__version__,
        "h5py": h5py.__version__,
        "hdf5": h5py.version.hdf5_version,
        "scipy": scipy.__version__,
        "platform": platform.platform(),
        "machine": platform.machine(),
        "threads": int(numba.get_num_threads() if threads is None else threads),
    }
