"""Constants, material stiffnesses, frames and trend checks of the force-propagation study."""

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
from .._util.fitting import power_law_fit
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


ALPHA = 1.4
K_N = 4000.0
#: Materials by the M' they give at v0 = 1 d/tau_c.
MATERIALS = {"hard": 0.3, "medium": 0.55, "soft": 1.0}
#: Paper: v_f ~= 5.3 d/t_c below this M', faster above.
M_SPLIT = 0.4
#: "Large force" for P: per-grain force sum above P_THRESHOLD * F_c (see module docstring).
P_THRESHOLD = 0.2
#: |exponent - (alpha-1)/(alpha+1)| allowed in the v0-exponent check.
EXPONENT_TOL = 0.1
#: "v_f ~= const d/t_c": coefficient of variation of v_f t_c/d below this for M' < M_SPLIT.
CONST_CV = 0.1
#: "grows": mean v_f t_c/d above M_SPLIT exceeds the one below by more than this many
#: standard errors of the difference.
GROWTH_SIGMAS = 2.0
#: "P rises with M'": Spearman rank correlation of P with M' above this.
RHO_MIN = 0.6
#: Runs whose mean static force sum per grain (gravity) is below this fraction of F_c form the
#: "low prestress" subset on which the checks are repeated (informational).
LOW_PRESTRESS = 0.1
#: Slowest front expected, in d per t_c (measured: >= 1.8); sets the run length.
V_SLOW = 1.4
#: Front fit starts this far below the intruder surface (d); the map stops this far above
#: the bottom wall.
R_FIT_MIN = 3.0
WALL_MARGIN = 3.0
DT_MAX = 0.02
DT_PER_TC = 50
SNAPSHOTS_PER_TC = 3
#: Time step of bed settling (the impact's dt is not needed for a static bed; settling speeds
#: are <= g/drag = 0.025 d/tau_c, where t_c >= 0.5 tau_c for the hardest material).
BED_DT = 0.02

#: Study variants by the gravity of bed and impact, as a fraction of g = pi^2/(2 k_n):
#: 'low_preload' (the paper's regime: the static contact forces well below the collision
#: force F_c; 0.05 keeps static/F_c < 0.06 for every run of the full study) and 'gravity'
#: (the default gravity, where the soft material's slow impacts meet contacts preloaded by
#: about F_c).
VARIANTS = {"low_preload": 0.05, "gravity": 1.0}
#: Time over which gravity is lowered after settling, tau_c (a few wave transit times of the
#: bed, so that the contacts unload quasi-statically).
GRAVITY_RAMP = 100.0

SIZES = {
    "tiny": {"width": 30.0, "height": 16.0, "n": 480, "materials": ("soft",),
             "speeds": (0.3, 1.0), "r_fit_max": 9.0},
    "quick": {"width": 50.0, "height": 30.0, "n": 1500, "materials": ("hard", "soft"),
              "speeds": (0.1, 0.35, 1.0), "r_fit_max": 22.0},
    "full": {"width": 100.0, "height": 60.0, "n": 6000, "materials": ("hard", "medium", "soft"),
             "speeds": (0.1, 0.2, 0.4, 0.7, 1.0), "r_fit_max": 30.0},
}


# -- checks ------------------------------------------------------------------------------------
# `Check` is the one of granimpact.studies.registry (statement, PASS/FAIL, numbers)


def _ok(table: pd.DataFrame, *cols) -> pd.DataFrame:
    t = table
    for c in cols:
        t = t[np.isfinite(t[c].astype(float))]
    return t


