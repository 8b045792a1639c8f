"""Where one step of an impact goes: time per part, in ns per particle-step.

Runs the shipped impact (`run_impact` with a run file, so the default snapshots are written)
on the default bed and times each part by wrapping it: the kernels (kick-drift, pair forces,
force sums), neighbour rebuilds, the energies, the writers (contact watcher, recorder,
snapshots, checkpoints) and the stop conditions; "driver" is the rest (the Python loop).
Rebuilds and snapshots are averaged over all steps; "driver" includes writing the run file
at the end.

The shipped driver runs many steps per kernel call (`kernels.advance`: the passes of a step
are not separate calls there), so by default its kernels show as one part, "fused steps".
``--driver each`` runs the same impact one step at a time (the per-step driver, the same
result to the bit) so that each kernel can be timed on its own.

    python bench/profile_step.py                       # model 2 and 1, 1 thread
    python bench/profile_step.py --threads 2 --t-max 100 --json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from granimpact.config import ImpactConfig
from granimpact.dem import impact as impact_mod
from granimpact.dem import kernels, simulation, writers
from granimpact.dem.bed import prepare_bed
from granimpact.io.runfile import RunWriter

CLOCK = time.perf_counter  # --clock cpu: time.process_time (steadier on a loaded machine, 1 thread)
PARTS = ("fused steps", "kick_drift", "pair_forces", "sum_kick", "rebuild", "energies", "watcher",
         "recorder", "snapshot", "checkpoint", "stops", "driver")


class Timers:
    def __init__(self):
        self.t = defaultdict(float)
        self.depth = 0  # nested timers: only the outermost counts (no double counting)

    def wrap(self, owner, name: str, part: str, exclusive_of: tuple = ()):
        fn = getattr(owner, name)
        timers = self

        def timed(*a, **k):
            t0 = CLOCK()
            try:
                return fn(*a, **k)
            finally:
                timers.t[part] += CLOCK() - t0

        setattr(owner, name, timed)
        return fn


def profile(model: int, threads: int, t_max: float, cache, snapshots: bool = True,
            driver: str = "fused") -> dict:
    cfg = ImpactConfig()
    cfg = cfg.model_copy(update={"contact": cfg.contact.with_model(model)})
    cfg.run.t_max = t_max
    cfg.run.threads = threads
    if not snapshots:
        cfg.run.snapshot_every = 1e9
        cfg.run.checkpoint_every = 1e9
    bed = prepare_bed(cfg, cache_dir=cache)
    # compile everything first (a short run), so the profile holds no compilation
    warm = cfg.model_copy(deep=True)
    warm.run.t_max = 1.0
    with tempfile.TemporaryDirectory() as d:
        impact_mod.run_impact(warm, out=Path(d) / "w.h5", bed=bed, csv=False)
    tm = Timers()
    saved = []
    # the kernels are looked up through the module at each call: patch the module
    for name in ("kick_drift", "pair_forces", "sum_kick"):
        saved.append((kernels, name, tm.wrap(kernels, name, name)))
    saved.append((kernels, "advance", tm.wrap(kernels, "advance", "fused steps")))
    if driver == "each":  # no segment plan: the per-step driver
        saved.append((simulation._RowPlan, "of", simulation._RowPlan.__dict__["of"]))
        simulation._RowPlan.of = classmethod(lambda cls, writers, stops: None)
    saved.append((simulation.Simulation, "_rebuild",
                   tm.wrap(simulation.Simulation, "_rebuild", "rebuild")))
    saved.append((kernels, "energies", tm.wrap(kernels, "energies", "energies")))
    for cls, part in ((writers.ContactWatcher, "watcher"), (writers.ImpactRecorder, "recorder"),
                      (writers.SnapshotWriter, "snapshot"), (writers.CheckpointWriter, "checkpoint")):
        saved.append((cls, "write", tm.wrap(cls, "write", part)))
    for cls in (writers.StopWithoutContact, writers.StopAtRest, writers.StopAfterContact):
        saved.append((cls, "check", tm.wrap(cls, "check", "stops")))
    try:
        with tempfile.TemporaryDirectory() as d:
            t0 = CLOCK()
            res = impact_mod.run_impact(cfg, out=Path(d) / "p.h5", bed=bed, csv=False)
            total = CLOCK() - t0  # the whole call: the final snapshot and the file's close too
            t_snap_close = tm.t["snapshot"]
    finally:
        for owner, name, fn in saved:
            setattr(owner, name, fn)
    s = res.summary
    ps = s["particles"] * s["steps"]
    t = dict(tm.t)
    t["recorder"] = t.get("recorder", 0.0) - t.get("energies", 0.0)  # energies shown apart
    t["snapshot"] = t_snap_close
    t["driver"] = total - sum(t.get(p, 0.0) for p in PARTS if p != "driver")
    ns = {p: 1e9 * t.get(p, 0.0) / ps for p in PARTS}
    return {"model": model, "threads": threads, "driver": driver, "steps": s["steps"],
            "particles": s["particles"],
            "time_s": total, "rebuilds": s["neighbor_builds"],
            "ns_per_particle_step": ns, "total_ns": 1e9 * total / ps,
            "M_particle_steps_per_s": ps / total / 1e6}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", default="2,1", help="friction models, comma list")
    ap.add_argument("--threads", type=int, default=1, help="numba threads")
    ap.add_argument("--t-max", type=float, default=100.0, help="tau_c after first contact")
    ap.add_argument("--no-snapshots", action="store_true", help="no periodic snapshots")
    ap.add_argument("--cache", default=None, help="bed cache folder")
    ap.add_argument("--driver", choices=("fused", "each"), default="fused",
                    help="the shipped segment driver, or one step per call (each kernel timed)")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="wall time, or the process's CPU time (1 thread on a loaded machine)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args(argv)
    global CLOCK
    CLOCK = time.process_time if a.clock == "cpu" else time.perf_counter
    out = [profile(int(m), a.threads, a.t_max, a.cache, not a.no_snapshots, a.driver)
           for m in a.models.split(",")]
    if a.json:
        print(json.dumps(out))
        return 0
    for r in out:
        print(f"model {r['model']}, {r['threads']} thread(s), {r['driver']} driver, "
              f"{r['particles']} particles, "
              f"{r['steps']} steps, {r['rebuilds']} rebuilds: {r['total_ns']:.1f} ns per "
              f"particle-step ({r['M_particle_steps_per_s']:.2f} M/s)")
        for p in PARTS:
            v = r["ns_per_particle_step"][p]
            print(f"  {p:12s} {v:8.2f} ns  {100 * v / r['total_ns']:5.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
