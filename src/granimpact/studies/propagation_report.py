"""Figures and the markdown report of the force-propagation study."""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from ..config import ImpactConfig, config_hash
from ..kinds import GRAIN
from ..units import gravity_dem
from ..errors import InputError
from .._util.plotting import new_figure, save
from ..fileio import atomic_path, write_text_atomic
from ..models.propagation import (C, CONVENTIONS, FRONT_PREFACTOR, collision_time,
                                 front_speed_exponent, max_overlap, stiffness_for_m_prime,
                                 v_b_dem)
from .registry import Check
from ..errors import SimulationBlowup
from ..io.bedfile import bed_path, default_cache_dir, read_bed
from ..sweep import Job, SweepProgress, SweepSpec, apply_params, run_sweep
from .propagation_checks import ALPHA, DT_MAX, DT_PER_TC, K_N, MATERIALS, M_SPLIT, P_THRESHOLD, R_FIT_MIN, SIZES, SNAPSHOTS_PER_TC, WALL_MARGIN, _ok, convention_table, material_stiffness, run_frames


# -- figures and report -------------------------------------------------------------------------
def _save(fig, base: Path) -> dict:
    return {p.suffix[1:]: str(p) for p in save(fig, base, ("png", "pdf"), dpi=150)}


_MARK = {"hard": ("s", "tab:blue"), "medium": ("^", "tab:green"), "soft": ("o", "tab:red")}


def _style(mat):
    return _MARK.get(mat, ("D", "k"))


def plot_m_prime(table: pd.DataFrame):
    """Fig. M-prime-scaling: (a) v_f/(d/t_c) against M', (b) P against M'."""
    fig = new_figure((10, 4))
    a, b = fig.subplots(1, 2)
    t = _ok(table, "vf_tc", "m_prime")
    for mat, g in t.groupby("material", sort=False):
        mk, col = _style(mat)
        a.errorbar(g["m_prime"], g["vf_tc"], yerr=g["vf_tc_err"], fmt=mk, color=col, ms=5,
                   capsize=2, label=f"{mat} (k = {g['stiffness'].iloc[0]:.3g})")
        b.plot(g["m_prime"], g["P"], mk, color=col, ms=5, label=f"{mat}: f > {P_THRESHOLD:g} F_c")
        if "P_bed" in g:
            b.plot(g["m_prime"], g["P_bed"], mk, mfc="none", color=col, ms=5,
                   label=f"{mat}: f > 2 ⟨f⟩_bed")
    low = t[t["m_prime"] < M_SPLIT]
    if len(low):
        cst = low["vf_tc"].mean()
        a.axhline(cst, color="0.3", ls="--", lw=1,
                  label=f"mean for M′ < {M_SPLIT:g}: {cst:.2f} (conv. 'a'; "
                        f"'d': {convention_table(cst)['d']:.2f})")
    for ax in (a, b):
        ax.axvline(M_SPLIT, color="0.6", ls=":", lw=1)
        ax.set_xscale("log")
        ax.set_xlabel(r"$M' = v_0 t_c / d$")
        ax.legend(fontsize=7, frameon=False)
    a.set_ylabel(r"$v_f / (d/t_c)$  ($t_c$ convention 'a')")
    a.set_title("(a) front speed over d/t_c", fontsize=9)
    b.set_ylabel("participation ratio P")
    b.set_ylim(0, 1.05)
    b.set_title("(b) fraction of grains with a large force behind the front", fontsize=9)
    return fig


