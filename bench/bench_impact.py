"""Speed benchmark: granimpact against LAMMPS on the paper's impact, side by side.

For each bed (the default 6000 grains, 100 d wide; 200 x 200 d, about 40,000 grains), each
friction model (1: static friction, a tangential spring k_t = 0.8 k_n; 2: kinetic friction
only, k_t = 0) and each way of running it:

* ``kernel``: the intruder recorded every step (with the energies), no snapshots;
* ``shipped``: as `granimpact impact` runs by default: a run file with snapshots every
  ``--snapshot-every`` tau_c (all bodies and contacts) and checkpoints; LAMMPS writes the same
  content on the same steps (``dump custom`` of the atoms, ``compute pair/local`` +
  ``dump local`` of the contacts and their forces: the launch state, every interval from the
  launch and the final state, all inside its timed loop),

granimpact runs on 1 and 2 numba threads and LAMMPS on 1 and 2 MPI ranks with
``pair_style granular`` and ``gran/hooke(/history)``, ``neighbor bin`` and ``multi``, from the
same settled bed, with the same intruder and the same number of steps (granimpact's run
decides it; LAMMPS then runs as many after 100 untimed ones). The result is particle-steps
per second (particles = grains + wall particles + intruder); granimpact's time is the whole
`run_impact` call (bed given, compilation excluded by a warm-up run), LAMMPS's the loop time
of its timed run. Every ratio is granimpact / LAMMPS at the same worker count.

    python bench/bench_impact.py                     # the full table (both beds, everything)
    python bench/bench_impact.py --quick             # smoke run: default bed, model 2, 300 steps
    python bench/bench_impact.py --beds default --models 2 --modes kernel --json
    python bench/bench_impact.py --write-readme      # also put the table into bench/README.md

A LAMMPS run that fails is reported in the table ("failed") and in the notes, and the rest
goes on. Beds come from the bed cache (``--cache``; the 40,000-grain bed is prepared on the
first run and kept).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from granimpact.config import BedConfig, ImpactConfig  # noqa: E402
from granimpact.dem.bed import prepare_bed, wall_rows  # noqa: E402
from granimpact.dem.contact import P_DAMP, P_KT, P_MU, GRAIN, INTRUDER, WALL, ContactTable  # noqa: E402
from granimpact.dem.impact import place_intruder, run_impact  # noqa: E402

README = Path(__file__).parent / "README.md"
BEGIN, END = "<!-- bench_impact table: begin -->", "<!-- bench_impact table: end -->"
LAMMPS_VARIANTS = (("granular", "bin"), ("granular", "multi"), ("gran/hooke/history", "bin"),
                   ("gran/hooke/history", "multi"))
BED_LABEL = {"default": "6000 grains, 100 d", "large": "40,200 grains, 200 d"}


def bed_config(name: str, model: int) -> ImpactConfig:
    cfg = ImpactConfig()
    if name == "large":
        # the grain count of `granimpact reproduce restitution`; prepared with the compact
        # method (minutes instead of a quarter of an hour: bed preparation is not timed here,
        # and both codes start from the same bed)
        from granimpact.studies.impacts import grains_for

        cfg = ImpactConfig(bed=BedConfig(n=grains_for(200.0, 200.0), width=200.0, height=200.0,
                                         method="compact"))
    elif name != "default":
        raise SystemExit(f"--beds: unknown bed {name!r} (allowed: default, large)")
    return cfg.model_copy(update={"contact": cfg.contact.with_model(model)})


def lammps_contact(cfg: ImpactConfig) -> dict:
    """Our pair parameters in the peer's form (F_damp = -gamma m_eff v)."""
    p = ContactTable(cfg.contact).params
    out = {}
    for name, kind in (("grain", GRAIN), ("wall", WALL), ("intruder", INTRUDER)):
        row = p[GRAIN, kind]
        out[name] = dict(k_n=cfg.contact.stiffness, gamma_n=row[P_DAMP], k_t=row[P_KT],
                         gamma_t=0.5 * row[P_DAMP], mu=row[P_MU])
    out["g"] = cfg.contact.gravity
    return out


def run_granimpact(cfg: ImpactConfig, bed, t_max: float, threads: int, mode: str,
                   snapshot_every: float) -> dict:
    """One impact of t_max tau_c after contact; ``mode`` "kernel" (no run file) or "shipped"."""
    cfg = cfg.model_copy(deep=True)
    cfg.run.t_max = t_max
    with tempfile.TemporaryDirectory(prefix="bench_impact_") as d:
        out = None
        if mode == "shipped":
            cfg.run.snapshot_every = snapshot_every
            out = Path(d) / "run.h5"
        else:
            cfg.run.snapshot_every = 1e9
            cfg.run.checkpoint_every = 1e9
        t0 = time.perf_counter()
        res = run_impact(cfg, out=out, bed=bed, threads=threads)
        wall = time.perf_counter() - t0
    s = res.summary
    return {"steps": s["steps"], "particles": s["particles"], "wall_s": wall,
            "threads": s["threads"], "rate": s["particles"] * s["steps"] / wall}


