"""Memory order benchmark: the cost of a step with the bodies scattered in memory, and what
the engine's re-sort (``run.reorder``) gives back.

The system is the start of a compact bed's fall (`granimpact.dem.packing`): the same random
placement of a bed's grains, above its wall rows, falling under the settle drag, listed three
ways and run side by side in one process, interleaved, best of ``--repeats``:

* ``tiles``: the grains in `neighbors.tile_order` (how the engine's own beds are made);
* ``random``: the grains in a random order, ``reorder = "off"`` (the engine keeps it);
* ``random, re-sorted``: the same random order with ``reorder = "on"``: the simulation keeps
  the bodies in memory in tile order, the caller's state stays in its random order.

Each is first run ``--warm`` steps (the fall under way, contacts formed); then ``--steps``
steps are timed. Prints ms per step and the ratios to ``tiles``.

    python bench/bench_order.py                    # 40k bed, 2 threads
    python bench/bench_order.py --size 6k --threads 1 --json
    python bench/bench_order.py --write-readme     # also replace the table in bench/README.md
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
import warnings
from datetime import date
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
MARK = ("<!-- bench_order:begin -->", "<!-- bench_order:end -->")
VARIANTS = ("tiles", "random", "random, re-sorted")


def systems(size: str, seed: int = 0):
    from bench_beds import config

    from granimpact.dem.bed import _frictionless
    from granimpact.dem.packing import placed_state

    cfg = config(size, "compact", 2, seed)
    bed = cfg.bed
    tiles, _ = placed_state(bed)  # the grains in tile order, then the wall rows
    n = tiles.n
    shuffled = tiles.take(np.concatenate([np.random.default_rng(seed + 1).permutation(bed.n),
                                          np.arange(bed.n, n)]))
    law = _frictionless(bed, cfg.contact)
    return {"tiles": (tiles, "off"), "random": (shuffled, "off"),
            "random, re-sorted": (shuffled.copy(), "on")}, law, bed


def measure(size: str, threads: int, steps: int, warm: int, repeats: int) -> dict:
    from granimpact.dem.neighbors import pair_index_span
    from granimpact.dem.simulation import Simulation

    made, law, bed = systems(size)
    sims = {}
    for name, (state, mode) in made.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # the scattered-order warning
            sims[name] = Simulation(state, law, dt=0.05, skin=0.3, threads=threads,
                                    drag=bed.settle_drag, reorder=mode)
        sims[name].run(warm)
    best = {k: float("inf") for k in sims}
    for _ in range(repeats):
        for k, sim in sims.items():
            t0 = time.perf_counter()
            sim.run(steps)
            best[k] = min(best[k], time.perf_counter() - t0)
    n = next(iter(sims.values())).state.n
    rows = []
    for k in VARIANTS:
        sim = sims[k]
        rows.append({"variant": k, "ms_per_step": 1e3 * best[k] / steps,
                     "ratio_to_tiles": best[k] / best["tiles"], "sorts": sim.sorts,
                     "span": pair_index_span(sim.clist)})
    # the three runs are one physical system: their states agree (to the round-off of sums
    # taken in another order, amplified over the steps of the fall)
    ref = sims["random"].state.pos
    dev = float(np.max(np.abs(sims["random, re-sorted"].state.pos - ref)))
    return {"size": size, "bodies": n, "threads": threads, "steps": steps, "warm": warm,
            "repeats": repeats, "rows": rows, "max_pos_difference_sorted_vs_random": dev}


def table(res: dict) -> str:
    lines = [f"Memory order (`python bench/bench_order.py`), measured {date.today().isoformat()} "
             f"({platform.machine()}, "
             f"{res['threads']} thread(s)): the {res['size']} bed's placement, {res['bodies']} "
             f"bodies, falling at dt = 0.05 tau_c; {res['steps']} steps timed after "
             f"{res['warm']}, best of {res['repeats']}, interleaved.", "",
             "| order in memory | ms per step | vs tiles | re-sorts | median pair index span |",
             "|---|---|---|---|---|"]
    for r in res["rows"]:
        lines.append(f"| {r['variant']} | {r['ms_per_step']:.2f} | {r['ratio_to_tiles']:.2f}x | "
                     f"{r['sorts']} | {r['span']:.0f} |")
    lines += ["", f"Largest position difference between the random and the re-sorted run after "
              f"the last step: {res['max_pos_difference_sorted_vs_random']:.1e} d (the same "
              "system; the sums are taken in another order)."]
    return "\n".join(lines)


def write_readme(text: str) -> None:
    path = HERE / "README.md"
    doc = path.read_text()
    a, b = MARK
    block = f"{a}\n{text}\n{b}"
    if a in doc:
        doc = doc[: doc.index(a)] + block + doc[doc.index(b) + len(b):]
    else:
        doc = doc.rstrip("\n") + "\n\n" + block + "\n"
    tmp = path.with_suffix(".md.tmp")
    tmp.write_text(doc)
    tmp.replace(path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="40k", choices=("6k", "40k"), help="bed (bench_beds sizes)")
    ap.add_argument("--threads", type=int, default=2, help="numba threads")
    ap.add_argument("--steps", type=int, default=300, help="timed steps per repeat")
    ap.add_argument("--warm", type=int, default=1000, help="untimed steps first")
    ap.add_argument("--repeats", type=int, default=3, help="timed repeats (best is kept)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--write-readme", action="store_true", help="write the table into README.md")
    a = ap.parse_args(argv)
    res = measure(a.size, a.threads, a.steps, a.warm, a.repeats)
    if a.json:
        print(json.dumps(res))
    else:
        print(table(res))
    if a.write_readme:
        write_readme(table(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
