"""Speed benchmark: granimpact against LAMMPS on the paper's impact (GitHub issue 2).

For each bed (the default 6000 grains, 100 d wide; and 200 x 200 d, about 40,000 grains) the
v0 = 0.7 impact is run by granimpact on 1 and 2 numba threads and by LAMMPS
(`pair_style granular`, and the older `gran/hooke(/history)`) on 1 and 2 MPI ranks, from the
same settled bed, the same intruder placement and the same number of steps. Both record the
intruder every step. Prints particle-steps/s and the ratios granimpact / LAMMPS.

    python bench/bench_impact.py                   # both beds, everything
    python bench/bench_impact.py --beds default --steps 4000 --json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from granimpact.config import BedConfig, ImpactConfig  # noqa: E402
from granimpact.dem.bed import prepare_bed, wall_rows  # noqa: E402
from granimpact.dem.contact import P_DAMP, P_KT, P_MU, GRAIN, INTRUDER, WALL, ContactTable  # noqa: E402
from granimpact.dem.impact import place_intruder, run_impact  # noqa: E402


def bed_config(name: str, model: int) -> ImpactConfig:
    cfg = ImpactConfig()
    if name == "large":
        # the grain count of `granimpact reproduce restitution`, so the cached bed is shared
        from granimpact.reproduce import grains_for

        cfg = ImpactConfig(bed=BedConfig(n=grains_for(200.0, 200.0), width=200.0, height=200.0))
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


def run_granimpact(cfg, bed, steps, threads):
    cfg = cfg.model_copy(deep=True)
    cfg.run.t_max = steps * cfg.run.dt
    cfg.run.snapshot_every = 1e9
    cfg.run.checkpoint_every = 1e9
    res = run_impact(cfg, out=None, bed=bed, threads=threads)
    s = res.summary
    return {"code": "granimpact", "style": "numba", "workers": threads, "steps": s["steps"],
            "particles": s["particles"], "wall_s": s["wall_s"],
            "particle_steps_per_s": s["particle_steps_per_s"]}


def run_lammps(cfg, bed, steps, nprocs, style, neighbor):
    from lammps_peer import run_lammps_impact

    st = bed.state
    x0 = (cfg.intruder.x * st.width) % st.width
    R = 0.5 * cfg.intruder.diameter
    yc, _ = place_intruder(st, x0, R, cfg.intruder.gap)
    intr = dict(x=x0, y=yc, radius=R, mass=cfg.intruder.mass_value, vx=0.0, vy=-cfg.intruder.v0)
    _, _, y_top = wall_rows(cfg.bed)
    r = run_lammps_impact(st.pos, st.radius, st.mass, st.kind, st.width, y_top + 1.0, intr,
                          lammps_contact(cfg), cfg.run.dt, steps, nprocs=nprocs,
                          pair_style=style, neighbor=neighbor)
    return {"code": "lammps", "style": f"{r['pair_style_used']} ({neighbor})", "workers": nprocs,
            "steps": r["steps"], "particles": r["particles"], "wall_s": r["wall_s"],
            "particle_steps_per_s": r["particle_steps_per_s"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--beds", default="default,large", help="comma list of: default, large")
    ap.add_argument("--steps", type=int, default=3000, help="timed steps per run")
    ap.add_argument("--workers", default="1,2", help="thread / rank counts")
    ap.add_argument("--model", type=int, default=2, help="friction model 1 or 2")
    ap.add_argument("--styles", default="granular,gran/hooke/history", help="LAMMPS pair styles")
    ap.add_argument("--neighbor", default="bin,multi", help="LAMMPS neighbour modes")
    ap.add_argument("--repeats", type=int, default=1, help="best of this many runs each")
    ap.add_argument("--cache", default=None, help="bed cache folder")
    ap.add_argument("--json", action="store_true", help="print all rows as one JSON object")
    a = ap.parse_args(argv)
    workers = [int(w) for w in a.workers.split(",")]
    rows = []
    for name in a.beds.split(","):
        cfg = bed_config(name, a.model)
        bed = prepare_bed(cfg, cache_dir=a.cache)
        for w in workers:
            best = max((run_granimpact(cfg, bed, a.steps, w) for _ in range(a.repeats)),
                       key=lambda r: r["particle_steps_per_s"])
            rows.append({"bed": name, **best})
            for style in a.styles.split(","):
                for nb in a.neighbor.split(","):
                    try:
                        best = max((run_lammps(cfg, bed, a.steps, w, style, nb) for _ in range(a.repeats)),
                                   key=lambda r: r["particle_steps_per_s"])
                    except Exception as exc:  # LAMMPS missing or failed: say so, go on
                        best = {"code": "lammps", "style": f"{style} ({nb})", "workers": w,
                                "error": str(exc)[:200], "particle_steps_per_s": math.nan}
                    rows.append({"bed": name, **best})
    # ratios: granimpact at w threads over each LAMMPS variant at w ranks
    for r in rows:
        if r["code"] == "lammps":
            ours = next(g for g in rows if g["code"] == "granimpact" and g["bed"] == r["bed"]
                        and g["workers"] == r["workers"])
            r["granimpact_ratio"] = ours["particle_steps_per_s"] / r["particle_steps_per_s"]
    if a.json:
        print(json.dumps({"model": a.model, "steps": a.steps, "rows": rows}))
        return 0
    print(f"model {a.model}, {a.steps} timed steps, v0 = 0.7 impact")
    print(f"{'bed':8} {'code':11} {'style':32} {'workers':>7} {'M p-steps/s':>12} {'ours/peer':>10}")
    for r in rows:
        ratio = f"{r['granimpact_ratio']:.2f}" if "granimpact_ratio" in r else ""
        print(f"{r['bed']:8} {r['code']:11} {r['style']:32} {r['workers']:>7} "
              f"{r['particle_steps_per_s'] / 1e6:12.2f} {ratio:>10}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