def plot_scaling(table: pd.DataFrame):
    """Fig. spacetime-plots (d, e): v_f against v0 per material, and v_f/v_b against v0/v_b with
    the (alpha-1)/(alpha+1) power law (prefactor from the M' < 0.4 runs)."""
    fig = new_figure((10, 4))
    a, b = fig.subplots(1, 2)
    t = _ok(table, "v_f", "v0")
    ex = front_speed_exponent(ALPHA)
    low = t[t["m_prime"] < M_SPLIT]
    cst = float(low["vf_tc"].mean()) if len(low) else float(t["vf_tc"].mean())
    for mat, g in t.groupby("material", sort=False):
        mk, col = _style(mat)
        a.errorbar(g["v0"], g["v_f"], yerr=g["v_f_err"], fmt=mk, color=col, ms=5, capsize=2,
                   label=mat)
        v = np.geomspace(g["v0"].min(), g["v0"].max(), 20)
        k = g["stiffness"].iloc[0]
        # v_f = R d/t_c = R v0^(1/6) v_b^(5/6) / C(alpha), R = this material's mean v_f t_c/d
        a.plot(v, g["vf_tc"].mean() / collision_time(k, ALPHA, 0.5, v), "-", color=col, lw=0.8,
               label=f"{mat}: {g['vf_tc'].mean():.2f} d/t_c")
        b.plot(g["v0_over_v_b"], g["v_f_over_v_b"], mk, color=col, ms=5, label=mat)
    x = np.geomspace(t["v0_over_v_b"].min() / 1.3, t["v0_over_v_b"].max() * 1.3, 20)
    b.plot(x, cst / C(ALPHA) * x**ex, "k-", lw=1,
           label=rf"$({cst:.2f}/C(\alpha))\,(v_0/v_b)^{{{ex:.3f}}}$")
    for ax in (a, b):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.legend(fontsize=7, frameon=False)
    a.set_xlabel(r"$v_0$ [d/$\tau_c$]")
    a.set_ylabel(r"$v_f$ [d/$\tau_c$] (lab frame)")
    a.set_title(r"(d) $v_f$ vs $v_0$; lines: const $\cdot\, d/t_c \propto v_0^{1/6}$", fontsize=9)
    b.set_xlabel(r"$v_0 / v_b$")
    b.set_ylabel(r"$v_f / v_b$")
    b.set_title("(e) collapse with the bulk sound speed", fontsize=9)
    return fig


def plot_spacetime(out: Path, table: pd.DataFrame, show: dict):
    """Fig. spacetime-plots (a-c): lab-frame space-time maps of the showcase runs, front dashed."""
    from ..analysis.spacetime import SpaceTime
    from ..io.runfile import load_run

    fig = new_figure((12, 3.6))
    axes = fig.subplots(1, max(1, len(show)))
    axes = np.atleast_1d(axes)
    for ax, (m, idx) in zip(axes, show.items()):
        r = table.loc[idx]
        run = load_run(out / r["file"])
        frames = run_frames(run)
        f0 = frames[0]
        depth = f0.intruder_pos[1] - f0.intruder_radius - 0.5 * run.config["bed"]["wall_diameter"]
        st = SpaceTime(r_max=depth - WALL_MARGIN, dr=0.5, origin="fixed").compute(frames)
        tt, rr, fld = st.t / r["t_c"], st.r, st.field / r["F_c"]
        te = np.concatenate(([tt[0]], 0.5 * (tt[1:] + tt[:-1]), [tt[-1]]))
        re = np.concatenate(([rr[0] - 0.25], rr + 0.25))
        mesh = ax.pcolormesh(te, re, np.ma.masked_invalid(fld.T), shading="flat", cmap="inferno")
        fig.colorbar(mesh, ax=ax, label=r"$\phi / F_c$")
        if np.isfinite(r["v_f"]):
            lo, hi = (float(x) for x in r["r_fit"].split("-"))
            rl = np.linspace(lo, hi, 2)
            ax.plot((r["t0"] + rl / r["v_f"]) / r["t_c"], rl, "w--", lw=1.2)
        ax.set_xlabel(r"$t / t_c$")
        ax.set_ylabel("depth below the intruder [d] (lab)")
        ax.set_title(f"{r['material']}, v0 = {r['v0']:g}: M′ = {r['m_prime']:.2f}, "
                     f"v_f = {r['vf_tc']:.2f} d/t_c", fontsize=9)
    return fig


