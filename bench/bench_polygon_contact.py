"""Micro-benchmark: cost of the grain-spheropolygon contact geometry per call.

Compares, per grain-intruder pair evaluation (ns per call, one thread):

* ``disk``: the disk-disk geometry (minimum image, squared distance, test, sqrt, normal);
* ``disk law``: the full disk-disk contact law `granimpact.dem.contact.contact_force`;
* ``polygon``: `polygon_contact` (closest core point, normal, overlap, lever arms) for a
  triangle with no tail (3 vertices), the paper's triangle with a tail (5) and a 64-gon;
* ``within``: the neighbour-build test `polygon_within` for the same bodies.

Grain centres are drawn uniformly in the annulus the neighbour search would keep (within
bounding radius + r_g + skin), i.e. the pairs a force pass really evaluates.

    PYTHONPATH=src NUMBA_NUM_THREADS=1 python bench/bench_polygon_contact.py [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numba as nb
import numpy as np

from granimpact.config import ContactConfig
from granimpact.dem.contact import GRAIN, INTRUDER, ContactTable, contact_force
from granimpact.dem.contact_polygon import polygon_contact, polygon_within
from granimpact.dem.neighbors import min_image
from granimpact.dem.spheropolygon import Spheropolygon


@nb.njit(cache=True)
def _disk(pts, X, Y, R, rg, width):
    acc = 0.0
    for i in range(pts.shape[0]):
        dx = min_image(pts[i, 0] - X, width)
        dy = pts[i, 1] - Y
        r2 = dx * dx + dy * dy
        rs = R + rg
        if r2 < rs * rs:
            r = math.sqrt(r2)
            acc += (rs - r) + dx / r + dy / r
    return acc


@nb.njit(cache=True)
def _disk_law(pts, X, Y, R, rg, width, prm, row):
    acc = 0.0
    for i in range(pts.shape[0]):
        dx = min_image(pts[i, 0] - X, width)
        dy = pts[i, 1] - Y
        hit, fx, fy, fn, ft, sx, sy, en, _ = contact_force(dx, dy, rg, R, 0.1, -0.2, 0.0, 0.0,
                                                           0.99, 0.0, 0.0, 0.01, prm, row)
        acc += fx + fy
    return acc


@nb.njit(cache=True)
def _poly(pts, X, Y, phi, rg, verts, normals, rounding, width):
    c = math.cos(phi)
    s = math.sin(phi)
    acc = 0.0
    for i in range(pts.shape[0]):
        x, dist, nx, ny, lx, ly, ax, ay, f = polygon_contact(
            min_image(pts[i, 0] - X, width), pts[i, 1] - Y, rg, c, s, verts, normals,
            rounding, 0.5)
        if x > 0:
            acc += x + nx + ny + lx + ly + ax + ay + f
    return acc


@nb.njit(cache=True)
def _within(pts, X, Y, phi, verts, normals, core_radius, cut, width):
    c = math.cos(phi)
    s = math.sin(phi)
    k = 0
    for i in range(pts.shape[0]):
        if polygon_within(min_image(pts[i, 0] - X, width), pts[i, 1] - Y, c, s, verts, normals,
                          core_radius, cut):
            k += 1
    return k


def _annulus(rng, n, rmin, rmax):
    r = np.sqrt(rng.uniform(rmin**2, rmax**2, n))
    a = rng.uniform(0, 2 * math.pi, n)
    return np.stack([50.0 + r * np.cos(a), 30.0 + r * np.sin(a)], 1)


def _time_all(jobs, repeat):
    """Best time of each job over ``repeat`` round-robin passes (the machine may be shared:
    the minimum is the least disturbed run)."""
    for fn, args in jobs.values():
        fn(*args)  # compile
    best = dict.fromkeys(jobs, math.inf)
    for _ in range(repeat):
        for name, (fn, args) in jobs.items():
            t0 = time.perf_counter()
            fn(*args)
            best[name] = min(best[name], time.perf_counter() - t0)
    return best


def main() -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100_000, help="grain positions per timing")
    ap.add_argument("--repeat", type=int, default=25, help="timed passes; the best is kept")
    ap.add_argument("--json", action="store_true", help="print the result as one JSON object")
    a = ap.parse_args()
    rng = np.random.default_rng(0)
    rg, skin, width = 0.5, 1.0, 100.0
    prm, row = ContactTable(ContactConfig()).rows, 3 * GRAIN + INTRUDER
    R = 5.0
    pts = _annulus(rng, a.n, 0.0, R + rg + skin)
    jobs = {"disk": (_disk, (pts, 50.0, 30.0, R, rg, width)),
            "disk law": (_disk_law, (pts, 50.0, 30.0, R, rg, width, prm, row))}
    bodies = {"triangle (3 vertices)": Spheropolygon.triangle(1.0, 16.0, 0.0, 0.375),
              "triangle + tail (5)": Spheropolygon.triangle(1.0, 16.0, 4.0, 0.375),
              "64-gon": Spheropolygon.regular(64, 5.0, 0.05)}
    for name, b in bodies.items():
        cut = rg + b.rounding + skin
        pts = _annulus(rng, a.n, 0.0, b.bounding_radius + rg + skin)
        jobs[f"polygon {name}"] = (_poly, (pts, 50.0, 30.0, 0.1, rg, b.vertices, b.normals,
                                           b.rounding, width))
        jobs[f"within {name}"] = (_within, (pts, 50.0, 30.0, 0.1, b.vertices, b.normals,
                                            b.core_radius, cut, width))
    out = {k: v / a.n * 1e9 for k, v in _time_all(jobs, a.repeat).items()}
    if a.json:
        print(json.dumps({k: round(v, 2) for k, v in out.items()}))
    else:
        for k, v in out.items():
            print(f"{k:32s} {v:8.2f} ns/call")
    return out


if __name__ == "__main__":
    main()