def check_v0_exponent(table: pd.DataFrame, alpha: float = ALPHA) -> list[Check]:
    """§3 item 17: at fixed stiffness v_f ~ v0^b with b ~= (alpha-1)/(alpha+1) (1/6).

    ``table``: one row per run with columns material, v0, v_f, m_prime. The exponent is fitted
    per material over the runs with M' < M_SPLIT (the regime of the power law; all runs if fewer
    than two speeds are there); PASS when every material with >= 2 speeds has
    |b - 1/6| < EXPONENT_TOL and b > 0.
    """
    want = front_speed_exponent(alpha)
    t = _ok(table, "v_f", "v0")
    parts, ok_all, n_mat = [], True, 0
    for mat, g in t.groupby("material", sort=False):
        low = g[g["m_prime"] < M_SPLIT]
        use = low if low["v0"].nunique() >= 2 else g
        if use["v0"].nunique() < 2:
            parts.append(f"{mat}: fewer than two speeds")
            continue
        b, se = power_law_fit(use["v0"], use["v_f"])
        b_all, _ = power_law_fit(g["v0"], g["v_f"]) if g["v0"].nunique() >= 2 else (math.nan, 0)
        n_mat += 1
        good = bool(b > 0 and abs(b - want) < EXPONENT_TOL)
        ok_all &= good
        rng = f"v0 {use['v0'].min():g}-{use['v0'].max():g}"
        parts.append(f"{mat}: b = {b:.3f}" + (f" ± {se:.3f}" if np.isfinite(se) else "")
                     + f" ({rng}{', M′ < %g' % M_SPLIT if use is low else ', all M′'}; all speeds "
                     f"{b_all:.3f})")
    return [Check(
        "v0_exponent",
        f"at fixed stiffness v_f rises weakly with v0, v_f ~ v0^b with b ≈ (α−1)/(α+1) = "
        f"{want:.3f} (|b − {want:.3f}| < {EXPONENT_TOL:g})",
        bool(n_mat and ok_all), "; ".join(parts) or "no runs")]


def convention_table(const_a: float, alpha: float = ALPHA) -> dict:
    """v_f t_c/d in every C(alpha) convention, from its value in convention 'a'
    (t_c scales with C, so the constant scales with C_x/C_a)."""
    ca = C(alpha, "a")
    return {cv: const_a * C(alpha, cv) / ca for cv in CONVENTIONS}


def check_low_m_constant(table: pd.DataFrame, alpha: float = ALPHA) -> list[Check]:
    """§1.5 / Fig. M-prime-scaling: v_f ~= const d/t_c for M' < 0.4. ``table`` columns:
    m_prime, vf_tc (v_f t_c/d in convention 'a'). PASS when the coefficient of variation of
    vf_tc over those runs is below CONST_CV (>= 3 runs). The constant is reported in all
    conventions; the paper's 5.3 belongs to an unknown one (informational check)."""
    t = _ok(table, "vf_tc", "m_prime")
    low = t[t["m_prime"] < M_SPLIT]
    if len(low) < 3:
        return [Check("low_m_constant", f"v_f ≈ const · d/t_c for M′ < {M_SPLIT:g}", False,
                      f"only {len(low)} runs with M′ < {M_SPLIT:g} (need 3)")]
    r = low["vf_tc"].to_numpy(float)
    mean, std = float(r.mean()), float(r.std(ddof=1))
    cv = std / mean
    dtc = (1.0 / low["t_c"]).to_numpy(float) if "t_c" in low else np.array([math.nan])
    conv = convention_table(mean, alpha)
    conv_s = ", ".join(f"'{k}': {v:.2f}" for k, v in conv.items())
    best = min(conv, key=lambda k: abs(conv[k] - FRONT_PREFACTOR))
    out = [Check(
        "low_m_constant",
        f"v_f ≈ const · d/t_c for M′ < {M_SPLIT:g} (coefficient of variation of v_f t_c/d < "
        f"{CONST_CV:g})",
        bool(cv < CONST_CV),
        f"v_f t_c/d = {mean:.3f} ± {std:.3f} (CV {cv:.3f}) over {len(low)} runs, M′ "
        f"{low['m_prime'].min():.3f}-{low['m_prime'].max():.3f}, while d/t_c spans "
        f"{np.nanmin(dtc):.2f}-{np.nanmax(dtc):.2f} d/τ_c")]
    out.append(Check(
        "low_m_constant_value",
        f"the constant against the paper's {FRONT_PREFACTOR:g} (its C(α) convention is unknown; "
        f"t_c here is convention 'a')",
        bool(abs(conv[best] - FRONT_PREFACTOR) / FRONT_PREFACTOR < 0.25),
        f"const by convention: {conv_s}; closest to {FRONT_PREFACTOR:g}: '{best}' "
        f"({100 * (conv[best] / FRONT_PREFACTOR - 1):+.0f} %)", informational=True))
    return out


def _mean_se(g: pd.DataFrame) -> tuple[float, float]:
    """Mean of vf_tc and its standard error: fit errors, plus the scatter when n >= 2."""
    r = g["vf_tc"].to_numpy(float)
    e = g["vf_tc_err"].to_numpy(float) if "vf_tc_err" in g else np.zeros(0)
    e = e[np.isfinite(e)]
    fit_var = float(np.mean(e**2)) / r.size if e.size else 0.0
    scatter_var = float(r.var(ddof=1)) / r.size if r.size > 1 else 0.0
    return float(r.mean()), math.sqrt(fit_var + scatter_var)


