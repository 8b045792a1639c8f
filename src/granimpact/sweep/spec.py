"""The sweep spec: jobs (a base config with dotted fields set), grids and run lists, the TOML spec reader."""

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

from ..config import ImpactConfig, apply_params, config_hash, describe_validation, read_toml
from ..errors import InputError
from ..fileio import atomic_path, write_text_atomic


#: Fixed columns of the results table, in order; after them come all config fields as
#: dotted columns (``bed.n``, ``contact.grain.mu``, ``intruder.v0``, ...), with
#: ``contact.intruder.*`` filled with the grain values when the config leaves it unset.
RESULT_COLUMNS = [
    "run_id", "name", "index", "status", "error", "z_stop", "t_stop", "z_rest", "t_rest",
    "z_max", "t_at_z_max",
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
    #: the config the bed is prepared from (None: ``config``); a study may settle its beds
    #: with another time step than its impacts use
    bed_config: ImpactConfig | None = None

    @property
    def bed_key(self) -> str:
        return (self.bed_config or self.config).bed_key()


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
        if not isinstance(opts["base"], str) or not opts["base"].strip():
            raise InputError(f"{where}sweep.base must be the path of a config file, got "
                             f"{opts['base']!r}")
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
    retries = _count(opts, "retries", 2, 0, where)
    threads = _count(opts, "threads", None, 1, where)
    workers = _count(opts, "workers", None, 1, where)
    for key in ("name", "cache_dir", "description"):
        if key in opts and not isinstance(opts[key], str):
            raise InputError(f"{where}sweep.{key} must be a string, got {opts[key]!r}")
    cache = opts.get("cache_dir")
    if cache is not None:
        cache = Path(cache) if Path(cache).is_absolute() else base_dir / cache
    name = opts.get("name") or (path.stem if path else "sweep")
    return SweepSpec(name=_safe(str(name)), base=base, jobs=jobs, retries=retries, cache_dir=cache,
                     threads=threads, workers=workers,
                     description=str(opts.get("description", "")), source=path)


def _count(opts: dict, key: str, default, lo: int, where: str):
    """[sweep] option ``key`` as an integer >= ``lo`` (a bool, float or string is refused)."""
    v = opts.get(key, default)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise InputError(f"{where}sweep.{key} must be an integer >= {lo}, got {v!r}")
    return v


def _merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