def run_lammps(cfg: ImpactConfig, bed, steps: int, nprocs: int, style: str, neighbor: str,
               snapshot_steps: int) -> dict:
    from lammps_peer import run_lammps_impact

    st = bed.state
    x0 = (cfg.intruder.x * st.width) % st.width
    R = 0.5 * cfg.intruder.diameter
    yc, _ = place_intruder(st, x0, R, cfg.intruder.gap)
    intr = dict(x=x0, y=yc, radius=R, mass=cfg.intruder.mass_value, vx=0.0, vy=-cfg.intruder.v0)
    _, _, y_top = wall_rows(cfg.bed)
    r = run_lammps_impact(st.pos, st.radius, st.mass, st.kind, st.width, y_top + 1.0, intr,
                          lammps_contact(cfg), cfg.run.dt, steps, nprocs=nprocs,
                          pair_style=style, neighbor=neighbor, snapshot_every=snapshot_steps)
    return {"style_used": r["pair_style_used"], "steps": r["steps"], "wall_s": r["wall_s"],
            "rate": r["particle_steps_per_s"]}


def best(runs: list) -> dict:
    return max(runs, key=lambda r: r["rate"])


def measure_row(a, cfg, bed, bed_name: str, model: int, mode: str, w: int, notes: list) -> dict:
    """One row: granimpact and each LAMMPS variant, best of ``a.repeats`` runs each. The
    repeats take turns (granimpact, then each variant, then again), so that a machine whose
    speed drifts during the row (a shared VM does) slows both codes alike."""
    variants = [(s, n) for s, n in LAMMPS_VARIANTS if s in a.styles and n in a.neighbor]
    snap_steps = int(round(a.snapshot_every / cfg.run.dt)) if mode == "shipped" else 0
    ours, theirs, failed = [], {f"{s} {n}": [] for s, n in variants}, {}
    for _ in range(a.repeats):
        ours.append(run_granimpact(cfg, bed, a.t_max, w, mode, a.snapshot_every))
        for style, nb in variants:
            key = f"{style} {nb}"
            if key in failed:
                continue
            try:
                theirs[key].append(run_lammps(cfg, bed, ours[0]["steps"], w, style, nb,
                                              snap_steps))
            except Exception as exc:  # LAMMPS missing or failed: say so, go on
                failed[key] = (f"{bed_name}/model {model}/{mode}/{w}: LAMMPS {key}: "
                               f"{type(exc).__name__}: {str(exc)[:300]}")
                notes.append(failed[key])
                print(failed[key], file=sys.stderr)
    g = best(ours)
    row = {"bed": bed_name, "model": model, "mode": mode, "workers": w,
           "particles": g["particles"], "steps": g["steps"], "granimpact": g["rate"],
           "threads_used": g["threads"], "lammps": {}}
    for key, runs in theirs.items():
        if key in failed:
            row["lammps"][key] = {"rate": math.nan, "error": failed[key]}
        else:
            r = best(runs)
            row["lammps"][key] = {"rate": r["rate"], "style_used": r["style_used"],
                                  "ratio": g["rate"] / r["rate"]}
    return row


def measure(a) -> dict:
    rows, notes = [], []
    for bed_name in a.beds:
        for model in a.models:
            cfg = bed_config(bed_name, model)
            t0 = time.perf_counter()
            bed = prepare_bed(cfg, cache_dir=a.cache)
            print(f"[{bed_name} bed, model {model}: {bed.state.n} bodies, ready in "
                  f"{time.perf_counter() - t0:.0f} s]", file=sys.stderr)
            run_granimpact(cfg, bed, 1.0, 1, "shipped", a.snapshot_every)  # compile, warm up
            for mode in a.modes:
                for w in a.workers:
                    row = measure_row(a, cfg, bed, bed_name, model, mode, w, notes)
                    rows.append(row)
                    print(_line(row), file=sys.stderr)
    return {"rows": rows, "notes": notes, "t_max": a.t_max, "snapshot_every": a.snapshot_every,
            "repeats": a.repeats, "machine": f"{platform.machine()}, {os.cpu_count()} cores",
            "date": time.strftime("%Y-%m-%d")}


def _cell(entry: dict | None) -> str:
    if entry is None:
        return "-"
    if math.isnan(entry["rate"]):
        return "failed"
    return f"{entry['rate'] / 1e6:.1f} ({entry['ratio']:.2f}x)"


def _line(row: dict) -> str:
    return (f"{row['bed']} model {row['model']} {row['mode']} {row['workers']}: granimpact "
            f"{row['granimpact'] / 1e6:.2f} M; " +
            "; ".join(f"{k} {_cell(v)}" for k, v in row["lammps"].items()))


