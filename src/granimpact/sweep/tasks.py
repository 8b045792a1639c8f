"""Tasks run on the Dask workers: prepare one bed, run one impact (each writes its own files)."""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import os
import re
import socket
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import pandas as pd

from ..config import ImpactConfig, config_hash, describe_validation, read_toml
from ..errors import InputError
from .._util.jsonable import jsonable
from ..fileio import atomic_path, write_text_atomic
from ..io.bedfile import bed_path


# -- tasks run on the workers --------------------------------------------------------------
def _limit_threads(threads: int) -> None:
    try:
        import numba

        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    except Exception:  # pragma: no cover - numba always present in practice
        pass


def _bed_task(config_json: str, cache_dir: str, threads: int) -> dict:
    """Prepare (or find in the cache) the bed of a config; returns its path or an error."""
    from ..dem.bed import prepare_bed

    _limit_threads(threads)
    cfg = ImpactConfig.model_validate_json(config_json)
    t0 = time.perf_counter()
    try:
        bed = prepare_bed(cfg, cache_dir=cache_dir, threads=threads)
    except Exception as exc:
        return {"ok": False, "error": f"bed preparation failed: {type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc()}
    return {"ok": True, "path": str(bed_path(cache_dir, bed.key)),
            "wall_s": time.perf_counter() - t0, "stats": bed.stats}


def _fault_hook(run_id: str, runs_dir: Path) -> None:
    """Test hook: ``GRANIMPACT_SWEEP_FAULT=die:<substr>`` kills the worker process the first
    time a run whose id contains <substr> starts; ``die-always:<substr>`` every time."""
    spec = os.environ.get("GRANIMPACT_SWEEP_FAULT", "")
    if ":" not in spec:
        return
    mode, sub = spec.split(":", 1)
    if sub and sub in run_id:
        marker = runs_dir / f"{run_id}.fault"
        if mode == "die-always" or (mode == "die" and not marker.exists()):
            marker.touch()
            os._exit(17)


def _run_task(job: dict, bed_path: str, runs_dir: str, threads: int, attempt: int) -> dict:
    """Run one impact into ``runs_dir/<run_id>.h5``; never raises (errors are recorded)."""
    from ..dem.bed import Bed
    from ..dem.impact import run_impact

    runs = Path(runs_dir)
    rid = job["run_id"]
    _fault_hook(rid, runs)
    _limit_threads(threads)
    t0 = time.perf_counter()
    rec = {"run_id": rid, "attempts": attempt, "worker": f"{socket.gethostname()}:{os.getpid()}"}
    try:
        cfg = ImpactConfig.model_validate_json(job["config"])
        bed = Bed.load(bed_path)
        res = run_impact(cfg, out=runs / f"{rid}.h5", bed=bed, threads=threads)
    except Exception as exc:
        rec.update(status="error", error=f"{type(exc).__name__}: {exc}",
                   traceback=traceback.format_exc(), wall_s=time.perf_counter() - t0)
        write_text_atomic(runs / f"{rid}.error.json", json.dumps(jsonable(rec), indent=1))
        return rec
    rec.update(status="ok", error=None, wall_s=time.perf_counter() - t0,
               summary=jsonable(res.summary))
    write_text_atomic(runs / f"{rid}.json", json.dumps(jsonable(rec), indent=1))
    with contextlib.suppress(FileNotFoundError):
        (runs / f"{rid}.error.json").unlink()
    return rec