def check_high_m_faster(table: pd.DataFrame, within: bool = True) -> list[Check]:
    """Fig. M-prime-scaling: v_f/(d/t_c) grows for M' > 0.4. ``table`` columns material, m_prime,
    vf_tc, optionally vf_tc_err.

    The comparison is made inside each material that has runs on both sides of M' = 0.4
    (mean vf_tc above minus mean below), so that an offset between materials at the same M'
    (e.g. from a different gravitational prestress) is not read as growth; the differences of
    the materials are averaged with inverse-variance weights. PASS when the average difference
    is positive and larger than GROWTH_SIGMAS standard errors. Without any such material the
    check fails (the across-material difference is reported for information).
    ``within=False`` compares all runs below with all runs above instead (for a subset in which
    the materials are otherwise alike, e.g. `LOW_PRESTRESS`).
    """
    t = _ok(table, "vf_tc", "m_prime")
    name, stmt = "high_m_faster", (f"v_f/(d/t_c) grows for M′ > {M_SPLIT:g}: inside each "
                                   f"material, the mean above exceeds the mean below by > "
                                   f"{GROWTH_SIGMAS:g} standard errors")
    low_all, high_all = t[t["m_prime"] < M_SPLIT], t[t["m_prime"] >= M_SPLIT]
    across = ""
    if len(low_all) and len(high_all):
        ml, sl = _mean_se(low_all)
        mh, sh = _mean_se(high_all)
        across = (f"; across all materials: below {ml:.3f} ± {sl:.3f}, above {mh:.3f} ± {sh:.3f} "
                  f"({100 * (mh / ml - 1):+.1f} %)")
        if not within:
            d, se = mh - ml, math.hypot(sl, sh)
            return [Check(name, f"v_f/(d/t_c) grows for M′ > {M_SPLIT:g}: the mean above exceeds "
                          f"the mean below by > {GROWTH_SIGMAS:g} standard errors",
                          bool(d > 0 and d > GROWTH_SIGMAS * se),
                          f"below {ml:.3f} ± {sl:.3f} ({len(low_all)} runs), above {mh:.3f} ± "
                          f"{sh:.3f} ({len(high_all)} runs): {d:+.3f} ± {se:.3f} "
                          f"({d / se if se > 0 else math.inf:.1f} σ, {100 * d / ml:+.1f} %)")]
    elif not within:
        return [Check(name, f"v_f/(d/t_c) grows for M′ > {M_SPLIT:g}", False,
                      f"runs below / above M′ = {M_SPLIT:g}: {len(low_all)} / {len(high_all)}")]
    diffs, parts = [], []
    mats = t["material"] if "material" in t else pd.Series(["all"] * len(t), index=t.index)
    for mat, g in t.groupby(mats, sort=False):
        lo, hi = g[g["m_prime"] < M_SPLIT], g[g["m_prime"] >= M_SPLIT]
        if not len(lo) or not len(hi):
            continue
        ml, sl = _mean_se(lo)
        mh, sh = _mean_se(hi)
        d, se = mh - ml, math.hypot(sl, sh)
        diffs.append((d, se))
        parts.append(f"{mat}: below {ml:.3f} ± {sl:.3f} ({len(lo)} runs), above {mh:.3f} ± "
                     f"{sh:.3f} ({len(hi)} runs), difference {d:+.3f} ± {se:.3f}")
    if not diffs:
        return [Check(name, stmt, False,
                      f"no material has runs on both sides of M′ = {M_SPLIT:g}{across}")]
    w = np.array([1.0 / max(se, 1e-12) ** 2 for _, se in diffs])
    dm = float(np.sum(w * np.array([d for d, _ in diffs])) / w.sum())
    dse = float(1.0 / math.sqrt(w.sum()))
    return [Check(name, stmt, bool(dm > 0 and dm > GROWTH_SIGMAS * dse),
                  "; ".join(parts) + f"; weighted mean difference {dm:+.3f} ± {dse:.3f} "
                  f"({dm / dse if dse > 0 else math.inf:.1f} σ){across}")]


def _spearman(x, y) -> float:
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.size < 3:
        return math.nan
    rx = pd.Series(x).rank().to_numpy()
    ry = pd.Series(y).rank().to_numpy()
    if np.std(rx) == 0 or np.std(ry) == 0:
        return math.nan
    return float(np.corrcoef(rx, ry)[0, 1])


