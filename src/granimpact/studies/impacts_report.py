"""Figure, tables and report of a depth study (`granimpact.studies.impacts`)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from ..config import ImpactConfig
from .._util.plotting import new_figure, save
from ..fileio import atomic_path, write_text_atomic
from .impacts import (CLOSE, FAST_V, FRICTION_ORDER, MUCH, OVERSHOOT_MIN, OWN, REDUCED, SLOW_V,
                      _pm)


def plot_study(study, conds, curves, stats, cfg: ImpactConfig, quick=False):
    fig = new_figure(figsize=(6.0, 4.2))
    ax = fig.add_subplot()
    t = curves["t"].to_numpy()
    for c in conds:
        if f"{c.key}:mean" not in curves:
            continue
        m, s = curves[f"{c.key}:mean"].to_numpy(), curves[f"{c.key}:std"].to_numpy()
        st = {"lw": 1.6, **c.style}
        n = int(stats.loc[c.key, "n"]) if c.key in stats.index else 0
        ax.plot(t, m, label=f"{c.label} (n = {n})", **st)
        ax.fill_between(t, m - s, m + s, color=st.get("color"), alpha=0.18, lw=0)
    D = cfg.intruder.diameter
    ax.axhline(D, color="0.4", lw=0.8, ls=(0, (2, 3)))
    ax.text(t[0], D, f"  z = D_i = {D:g} d", va="bottom", ha="left", fontsize=8, color="0.3")
    ax.axhline(0, color="0.6", lw=0.6)
    if study.name == "speeds" and len(conds) > 1:
        k = int(0.55 * (len(t) - 1))
        first, last = f"{conds[0].key}:mean", f"{conds[-1].key}:mean"
        if first in curves and last in curves:
            ax.annotate("", xy=(t[k], curves[last].iloc[k]), xytext=(t[k], curves[first].iloc[k]),
                        arrowprops={"arrowstyle": "->", "color": "0.2"})
            ax.text(t[k], 0.5 * (curves[first].iloc[k] + curves[last].iloc[k]), "  v0 rising",
                    fontsize=8)
    ax.set_xlabel("t [τ_c] (from first contact)")
    ax.set_ylabel("z [d] (depth of the intruder's lowest point, down)")
    ax.invert_yaxis()
    ax.set_xlim(t[0], t[-1])
    b = cfg.bed
    ax.set_title(f"{study.title}{' (quick)' if quick else ''}\n"
                 f"{b.n} grains, {b.width:g} x {b.height:g} d, D_i = {D:g} d, "
                 f"r = {b.polydispersity:g}, k_n = {cfg.contact.k_n:g}", fontsize=9)
    ax.legend(frameon=False, fontsize=8, loc="best")
    return fig


def write_outputs(out: Path, study, spec, conds, stats, curves, checks, res, wall_s, quick,
                  vary, timing=()) -> dict:
    name = study.name
    fig = plot_study(study, conds, curves, stats, spec.base, quick)
    (png,) = save(fig, out / name, ("png",), dpi=150)
    (pdf,) = save(fig, out / name, ("pdf",), dpi=None)
    table, ctable = out / f"{name}.csv", out / f"{name}-curves.csv"
    with atomic_path(table) as tmp:
        stats.to_csv(tmp)
    with atomic_path(ctable) as tmp:
        curves.to_csv(tmp, index=False, float_format="%.6g")
    report = out / "report.md"
    write_text_atomic(report, _report(study, spec, stats, checks, res, wall_s, quick, vary, timing))
    return {"figure_png": str(png), "figure_pdf": str(pdf), "table": str(table),
            "curves": str(ctable), "report": str(report),
            "results": str(out / "sweep" / "results.parquet")}


def _preparation_table(stats: pd.DataFrame) -> list[str]:
    """The friction conditions with both bed preparations side by side (mean over repeats)."""
    def cell(key, col):
        if key not in stats.index or f"{col}_mean" not in stats:
            return "–"
        v = stats.loc[key, f"{col}_mean"]
        return f"{v:.3f}" if col == "packing" else f"{v:.2f}"

    lines = ["", "## Bed preparation: settled frictionless vs with the material's friction", "",
             "Depths in d (z_max: deepest point, z_rest: depth at rest, NaN if never at rest). "
             "μ = 0 gives the same bed either way.", "",
             "| condition | packing (μ=0 settle) | packing (own μ) | z_max (μ=0 settle) "
             "| z_max (own μ) | z_rest (μ=0 settle) | z_rest (own μ) | z_final (μ=0 settle) "
             "| z_final (own μ) |", "|---|---|---|---|---|---|---|---|---|"]
    for k in FRICTION_ORDER:
        if k not in stats.index:
            continue
        own = k + OWN if k != "mu0" else k
        lines.append(f"| {stats.loc[k, 'label']} | " + " | ".join(
            cell(key, col) for col in ("packing", "z_max", "z_rest", "z_final")
            for key in (k, own)) + " |")
    return lines


def _report(study, spec, stats, checks, res, wall_s, quick, vary, timing=()) -> str:
    cfg = spec.base
    b, c, i = cfg.bed, cfg.contact, cfg.intruder
    ok = res[res["status"] == "ok"]
    lines = [f"# Reproduction: {study.name}{' (quick)' if quick else ''} — paper {study.paper_figure}",
             "", study.title + ".", "",
             f"- bed: {b.n} grains, box {b.width:g} x {b.height:g} d, r = {b.polydispersity:g}, "
             f"seed {b.seed}; k_n = {c.k_n:g}, alpha = {c.alpha:g}, damping '{c.damping}'",
             f"- grains (unless varied): e = {c.grain.e:g}, mu = {c.grain.mu:g}, "
             f"k_t/k_n = {c.grain.kt_ratio:g}; walls e = {c.wall.e:g}, mu = {c.wall.mu:g}",
             f"- intruder: D_i = {i.diameter:g} d, mass {i.mass_value:g} m, v0 = {i.v0:g} d/τ_c "
             f"(unless varied); t_max = {cfg.run.t_max:g} τ_c, dt = {cfg.run.dt:g} τ_c",
             f"- repeats per condition: {len(spec.jobs) // max(1, len(spec.jobs) and len({j.name.split('_')[0] for j in spec.jobs}))} "
             f"({'drop positions x = ' if vary == 'x' else 'bed seeds '}"
             f"{sorted({j.params.get('intruder.x', j.params.get('bed.seed')) for j in spec.jobs})}); "
             f"spread = ±1 sample std",
             f"- runs: {len(res)} planned, {len(ok)} ok, "
             f"{int(res['status'].isin(['error', 'killed']).sum())} failed, "
             f"{int((res['status'] == 'pending').sum())} pending",
             f"- wall time: {sum(x['wall_s'] for x in timing) or wall_s:.0f} s over "
             f"{max(1, len(timing))} invocation(s) (this one {wall_s:.0f} s); sum of run wall "
             f"times {res['wall_s'].sum():.0f} s (beds not included)", "",
             "## Trend checks", ""]
    lines += [ch.markdown() for ch in checks]
    lines += ["", f"Thresholds: slow v0 <= {SLOW_V:g}, fast v0 >= {FAST_V:g}, overshoot when the mean "
              f"rebound > {OVERSHOOT_MIN:g} d, 'much shallower' > {100 * MUCH:g} %, 'close' < "
              f"{100 * CLOSE:g} %, 'strongly reduced' <= {REDUCED:g} x. rebound = z_max - "
              "z_final; 'rise after 1st stop' = z_stop - min z(t > t_stop).", "",
              "## Per condition (mean ± std over repeats; depths in d, times in τ_c)", "",
              "| condition | n | z_max | z_final | rebound | rise after 1st stop | z_stop | z_rest "
              "| t at z_max | overshoot frac | bed packing |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for key, r in stats.iterrows():
        z_rest = _pm(r, "z_rest") if "z_rest_mean" in r else "n/a"
        packing = f"{r['packing_mean']:.3f}" if "packing_mean" in r else "n/a"
        lines.append(f"| {r['label']} | {int(r['n'])} | {_pm(r, 'z_max')} | {_pm(r, 'z_final')} | "
                     f"{_pm(r, 'rebound')} | {_pm(r, 'rebound_first')} | {_pm(r, 'z_stop')} | "
                     f"{z_rest} | {_pm(r, 't_at_z_max')} | {r['overshoot_frac']:.2f} | {packing} |")
    if study.name == "friction":
        lines += _preparation_table(stats)
    failed = res[res["status"].isin(["error", "killed"])]
    if len(failed):
        lines += ["", "## Failed runs", ""]
        lines += [f"- `{r['run_id']}`: {r['status']}: {r['error']}" for _, r in failed.iterrows()]
    lines += ["", f"Figure: `{study.name}.png` / `.pdf`; table `{study.name}.csv`; curves "
              f"`{study.name}-curves.csv`; all runs `sweep/results.parquet`.", ""]
    return "\n".join(lines)
