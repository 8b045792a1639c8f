"""Parameter sweeps of DEM impacts, run on Dask distributed, resumable.

A sweep is a list of runs; each run is the base `ImpactConfig` with some dotted fields set
(``intruder.v0``, ``contact.grain.e``, ``bed.seed``, ...). Runs that share a bed (the same
`ImpactConfig.bed_key`) share one prepared bed: it is prepared once (a Dask task), written to
the bed cache, and every run of that bed reads the cached file.

Folder layout of a sweep (``out``)::

    out/sweep.json              the plan: every run's id, name and swept parameters
    out/results.parquet         one row per run (see `RESULT_COLUMNS`), CSV beside it
    out/results.csv
    out/runs/<run_id>.h5        run file (written to a temporary name, renamed on success)
    out/runs/<run_id>.csv       its intruder time series
    out/runs/<run_id>.json      record of a finished run (summary, wall time, attempts)
    out/runs/<run_id>.error.json  record of a failed run (error text)

Resume: a run whose ``.h5`` exists and can be read is finished and skipped. A run with an
``.error.json`` is skipped too unless ``retry_failed``. Temporary files of interrupted runs
(``.<name>.*.tmp``) are never taken for finished runs and are removed on start.

The spec file format is described in docs/sweeps.md and in `parse_spec`.
"""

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

from .config import ImpactConfig, config_hash, describe_validation, read_toml
from .errors import InputError
from .fileio import atomic_path, write_text_atomic

#: Fixed columns of the results table, in order; after them come all config fields as
#: dotted columns (``bed.n``, ``contact.grain.mu``, ``intruder.v0``, ...), with
#: ``contact.intruder.*`` filled with the grain values when the config leaves it unset.
RESULT_COLUMNS = [
    "run_id", "name", "index", "status", "error", "z_stop", "t_stop", "z_max", "t_max",
    "z_final", "rebound", "overshoot", "wall_s", "sim_wall_s", "steps", "particles",
    "particle_steps_per_s", "t_contact", "contacted", "attempts", "worker", "bed_key", "file",
]

#: Status values in the results table.
STATUSES = ("ok", "error", "killed", "pending")

_SECTIONS = ("bed", "contact", "intruder", "run")
_TOP_KEYS = {"sweep", "grid", "runs", *_SECTIONS}
_SWEEP_KEYS = {"name", "base", "retries", "cache_dir", "description", "threads", "workers"}


# -- the spec ------------------------------------------------------------------------------
@dataclass
class Job:
    """One run of a sweep."""

    run_id: str
    name: str
    index: int
    params: dict
    config: ImpactConfig

    @property
    def bed_key(self) -> str:
        return self.config.bed_key()


@dataclass
class SweepSpec:
    """A parsed sweep: its name, base config, runs and execution options."""

    name: str
    base: ImpactConfig
    jobs: list[Job]
    retries: int = 2
    cache_dir: Path | None = None
    threads: int | None = None
    workers: int | None = None
    description: str = ""
    source: Path | None = None


def _flatten(d: dict, prefix: str = "") -> dict:
    """{'intruder': {'v0': 1}} -> {'intruder.v0': 1}; quoted dotted keys pass through."""
    out = {}
    for k, v in d.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, dict):
            out.update(_flatten(v, key))
        else:
            out[key] = v
    return out


