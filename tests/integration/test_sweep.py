"""Sweeps on a local Dask cluster: spec parsing, results table, resume, failures, worker deaths.

Tiny beds (300 grains, 20 x 15 d, D_i = 4 d) and 50 tau_c runs keep each run under a second.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pandas as pd
import pytest

from granimpact.errors import InputError
from granimpact.sweep.execute import _dask_client
from granimpact.sweep import (RESULT_COLUMNS, apply_params, build_jobs,
                              parse_spec, run_sweep, run_state)

TINY = {
    "bed": {"n": 300, "width": 20.0, "height": 15.0, "max_settle_time": 3000.0},
    "intruder": {"diameter": 4.0},
    "run": {"t_max": 50.0, "snapshot_every": 25.0},
}
FAULT = "diesonce"  # runs whose id contains this kill their worker once (test hook)
FAULT_ALWAYS = "diesalways"


def tiny_spec(cache, **extra):
    data = {"sweep": {"name": "tiny", "cache_dir": str(cache), "retries": 1}, **TINY}
    data.update(extra)
    return parse_spec(data)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("beds")


@pytest.fixture(scope="module")
def client():
    """One local cluster (2 single-thread worker processes) shared by this module's tests."""
    old = os.environ.get("GRANIMPACT_SWEEP_FAULT")
    os.environ["GRANIMPACT_SWEEP_FAULT"] = f"die:{FAULT}"
    try:
        with _dask_client(None, 2, 1) as cl:
            yield cl
    finally:
        if old is None:
            os.environ.pop("GRANIMPACT_SWEEP_FAULT", None)
        else:
            os.environ["GRANIMPACT_SWEEP_FAULT"] = old


# -- the spec ------------------------------------------------------------------------------
def test_grid_times_runs_and_names():
    spec = parse_spec({**TINY, "grid": {"intruder": {"v0": [0.3, 0.7]}, "bed.seed": [0, 1, 2]},
                       "runs": [{"name": "soft", "contact.grain.e": 0.9}, {"name": "hard"}]})
    assert len(spec.jobs) == 2 * 2 * 3
    names = [j.name for j in spec.jobs]
    assert names[0] == "soft_v0=0.3_seed=0" and names[-1] == "hard_v0=0.7_seed=2"
    assert len({j.run_id for j in spec.jobs}) == 12
    assert {j.config.contact.grain.e for j in spec.jobs} == {0.9, 0.5}
    # runs that differ only by v0 share a bed; the seed (and e) change it
    assert len({j.bed_key for j in spec.jobs}) == 2 * 3
    # ids are stable: parsing again gives the same ids (resume depends on it)
    again = parse_spec({**TINY, "grid": {"intruder.v0": [0.3, 0.7], "bed.seed": [0, 1, 2]},
                        "runs": [{"name": "soft", "contact.grain.e": 0.9}, {"name": "hard"}]})
    assert [j.run_id for j in again.jobs] == [j.run_id for j in spec.jobs]


def test_intruder_pair_set_after_grain(tmp_path):
    base = parse_spec(TINY).base
    cfg = apply_params(base, {"contact.intruder.mu": 0.1, "contact.grain.e": 0.9})
    assert cfg.contact.intruder.mu == 0.1 and cfg.contact.intruder.e == 0.9
    # several fields validated together: n and width may grow at once
    cfg = apply_params(base, {"bed.n": 1200, "bed.width": 80.0})
    assert cfg.bed.n == 1200


def test_spec_file_with_base_and_errors(tmp_path):
    (tmp_path / "base.toml").write_text('[bed]\nn = 300\nwidth = 20.0\nheight = 15.0\n'
                                        '[intruder]\ndiameter = 4.0\n')
    (tmp_path / "s.toml").write_text('[sweep]\nbase = "base.toml"\n[run]\nt_max = 20.0\n'
                                     '[grid]\n"intruder.v0" = [0.1, 0.2]\n')
    spec = parse_spec(tmp_path / "s.toml")
    assert spec.name == "s" and len(spec.jobs) == 2
    assert spec.base.bed.n == 300 and spec.base.run.t_max == 20.0
    with pytest.raises(InputError, match="unknown config field"):
        parse_spec({**TINY, "grid": {"intruder.speed": [1.0]}})
    with pytest.raises(InputError, match="intruder.v0"):
        parse_spec({**TINY, "grid": {"intruder.v0": [50.0]}})
    with pytest.raises(InputError, match="non-empty list"):
        parse_spec({**TINY, "grid": {"intruder.v0": 0.5}})
    with pytest.raises(InputError, match="identical"):
        build_jobs(spec.base, {"intruder.v0": [0.1, 0.1]})
    with pytest.raises(InputError, match="unknown top-level"):
        parse_spec({**TINY, "grids": {}})


