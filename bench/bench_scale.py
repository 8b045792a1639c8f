"""Scaling benchmark: cost per particle-step and memory per grain from 6,000 to 10^6 grains.

Each bed is the default bed (6000 grains, 100 d wide, 56 d deep, prepared with
``bed.method = "compact"``) repeated side by side ``k`` times: the bed is periodic in x, so k
copies are a bed of width 100 k d that is at rest with the same contacts and statistics, at
no preparation cost. The impact is the same for every size (a fixed intruder: D = 10 d,
v0 = 0.7 d/tau_c, dropped at the middle), so the cost measured is that of a bed k times as
wide. Each size and thread count runs in its own child process (so that its peak resident
memory, ru_maxrss, is its own) for ``--steps`` steps, with no snapshots (small beds repeat
the run up to 2e7 particle-steps); a 6000-grain warm-up run of a few steps loads the compiled
kernels first. The cost is given as wall-clock particle-steps/s and as CPU time (all
threads) per particle-step, the measure that survives a loaded machine.

    python bench/bench_scale.py                      # 6k, 40k, 160k, 640k on 1 and 2 threads
    python bench/bench_scale.py --sizes 6k 1m --threads 1 --steps 200
    python bench/bench_scale.py --write              # also write the table into bench/README.md
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
SIZES = {"6k": 1, "40k": 7, "160k": 27, "640k": 107, "1m": 167}  # copies of the 6000-grain bed
MARK = ("<!-- bench_scale:begin -->", "<!-- bench_scale:end -->")
MIN_WORK = 2e7  # particle-steps per size at least: small beds repeat the run


def base_config():
    from granimpact.config import ImpactConfig, apply_params

    return apply_params(ImpactConfig(), {"bed.method": "compact", "run.snapshot_every": 1e9,
                                         "run.checkpoint_every": 1e9})


def tiled_bed(bed, copies: int):
    """``copies`` of the periodic ``bed`` side by side in x: a bed ``copies`` times as wide,
    with the same contacts (the seam between copies is the periodic boundary)."""
    import numpy as np

    from granimpact.dem.bed import Bed
    from granimpact.dem.state import State
    from granimpact.kinds import GRAIN

    st = bed.state
    if copies == 1:
        return bed
    n, w = st.n, st.width
    g = st.kind == GRAIN
    # grains of all copies first, then the wall particles of all copies (the bed's layout)
    order = np.concatenate([np.flatnonzero(g), np.flatnonzero(~g)])
    inv = np.empty(n, np.int64)
    inv[order] = np.arange(n)
    ng = int(g.sum())
    parts = {k: [] for k in ("pos", "radius", "mass", "kind")}
    for block in (g, ~g):
        for c in range(copies):
            p = st.pos[block].copy()
            p[:, 0] += c * w
            parts["pos"].append(p)
            for k in ("radius", "mass", "kind"):
                parts[k].append(getattr(st, k)[block])
    arr = {k: np.concatenate(v) for k, v in parts.items()}

    def new_index(i, c):  # body i of the original in copy c
        j = inv[i]
        return np.where(j < ng, c * ng + j, copies * ng + c * (n - ng) + (j - ng))

    hist = None
    if bed.history is not None:
        h = bed.history
        hi, hj, sp = np.asarray(h["i"]), np.asarray(h["j"]), np.asarray(h["spring"])
        ii, jj, ss = [], [], []
        for c in range(copies):
            a = new_index(hi, c)
            # a pair across the seam joins copy c to copy c+1 (mod copies)
            dx = st.pos[hj, 0] - st.pos[hi, 0]
            cj = (c + np.where(dx > 0.5 * w, -1, np.where(dx < -0.5 * w, 1, 0))) % copies
            b = new_index(hj, cj)
            flip = np.where(a > b, -1.0, 1.0)  # the spring of pair (j, i) is minus that of (i, j)
            ii.append(np.minimum(a, b))
            jj.append(np.maximum(a, b))
            ss.append(sp * (flip[:, None] if sp.ndim == 2 else flip))
        hist = {"i": np.concatenate(ii), "j": np.concatenate(jj), "spring": np.concatenate(ss)}
    state = State(pos=arr["pos"], vel=np.zeros_like(arr["pos"]), omega=np.zeros(len(arr["pos"])),
                  radius=arr["radius"], mass=arr["mass"], kind=arr["kind"], width=w * copies)
    cfg = bed.config.model_copy(update={"n": ng * copies, "width": w * copies})
    return Bed(state, cfg, bed.contact, dict(bed.stats), bed.key + f"x{copies}", hist)


def _child(size: str, threads: int, steps: int, cache: str) -> dict:
    import resource
    import time

    from granimpact.dem.bed import prepare_bed
    from granimpact.dem.impact import run_impact

    cfg = base_config()
    bed = prepare_bed(cfg, cache_dir=cache, threads=threads)
    warm = cfg.model_copy(deep=True)
    warm.run.t_max = 5 * cfg.run.dt
    run_impact(warm, out=None, bed=bed, threads=threads)  # loads the compiled kernels
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    big = tiled_bed(bed, SIZES[size])
    t_tile = time.perf_counter() - t0
    c = cfg.model_copy(deep=True)
    c.bed = big.config
    # the same steps (the same stretch of the impact, with its neighbour rebuilds) at every
    # size; small beds repeat the run to reach MIN_WORK particle-steps
    c.run.t_max = steps * cfg.run.dt
    reps = max(1, int(MIN_WORK / (big.state.n * steps)))
    ru0 = resource.getrusage(resource.RUSAGE_SELF)
    wall = 0.0
    for _ in range(reps):
        s = run_impact(c, out=None, bed=big, threads=threads).summary
        wall += s["wall_s"]
    ru = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (ru.ru_utime - ru0.ru_utime) + (ru.ru_stime - ru0.ru_stime)
    rss = ru.ru_maxrss
    s["particle_steps_per_s"] = reps * s["particles"] * s["steps"] / wall
    return {"size": size, "threads": threads, "particles": s["particles"], "steps": s["steps"],
            "wall_s": wall, "particle_steps_per_s": s["particle_steps_per_s"],
            "ns_per_particle_step": 1e9 / s["particle_steps_per_s"] * threads,
            # CPU time (all threads) of the whole run, set-up included: the cost on a loaded
            # machine, where wall time also counts the waits for a core
            "cpu_ns_per_particle_step": 1e9 * cpu / (reps * s["particles"] * s["steps"]),
            "repeats": reps,
            "neighbor_builds": s["neighbor_builds"], "maxrss_mb": rss / 1024,
            "rss_before_mb": rss0 / 1024, "tile_s": t_tile}


def run_child(size: str, threads: int, steps: int, cache: str, timeout: float) -> dict:
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
    env["PYTHONPATH"] = str(HERE.parent / "src") + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run([sys.executable, __file__, "--child", size, str(threads), str(steps), cache],
                         env=env, capture_output=True, text=True, timeout=timeout, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"child {size}/{threads} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def caption(steps: int, repeats: int) -> str:
    import datetime
    import platform

    return (f"Scaling (`python bench/bench_scale.py`), measured {datetime.date.today()} "
            f"({platform.machine()}, {os.cpu_count()} cores): the default bed tiled 1, 7, 27, "
            f"107 (and 167) times, the same impact, {steps} steps after contact, no snapshots; "
            f"each row the run with the lowest CPU time of {repeats}, the sizes taking turns. "
            "The CPU time is that of the whole run (all threads, the contact list's set-up "
            "and its rebuilds included); peak RSS is the child process's, with the compiled "
            "kernels loaded (about 300 MB before the bed).")


def table(rows: list[dict]) -> str:
    ref = {r["threads"]: r["cpu_ns_per_particle_step"] for r in rows if r["size"] == "6k"}
    lines = ["| bodies | threads | steps | M particle-steps/s (wall) | CPU ns per particle-step "
             "| CPU cost vs 6k | peak RSS MB | RSS per body (B) | marginal B per body vs 6k |",
             "|---|---|---|---|---|---|---|---|---|"]
    base = {r["threads"]: r for r in rows if r["size"] == "6k"}
    for r in rows:
        rel = r["cpu_ns_per_particle_step"] / ref[r["threads"]] if r["threads"] in ref else math.nan
        b = base.get(r["threads"])
        marg = ((r["maxrss_mb"] - b["maxrss_mb"]) * 2**20 / (r["particles"] - b["particles"])
                if b is not None and r["particles"] > b["particles"] else math.nan)
        lines.append(f"| {r['particles']} | {r['threads']} | {r['steps']} | "
                     f"{r['particle_steps_per_s'] / 1e6:.2f} | {r['cpu_ns_per_particle_step']:.0f} | "
                     f"{rel:.2f} | {r['maxrss_mb']:.0f} | "
                     f"{r['maxrss_mb'] * 2**20 / r['particles']:.0f} | {marg:.0f} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", nargs="+", default=["6k", "40k", "160k", "640k"], choices=list(SIZES),
                    help="bed sizes (copies of the 6000-grain bed: 1, 7, 27, 107, 167)")
    ap.add_argument("--threads", nargs="+", type=int, default=[1, 2], help="numba thread counts")
    ap.add_argument("--steps", type=int, default=300,
                    help="impact steps per run (small beds repeat it to 2e7 particle-steps)")
    ap.add_argument("--repeats", type=int, default=3,
                    help="runs of each size and thread count, taking turns; the table keeps "
                         "each one's lowest CPU time (a shared machine's speed drifts)")
    ap.add_argument("--timeout", type=float, default=1800.0, help="time limit per child, s")
    ap.add_argument("--cache", default=None, help="bed cache folder (default: granimpact's)")
    ap.add_argument("--write", action="store_true", help="write the table into bench/README.md")
    ap.add_argument("--json", action="store_true", help="print the rows as JSON on stdout")
    ap.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        size, threads, steps, cache = a.child
        print(json.dumps(_child(size, int(threads), int(steps), cache)))
        return
    from granimpact.io.bedfile import default_cache_dir

    cache = str(a.cache or default_cache_dir())
    best: dict = {}
    for _ in range(max(1, a.repeats)):  # rounds over all sizes, so drift touches each alike
        for size in a.sizes:  # one at a time: the large sizes must not run side by side
            for t in a.threads:
                r = run_child(size, t, a.steps, cache, a.timeout)
                print(json.dumps(r), file=sys.stderr, flush=True)
                k = (size, t)
                if k not in best or r["cpu_ns_per_particle_step"] < best[k]["cpu_ns_per_particle_step"]:
                    best[k] = r
    rows = [best[(size, t)] for size in a.sizes for t in a.threads]
    text = caption(a.steps, a.repeats) + "\n\n" + table(rows)
    print(text, file=sys.stderr)
    if a.json:
        print(json.dumps(rows))
    if a.write:
        sys.path.insert(0, str(HERE))
        from bench_beds import write_readme

        write_readme(text, MARK)


if __name__ == "__main__":
    sys.path.insert(0, str(HERE.parent / "src"))
    main()
