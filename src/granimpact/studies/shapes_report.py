"""Figures, tables and report of the shape study (`granimpact.studies.shapes`)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from .._util.plotting import new_figure, save
from ..fileio import atomic_path, write_text_atomic
from . import shapes_checks as sc

_COLORS = {"circle": "tab:blue", "ogive": "tab:green", "triangle": "tab:red"}


def _f(x, n=2) -> str:
    try:
        return f"{float(x):.{n}f}" if np.isfinite(float(x)) else "–"
    except (TypeError, ValueError):
        return "–"


def plot_study(result: dict, res: pd.DataFrame, meta: dict, sweep_dir: Path, quick: bool):
    """Four panels: h0 vs I[C] with the line through the origin; ogive and side-drag ratios;
    ln|theta| against depth of the tilted triangles; growth rate vs s beside lambda_+."""
    from .shapes import _descent, _series

    t, line, pred = result["table"], result["line"], result["pred"]
    fig = new_figure(figsize=(11.0, 8.0))
    (a, b), (c, d) = fig.subplots(2, 2)
    hl = "h_line" if "h_line" in t else "h_global"
    for fam, g in t.groupby("family"):
        a.errorbar(g["I"], g[hl], yerr=g[f"{hl}_err"], fmt="o",
                   color=_COLORS.get(fam), label=fam + (" (sides)" if fam == "triangle" else ""),
                   capsize=2)
        for k, r in g.iterrows():
            a.annotate(f"{r['param']:g}", (r["I"], r[hl]), fontsize=7,
                       xytext=(3, 3), textcoords="offset points")
        if fam == "triangle":  # total drag of the pointed ones: the tip's share on top
            pt = g[g["param"] > 0]
            a.plot(pt["I"], pt["h_global"], "^", mfc="none", color=_COLORS.get(fam), ms=5,
                   label="triangle (total, with tip)")
    if np.isfinite(line.slope):
        x = np.linspace(0, 1.05 * np.nanmax(t["I"]), 2)
        a.plot(x, line.slope * x, "k-", lw=1,
               label=f"h0 = B0 I, B0 = {line.slope:.2f} ± {line.stderr:.2f} m/d², R² = {line.r2:.2f}")
    lb = result.get("line_blunt")
    if lb is not None and np.isfinite(lb.slope):
        x = np.linspace(0, 1.05 * np.nanmax(t["I"]), 2)
        a.plot(x, lb.slope * x, "k--", lw=0.8,
               label=f"circles, ogives, flat nose: B0 = {lb.slope:.2f} ± {lb.stderr:.2f}, R² = {lb.r2:.2f}")
    a.set_xlabel("I[C] of the collisional model [d]")
    a.set_ylabel("h0, DEM Poncelet fit (global) [m/d]")
    a.set_xlim(left=0)
    a.set_ylim(bottom=0)
    a.legend(frameon=False, fontsize=7)
    for key, lab, mk in (("ogive_ratios", "ogive h0 / h0(a/b=1)", "s"),
                         ("side_ratios", "triangle side drag / flat nose", "o")):
        if key in result:
            p, m, pr = result[key]
            b.plot(p, m, mk, color="k", label=f"{lab}: DEM")
            b.plot(p, pr, mk + "--", mfc="none", color="0.5", label=f"{lab}: model")
    if "side_ratios" in result:
        s = np.linspace(0, max(result["side_ratios"][0]), 60)
        b.plot(s, 1 / (1 + s * s), ":", color="0.6", lw=0.8, label="1/(1+s²)")
    b.set_xlabel("a/b (ogives) or s (triangles)")
    b.set_ylabel("ratio")
    b.legend(frameon=False, fontsize=7)
    ok = res[res["status"] == "ok"]
    import matplotlib

    cmap = matplotlib.colormaps["plasma"]
    tri = t[t["family"] == "triangle"].sort_values("param")
    smax = max(float(tri["param"].max()), 1.0) if len(tri) else 1.0
    for key, r in tri.iterrows():
        col = cmap(0.85 * r["param"] / smax)
        first = True
        for _, run in ok.iterrows():
            if meta.get(run["run_id"]) != (key, "tilt"):
                continue
            s = _descent(_series(sweep_dir, run["file"]))
            c.plot(s["z"], np.log(np.abs(s["theta"]) + 1e-12), color=col, lw=0.9,
                   label=f"s = {r['param']:g}" if first else None)
            first = False
    c.set_xlabel("z [d]")
    c.set_ylabel("ln|θ| (tilted triangles, to the first stop)")
    c.legend(frameon=False, fontsize=7)
    if "rate" in tri:
        d.errorbar(tri["param"], tri["rate"], yerr=tri.get("rate_std"), fmt="o", color="k",
                   label="DEM: d ln(θ/θ0)/dz", capsize=2)
        for k, style in (("lambda_tip", "r--"), ("lambda_notip", "b:")):
            lam = pred.get(k, {})
            if lam:
                d.plot(list(lam), list(lam.values()), style,
                       label=f"model λ+ ({'with' if k == 'lambda_tip' else 'without'} tip)")
        d.axhline(0, color="0.5", lw=0.6)
        if np.isfinite(result.get("s_c_measured", math.nan)):
            d.axvline(result["s_c_measured"], color="k", lw=0.6, ls="--")
    d.set_xlabel("triangle slope s")
    d.set_ylabel("growth rate [1/d]")
    d.legend(frameon=False, fontsize=7)
    fig.suptitle("Shape study" + (" (quick)" if quick else ""), fontsize=10)
    return fig


def write_outputs(out: Path, study, spec, result, res, quick, wall_s, timing=()) -> dict:
    from .shapes import study_spec

    _, meta = study_spec(quick)
    fig = plot_study(result, res, meta, out / "sweep", quick)
    (png,) = save(fig, out / "shapes", ("png",), dpi=150)
    (pdf,) = save(fig, out / "shapes", ("pdf",), dpi=None)
    table = out / "shapes.csv"
    with atomic_path(table) as tmp:
        result["table"].to_csv(tmp)
    report = out / "report.md"
    write_text_atomic(report, _report(study, spec, result, res, quick, wall_s, timing))
    summary = out / "summary.json"
    write_text_atomic(summary, json.dumps({
        "B0": result["line"].slope, "B0_err": result["line"].stderr, "R2": result["line"].r2,
        "B0_no_tip": result["line_blunt"].slope, "B0_no_tip_err": result["line_blunt"].stderr,
        "R2_no_tip": result["line_blunt"].r2,
        "checks": [c.as_dict() for c in result["checks"]]}, indent=1, default=float))
    return {"figure_png": str(png), "figure_pdf": str(pdf), "table": str(table),
            "report": str(report), "summary_json": str(summary),
            "results": str(out / "sweep" / "results.parquet")}


def _report(study, spec, result, res, quick, wall_s, timing) -> str:
    from .shapes import (FIT_CAP, FIT_FROM, FIT_MIN, FULL, QUICK, TILT, TILT_V0, TIP_RADIUS, TRI_AREA,
                         cases, paper_critical_slopes)

    p = QUICK if quick else FULL
    cfg = spec.base
    b, c = cfg.bed, cfg.contact
    t, line, pred = result["table"], result["line"], result["pred"]
    ok = res[res["status"] == "ok"]
    sc_paper = paper_critical_slopes()
    diams = ", ".join(f"{f * p['width']:g}" for f in p["circles"])
    L = [f"# Reproduction: shapes{' (quick)' if quick else ''} — paper {study.paper_figure}", "",
         study.title + ".", "",
         f"- bed: {b.n} grains, box {b.width:g} x {b.height:g} d (the widest intruder is "
         f"{max(r.model.width for r in cases(quick)):g} d), "
         f"r = {b.polydispersity:g}, seed {b.seed}; k_n = {c.k_n:g}, grains e = {c.grain.e:g}, "
         f"μ = {c.grain.mu:g}, k_t/k_n = {c.grain.kt_ratio:g}",
         f"- intruders: width W = {p['width']:g} d, mass M = {p['mass']:g} m (all shapes; "
         f"circles of diameters {diams} d at the "
         f"same mass); triangles of area {TRI_AREA:g} W², every corner rounded by "
         f"{TIP_RADIUS:g} d; ogives of equal area",
         f"- drops per shape: v0 = {', '.join(map(str, p['v0']))} d/τ_c at x = "
         f"{', '.join(map(str, p['x']))} of the width ({len(p['v0']) * len(p['x'])} drops); "
         f"tilted triangles: θ0 = {TILT:g} rad, v0 = {TILT_V0:g}, x = "
         f"{', '.join(map(str, p['tilt_x']))}; t_max = {cfg.run.t_max:g} τ_c, dt = {cfg.run.dt:g} τ_c",
         f"- Poncelet fits from the depth z_fit = max(min({FIT_FROM:g} x nose length, {FIT_CAP:g} W), "
         f"{FIT_MIN:g} d) "
         "down to the first stop (the same range for every method)",
         f"- runs: {len(res)} planned, {len(ok)} ok, "
         f"{int(res['status'].isin(['error', 'killed']).sum())} failed",
         f"- wall time: {sum(x['wall_s'] for x in timing) or wall_s:.0f} s over "
         f"{max(1, len(timing))} invocation(s); sum of run wall times {res['wall_s'].sum():.0f} s",
         "", "## Trend checks", ""]
    L += [ch.markdown() for ch in result["checks"]]
    L += ["", f"Thresholds (fixed before the runs): methods agree within {sc.AGREE_Z:g} combined "
          f"standard errors; R² >= {sc.R2_MIN:g}; ratios within {sc.RATIO_TOL:g}; stable when the "
          f"growth rate < {sc.STABLE_MAX:g} 1/d; critical slope within {sc.SC_TOL:g} of the model.",
          "", "## h0 against I[C]", "",
          f"Line through the origin (weighted by the fit errors) of h0 for circles, ogives and "
          f"the flat nose and of the side drag for the pointed triangles (their I[C] counts the "
          f"sides; the tip drag is a separate term): B0 = {_f(line.slope, 3)} ± "
          f"{_f(line.stderr, 3)} m/d², R² = {_f(line.r2, 3)}. Circles, ogives and the flat nose "
          f"alone: B0 = {_f(result['line_blunt'].slope, 3)} ± "
          f"{_f(result['line_blunt'].stderr, 3)} m/d², R² = {_f(result['line_blunt'].r2, 3)}. "
          + (f"Every shape's total h0 (tips included): B0 = {_f(result['line_total'].slope, 3)} ± "
             f"{_f(result['line_total'].stderr, 3)} m/d², R² = {_f(result['line_total'].r2, 3)}."
             if "line_total" in result else ""), "",
          "| shape | I[C] [d] | h0 (global) [m/d] | h on the line [m/d] | B0 I[C] [m/d] | f0 [m d/τ_c²] | z_fit [d] | mean z_max [d] |",
          "|---|---|---|---|---|---|---|---|"]
    for k, r in t.iterrows():
        L.append(f"| {r['label']} | {_f(r['I'], 3)} | {_f(r['h_global'])} ± "
                 f"{_f(r['h_global_err'])} | {_f(r.get('h_line'))} ± {_f(r.get('h_line_err'))} | "
                 f"{_f(r['h_pred'])} | {_f(r.get('f0_global'))} | "
                 f"{_f(r['fit_from'])} | {_f(r['z_max_mean'])} |")
    L += ["", "## h per fit method", "",
          "| shape | global | a–v² | energy | stop depth | f0 global | f0 a–v² | f0 energy |",
          "|---|---|---|---|---|---|---|---|"]
    for k, r in t.iterrows():
        cell = [f"{_f(r.get(f'h_{m}'))} ± {_f(r.get(f'h_{m}_err'))}"
                for m in ("global", "acceleration", "energy", "stop")]
        f0 = [_f(r.get(f"f0_{m}")) for m in ("global", "acceleration", "energy")]
        L.append(f"| {r['label']} | " + " | ".join(cell + f0) + " |")
    if "ogive_ratios" in result:
        pa, m, pr = result["ogive_ratios"]
        L += ["", "## Ogive ratios", "", "| a/b | h0 / h0(1), DEM | I / I(1), model |",
              "|---|---|---|"]
        L += [f"| {x:g} | {_f(a, 3)} | {_f(bb, 3)} |" for x, a, bb in zip(pa, m, pr)]
    tri = t[t["family"] == "triangle"].sort_values("param")
    if len(tri) and "h_sides" in tri:
        L += ["", "## Triangle side drag", "",
              "Drag of the two sides (flat nose: its bottom) from their vertical contact force "
              "F = c0 + c1 z + h_sides v² over the descents, beside 1/(1 + s²).", "",
              "h_tip region: the rounded tip's own contact force. Tip excess: h0 − B0 I[C] with "
              f"the B0 of the model ({_f(pred.get('B0'), 3)} m/d², the blunt shapes' line), beside "
              "the model's tip drag h_inf (1 − e^(−2s)) with h_inf scaled as above.", "",
              "| s | h_sides [m/d] | h_sides / h_sides(0) | 1/(1+s²) | h_tip region [m/d] "
              "| tip excess [m/d] | model tip drag [m/d] |",
              "|---|---|---|---|---|---|---|"]
        h0 = tri["h_sides"].iloc[0]
        for _, r in tri.iterrows():
            L.append(f"| {r['param']:g} | {_f(r['h_sides'])} ± {_f(r['h_sides_err'])} | "
                     f"{_f(r['h_sides'] / h0, 3)} | {_f(1 / (1 + r['param'] ** 2), 3)} | "
                     f"{_f(r.get('h_tip'))} | {_f(r.get('tip_excess'))} | "
                     f"{_f(r.get('h_tip_model'))} |")
    if len(tri) and "rate" in tri:
        L += ["", "## Rotation", "",
              f"Growth rate of ln(θ/θ0) with depth from z_fit (to the first stop, while θ keeps "
              f"its sign and |θ| <= {sc.THETA_FIT_MAX:g}; a restored tilt gives a negative rate), "
              "mean ± std over the tilted drops, beside the model's λ+ (constant-speed "
              f"approximation, B0 = {_f(pred.get('B0'), 3)} m/d² of the blunt shapes, tip drag "
              f"h_inf = {_f(pred.get('h_inf'), 3)} m/d: "
              "the paper's h_inf/B0 scaled with the width). 'turned back': drops whose |θ| first "
              "fell below 0.9 θ0 in the top 2 d.", "",
              "| s | DEM rate [1/d] | λ+ with tip [1/d] | λ+ without tip [1/d] | turned back |",
              "|---|---|---|---|---|"]
        for _, r in tri.iterrows():
            s = r["param"]
            L.append(f"| {s:g} | {_f(r['rate'], 3)} ± {_f(r.get('rate_std'), 3)} | "
                     f"{_f(pred['lambda_tip'].get(s), 3)} | {_f(pred['lambda_notip'].get(s), 3)} | "
                     f"{int(r.get('turned_back', 0))}/{int(r.get('n_tilt', 0))} |")
        L += ["", f"Critical slope: measured {_f(result.get('s_c_measured'))} (growth rate "
              f"crossing {sc.STABLE_MAX:g} 1/d); model for this family {_f(pred.get('s_c_tip'))} "
              f"with the tip, {_f(pred.get('s_c_notip'))} without; model for the paper's "
              f"triangles {_f(sc_paper[0])} with the tip, {_f(sc_paper[1])} without."]
    failed = res[res["status"].isin(["error", "killed"])]
    if len(failed):
        L += ["", "## Failed runs", ""]
        L += [f"- `{r['run_id']}`: {r['status']}: {r['error']}" for _, r in failed.iterrows()]
    L += ["", "Figure `shapes.png` / `.pdf`; table `shapes.csv`; summary `summary.json`; all runs "
          "`sweep/results.parquet`.", ""]
    return "\n".join(L)