def plot_snapshots(out: Path, table: pd.DataFrame, show: dict):
    """Fig. vary-M: grains coloured by the force sum the impact added (minus the static load at
    first contact), over F_c, when the front is 60 % down the fitted range, for low, medium and
    high M'."""
    from ..io.runfile import load_run
    from .._util.plotting import plot_grains

    fig = new_figure((12, 4.2))
    axes = np.atleast_1d(fig.subplots(1, max(1, len(show))))
    for ax, (m, idx) in zip(axes, show.items()):
        r = table.loc[idx]
        run = load_run(out / r["file"])
        lo, hi = (float(x) for x in r["r_fit"].split("-"))
        t_star = r["t0"] + 0.6 * hi / r["v_f"] if np.isfinite(r["v_f"]) else run.snapshot_times[-1] / 2
        k = int(np.argmin(np.abs(run.snapshot_times - t_star)))
        s = run.snapshot(k)
        static = run.snapshot(0).load
        ii = s.intruder_index
        x0 = s.pos[ii, 0]
        half = min(0.5 * s.width, 30.0)
        g = s.kind == GRAIN
        top = max(float((s.pos[g, 1] + s.radius[g]).max()), s.pos[ii, 1] + s.radius[ii]) + 0.5
        pos = s.pos.copy()
        pos[:, 0] = (pos[:, 0] - x0 + 0.5 * s.width) % s.width - 0.5 * s.width  # centre on intruder
        plot_grains(pos, s.radius, s.kind, np.maximum(s.load - static, 0.0) / r["F_c"],
                    width=s.width, ax=ax, vmax=1.0,
                    label=r"$(\sum|f| - \sum|f|_{static}) / F_c$",
                    window=(-half, half, -1.0, top), cmap="inferno")
        ax.set_title(f"M′ = {r['m_prime']:.2f} ({r['material']}, v0 = {r['v0']:g}), "
                     f"t = {s.t / r['t_c']:.1f} t_c", fontsize=9)
        ax.set_xlabel(r"$x - x_{intruder}$ [d]")
    return fig


def write_propagation_outputs(out: Path, table: pd.DataFrame, checks, show: dict, size,
                              root: Path | None = None) -> dict:
    """Table and figures of one variant into ``out``; run files are found under ``root``
    (the study folder; default ``out``)."""
    root = out if root is None else root
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    with atomic_path(out / "propagation.csv") as tmp:
        table.to_csv(tmp, index=False, float_format="%.6g")
    files["table"] = str(out / "propagation.csv")
    for name, maker in (("mprime", lambda: plot_m_prime(table)),
                        ("scaling", lambda: plot_scaling(table)),
                        ("spacetime", lambda: plot_spacetime(root, table, show)),
                        ("snapshots", lambda: plot_snapshots(root, table, show))):
        try:
            fig = maker()
        except (InputError, ValueError, KeyError) as exc:  # a figure must not sink the study
            files[f"figure_{name}_error"] = str(exc)
            continue
        p = _save(fig, out / f"propagation-{name}")
        files[f"figure_{name}"] = p["png"]
        files[f"figure_{name}_pdf"] = p["pdf"]
    return files


def _f(x, fmt=".3f"):
    return format(x, fmt) if isinstance(x, (int, float)) and np.isfinite(x) else "—"


