"""Force fluctuations against M': tau_d, P(eta) and its tail, L_d, and the bias of the F_slow
window, for groups of runs at one (alpha, k, v0) each, with the paper's statements checked
per group.

The paper's statements (section on force fluctuations): the autocorrelation of
eta = F/F_slow decays in tau_d ~ 1 ms, P(eta) ~ exp(-eta), pulses decay over L_d ~ 10 d, and
the intruder speed < L_d/tau_d < v_f. Here every statement is evaluated per group, so that
one sees in which range of M' = v0 t_c/d it holds.

F_slow is "a low-order polynomial fit" in the paper; the fitted window is the whole signal,
so its length decides which slow variations count as fluctuations. The bias is measured by
replacing the polynomial with a Savitzky-Golay smoother of window W (`WINDOWS`, in t_c):
tau_d(W) rising with W means the polynomial's tau_d carries part of the slow drag.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from ..errors import InputError
from ..fileio import atomic_path, write_text_atomic
from ..models.propagation import collision_time
from .fluctuations import fluctuation_statistics
from .propagation_report import _f, _save
from .registry import Check

#: Savitzky-Golay windows for F_slow, in units of t_c of the group
WINDOWS = (2.0, 4.0, 8.0, 16.0)
#: The paper's values and the tolerances used to call a statement true (factor ranges)
TAU_PAPER = 1.4      # tau_d / t_c (the issue's reading of tau_d ~ 1 ms)
TAU_RANGE = (0.7, 2.8)
TAIL_RANGE = (0.7, 1.3)   # tail rate of P(eta), paper 1
LD_RANGE = (5.0, 20.0)    # L_d in d, paper ~10


@dataclass
class FluctuationTable:
    """One row per group (alpha, stiffness, v0) with tau_d, P(eta) tail, L_d and the window
    bias; ``statements``: the paper's statements per group. Units: d, tau_c (and t_c)."""

    table: pd.DataFrame
    statements: list

    @property
    def summary(self) -> dict:
        return {"groups": len(self.table), "statements": [c.as_dict() for c in self.statements]}

    def to_frame(self) -> pd.DataFrame:
        return self.table

    def plot(self, fig=None):
        """tau_d/t_c, tail rate and L_d against M' (log x), and tau_d against the window."""
        from .._util.plotting import new_figure

        fig = fig or new_figure((13, 3.6))
        axs = fig.subplots(1, 4)
        t = self.table
        for (lab, g), mk in zip(t.groupby("label", sort=False), "osD^v<>"):
            axs[0].plot(g["m_prime"], g["tau_d_over_t_c"], mk, label=lab)
            axs[1].plot(g["m_prime"], g["tail_rate"], mk, label=lab)
            axs[2].plot(g["m_prime"], g["L_d"], mk, label=lab)
            for _, r in g.iterrows():
                ws = [w for w in WINDOWS if np.isfinite(r.get(f"tau_d_W{w:g}", math.nan))]
                axs[3].plot(ws, [r[f"tau_d_W{w:g}"] / r["t_c"] for w in ws], "-" + mk, lw=0.8,
                            ms=3)
        axs[0].axhspan(*TAU_RANGE, color="0.9")
        axs[1].axhspan(*TAIL_RANGE, color="0.9")
        axs[2].axhspan(*LD_RANGE, color="0.9")
        for a, yl in zip(axs[:3], ("τ_d / t_c", "tail rate of P(η)", "L_d [d]")):
            a.set_xscale("log")
            a.set_xlabel("M′ = v0 t_c/d")
            a.set_ylabel(yl)
        axs[0].legend(frameon=False, fontsize=7)
        axs[2].set_yscale("log")
        axs[3].set_xscale("log")
        axs[3].set_xticks(list(WINDOWS), [f"{w:g}" for w in WINDOWS])
        axs[3].minorticks_off()
        axs[3].set_xlabel("Savitzky-Golay window of F_slow [t_c]")
        axs[3].set_ylabel("τ_d / t_c")
        return fig