def apply_params(cfg: ImpactConfig, params: dict) -> ImpactConfig:
    """``cfg`` with each dotted field of ``params`` set (validated).

    Fields of ``contact.intruder`` are set last: the intruder pair starts as a copy of the
    grain pair (when unset), so grain values given in the same run are inherited first.
    """
    from pydantic import ValidationError

    data = cfg.model_dump()
    for dotted in sorted(params, key=lambda k: k.startswith("contact.intruder.")):
        node, keys = data, dotted.split(".")
        for k in keys[:-1]:
            if not isinstance(node, dict) or k not in node:
                raise InputError(f"unknown config field {dotted!r}")
            if node[k] is None:  # contact.intruder unset = the same as contact.grain
                node[k] = dict(data["contact"]["grain"])
            node = node[k]
        if not isinstance(node, dict) or keys[-1] not in node or isinstance(node[keys[-1]], dict):
            raise InputError(f"unknown config field {dotted!r}")
        node[keys[-1]] = params[dotted]
    try:  # validated once, so that e.g. bed.n and bed.width may change together
        return ImpactConfig.model_validate(data)
    except ValidationError as exc:
        raise InputError(f"{params}: {describe_validation(exc)}") from None


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def _label(params: dict) -> str:
    lasts = [k.rsplit(".", 1)[-1] for k in params]
    parts = []
    for k, last in zip(params, lasts):
        short = last if lasts.count(last) == 1 else k.replace("contact.", "")
        parts.append(f"{short}={_fmt(params[k])}")
    return "_".join(parts)


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._=+-]+", "-", name).strip("-")[:80] or "run"


def build_jobs(base: ImpactConfig, grid: dict | None = None, runs: list[dict] | None = None
               ) -> list[Job]:
    """The runs of a sweep: every explicit run (or one empty run) times every grid point.

    ``grid`` maps dotted keys to lists of values (the Cartesian product is taken, in key
    order); ``runs`` is a list of dicts of dotted keys, each with an optional ``name``.
    """
    grid = _flatten(grid or {})
    for k, vals in grid.items():
        if not isinstance(vals, list) or not vals:
            raise InputError(f"grid.{k}: must be a non-empty list of values, got {vals!r}")
    explicit = []
    for n, r in enumerate(runs or [{}]):
        if not isinstance(r, dict):
            raise InputError(f"runs[{n}]: must be a table of dotted keys, got {r!r}")
        r = dict(r)
        name = r.pop("name", None)
        explicit.append((name, _flatten(r)))
    jobs, seen = [], {}
    gkeys = list(grid)
    for name, rparams in explicit:
        for values in itertools.product(*(grid[k] for k in gkeys)):
            gparams = dict(zip(gkeys, values))
            params = {**rparams, **gparams}
            cfg = apply_params(base, params)
            label = "_".join(p for p in (name or (_label(rparams) if rparams else ""),
                                         _label(gparams)) if p)
            label = _safe(label or "run")
            run_id = f"{label}-{config_hash(cfg.model_dump())[:8]}"
            if run_id in seen:
                raise InputError(f"two runs of the sweep are identical: {run_id} "
                                 f"(params {seen[run_id]} and {params})")
            seen[run_id] = params
            jobs.append(Job(run_id, label, len(jobs), params, cfg))
    return jobs