# -- execution -----------------------------------------------------------------------------
def test_four_run_sweep_on_local_cluster(tmp_path, cache):
    """Its own default local cluster (one process per core, numba threads limited)."""
    spec = tiny_spec(cache, grid={"intruder.v0": [0.3, 0.7], "bed.seed": [0, 1]})
    out = run_sweep(spec, tmp_path / "sw")
    assert out.counts["ok"] == 4 and out.counts["done"] == 4 and out.counts["failed"] == 0
    res = pd.read_parquet(out.results_path)
    assert list(res.columns[: len(RESULT_COLUMNS)]) == RESULT_COLUMNS
    for col in ("intruder.v0", "bed.seed", "contact.grain.mu", "contact.intruder.e", "bed.n"):
        assert col in res.columns
    assert len(res) == 4 and (res["status"] == "ok").all()
    assert res["error"].isna().all()
    assert (res["rebound"] - (res["z_max"] - res["z_final"])).abs().max() < 1e-12
    assert (res["z_max"] > 0).all() and (res["wall_s"] > 0).all()
    # faster impacts go deeper on each bed
    for seed in (0, 1):
        g = res[res["bed.seed"] == seed].set_index("intruder.v0")
        assert g.loc[0.7, "z_max"] > g.loc[0.3, "z_max"]
    csv = pd.read_csv(out.results_csv)
    assert list(csv.columns) == list(res.columns) and len(csv) == 4
    for f in res["file"]:
        assert (tmp_path / "sw" / f).exists()
    # two beds (seed 0 and 1), each prepared once into the cache
    assert len(list(cache.glob("bed-*.h5"))) >= 2
    plan = json.loads((tmp_path / "sw" / "sweep.json").read_text())
    assert [r["run_id"] for r in plan["runs"]] == list(res["run_id"])


def test_resume_skips_finished_and_never_trusts_partial(tmp_path, cache, client):
    spec = tiny_spec(cache, grid={"intruder.v0": [0.3, 0.5, 0.7]})
    folder = tmp_path / "sw"
    first = run_sweep(spec, folder, client=client)
    assert first.counts["done"] == 3
    runs = folder / "runs"
    mtimes = {p.name: p.stat().st_mtime_ns for p in runs.glob("*.h5")}
    again = run_sweep(spec, folder, client=client)
    assert again.counts["skipped"] == 3 and again.counts["done"] == 0
    assert {p.name: p.stat().st_mtime_ns for p in runs.glob("*.h5")} == mtimes
    # an interrupted run: only its temporary file exists; a truncated file under the final
    # name (cannot happen with the rename, but must not count either)
    victim, broken = spec.jobs[0].run_id, spec.jobs[1].run_id
    tmp = runs / f".{victim}.h5.abc123.tmp"
    (runs / f"{victim}.h5").rename(tmp)
    os.utime(tmp, (1e9, 1e9))  # an old leftover (recent ones may belong to a live run)
    (runs / f"{broken}.h5").write_bytes(b"\x89HDF\r\n partial")
    assert run_state(runs, victim)[0] == "pending" and run_state(runs, broken)[0] == "pending"
    third = run_sweep(spec, folder, client=client)
    assert third.counts["skipped"] == 1 and third.counts["done"] == 2
    assert third.counts["ok"] == 3
    assert not list(runs.glob(".*.tmp"))
    assert (runs / f"{spec.jobs[2].run_id}.h5").stat().st_mtime_ns == mtimes[f"{spec.jobs[2].run_id}.h5"]