def _group_key(run) -> tuple:
    c = run.config
    return (float(c["contact"]["alpha"]), float(c["contact"]["stiffness"]),
            float(c["intruder"]["v0"]), float(c["bed"].get("gravity_after", 1.0)))


def fluctuations_vs_m_prime(runs: Sequence, labels: dict | None = None,
                            windows: Sequence[float] = WINDOWS) -> FluctuationTable:
    """Group ``runs`` (run files) by (alpha, stiffness, v0, gravity fraction) and compute, per
    group: t_c (convention 'a', two mean grains at v0) and M'; tau_d (polynomial F_slow of
    order 3 over the whole signal, as in `fluctuation_statistics`) in tau_c and in t_c; std(eta)
    and the exponential tail rate above eta = 1; L_d (pulse decay, dense runs), v_f, the mean
    intruder speed and L_d/tau_d; tau_d and the tail rate with a Savitzky-Golay F_slow of each
    window in ``windows`` (t_c). ``labels``: optional name per (alpha, stiffness, gravity)."""
    from ..analysis.signals import ForceFluctuations, force_signal
    from ..io.runfile import load_run

    paths = [Path(p) for p in runs]
    if not paths:
        raise InputError("runs: need at least one run file")
    groups: dict = {}
    for p in paths:
        r = load_run(p)
        groups.setdefault(_group_key(r), []).append((p, r))
    rows = []
    for key in sorted(groups):
        alpha, k, v0, gs = key
        members = groups[key]
        tc = float(collision_time(k, alpha, 0.5, v0)) if v0 > 0 else math.nan
        lab = (labels or {}).get((alpha, k, gs)) or f"α={alpha:g}, k={k:.3g}, g×{gs:g}"
        row = {"label": lab, "alpha": alpha, "stiffness": k, "v0": v0, "gravity_scale": gs,
               "t_c": tc, "m_prime": v0 * tc, "n_runs": len(members)}
        try:
            st = fluctuation_statistics([m[0] for m in members])
        except InputError as exc:
            row["error"] = str(exc)
            rows.append(row)
            continue
        g = st["by_v0"][0] if st["by_v0"] else {}
        row.update({c: g.get(c, math.nan) for c in (
            "tau_d", "eta_std", "tail_rate", "v_intruder", "L_d", "L_d_window", "ld_over_tau",
            "v_f", "n_dense")})
        row["tau_d_over_t_c"] = row["tau_d"] / tc
        row["t_window"] = float(np.mean([q["t_window"] for q in st["runs"]]))
        signals = [force_signal(m[1]) for m in members]
        for w in windows:
            try:
                ff = ForceFluctuations(slow="savgol", window=w * tc).compute_runs(signals)
                row[f"tau_d_W{w:g}"], row[f"tail_W{w:g}"] = ff.tau_d, ff.tail_rate
            except (InputError, ValueError) as exc:
                row[f"tau_d_W{w:g}"] = row[f"tail_W{w:g}"] = math.nan
                row.setdefault("error", f"window {w:g}: {exc}")
        rows.append(row)
    table = pd.DataFrame(rows)
    return FluctuationTable(table, fluctuation_statements(table))


def _where(table: pd.DataFrame, ok: pd.Series) -> str:
    yes = table.loc[ok, "m_prime"]
    no = table.loc[~ok, "m_prime"]
    part = f"holds in {int(ok.sum())}/{len(ok)} groups"
    if len(yes):
        part += f" (M′ {yes.min():.3g}–{yes.max():.3g})"
    if len(no):
        part += f"; fails at M′ {', '.join(f'{m:.3g}' for m in sorted(no))}"
    return part