def parse_spec(source, base_dir=None) -> SweepSpec:
    """Read a sweep spec from a TOML file (path) or from an already parsed dict.

    Top-level tables: ``[sweep]`` (name, base = path of a config TOML relative to the spec,
    retries, cache_dir, threads, workers, description); ``[bed]``, ``[contact]``,
    ``[intruder]``, ``[run]`` (inline config, overriding ``base``); ``[grid]`` (dotted key =
    list of values); ``[[runs]]`` (explicit runs: dotted key = value, optional ``name``).
    """
    from pydantic import ValidationError

    path = None
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        data = read_toml(path, "sweep file")
        base_dir = path.parent if base_dir is None else Path(base_dir)
    else:
        data = dict(source)
    base_dir = Path(base_dir) if base_dir is not None else Path.cwd()
    where = f"{path}: " if path else ""
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise InputError(f"{where}unknown top-level keys {sorted(unknown)}; allowed: "
                         f"{sorted(_TOP_KEYS)}")
    opts = data.get("sweep", {})
    bad = set(opts) - _SWEEP_KEYS
    if bad:
        raise InputError(f"{where}unknown [sweep] keys {sorted(bad)}; allowed: {sorted(_SWEEP_KEYS)}")
    cfg_data: dict = {}
    if "base" in opts:
        bpath = Path(opts["base"])
        bpath = bpath if bpath.is_absolute() else base_dir / bpath
        cfg_data = read_toml(bpath, f"{where}base config")
    for sec in _SECTIONS:
        if sec in data:
            cfg_data = _merge(cfg_data, {sec: data[sec]})
    try:
        base = ImpactConfig.model_validate(cfg_data)
    except ValidationError as exc:
        raise InputError(where + describe_validation(exc)) from None
    grid = data.get("grid", {})
    runs = data.get("runs")
    if runs is not None and not isinstance(runs, list):
        raise InputError(f"{where}runs must be an array of tables ([[runs]])")
    try:
        jobs = build_jobs(base, grid, runs)
    except InputError as exc:
        raise InputError(f"{where}{exc}") from None
    retries = int(opts.get("retries", 2))
    if retries < 0:
        raise InputError(f"{where}sweep.retries must be >= 0, got {retries}")
    cache = opts.get("cache_dir")
    if cache is not None:
        cache = Path(cache) if Path(cache).is_absolute() else base_dir / cache
    name = opts.get("name") or (path.stem if path else "sweep")
    return SweepSpec(name=_safe(str(name)), base=base, jobs=jobs, retries=retries, cache_dir=cache,
                     threads=opts.get("threads"), workers=opts.get("workers"),
                     description=str(opts.get("description", "")), source=path)


def _merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


# -- tasks run on the workers --------------------------------------------------------------
def _limit_threads(threads: int) -> None:
    try:
        import numba

        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    except Exception:  # pragma: no cover - numba always present in practice
        pass


def _bed_task(config_json: str, cache_dir: str, threads: int) -> dict:
    """Prepare (or find in the cache) the bed of a config; returns its path or an error."""
    from .dem.bed import prepare_bed

    _limit_threads(threads)
    cfg = ImpactConfig.model_validate_json(config_json)
    t0 = time.perf_counter()
    try:
        bed = prepare_bed(cfg, cache_dir=cache_dir, threads=threads)
    except Exception as exc:
        return {"ok": False, "error": f"bed preparation failed: {type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc()}
    return {"ok": True, "path": str(Path(cache_dir) / f"bed-{bed.key}.h5"),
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
    from .dem.bed import Bed
    from .dem.impact import run_impact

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
        write_text_atomic(runs / f"{rid}.error.json", json.dumps(_jsonable(rec), indent=1))
        return rec
    rec.update(status="ok", error=None, wall_s=time.perf_counter() - t0,
               summary=_jsonable(res.summary))
    write_text_atomic(runs / f"{rid}.json", json.dumps(_jsonable(rec), indent=1))
    with contextlib.suppress(FileNotFoundError):
        (runs / f"{rid}.error.json").unlink()
    return rec


def _jsonable(obj):
    from .cli.common import _clean

    return _clean(obj)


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


def _clean_temporaries(runs_dir: Path, older_than_s: float = 300.0) -> int:
    """Remove temporary files of interrupted runs, unless touched in the last
    ``older_than_s`` seconds (a run of an earlier driver may still be writing on a worker)."""
    n, now = 0, time.time()
    for p in runs_dir.glob(".*.tmp"):
        with contextlib.suppress(OSError):
            if now - p.stat().st_mtime > older_than_s:
                p.unlink()
                n += 1
    return n


def effective_params(cfg: ImpactConfig) -> dict:
    """All config fields as dotted keys; contact.intruder filled from contact.grain if unset."""
    d = cfg.model_dump()
    if d["contact"].get("intruder") is None:
        d["contact"]["intruder"] = dict(d["contact"]["grain"])
    return _flatten(d)


def results_table(spec: SweepSpec, out) -> pd.DataFrame:
    """One row per run of ``spec`` from the files in ``out/runs`` (pending runs included)."""
    runs_dir = Path(out) / "runs"
    rows = []
    for job in spec.jobs:
        status, rec = run_state(runs_dir, job.run_id)
        s = rec.get("summary") or {}
        row = {"run_id": job.run_id, "name": job.name, "index": job.index, "status": status,
               "error": rec.get("error")}
        for k in ("z_stop", "t_stop", "z_max", "t_max", "z_final"):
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


def write_results(spec: SweepSpec, out) -> tuple[pd.DataFrame, Path, Path]:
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
    write_text_atomic(out / "sweep.json", json.dumps(_jsonable(plan), indent=1))


# -- execution -----------------------------------------------------------------------------
@dataclass
class SweepOutcome:
    """What `run_sweep` did."""

    name: str
    out: Path
    results: pd.DataFrame
    results_path: Path
    results_csv: Path
    counts: dict = field(default_factory=dict)
    wall_s: float = 0.0
    interrupted: bool = False

    def as_dict(self) -> dict:
        return {"name": self.name, "out": str(self.out), "results": str(self.results_path),
                "results_csv": str(self.results_csv), **self.counts, "wall_s": self.wall_s,
                "interrupted": self.interrupted}


@contextlib.contextmanager
def _dask_client(scheduler: str | None, workers: int, threads: int):
    import dask
    import logging

    from distributed import Client, LocalCluster

    if scheduler:
        client = Client(scheduler, timeout="30s")
        try:
            yield client
        finally:
            client.close()
        return
    env = {"NUMBA_NUM_THREADS": str(threads), "OMP_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    # allowed-failures 0: a worker death is reported at once and retried here (counted per
    # run); worker-saturation 1.0: a worker holds only the task it runs, so a death charges
    # no queued bystander.
    with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                          "distributed.scheduler.worker-saturation": 1.0,
                          "distributed.worker.daemon": True}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.CRITICAL, env=env)
        client = Client(cluster)
        try:
            yield client
        finally:
            with contextlib.suppress(Exception):
                client.close(timeout=10)
            with contextlib.suppress(Exception):
                cluster.close(timeout=10)


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)


