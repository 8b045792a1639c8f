"""Bed preparation benchmark: the 'settle' and 'compact' methods side by side.

For each bed size and method the bed is prepared from scratch (no cache) in a child process
and its preparation time, integration steps, particle-steps and statistics (surface height,
bulk packing fraction, coordination, rattlers, kinetic energy per grain at the end, the
bottom wall's load over the weight) are printed. With ``--impacts`` the v0 = 0.7 impact
(D = 10 d, 150 tau_c after contact) is dropped at three positions (x = 0.3, 0.5, 0.7 of the
width, or ``--drops``) on each 6k bed, and z_max, the first stop time t_stop (first zero
of v_z) and the depth at that stop z_stop are given as mean +- standard deviation per
method, pooled over the beds of ``--seeds`` (one bed per seed, so that the spread between
beds of one method is sampled too, not only the spread between drop positions).
``--models`` picks the friction models (1: k_t = 0.8 k_n, 2: k_t = 0; default 2): a bed is
settled frictionless and relaxed with its model's friction, so each model has its own beds.

Beds: ``6k`` the default (6000 grains, 100 x 60 d), ``40k`` the restitution study's
(40,200 grains, 200 x 200 d), ``1m`` 10^6 grains in a 16,667 d wide, 60 d placement region.

    python bench/bench_beds.py --sizes 6k 40k --methods settle compact
    python bench/bench_beds.py --impacts --threads 2
    python bench/bench_beds.py --sizes 6k --models 1 2 --seeds 0 1 2 --impacts \
        --drops 0.2 0.35 0.5 0.65 0.8
    python bench/bench_beds.py --sizes 6k --write    # also write the tables into bench/README.md
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
BEDS = {"6k": (6000, 100.0, 60.0), "40k": (40200, 200.0, 200.0), "1m": (1_000_000, 16667.0, 60.0)}
MARK = ("<!-- bench_beds:begin -->", "<!-- bench_beds:end -->")
DROPS = (0.3, 0.5, 0.7)
T_MAX = 150.0  # tau_c after first contact


def config(size: str, method: str, model: int = 2, seed: int = 0):
    from granimpact.config import ImpactConfig, apply_params

    n, w, h = BEDS[size]
    cfg = apply_params(ImpactConfig(), {"bed.n": n, "bed.width": w, "bed.height": h,
                                        "bed.method": method, "bed.seed": seed})
    return cfg.model_copy(update={"contact": cfg.contact.with_model(model)})


def _child_prepare(size: str, method: str, threads: int, cache: str, model: int,
                   seed: int) -> dict:
    import resource
    import time

    from granimpact.dem.bed import prepare_bed

    cfg = config(size, method, model, seed)
    t0 = time.perf_counter()
    bed = prepare_bed(cfg, cache_dir=cache, threads=threads)
    wall = time.perf_counter() - t0
    s = bed.stats
    n = bed.state.n
    return {"bed": size, "model": model, "method": method, "seed": seed, "threads": threads,
            "grains": cfg.bed.n,
            "wall_s": wall, "steps": s["steps"], "particle_steps": n * s["steps"],
            "surface_height": s["surface_height"], "packing_fraction": s["packing_fraction"],
            "coordination": s["coordination"], "rattler_fraction": s["rattler_fraction"],
            "ke_final": s["ke_final"], "wall_load_ratio": s.get("wall_load_ratio", math.nan),
            "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def _child_impacts(method: str, threads: int, cache: str, model: int, seed: int,
                   drops=DROPS) -> list[dict]:
    from granimpact.dem.bed import prepare_bed
    from granimpact.dem.impact import run_impact

    cfg = config("6k", method, model, seed)
    bed = prepare_bed(cfg, cache_dir=cache, threads=threads)
    rows = []
    for x in drops:
        c = cfg.model_copy(deep=True)
        c.intruder.x = x
        c.run.t_max = T_MAX  # the stop (t_stop ~ 20-60 tau_c) and 50 tau_c at rest fit
        c.run.snapshot_every = 1e9
        c.run.checkpoint_every = 1e9
        s = run_impact(c, out=None, bed=bed, threads=threads).summary
        rows.append({"model": model, "method": method, "seed": seed, "x": x,
                     "z_max": s["z_max"], "t_stop": s["t_stop"],
                     "z_stop": s.get("z_stop", math.nan), "t_at_z_max": s["t_at_z_max"]})
    return rows


def child(kind: str, threads: int, **job):
    """Run one job (`_child_prepare` or `_child_impacts` with the keyword arguments ``job``)
    in a child process with its own memory and ``threads`` numba threads; returns its result."""
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
    src = str(HERE.parent / "src")
    env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    spec = json.dumps({"kind": kind, "threads": threads, **job})
    out = subprocess.run([sys.executable, __file__, "--child", spec], env=env,
                         capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"child {spec} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def mean_sd(v):
    v = [x for x in v if not math.isnan(x)]
    if not v:
        return "nan"
    m = sum(v) / len(v)
    sd = math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1)) if len(v) > 1 else 0.0
    return f"{m:.2f} +- {sd:.2f}"


def stopped(rows) -> int:
    """How many drops came to a first stop within the run (t_stop and z_stop are their means:
    an intruder that creeps on without stopping has none)."""
    return sum(not math.isnan(r["t_stop"]) for r in rows)


def tables(prep: list[dict], drops: list[dict]) -> str:
    lines = []
    if prep:
        lines += ["| bed | model | method | seed | threads | grains | wall s | steps "
                  "| particle-steps | surface d | packing | coordination | rattlers "
                  "| KE/grain end | wall load / weight |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in prep:
            lines.append(f"| {r['bed']} | {r['model']} | {r['method']} | {r['seed']} | "
                         f"{r['threads']} | {r['grains']} | "
                         f"{r['wall_s']:.0f} | {r['steps']} | {r['particle_steps']:.2e} | "
                         f"{r['surface_height']:.2f} | {r['packing_fraction']:.4f} | "
                         f"{r['coordination']:.3f} | {r['rattler_fraction']:.3f} | "
                         f"{r['ke_final']:.1e} | {r['wall_load_ratio']:.3f} |")
    if drops:
        lines += ["", "| model | method | beds (seeds) | drops per bed (x / L) "
                  "| z_max (d, to 150 tau_c) | t_stop (tau_c) | z_stop (d) |",
                  "|---|---|---|---|---|---|---|"]
        for mm in dict.fromkeys((r["model"], r["method"]) for r in drops):
            rs = [r for r in drops if (r["model"], r["method"]) == mm]
            seeds = list(dict.fromkeys(r["seed"] for r in rs))
            xs = list(dict.fromkeys(r["x"] for r in rs))
            lines.append(f"| {mm[0]} | {mm[1]} | {', '.join(map(str, seeds))} | "
                         f"{', '.join(map(str, xs))} | "
                         f"{mean_sd([r['z_max'] for r in rs])} | "
                         f"{mean_sd([r['t_stop'] for r in rs])} ({stopped(rs)} of {len(rs)} "
                         f"stop) | "
                         f"{mean_sd([r.get('z_stop', math.nan) for r in rs])} |")
    return "\n".join(lines)


def write_readme(text: str, marks=MARK) -> None:
    """Put ``text`` between this benchmark's markers in bench/README.md (appended with its
    markers when absent); written to a temporary and renamed."""
    path = HERE / "README.md"
    old = path.read_text() if path.exists() else ""
    block = f"{marks[0]}\n{text}\n{marks[1]}"
    if marks[0] in old and marks[1] in old:
        a, b = old.index(marks[0]), old.index(marks[1]) + len(marks[1])
        new = old[:a] + block + old[b:]
    else:
        new = old.rstrip("\n") + "\n\n" + block + "\n"
    fd, tmp = tempfile.mkstemp(dir=HERE, prefix=".README.")
    with os.fdopen(fd, "w") as f:
        f.write(new)
    os.replace(tmp, path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", nargs="*", default=["6k", "40k"], choices=list(BEDS),
                    help="beds to prepare (6k, 40k, 1m; see above)")
    ap.add_argument("--methods", nargs="+", default=["settle", "compact"],
                    choices=["settle", "compact"], help="preparation methods")
    ap.add_argument("--models", nargs="+", type=int, default=[2], choices=[1, 2],
                    help="friction models (1: static friction, 2: kinetic only)")
    ap.add_argument("--seeds", nargs="+", type=int, default=[0],
                    help="bed seeds: one bed per seed (the drops are made on each 6k bed)")
    ap.add_argument("--threads", type=int, default=2, help="numba threads of each child")
    ap.add_argument("--impacts", action="store_true", help="also the drops on each 6k bed")
    ap.add_argument("--drops", nargs="+", type=float, default=list(DROPS),
                    help="drop positions, fractions of the bed width (default 0.3 0.5 0.7)")
    ap.add_argument("--cache", default=None,
                    help="bed cache folder (default: a fresh temporary one, so beds are rebuilt)")
    ap.add_argument("--write", action="store_true", help="write the tables into bench/README.md")
    ap.add_argument("--json", action="store_true", help="print the rows as JSON on stdout")
    ap.add_argument("--child", help=argparse.SUPPRESS)  # one job, as JSON (see `child`)
    a = ap.parse_args()
    if a.child:
        job = json.loads(a.child)
        run = _child_prepare if job.pop("kind") == "prepare" else _child_impacts
        print(json.dumps(run(**job)))
        return
    beds = list(itertools.product(a.models, a.methods, a.seeds))
    with tempfile.TemporaryDirectory() as tmp:
        cache = a.cache or tmp
        prep = []
        for size in a.sizes:
            for model, m, seed in beds:
                prep.append(child("prepare", a.threads, size=size, method=m, cache=cache,
                                  model=model, seed=seed))
                print(json.dumps(prep[-1]), file=sys.stderr, flush=True)
        drops = []
        for model, m, seed in beds if a.impacts else ():
            got = child("impacts", a.threads, method=m, cache=cache, model=model, seed=seed,
                        drops=a.drops)
            drops += got
            print(json.dumps(got), file=sys.stderr, flush=True)
    text = tables(prep, drops)
    print(text, file=sys.stderr)
    if a.json:
        print(json.dumps({"prepare": prep, "impacts": drops}))
    if a.write:
        write_readme(text)


if __name__ == "__main__":
    main()