def propagation_report(table, checks, size, seeds, wall, bed_wall, files, beds=None,
                       variant: str = "gravity", positions: int = 1) -> str:
    sz = SIZES[size]
    g_scale = float(table["gravity_scale"].iloc[0]) if "gravity_scale" in table else 1.0
    mats = ", ".join(f"{m} (M′(v0=1) = {MATERIALS[m]:g}, k = {material_stiffness(m):.4g})"
                     for m in sz["materials"])
    pre = table["preload_ratio"].astype(float) if "preload_ratio" in table else None
    lines = [f"# Force propagation at α = {ALPHA:g} ({size}, variant {variant}: gravity × "
             f"{g_scale:g}) — paper Figs. M-prime-scaling, spacetime-plots, vary-M", "",
             f"- bed: {sz['n']} grains, {sz['width']:g} x {sz['height']:g} d placement box, "
             f"r = 0.2, {seeds} seed(s) per material, {positions} drop position(s) per bed; "
             f"e = 0.5, μ = 0.5, k_t = 0 (scale-free damping: e at every speed); k_n = {K_N:g} "
             f"(settled at g = {gravity_dem(K_N):.4g} d/τ_c², impact at g × {g_scale:g}"
             + (", reached by a linear ramp after settling" if g_scale != 1 else "") + ")",
             f"- preload ratio (mean static force sum of a grain / F_c): "
             + (f"{pre.min():.3g} – {pre.max():.3g}" if pre is not None and len(pre) else "—"),
             f"- materials (contact.stiffness, m d^(1−α)/τ_c²): {mats}",
             f"- speeds v0 = {', '.join(f'{v:g}' for v in sz['speeds'])} d/τ_c; intruder D_i = 10 d, "
             "mass 100 m, starting in contact at x = L/2",
             f"- t_c = collision_time(k, α, 1/2, v0) (convention 'a'); dt = min({DT_MAX:g}, "
             f"t_c/{DT_PER_TC}); snapshots every t_c/{SNAPSHOTS_PER_TC}",
             f"- v_f: lab-frame space-time map of the per-grain force sum, slice π/8 below the "
             f"intruder, Gaussian kernel 1 d, half-amplitude arrival, fit r ∈ [{R_FIT_MIN:g}, "
             f"{sz['r_fit_max']:g}] d (or 3 d above the wall)",
             f"- P: grains whose force sum rose by more than {P_THRESHOLD:g} F_c over its static "
             "value (F_c = peak force of a grain pair colliding at v0) between the intruder and "
             "the front, lower half plane, pooled over frames; P_bed: Σ|f| > 2 × the bed mean "
             "of the frame (static load included); static/F_c = mean static force sum of a "
             "grain over F_c (gravitational prestress)",
             f"- run wall time of this variant: {np.nansum(table['wall_s']):.0f} s"]
    for name, b in sorted((beds or {}).items()):
        lines.append(f"- bed {name}: packing fraction {_f(b.get('packing_fraction'))}, "
                     f"coordination {_f(b.get('coordination'), '.2f')}, surface "
                     f"{_f(b.get('surface_height'), '.1f')} d"
                     + (f", relaxed to g × {g_scale:g}: at rest {b.get('at_rest')}, bottom-wall "
                        f"load / weight {_f(b.get('wall_load_ratio'))}"
                        if b.get("wall_load_ratio") is not None else ""))
    lines += ["", "## Trend checks", ""]
    lines += [ch.markdown() for ch in checks]
    lines += ["", "## Runs (speeds in d/τ_c, times in τ_c)", "",
              "| run | k | v0 | t_c | M′ | v_f ± err | v_f t_c/d | co-moving v_f | P | P_bed | "
              "static/F_c | L_d [d] | fit bins |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for _, r in table.iterrows():
        lines.append(
            f"| {r['run_id']} | {r['stiffness']:.4g} | {r['v0']:g} | {_f(r['t_c'])} | "
            f"{_f(r['m_prime'])} | {_f(r['v_f'])} ± {_f(r['v_f_err'])} | {_f(r['vf_tc'])} | "
            f"{_f(r.get('v_f_comoving', math.nan))} | {_f(r['P'], '.2f')} | "
            f"{_f(r.get('P_bed', math.nan), '.2f')} | {_f(r.get('static_over_F_c', math.nan))} | "
            f"{_f(r.get('L_d', math.nan), '.1f')} | "
            f"{int(r['n_fit'])} |")
    errs = table[table["error"].notna()] if "error" in table else table.iloc[:0]
    if len(errs):
        lines += ["", "## Analysis problems", ""]
        lines += [f"- `{r['run_id']}`: {r['error']}" for _, r in errs.iterrows()]
    lines += ["", "Files: " + ", ".join(f"`{Path(v).name}`" for k, v in files.items()
                                         if not k.endswith("_error")), ""]
    return "\n".join(lines)