def run_sweep(spec: SweepSpec, out=None, *, scheduler: str | None = None, client=None,
              workers: int | None = None, threads: int | None = None,
              retries: int | None = None, retry_failed: bool = False,
              cache_dir=None, show_progress: bool = True, throttle: bool | None = None,
              on_result: Callable[[dict], Any] | None = None) -> SweepOutcome:
    """Run every unfinished run of ``spec`` on Dask and write the results table.

    Default: a local cluster of ``workers`` processes (one per core) with one Dask thread and
    ``threads`` numba threads each (default ``cores // workers``, at least 1). ``scheduler``:
    address of an existing Dask scheduler instead; ``client``: an existing `Client`.
    ``retries``: how often a run whose worker died is resubmitted (default: the spec's).
    ``throttle``: submit no more runs than there are worker threads, so that a dying worker
    holds only its own run (default: on, except with ``scheduler``, where adaptive clusters
    need to see the whole queue; the scheduler's own ``allowed-failures`` then applies too).
    ``on_result(record)`` is called on the driver after each run.
    """
    t_start = time.perf_counter()
    throttle = (scheduler is None) if throttle is None else throttle
    out = Path(out) if out is not None else Path("sweeps") / spec.name
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    _write_plan(spec, out)
    _clean_temporaries(runs_dir)
    from .dem.bed import default_cache_dir

    cache = Path(cache_dir or spec.cache_dir or default_cache_dir()).resolve()
    cache.mkdir(parents=True, exist_ok=True)
    ncores = default_workers()
    workers = workers or spec.workers or ncores
    threads = threads or spec.threads or max(1, ncores // workers)
    retries = spec.retries if retries is None else retries

    states = {j.run_id: run_state(runs_dir, j.run_id)[0] for j in spec.jobs}
    todo = [j for j in spec.jobs
            if states[j.run_id] == "pending" or (retry_failed and states[j.run_id] != "ok")]
    skipped = len(spec.jobs) - len(todo)
    counts = {"runs": len(spec.jobs), "skipped": skipped, "done": 0, "failed": 0}
    interrupted = False
    try:
        if todo:
            if client is not None:
                _execute(client, todo, runs_dir, cache, threads, retries, counts,
                         show_progress, on_result, spec.name, throttle)
            else:
                with _dask_client(scheduler, workers, threads) as cl:
                    _execute(cl, todo, runs_dir, cache, threads, retries, counts,
                             show_progress, on_result, spec.name, throttle)
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        frame, pq, csv = write_results(spec, out)
        st = frame["status"].value_counts().to_dict()
        counts.update({s: int(st.get(s, 0)) for s in STATUSES})
        outcome = SweepOutcome(spec.name, out, frame, pq, csv, counts,
                               time.perf_counter() - t_start, interrupted)
    return outcome


def _execute(client, todo, runs_dir, cache, threads, retries, counts, show_progress,
             on_result, title, throttle):
    from distributed import as_completed
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                               TimeElapsedColumn, TimeRemainingColumn)

    from .cli.common import console

    by_bed: dict[str, list[Job]] = {}
    for j in todo:
        by_bed.setdefault(j.bed_key, []).append(j)
    meta: dict[str, tuple] = {}
    attempts: dict[str, int] = {}
    bed_attempts: dict[str, int] = {}
    ac = as_completed()
    run_keys: set[str] = set()
    verbose = not console.is_terminal

    def submit_bed(bkey):
        bed_attempts[bkey] = bed_attempts.get(bkey, 0) + 1
        cfg = by_bed[bkey][0].config
        f = client.submit(_bed_task, cfg.model_dump_json(), str(cache), threads, pure=False,
                          key=f"bed-{bkey}-{bed_attempts[bkey]}-{time.time_ns()}")
        meta[f.key] = ("bed", bkey)
        inflight.add(f.key)
        ac.add(f)

    ready: list[tuple] = []  # runs whose bed is ready, waiting for a free worker thread
    inflight: set[str] = set()

    def submit_run(job, bed_path):
        ready.append((job, bed_path))

    def drain():
        limit = math.inf
        if throttle:
            with contextlib.suppress(Exception):
                limit = max(1, sum(client.nthreads().values()))
        while ready and len(inflight) < limit:
            _submit_run(*ready.pop(0))

    def _submit_run(job, bed_path):
        attempts[job.run_id] = attempts.get(job.run_id, 0) + 1
        payload = {"run_id": job.run_id, "config": job.config.model_dump_json()}
        f = client.submit(_run_task, payload, bed_path, str(runs_dir), threads,
                          attempts[job.run_id], pure=False,
                          key=f"run-{job.run_id}-{attempts[job.run_id]}-{time.time_ns()}")
        meta[f.key] = ("run", job, bed_path)
        run_keys.add(f.key)
        inflight.add(f.key)
        ac.add(f)

    def record_failure(job, status, error):
        rec = {"run_id": job.run_id, "status": status, "error": error,
               "attempts": attempts.get(job.run_id, 0)}
        write_text_atomic(runs_dir / f"{job.run_id}.error.json", json.dumps(rec, indent=1))
        return rec

    cols = [TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
            TextColumn("running {task.fields[running]}  failed {task.fields[failed]}"
                       "  beds {task.fields[beds]}"),
            TimeElapsedColumn(), TextColumn("left"), TimeRemainingColumn()]
    progress = Progress(*cols, console=console, disable=not show_progress, transient=False)
    with progress:
        task = progress.add_task(title, total=len(todo), running=0, failed=0, beds=len(by_bed))
        for bkey in by_bed:
            submit_bed(bkey)
        pending_beds = len(by_bed)
        last_poll = 0.0
        while not ac.is_empty() or ready:
            drain()
            batch = ac.next_batch(block=False)
            if not batch:
                now = time.monotonic()
                if now - last_poll > 1.0:
                    last_poll = now
                    with contextlib.suppress(Exception):
                        proc = client.processing()
                        nthreads = sum(client.nthreads().values()) or 1
                        busy = sum(1 for ks in proc.values() for k in ks if k in run_keys)
                        progress.update(task, running=min(busy, nthreads))
                time.sleep(0.2)
                continue
            for f in batch:
                kind = meta.pop(f.key)
                inflight.discard(f.key)
                res, err = _outcome(f)
                f.release()
                if kind[0] == "bed":
                    bkey = kind[1]
                    if res is not None and res.get("ok"):
                        pending_beds -= 1
                        for j in by_bed[bkey]:
                            submit_run(j, res["path"])
                    elif (res is None and (err is None or _is_worker_death(err))
                          and bed_attempts[bkey] <= retries + 1):
                        submit_bed(bkey)  # worker died, or the result was lost with it
                    else:
                        pending_beds -= 1
                        msg = res["error"] if res is not None else _describe_exc(err, "bed preparation")
                        status = "killed" if res is None and (
                            err is None or _is_worker_death(err)) else "error"
                        for j in by_bed[bkey]:
                            rec = record_failure(j, status, msg)
                            counts["failed"] += 1
                            progress.advance(task)
                            _report(progress, console, verbose, j, rec, on_result)
                    progress.update(task, beds=pending_beds, failed=counts["failed"])
                    continue
                job, bed_path = kind[1], kind[2]
                run_keys.discard(f.key)
                if res is None:
                    # the record may be lost with its worker (it held the result) although
                    # the run finished: the files on disk are the truth
                    st, disk = run_state(runs_dir, job.run_id)
                    if st == "ok":
                        res = disk
                died = err is None or _is_worker_death(err)  # (None: lost with its worker)
                if res is not None:
                    rec = res
                elif died and attempts[job.run_id] <= retries:
                    if verbose or show_progress:
                        progress.console.print(f"[yellow]worker died during {job.run_id}; "
                                               f"retry {attempts[job.run_id]}/{retries}")
                    submit_run(job, bed_path)
                    continue
                else:
                    rec = record_failure(job, "killed" if died else "error",
                                         _describe_exc(err, "run"))
                if rec.get("status") == "ok":
                    counts["done"] += 1
                else:
                    counts["failed"] += 1
                progress.advance(task)
                progress.update(task, failed=counts["failed"])
                _report(progress, console, verbose, job, rec, on_result)
        progress.update(task, running=0)