def check_p_rises(table: pd.DataFrame, column: str = "P") -> list[Check]:
    """Fig. M-prime-scaling (b), §3 item 18: P rises with M'. ``table`` columns m_prime and
    ``column``. PASS when the Spearman rank correlation exceeds RHO_MIN (>= 3 runs) and P at the
    largest M' exceeds P at the smallest."""
    name = "P_rises" if column == "P" else f"{column}_rises"
    t = _ok(table, column, "m_prime").sort_values("m_prime")
    if len(t) < 3:
        return [Check(name, f"P ({column}) rises with M′", False,
                      f"only {len(t)} runs with {column} (need 3)", informational=(column != "P"))]
    rho = _spearman(t["m_prime"], t[column])
    p, m = t[column].to_numpy(float), t["m_prime"].to_numpy(float)
    pairs = ", ".join(f"{a:.3f}: {b:.2f}" for a, b in zip(m, p))
    return [Check(
        name,
        f"P ({column}) rises with M′: Spearman ρ(P, M′) > {RHO_MIN:g} and P(largest M′) > "
        f"P(smallest M′)",
        bool(rho > RHO_MIN and p[-1] > p[0]),
        f"ρ = {rho:.2f}; P by M′: {pairs}", informational=(column != "P"))]


def check_tc_long(table: pd.DataFrame) -> list[Check]:
    """§3 item 19: t_c >> d/v_b (informational; follows from the contact law)."""
    t = _ok(table, "t_c", "v_b")
    if not len(t):
        return []
    x = (t["t_c"] * t["v_b"]).to_numpy(float)
    return [Check("tc_long", "t_c ≫ d/v_b", bool(x.min() > 3),
                  f"t_c v_b/d = {x.min():.1f}-{x.max():.1f}", informational=True)]


def check_material_collapse(table: pd.DataFrame) -> list[Check]:
    """Informational: for M' < 0.4 the materials give the same v_f t_c/d (their means within
    CONST_CV of each other), i.e. v_f/(d/t_c) is a function of M' alone. The per-material
    gravitational prestress (mean static force sum of a grain over F_c) is reported beside it:
    with k_n fixed, softer materials and slower impacts are more precompressed by gravity."""
    t = _ok(table, "vf_tc", "m_prime")
    t = t[t["m_prime"] < M_SPLIT]
    if "material" not in t or t["material"].nunique() < 2:
        return []
    parts, means = [], []
    for mat, g in t.groupby("material", sort=False):
        m = float(g["vf_tc"].mean())
        means.append(m)
        pre = (f", static/F_c {g['static_over_F_c'].min():.3f}-{g['static_over_F_c'].max():.3f}"
               if "static_over_F_c" in g else "")
        parts.append(f"{mat}: {m:.3f} ({len(g)} runs, M′ {g['m_prime'].min():.3f}-"
                     f"{g['m_prime'].max():.3f}{pre})")
    spread = (max(means) - min(means)) / float(np.mean(means))
    return [Check("material_collapse",
                  f"for M′ < {M_SPLIT:g} the materials give the same v_f t_c/d (spread of the "
                  f"material means < {CONST_CV:g})", bool(spread < CONST_CV),
                  "; ".join(parts) + f"; spread {100 * spread:.1f} %", informational=True)]


def check_preload(table: pd.DataFrame, bound: float = LOW_PRESTRESS) -> list[Check]:
    """The paper's regime: every run's preload ratio (mean static force sum of a grain over
    F_c) below ``bound``."""
    pre = table["preload_ratio"].astype(float) if "preload_ratio" in table else \
        table["static_over_F_c"].astype(float)
    worst = table.loc[pre.idxmax()] if len(pre) else None
    return [Check("preload", f"every run has preload ratio static/F_c < {bound:g} (contacts "
                  "loaded by the impact, not by gravity)", bool(len(pre) and pre.max() < bound),
                  f"{len(pre)} runs, static/F_c {pre.min():.3g} – {pre.max():.3g}"
                  + (f" (largest: {worst.get('run_id', '?')})" if worst is not None else ""))]


