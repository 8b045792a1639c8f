"""Per-step cost of shaped intruders against the disk on the default bed.

The intruder (disk D = 10 d; triangle s = 1, W = 10 d, tail 3 d, tip radius 0.2 d; the
slender s = 3 triangle of the same width; a 64-gon of the disk's area, rounding 0.05 d; the
shape study's ogive a/b = 2, W = 10 d, 128 vertices, rounding 0.1 d) is dropped at v0 = 0.7 d/tau_c on the default settled
6000-grain bed; after `--warm` steps (it is then in the bed, with its contacts) the engine
alone (`Simulation.run`, no writers) is timed over `--steps` steps, best of `--repeat`
(the repeats go round the shapes, so that a drifting machine load hits all of them alike).
Prints microseconds per step and the ratio to the disk.

    PYTHONPATH=src NUMBA_NUM_THREADS=1 python bench/bench_shapes.py [--steps 1000] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from granimpact.config import ImpactConfig
from granimpact.dem.bed import prepare_bed
from granimpact.dem.impact import place_body, place_intruder
from granimpact.dem.simulation import Simulation
from granimpact.dem.spheropolygon import Spheropolygon
from granimpact.kinds import INTRUDER


def bodies(D: float) -> dict:
    t = 2 * math.pi * np.arange(64) / 64
    area = math.pi * D * D / 4
    lo, hi = 0.4 * D, D
    for _ in range(60):  # 64-gon outline whose rounded body has the disk's area
        R = 0.5 * (lo + hi)
        v = np.stack([R * np.cos(t), R * np.sin(t)], axis=1)
        lo, hi = (R, hi) if Spheropolygon.polygon(v, 0.05).area < area else (lo, R)
    from granimpact.models.collisional.shapes import Ogive

    return {"disk": None,
            "triangle": Spheropolygon.triangle(1.0, D, tail=3.0, tip_radius=0.2),
            "triangle s=3": Spheropolygon.triangle(3.0, D, tail=0.5, tip_radius=0.2),
            "64-gon": Spheropolygon.polygon(v, 0.05, mass=D * D),
            "ogive a/b=2": Spheropolygon.from_shape(Ogive(2.0, D, 1.0), 1.0, rounding=0.1,
                                                    n_vertices=128, mass=D * D)}


def per_step(cfg: ImpactConfig, bed, body, steps: int, warm: int, repeat: int,
             threads: int) -> tuple[float, int]:
    best, pairs = math.inf, 0
    for _ in range(repeat):
        s = bed.state.copy()
        x0 = 0.5 * s.width
        if body is None:
            R = 0.5 * cfg.intruder.diameter
            y, _ = place_intruder(s, x0, R, 0.05)
            s.append((x0, y), (0.0, -0.7), 0.0, R, cfg.intruder.mass_value, INTRUDER)
        else:
            y, _ = place_body(s, x0, body, 0.0, 0.05)
            s.append((x0, y), (0.0, -0.7), 0.0, 0.0, body.mass, INTRUDER, shape=body)
        sim = Simulation(s, cfg.contact, dt=cfg.run.dt, skin=cfg.run.skin, threads=threads)
        sim.run(warm)
        t0 = time.perf_counter()
        sim.run(steps)
        best = min(best, (time.perf_counter() - t0) / steps)
        pairs = int(np.count_nonzero(sim.clist.fpair[:, 7]))
    return best, pairs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1000, help="timed steps per repeat")
    ap.add_argument("--warm", type=int, default=500, help="steps before timing (penetration)")
    ap.add_argument("--repeat", type=int, default=3, help="repeats; the best is kept")
    ap.add_argument("--threads", type=int, default=1, help="numba threads")
    ap.add_argument("--cache", default=None, help="bed cache folder")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args()
    cfg = ImpactConfig()
    bed = prepare_bed(cfg, cache_dir=a.cache, threads=a.threads)
    out = {}
    shapes = bodies(cfg.intruder.diameter)
    # repeats round-robin over the shapes, best of each: on a shared machine the load drifts,
    # and timing one shape after the other would put the drift into the ratios
    for _ in range(a.repeat):
        for name, body in shapes.items():
            t, pairs = per_step(cfg, bed, body, a.steps, a.warm, 1, a.threads)
            if name not in out or 1e6 * t < out[name]["us_per_step"]:
                out[name] = {"us_per_step": 1e6 * t, "shaped_contacts": pairs}
    for v in out.values():
        v["ratio_to_disk"] = v["us_per_step"] / out["disk"]["us_per_step"]
    if a.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:13s} {v['us_per_step']:9.1f} us/step  x{v['ratio_to_disk']:.3f}  "
                  f"({v['shaped_contacts']} shaped contacts)")


if __name__ == "__main__":
    main()