def _outcome(f):
    """(result, exception) of a completed future; (None, None) if its result was lost."""
    if f.status == "finished":
        try:
            return f.result(timeout=30), None
        except Exception as exc:  # lost between completion and fetch
            return None, (exc if _is_worker_death(exc) else None)
    if f.status == "error":
        try:
            return None, f.exception(timeout=30)
        except Exception as exc:
            return None, exc
    return None, None


def _report(progress, console, verbose, job, rec, on_result):
    if rec.get("status") != "ok":
        progress.console.print(f"[red]{job.run_id}: {rec.get('status')}: {rec.get('error')}")
    elif verbose:
        s = rec.get("summary", {})
        progress.console.print(f"{job.run_id}: ok z_max={s.get('z_max', math.nan):.3g} "
                               f"wall {rec.get('wall_s', 0):.1f} s")
    if on_result is not None:
        on_result(rec)


def _is_worker_death(exc) -> bool:
    if exc is None:
        return False
    from distributed import KilledWorker

    return isinstance(exc, KilledWorker) or "KilledWorker" in type(exc).__name__


def _describe_exc(exc, what) -> str:
    if exc is None or _is_worker_death(exc):
        return f"{what}: the worker died (process killed or crashed) on every attempt: {exc}"
    return f"{what}: {type(exc).__name__}: {exc}"
