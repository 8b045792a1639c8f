"""A sweep's state on disk: finished and failed runs, temporaries, the plan and the results table."""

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
from .spec import SweepSpec, _flatten


# -- state on disk -------------------------------------------------------------------------
def _read_h5_summary(path: Path) -> dict | None:
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return json.loads(f.attrs["summary"])
    except Exception:
        return None


def run_state(runs_dir: Path, run_id: str) -> tuple[str, dict]:
    """('ok' | 'error' | 'pending', record) of one run from the files in ``runs_dir``."""
    h5 = runs_dir / f"{run_id}.h5"
    if h5.exists():
        summary = _read_h5_summary(h5)
        if summary is not None:
            rec = {}
            side = runs_dir / f"{run_id}.json"
            if side.exists():
                with contextlib.suppress(Exception):
                    rec = json.loads(side.read_text())
            rec.setdefault("summary", summary)
            rec.setdefault("wall_s", summary.get("wall_s"))
            rec["status"] = "ok"
            return "ok", rec
    err = runs_dir / f"{run_id}.error.json"
    if err.exists():
        with contextlib.suppress(Exception):
            rec = json.loads(err.read_text())
            return rec.get("status", "error"), rec
        return "error", {"status": "error", "error": "unreadable error record"}
    return "pending", {"status": "pending"}


def _clean_temporaries(runs_dir: Path, older_than_s: float = 3600.0) -> int:
    """Remove the temporary files of killed writers in ``runs_dir``
    (`fileio.remove_stale_temporaries`); returns how many."""
    from ..fileio import remove_stale_temporaries

    return remove_stale_temporaries(runs_dir, older_than_s=older_than_s)


LOCK_NAME = ".sweep.lock"


@contextlib.contextmanager
def sweep_lock(out: Path):
    """Hold the lock file ``out/.sweep.lock`` for as long as one driver runs the sweep; a
    second driver on the same folder gets an InputError naming the holder. The lock is an
    advisory ``flock``: the system drops it when its process ends, even on ``kill -9``."""
    import fcntl

    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        holder = ""
        with contextlib.suppress(OSError):
            holder = os.pread(fd, 200, 0).decode(errors="replace").strip()
        os.close(fd)
        raise InputError(f"sweep folder {out} is in use by another driver ({holder or 'unknown'}; "
                         f"lock file {path}): wait for it to finish, or use another --out") from None
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()} since "
                      f"{time.strftime('%Y-%m-%dT%H:%M:%S')}\n".encode(), 0)
        yield path
    finally:
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
        os.close(fd)  # releases the lock; the file stays (removing it would race a waiter)


def effective_params(cfg: ImpactConfig) -> dict:
    """All config fields as dotted keys; contact.intruder filled from contact.grain if unset."""
    d = cfg.model_dump()
    if d["contact"].get("intruder") is None:
        d["contact"]["intruder"] = dict(d["contact"]["grain"])
    return _flatten(d)


def results_table(spec: SweepSpec, out: str | Path) -> pd.DataFrame:
    """One row per run of ``spec`` from the files in ``out/runs`` (pending runs included)."""
    runs_dir = Path(out) / "runs"
    rows = []
    for job in spec.jobs:
        status, rec = run_state(runs_dir, job.run_id)
        s = rec.get("summary") or {}
        row = {"run_id": job.run_id, "name": job.name, "index": job.index, "status": status,
               "error": rec.get("error")}
        for k in ("z_stop", "t_stop", "z_rest", "t_rest", "z_max", "t_at_z_max", "z_final"):
            row[k] = s.get(k, math.nan)
            row[k] = math.nan if row[k] is None else float(row[k])
        row["rebound"] = row["z_max"] - row["z_final"]
        row["overshoot"] = s.get("overshoot") if s else None
        row["wall_s"] = rec.get("wall_s", math.nan)
        row["sim_wall_s"] = s.get("wall_s", math.nan)
        row["steps"] = s.get("steps")
        row["particles"] = s.get("particles")
        row["particle_steps_per_s"] = s.get("particle_steps_per_s", math.nan)
        row["t_contact"] = s.get("t_contact", math.nan)
        row["contacted"] = s.get("contacted")
        row["attempts"] = rec.get("attempts")
        row["worker"] = rec.get("worker")
        row["bed_key"] = job.bed_key
        row["file"] = f"runs/{job.run_id}.h5" if status == "ok" else None
        row.update(effective_params(job.config))
        rows.append(row)
    frame = pd.DataFrame(rows)
    for c in ("wall_s", "sim_wall_s", "particle_steps_per_s", "t_contact"):
        frame[c] = pd.to_numeric(frame[c], errors="coerce")
    for c in ("steps", "particles", "attempts"):
        frame[c] = pd.array(frame[c], dtype="Int64")
    for c in ("overshoot", "contacted"):
        frame[c] = pd.array(frame[c], dtype="boolean")
    return frame


def write_results(spec: SweepSpec, out: str | Path) -> tuple[pd.DataFrame, Path, Path]:
    out = Path(out)
    frame = results_table(spec, out)
    pq, csv = out / "results.parquet", out / "results.csv"
    with atomic_path(pq) as tmp:
        frame.to_parquet(tmp, index=False)
    with atomic_path(csv) as tmp:
        frame.to_csv(tmp, index=False)
    return frame, pq, csv


def _write_plan(spec: SweepSpec, out: Path) -> None:
    plan = {"name": spec.name, "description": spec.description,
            "source": str(spec.source) if spec.source else None,
            "base": spec.base.model_dump(),
            "runs": [{"run_id": j.run_id, "name": j.name, "index": j.index, "params": j.params,
                      "bed_key": j.bed_key} for j in spec.jobs]}
    write_text_atomic(out / "sweep.json", json.dumps(jsonable(plan), indent=1))