def fluctuation_statements(table: pd.DataFrame) -> list[Check]:
    """The paper's four statements on the groups of `fluctuations_vs_m_prime` (PASS when every
    group agrees; the detail says where it holds)."""
    out = []
    t = table
    if not len(t) or "tau_d" not in t:
        return [Check("fluctuations", "fluctuation statistics", False, "no group")]
    specs = (("tau_d", f"τ_d ≈ {TAU_PAPER:g} t_c (within {TAU_RANGE[0]:g}–{TAU_RANGE[1]:g} t_c)",
              "tau_d_over_t_c", TAU_RANGE),
             ("eta_tail", f"P(η) ∝ e^(−η): tail rate in {TAIL_RANGE[0]:g}–{TAIL_RANGE[1]:g}",
              "tail_rate", TAIL_RANGE),
             ("L_d", f"L_d ≈ 10 d (within {LD_RANGE[0]:g}–{LD_RANGE[1]:g} d)", "L_d", LD_RANGE))
    for name, statement, col, (lo, hi) in specs:
        v = t[col].astype(float)
        ok = (v >= lo) & (v <= hi)
        vals = ", ".join(f"{m:.3g}: {x:.3g}" for m, x in zip(t["m_prime"], v))
        out.append(Check(name, statement, bool(len(t) and ok.all()),
                         f"{_where(t, ok)}; by M′: {vals}", informational=True))
    lt = t["ld_over_tau"].astype(float)
    ok = (t["v_intruder"].astype(float) < lt) & (lt < t["v_f"].astype(float))
    vals = ", ".join(f"{m:.3g}: {vi:.3g} < {x:.3g} < {vf:.3g}" for m, vi, x, vf in
                     zip(t["m_prime"], t["v_intruder"], lt, t["v_f"]))
    out.append(Check("ld_over_tau", "intruder speed < L_d/τ_d < v_f", bool(ok.all()),
                     f"{_where(t, ok)}; by M′ (v_int < L_d/τ_d < v_f): {vals}",
                     informational=True))
    return out


def write_fluctuation_report(result: FluctuationTable, out: str | Path, title: str) -> dict:
    """``fluct-mprime.csv``, ``fluct-mprime.md`` and the figure ``fluct-mprime.png/.pdf``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t = result.table
    with atomic_path(out / "fluct-mprime.csv") as tmp:
        t.to_csv(tmp, index=False, float_format="%.6g")
    files = {"table": str(out / "fluct-mprime.csv")}
    files["figure"] = _save(result.plot(), out / "fluct-mprime")["png"]
    wcols = [f"tau_d_W{w:g}" for w in WINDOWS if f"tau_d_W{w:g}" in t]
    lines = [f"# {title}", "", "τ_d: 1/e time of the pooled autocorrelation of η = F/F_slow "
             "(F_slow: cubic over the signal); W: Savitzky-Golay F_slow of window W t_c. "
             "Times in τ_c unless marked t_c; lengths in d; speeds in d/τ_c.", "",
             "| group | v0 | M′ | t_c | runs | window | τ_d | τ_d/t_c | std η | tail rate | "
             "L_d | L_d/τ_d | v_int | v_f | " + " | ".join(f"τ_d/t_c (W={c[7:]})" for c in wcols)
             + " |", "|" + "---|" * (14 + len(wcols))]
    for _, r in t.iterrows():
        lines.append(
            f"| {r['label']} | {r['v0']:g} | {_f(r['m_prime'])} | {_f(r['t_c'])} | "
            f"{int(r['n_runs'])} | {_f(r.get('t_window', math.nan), '.0f')} | "
            f"{_f(r.get('tau_d', math.nan), '.2f')} | {_f(r.get('tau_d_over_t_c', math.nan), '.2f')} | "
            f"{_f(r.get('eta_std', math.nan), '.2f')} | {_f(r.get('tail_rate', math.nan), '.2f')} | "
            f"{_f(r.get('L_d', math.nan), '.1f')} | {_f(r.get('ld_over_tau', math.nan), '.2f')} | "
            f"{_f(r.get('v_intruder', math.nan))} | {_f(r.get('v_f', math.nan), '.2f')} | "
            + " | ".join(_f(r.get(c, math.nan) / r["t_c"], ".2f") for c in wcols) + " |")
    lines += ["", "## The paper's statements", ""] + [c.markdown() for c in result.statements]
    write_text_atomic(out / "fluct-mprime.md", "\n".join(lines) + "\n")
    files["report"] = str(out / "fluct-mprime.md")
    return files
