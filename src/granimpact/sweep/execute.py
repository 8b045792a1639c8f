"""Running a sweep on Dask distributed: submit the beds and runs, retry, collect the outcome."""

from __future__ import annotations

import contextlib
import itertools
import json
import logging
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
from .._util.validation import writable_dir
from ..errors import InputError
from ..fileio import atomic_path, write_text_atomic
from ..io.bedfile import default_cache_dir
from .spec import Job, STATUSES, SweepSpec
from .store import _clean_temporaries, _write_plan, run_state, sweep_lock, write_results
from .tasks import _bed_task, _run_task

log = logging.getLogger(__name__)


# -- execution -----------------------------------------------------------------------------
class SweepProgress:
    """How a running sweep reports progress; this base class shows nothing.

    A front end (the CLI's progress bar) overrides the methods. ``verbose``: print one line per
    finished run (for logs that are not a terminal).
    """

    verbose = False

    def __enter__(self) -> "SweepProgress":
        return self

    def __exit__(self, *exc) -> None:
        return None

    def start(self, title: str, total: int, beds: int) -> None:
        """The sweep starts ``total`` runs on ``beds`` beds."""

    def update(self, **fields: int) -> None:
        """Counters changed: ``running``, ``failed``, ``beds`` (beds still being prepared)."""

    def advance(self) -> None:
        """One run finished (or failed for good)."""

    def message(self, text: str, level: str = "info") -> None:
        """A line for the user; ``level`` is 'info', 'warning' or 'error'."""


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
    bed_wall_s: float = 0.0  #: seconds spent preparing beds in this call (0 when all cached)

    def to_frame(self) -> pd.DataFrame:
        """The results table: one row per run."""
        return self.results

    @property
    def summary(self) -> dict:
        """Counts, paths and wall time of the sweep (what `granimpact sweep --json` prints)."""
        return {"name": self.name, "out": str(self.out), "results": str(self.results_path),
                "results_csv": str(self.results_csv), **self.counts, "wall_s": self.wall_s,
                "interrupted": self.interrupted}


@contextlib.contextmanager
def _dask_client(scheduler: str | None, workers: int, threads: int, cluster: str | None = None,
                 cluster_config=None):
    import dask
    import logging

    from distributed import Client, LocalCluster

    if cluster:
        from .cluster import make_cluster

        jq = make_cluster(cluster, cluster_config, workers, threads)
        yield from _client_of(Client, jq)
        return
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
        yield from _client_of(Client, cluster)


def _client_of(Client, cluster):
    """Yield a client of ``cluster``; close both afterwards, whatever happens."""
    client = Client(cluster)
    try:
        yield client
    finally:
        with contextlib.suppress(Exception):
            client.close(timeout=10)
        with contextlib.suppress(Exception):
            cluster.close(timeout=10)


def _announce(client, progress) -> None:
    """Say where the Dask dashboard of the sweep is (when the scheduler serves one)."""
    try:
        link = client.dashboard_link
    except Exception:  # no dashboard (bokeh missing) or a scheduler without one
        return
    if link:
        log.debug("Dask dashboard: %s", link)
        progress.message(f"Dask dashboard: {link}")


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)