def check_resolution(table: pd.DataFrame, sigmas: float = 3.0) -> list[Check]:
    """Is the M' effect (v_f t_c/d above M' = 0.4 over below, inside a material) resolved at
    ``sigmas`` standard errors, and how many samples (beds x drop positions) per material and
    speed would resolve it?

    s = pooled relative scatter of v_f t_c/d among the samples of one (material, v0); with m
    samples per speed and n_lo / n_hi speeds below / above, the standard error of the relative
    difference is s sqrt((1/n_lo + 1/n_hi)/m), so m_needed = sigmas^2 s^2 (1/n_lo + 1/n_hi)/D^2
    for the measured relative difference D (informational)."""
    t = _ok(table, "vf_tc", "m_prime")
    parts, ok_all, n_mat = [], True, 0
    for mat, g in t.groupby("material", sort=False):
        dev = []
        for _, gv in g.groupby("v0"):
            r = gv["vf_tc"].to_numpy(float)
            if r.size > 1:
                dev.extend(r / r.mean() - 1.0)
        m = float(g.groupby("v0").size().mean())
        lo, hi = g[g["m_prime"] < M_SPLIT], g[g["m_prime"] >= M_SPLIT]
        if not len(lo) or not len(hi):
            parts.append(f"{mat}: no runs on both sides of M′ = {M_SPLIT:g} (not counted)")
            continue
        if not dev:
            parts.append(f"{mat}: one sample per speed, no scatter to measure")
            ok_all = False
            continue
        n_mat += 1
        dof = len(dev) - g.groupby("v0").ngroups
        s_rel = float(math.sqrt(np.sum(np.square(dev)) / max(dof, 1)))
        n_lo, n_hi = lo["v0"].nunique(), hi["v0"].nunique()
        d_rel = float(hi["vf_tc"].mean() / lo["vf_tc"].mean() - 1.0)
        se = s_rel * math.sqrt((1 / n_lo + 1 / n_hi) / m)
        need = sigmas**2 * s_rel**2 * (1 / n_lo + 1 / n_hi) / d_rel**2 if d_rel else math.inf
        good = bool(abs(d_rel) > sigmas * se)
        ok_all &= good
        parts.append(f"{mat}: scatter {100 * s_rel:.1f} % per sample, {m:.0f} samples per speed, "
                     f"D = {100 * d_rel:+.1f} % ± {100 * se:.1f} % ({abs(d_rel) / se:.1f} σ); "
                     f"{math.ceil(need)} samples per speed would give {sigmas:g} σ")
    return [Check("resolution", f"the M′ effect inside each material is resolved at "
                  f"{sigmas:g} standard errors", bool(n_mat and ok_all),
                  "; ".join(parts) or "no runs", informational=True)]


def propagation_checks(table: pd.DataFrame, alpha: float = ALPHA,
                       preload_bound: bool = False) -> list[Check]:
    """All trend checks of the study on its run table; then, as informational checks named
    ``*@low_prestress``, the same on the runs with static/F_c < `LOW_PRESTRESS` (where gravity
    hardly precompresses the contacts, as in the paper's fast impacts). ``preload_bound``:
    also require every run below that bound (`check_preload`; the low-preload variant)."""
    out = check_preload(table) if preload_bound else []
    out += check_v0_exponent(table, alpha)
    out += check_low_m_constant(table, alpha)
    out += check_material_collapse(table)
    out += check_high_m_faster(table)
    out += check_resolution(table)
    out += check_p_rises(table, "P")
    if "P_bed" in table:
        out += check_p_rises(table, "P_bed")
    out += check_tc_long(table)
    if "static_over_F_c" in table and not preload_bound:
        sub = table[table["static_over_F_c"].astype(float) < LOW_PRESTRESS]
        extra = (check_v0_exponent(sub, alpha) + check_low_m_constant(sub, alpha)[:1]
                 + check_high_m_faster(sub, within=False) + check_p_rises(sub, "P"))
        for c in extra:
            c.name += "@low_prestress"
            c.statement = f"[{len(sub)} runs with static/F_c < {LOW_PRESTRESS:g}] " + c.statement
            c.informational = True
        out += extra
    return out


def material_stiffness(name_or_mprime) -> float:
    """DEM stiffness of a material of `MATERIALS` (or of a given M' at v0 = 1)."""
    mp = MATERIALS[name_or_mprime] if isinstance(name_or_mprime, str) else float(name_or_mprime)
    return float(stiffness_for_m_prime(mp, 1.0, ALPHA))


def run_frames(run, quantity: str = "force"):
    """Frames of a run with strictly increasing times (snapshots taken before first contact all
    carry t = 0; the first of them is kept as the baseline)."""
    from ..analysis.spacetime import frames_from_run

    frames = frames_from_run(run, quantity)
    keep = [frames[0]]
    for f in frames[1:]:
        if f.t > keep[-1].t:
            keep.append(f)
    return keep