def table(result: dict) -> str:
    """The markdown table of `measure`'s rows, with the thread / rank scaling 1 -> 2."""
    head = ["bed", "model", "run", "workers", "granimpact"] + \
        [f"{s.replace('/history', '(/history)')} {n}" for s, n in LAMMPS_VARIANTS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    rows = result["rows"]
    for r in rows:
        cells = [BED_LABEL.get(r["bed"], r["bed"]), str(r["model"]), r["mode"], str(r["workers"]),
                 f"**{r['granimpact'] / 1e6:.1f}**"]
        cells += [_cell(r["lammps"].get(f"{s} {n}")) for s, n in LAMMPS_VARIANTS]
        lines.append("| " + " | ".join(cells) + " |")
    scale = []
    for r in rows:
        if r["workers"] != 2:
            continue
        one = next((o for o in rows if o["workers"] == 1 and all(
            o[k] == r[k] for k in ("bed", "model", "mode"))), None)
        if one is not None:
            peers = [f"{k} {v['rate'] / one['lammps'][k]['rate']:.2f}"
                     for k, v in r["lammps"].items()
                     if k in one["lammps"] and not math.isnan(v["rate"])
                     and not math.isnan(one["lammps"][k]["rate"])]
            scale.append(f"{BED_LABEL.get(r['bed'], r['bed'])}, model {r['model']}, {r['mode']}: "
                         f"granimpact {r['granimpact'] / one['granimpact']:.2f}"
                         + (f"; LAMMPS {', '.join(peers)}" if peers else ""))
    out = "\n".join(lines)
    if scale:
        out += "\n\nSpeed-up from 1 to 2 workers:\n\n" + "\n".join(f"* {s}" for s in scale)
    if result["notes"]:
        out += "\n\nFailed runs:\n\n" + "\n".join(f"* {n}" for n in result["notes"])
    return out


def header(result: dict) -> str:
    return (f"Measured {result['date']} ({result['machine']}); million particle-steps per second, "
            f"t_max = {result['t_max']:g} tau_c after contact, v0 = 0.7, dt = 0.02; snapshots "
            f"(shipped) every {result['snapshot_every']:g} tau_c; best of {result['repeats']} "
            "(the two codes' runs taking turns); "
            "in brackets granimpact / LAMMPS at the same number of workers."
            + (f" {result['label']}" if result.get("label") else ""))


def write_readme(text: str, path: Path = README) -> None:
    """Put ``text`` between the table markers of ``path`` (appended with them if absent)."""
    old = path.read_text() if path.exists() else ""
    block = f"{BEGIN}\n{text}\n{END}"
    if BEGIN in old and END in old:
        new = old[: old.index(BEGIN)] + block + old[old.index(END) + len(END):]
    else:
        new = old.rstrip("\n") + "\n\n" + block + "\n"
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(new)
    tmp.replace(path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--beds", default="default,large", help="comma list of: default, large")
    ap.add_argument("--models", default="2,1", help="friction models (1, 2), comma list")
    ap.add_argument("--modes", default="kernel,shipped", help="comma list of: kernel, shipped")
    ap.add_argument("--workers", default="1,2", help="thread / rank counts, comma list")
    ap.add_argument("--t-max", type=float, default=100.0,
                    help="simulated time after first contact, tau_c (about 50 steps per tau_c)")
    ap.add_argument("--snapshot-every", type=float, default=20.0,
                    help="snapshot interval of the shipped runs, tau_c (the default config's)")
    ap.add_argument("--styles", default="granular,gran/hooke/history", help="LAMMPS pair styles")
    ap.add_argument("--neighbor", default="bin,multi", help="LAMMPS neighbour modes")
    ap.add_argument("--repeats", type=int, default=1, help="best of this many runs each")
    ap.add_argument("--cache", default=None, help="bed cache folder (default: the user cache)")
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: default bed, model 2, t_max 4 tau_c, snapshots every 2 tau_c")
    ap.add_argument("--write-readme", action="store_true",
                    help="write the table into bench/README.md (between its markers)")
    ap.add_argument("--label", default="", help="a remark for the table's header (e.g. the load)")
    ap.add_argument("--json", action="store_true", help="print all rows as one JSON object")
    a = ap.parse_args(argv)
    if a.quick:
        a.beds, a.models, a.t_max, a.snapshot_every = "default", "2", 4.0, 2.0
    a.beds = a.beds.split(",")
    a.models = [int(m) for m in a.models.split(",")]
    a.modes = a.modes.split(",")
    if set(a.modes) - {"kernel", "shipped"} or set(a.models) - {1, 2}:
        ap.error("--modes: kernel, shipped; --models: 1, 2")
    a.workers = [int(w) for w in a.workers.split(",")]
    a.styles = a.styles.split(",")
    a.neighbor = a.neighbor.split(",")
    t0 = time.perf_counter()
    result = measure(a)
    result["bench_wall_s"] = time.perf_counter() - t0
    result["label"] = a.label
    text = header(result) + "\n\n" + table(result)
    if a.write_readme:
        write_readme(text)
    if a.json:
        print(json.dumps(result, default=str))
    else:
        print(text)
        print(f"\n(benchmark took {result['bench_wall_s'] / 60:.1f} min)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