def test_failing_run_is_recorded_and_others_finish(tmp_path, cache, client):
    # a 10^4 m intruder at 20 d/tau_c would overlap grains by many diameters: the run's
    # set-up check refuses it (InputError) before it starts
    spec = tiny_spec(cache, runs=[{"name": "good"},
                                  {"name": "blowup", "intruder.mass": 1e4, "intruder.v0": 20.0},
                                  {"name": "good2", "intruder.v0": 0.4}])
    out = run_sweep(spec, tmp_path / "sw", client=client)
    res = out.results.set_index("name")
    assert res.loc["blowup", "status"] == "error"
    assert "InputError" in res.loc["blowup", "error"] and "too soft" in res.loc["blowup", "error"]
    assert res.loc["good", "status"] == "ok" and res.loc["good2", "status"] == "ok"
    assert out.counts == {**out.counts, "ok": 2, "error": 1, "failed": 1}
    assert not (tmp_path / "sw" / "runs" / f"{res.loc['blowup', 'run_id']}.h5").exists()
    # a resumed sweep keeps the recorded failure without running it again
    again = run_sweep(spec, tmp_path / "sw", client=client)
    assert again.counts["skipped"] == 3 and again.counts["error"] == 1
    # ... unless asked to retry it (it fails again, deterministically)
    third = run_sweep(spec, tmp_path / "sw", client=client, retry_failed=True)
    assert third.counts["done"] == 0 and third.counts["failed"] == 1


def test_dead_worker_is_retried(tmp_path, cache, client):
    spec = tiny_spec(cache, runs=[{"name": f"{FAULT}-a"}, {"name": "calm", "intruder.v0": 0.4}])
    out = run_sweep(spec, tmp_path / "sw", client=client, retries=1)
    res = out.results.set_index("name")
    assert (res["status"] == "ok").all()
    assert res.loc[f"{FAULT}-a", "attempts"] == 2 and res.loc["calm", "attempts"] == 1


def test_worker_dying_every_time_is_killed_after_retries(tmp_path, cache, monkeypatch):
    monkeypatch.setenv("GRANIMPACT_SWEEP_FAULT", f"die-always:{FAULT_ALWAYS}")
    spec = tiny_spec(cache, runs=[{"name": FAULT_ALWAYS}, {"name": "calm", "intruder.v0": 0.4}])
    out = run_sweep(spec, tmp_path / "sw", workers=2, retries=1)
    res = out.results.set_index("name")
    assert res.loc[FAULT_ALWAYS, "status"] == "killed"
    assert "worker died" in res.loc[FAULT_ALWAYS, "error"]
    assert res.loc[FAULT_ALWAYS, "attempts"] == 2
    assert res.loc["calm", "status"] == "ok"


def test_cli_sweep_json_and_exit_codes(tmp_path, cache):
    spec = tmp_path / "s.toml"
    spec.write_text(f'[sweep]\nname = "cli"\ncache_dir = "{cache}"\n[bed]\nn = 300\nwidth = 20.0\n'
                    'height = 15.0\nmax_settle_time = 3000.0\n[intruder]\ndiameter = 4.0\n'
                    '[run]\nt_max = 30.0\nsnapshot_every = 30.0\n[grid]\n"intruder.v0" = [0.3, 0.6]\n')
    exe = [os.path.join(os.path.dirname(sys.executable), "granimpact")]
    dry = subprocess.run([*exe, "sweep", str(spec), "--dry-run", "--json"], capture_output=True,
                         text=True, timeout=60)
    assert dry.returncode == 0, dry.stderr
    assert len(json.loads(dry.stdout)["runs"]) == 2
    run = subprocess.run([*exe, "sweep", str(spec), "--out", str(tmp_path / "o"), "--json",
                          "--workers", "2"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    js = json.loads(run.stdout)
    assert js["ok"] == 2 and js["runs"] == 2 and os.path.exists(js["results"])
    assert set(js) >= {"name", "out", "results", "results_csv", "runs", "skipped", "done",
                       "failed", "ok", "error", "killed", "pending", "wall_s", "interrupted"}
    bad = tmp_path / "bad.toml"
    bad.write_text('[grid]\n"intruder.v0" = [99.0]\n')
    r = subprocess.run([*exe, "sweep", str(bad)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "intruder.v0" in r.stderr