def run_sweep(spec: SweepSpec, out: str | Path | None = None, *, scheduler: str | None = None, client=None,
              workers: int | None = None, threads: int | None = None,
              retries: int | None = None, retry_failed: bool = False,
              cache_dir: str | Path | None = None, progress: "SweepProgress | None" = None, throttle: bool | None = None,
              on_result: Callable[[dict], Any] | None = None, cluster: str | None = None,
              cluster_config: str | Path | None = None) -> SweepOutcome:
    """Run every unfinished run of ``spec`` on Dask and write the results table.

    Default: a local cluster of ``workers`` processes (one per core) with one Dask thread and
    ``threads`` numba threads each (default ``cores // workers``, at least 1). ``scheduler``:
    address of an existing Dask scheduler instead; ``client``: an existing `Client`.
    ``retries``: how often a run whose worker died is resubmitted (default: the spec's).
    ``throttle``: submit no more runs than there are worker threads, so that a dying worker
    holds only its own run (default: on, except with ``scheduler``, where adaptive clusters
    need to see the whole queue; the scheduler's own ``allowed-failures`` then applies too).
    ``on_result(record)`` is called on the driver after each run. ``progress``: a
    `SweepProgress` that shows how far the sweep is (default: none; the CLI passes a bar).
    ``cluster``: 'slurm' or 'pbs': ``workers`` batch jobs through dask-jobqueue, configured by
    its config or ``cluster_config`` (`granimpact.sweep.cluster`); ``threads`` default 1 there.
    """
    progress = progress if progress is not None else SweepProgress()
    t_start = time.perf_counter()
    throttle = (scheduler is None) if throttle is None else throttle
    out = Path(out) if out is not None else Path("sweeps") / spec.name
    ncores = default_workers()
    workers = _positive("workers", workers if workers is not None else spec.workers, ncores)
    # threads 0 (or none given): the cores shared among the workers (1 per batch job)
    threads = threads if threads is not None else spec.threads
    threads = _positive("threads", threads or None, 1 if cluster else max(1, ncores // workers))
    retries = spec.retries if retries is None else retries
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise InputError(f"retries must be an integer >= 0, got {retries!r}")
    runs_dir = out / "runs"
    cache = Path(cache_dir or spec.cache_dir or default_cache_dir())
    for what, folder in (("sweep folder (--out)", runs_dir), ("bed cache (--cache-dir)", cache)):
        writable_dir(folder, what)
    cache = cache.resolve()
    with sweep_lock(out):
        return _run_locked(spec, out, runs_dir, cache, scheduler, client, workers, threads,
                           retries, retry_failed, progress, throttle, on_result, t_start,
                           cluster, cluster_config)


def _positive(name: str, value, default: int) -> int:
    """A worker or thread count: None gives ``default``; otherwise an integer >= 1."""
    if value is None:
        return default
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise InputError(f"{name} must be an integer >= 1, got {value!r}")
    return value


def _run_locked(spec, out, runs_dir, cache, scheduler, client, workers, threads, retries,
                retry_failed, progress, throttle, on_result, t_start, cluster=None,
                cluster_config=None) -> SweepOutcome:
    _write_plan(spec, out)
    _clean_temporaries(runs_dir)

    states = {j.run_id: run_state(runs_dir, j.run_id)[0] for j in spec.jobs}
    todo = [j for j in spec.jobs
            if states[j.run_id] == "pending" or (retry_failed and states[j.run_id] != "ok")]
    skipped = len(spec.jobs) - len(todo)
    counts = {"runs": len(spec.jobs), "skipped": skipped, "done": 0, "failed": 0}
    bed_wall = 0.0
    interrupted = False
    try:
        if todo:
            if client is not None:
                bed_wall = _execute(client, todo, runs_dir, cache, threads, retries, counts,
                         progress, on_result, spec.name, throttle)
            else:
                with _dask_client(scheduler, workers, threads, cluster, cluster_config) as cl:
                    _announce(cl, progress)
                    bed_wall = _execute(cl, todo, runs_dir, cache, threads, retries, counts,
                             progress, on_result, spec.name, throttle)
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        frame, pq, csv = write_results(spec, out)
        st = frame["status"].value_counts().to_dict()
        counts.update({s: int(st.get(s, 0)) for s in STATUSES})
        outcome = SweepOutcome(spec.name, out, frame, pq, csv, counts,
                               time.perf_counter() - t_start, interrupted, bed_wall)
    return outcome


def _execute(client, todo, runs_dir, cache, threads, retries, counts, progress,
             on_result, title, throttle):
    from distributed import as_completed
    by_bed: dict[str, list[Job]] = {}
    for j in todo:
        by_bed.setdefault(j.bed_key, []).append(j)
    meta: dict[str, tuple] = {}
    attempts: dict[str, int] = {}
    bed_attempts: dict[str, int] = {}
    ac = as_completed()
    bed_wall = 0.0
    run_keys: set[str] = set()
    verbose = progress.verbose

    def submit_bed(bkey):
        bed_attempts[bkey] = bed_attempts.get(bkey, 0) + 1
        first = by_bed[bkey][0]
        cfg = first.bed_config or first.config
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

    with progress:
        progress.start(title, total=len(todo), beds=len(by_bed))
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
                        progress.update(running=min(busy, nthreads))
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
                        bed_wall += res.get("wall_s", 0.0)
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
                            progress.advance()
                            _report(progress, verbose, j, rec, on_result)
                    progress.update(beds=pending_beds, failed=counts["failed"])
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
                    progress.message(f"worker died during {job.run_id}; "
                                     f"retry {attempts[job.run_id]}/{retries}", "warning")
                    submit_run(job, bed_path)
                    continue
                else:
                    rec = record_failure(job, "killed" if died else "error",
                                         _describe_exc(err, "run"))
                if rec.get("status") == "ok":
                    counts["done"] += 1
                else:
                    counts["failed"] += 1
                progress.advance()
                progress.update(failed=counts["failed"])
                _report(progress, verbose, job, rec, on_result)
        progress.update(running=0)
    return bed_wall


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


def _report(progress, verbose, job, rec, on_result):
    if rec.get("status") != "ok":
        progress.message(f"{job.run_id}: {rec.get('status')}: {rec.get('error')}", "error")
    elif verbose:
        s = rec.get("summary", {})
        progress.message(f"{job.run_id}: ok z_max={s.get('z_max', math.nan):.3g} "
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
