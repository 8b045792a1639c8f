"""The force-propagation study (issue 6): alpha = 1.4 impacts spanning M' from ~0.04 to 1.

The seed paper (section "Impacts at higher speed"; docs/theory.md §1.5 and section 3 items
16-20) measures the speed v_f of the force front below the intruder and the participation ratio
P for three photoelastic materials and a range of impact speeds, and finds

* v_f rises weakly with v0 at fixed material, v_f ~ v0^((alpha-1)/(alpha+1)) = v0^(1/6);
  v_f/v_b against v0/v_b collapses the materials (Fig. "spacetime-plots");
* v_f ~= 5.3 d/t_c for M' = v0 t_c/d < 0.4, faster above; P rises with M' (Fig.
  "M-prime-scaling");
* chain-like propagation at low M', a dense front at high M' (Fig. "vary-M").

Here the same is done with the DEM: a power-law contact f = k x^alpha, alpha = 1.4, with the
scale-free damping of ``dem/contact.py`` (restitution e at every speed). A "material" is a
stiffness k (``contact.stiffness``, m d^(1-alpha)/tau_c^2); k_n stays 4000, so the time unit
tau_c and gravity g = pi^2/(2 k_n) are the same for all materials. Each material gets its own
settled bed (the bed cache key includes the contact). The stiffnesses are chosen by the M' they
give at v0 = 1 d/tau_c (`MATERIALS`), with ``stiffness_for_m_prime``.

Per run (`plan`, `run_propagation`):

* t_c = ``collision_time(k, alpha, 1/2, v0)`` (convention 'a' of docs/theory.md §1.5: two mean grains at
  relative speed v0), M' = v0 t_c / d, v_b = sqrt(pi k/4) d/tau_c;
* time step dt = min(0.02, t_c/50); snapshots every t_c/3; the run lasts until a front moving at
  `V_SLOW` d per t_c (slower than any measured) has crossed the fitted range;
* the intruder (D_i = 10 d, mass 100 m) starts touching the surface (gap 0) at x = L/2.

Analysis of a run (`analyse_run`):

* v_f: space-time map (``analysis.spacetime.SpaceTime``) of the per-grain contact-force sum in
  the paper's slice of width pi/8 straight below the intruder, in the lab frame
  (``origin='fixed'``: distance below the intruder's surface at first contact), Gaussian kernel
  1 d, bins 0.5 d; arrival = first crossing of half the bin's amplitude; straight-line fit over
  r in [`R_FIT_MIN`, r_hi], r_hi = the study's fit limit or 3 d above the bottom wall. The
  lab frame is the frame of the grains ahead of the front. The co-moving estimate (map in the
  intruder frame plus the mean intruder speed over the fit window, as ``granimpact analyze
  spacetime`` reports ``v_f_lab``) is kept as ``v_f_comoving``.
* P: ``analysis.network.Participation`` over the lower half plane between the intruder and the
  measured front, with "large force" meaning that a grain's force sum rose above its static
  value (gravity load at first contact) by more than `P_THRESHOLD` x F_c,
  F_c = k x_m^alpha the peak force of a binary grain collision at v0 (x_m =
  ``max_overlap(k, alpha, 1/2, v0)``). F_c is the force scale of a chain carrying the impact
  (a grain inside a 1-D chain struck at v0 carries about 1.6 F_c), and because it scales like
  the dynamics, P depends on M' and not on the units. The paper does not define "large";
  ``P_bed`` (threshold 2 x the mean force over the whole bed in the same frame, the analysis
  module's default) is reported too. P is pooled over the frames (sum of strong grains / sum of
  region grains).

Trend checks (`check_*`, PASS/FAIL with their numbers, all on the run table so that they can be
tested on synthetic tables): the v0 exponent at fixed stiffness, v_f/(d/t_c) constant for
M' < 0.4 (its value in every C(alpha) convention, against the paper's 5.3), v_f/(d/t_c) larger
for M' > 0.4, P rising with M'.

`fluctuation_statistics(runs)` computes, for any list of run files (e.g. the ``speeds`` study's),
the decay time tau_d of the force fluctuations eta = F/F_slow, the PDF of eta with its
exponential fit, and, for runs with dense snapshots, L_d and v_f from the space-time maps; it
checks docs/theory.md §3 item 20 (L_d/tau_d between the intruder speed and v_f).

Sizes (``size``): 'tiny' (480 grains, one material, two speeds: for tests), 'quick' (1500 grains
in a 50 d box, two materials x three speeds) and 'full' (6000 grains in 100 x 60 d, the paper's
DEM box, three materials x five speeds).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from .config import ImpactConfig
from .errors import InputError
from .fileio import atomic_path, write_text_atomic
from .models.propagation import (C, CONVENTIONS, FRONT_PREFACTOR, collision_time,
                                 front_speed_exponent, max_overlap, stiffness_for_m_prime,
                                 v_b_dem)
from .reproduce import Check
from .sweep import apply_params

ALPHA = 1.4
K_N = 4000.0
#: Materials by the M' they give at v0 = 1 d/tau_c (docs/theory.md §1.5: the paper's three materials
#: had M' ~ 0.1 / 0.3 / 0.6 at 5 m/s).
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

SIZES = {
    "tiny": {"width": 30.0, "height": 16.0, "n": 480, "materials": ("soft",),
             "speeds": (0.3, 1.0), "r_fit_max": 9.0},
    "quick": {"width": 50.0, "height": 30.0, "n": 1500, "materials": ("hard", "soft"),
              "speeds": (0.1, 0.35, 1.0), "r_fit_max": 22.0},
    "full": {"width": 100.0, "height": 60.0, "n": 6000, "materials": ("hard", "medium", "soft"),
             "speeds": (0.1, 0.2, 0.4, 0.7, 1.0), "r_fit_max": 30.0},
}


# -- checks ------------------------------------------------------------------------------------
# `Check` is the one of granimpact.reproduce (statement, PASS/FAIL, numbers)


def _ok(table: pd.DataFrame, *cols) -> pd.DataFrame:
    t = table
    for c in cols:
        t = t[np.isfinite(t[c].astype(float))]
    return t


def _loglog_fit(x, y):
    """Least-squares ln y = a + b ln x: (b, se_b)."""
    lx, ly = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    if lx.size < 2 or np.ptp(lx) == 0:
        return math.nan, math.nan
    A = np.column_stack([np.ones_like(lx), lx])
    coef, *_ = np.linalg.lstsq(A, ly, rcond=None)
    if lx.size > 2:
        res = ly - A @ coef
        s2 = float(res @ res) / (lx.size - 2)
        se = math.sqrt(s2 / float(np.sum((lx - lx.mean()) ** 2)))
    else:
        se = math.nan
    return float(coef[1]), se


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
        b, se = _loglog_fit(use["v0"], use["v_f"])
        b_all, _ = _loglog_fit(g["v0"], g["v_f"]) if g["v0"].nunique() >= 2 else (math.nan, 0)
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
    return [Check("tc_long", "t_c ≫ d/v_b (docs/theory.md §3 item 19)", bool(x.min() > 3),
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


def propagation_checks(table: pd.DataFrame, alpha: float = ALPHA) -> list[Check]:
    """All trend checks of the study on its run table; then, as informational checks named
    ``*@low_prestress``, the same on the runs with static/F_c < `LOW_PRESTRESS` (where gravity
    hardly precompresses the contacts, as in the paper's fast impacts)."""
    out = check_v0_exponent(table, alpha)
    out += check_low_m_constant(table, alpha)
    out += check_material_collapse(table)
    out += check_high_m_faster(table)
    out += check_p_rises(table, "P")
    if "P_bed" in table:
        out += check_p_rises(table, "P_bed")
    out += check_tc_long(table)
    if "static_over_F_c" in table:
        sub = table[table["static_over_F_c"].astype(float) < LOW_PRESTRESS]
        extra = (check_v0_exponent(sub, alpha) + check_low_m_constant(sub, alpha)[:1]
                 + check_high_m_faster(sub, within=False) + check_p_rises(sub, "P"))
        for c in extra:
            c.name += "@low_prestress"
            c.statement = f"[{len(sub)} runs with static/F_c < {LOW_PRESTRESS:g}] " + c.statement
            c.informational = True
        out += extra
    return out


# -- plan ----------------------------------------------------------------------------------------
@dataclass
class PlannedRun:
    """One impact of the study and its theory numbers (DEM units)."""

    run_id: str
    material: str
    seed: int
    stiffness: float
    v0: float
    t_c: float
    m_prime: float
    v_b: float
    config: ImpactConfig
    bed_config: ImpactConfig
    r_fit_max: float
    extra: dict = field(default_factory=dict)


def _size(size: str | None, quick: bool) -> str:
    size = size or ("quick" if quick else "full")
    if size not in SIZES:
        raise InputError(f"size must be one of {sorted(SIZES)}, got {size!r}")
    return size


def material_stiffness(name_or_mprime) -> float:
    """DEM stiffness of a material of `MATERIALS` (or of a given M' at v0 = 1)."""
    mp = MATERIALS[name_or_mprime] if isinstance(name_or_mprime, str) else float(name_or_mprime)
    return float(stiffness_for_m_prime(mp, 1.0, ALPHA))


def plan(size: str = "quick", seeds: int = 1, materials: Sequence[str] | None = None,
         speeds: Sequence[float] | None = None) -> list[PlannedRun]:
    """The runs of the study at ``size`` ('tiny', 'quick' or 'full'), ``seeds`` beds per
    material (bed.seed = 0 .. seeds-1)."""
    size = _size(size, False)
    if int(seeds) < 1:
        raise InputError(f"seeds must be >= 1, got {seeds}")
    sz = SIZES[size]
    materials = tuple(materials) if materials is not None else sz["materials"]
    speeds = tuple(speeds) if speeds is not None else sz["speeds"]
    for m in materials:
        if m not in MATERIALS:
            raise InputError(f"unknown material {m!r}; known: {sorted(MATERIALS)}")
    runs = []
    for mat in materials:
        k = material_stiffness(mat)
        for seed in range(int(seeds)):
            base = {"bed.width": sz["width"], "bed.height": sz["height"], "bed.n": sz["n"],
                    "bed.seed": seed, "bed.polydispersity": 0.2,
                    "contact.alpha": ALPHA, "contact.stiffness": k, "contact.k_n": K_N,
                    "contact.grain.e": 0.5, "contact.grain.mu": 0.5,
                    "contact.grain.kt_ratio": 0.0, "intruder.diameter": 10.0,
                    "intruder.x": 0.5, "intruder.gap": 0.0, "run.dt": BED_DT}
            bed_cfg = apply_params(ImpactConfig(), base)
            for v0 in speeds:
                tc = float(collision_time(k, ALPHA, 0.5, v0))
                dt = min(DT_MAX, tc / DT_PER_TC)
                t_max = (sz["r_fit_max"] + WALL_MARGIN + 1.0) / V_SLOW * tc
                cfg = apply_params(bed_cfg, {
                    "intruder.v0": float(v0), "run.dt": dt, "run.t_max": t_max,
                    "run.snapshot_every": tc / SNAPSHOTS_PER_TC, "run.checkpoint_every": 1e9,
                    "run.record_every": 1})
                rid = f"{mat}_s{seed}_v0={v0:g}"
                runs.append(PlannedRun(rid, mat, seed, k, float(v0), tc, float(v0) * tc,
                                       float(v_b_dem(k)), cfg, bed_cfg, sz["r_fit_max"]))
    return runs


# -- analysis of one run ------------------------------------------------------------------------
def run_frames(run, quantity: str = "force"):
    """Frames of a run with strictly increasing times (snapshots taken before first contact all
    carry t = 0; the first of them is kept as the baseline)."""
    from .analysis.spacetime import frames_from_run

    frames = frames_from_run(run, quantity)
    keep = [frames[0]]
    for f in frames[1:]:
        if f.t > keep[-1].t:
            keep.append(f)
    return keep


def dynamic_frames(frames):
    """The same frames with each grain's value minus its value in the first frame (the static
    gravity load before impact): the force the impact added. Grains keep their order in every
    snapshot, so the subtraction is per grain."""
    from .analysis.spacetime import Frame

    base = frames[0].value
    return [Frame(f.t, f.pos, f.value - base, f.intruder_pos, f.intruder_radius, f.width)
            for f in frames]


def collision_force(k: float, alpha: float, v0: float) -> float:
    """F_c = k x_m^alpha: the peak force of an undamped collision of two mean grains at v0."""
    return float(k * max_overlap(k, alpha, 0.5, v0) ** alpha)


def analyse_run(path, r_fit_max: float | None = None, p_threshold: float = P_THRESHOLD,
                front_threshold: float = 0.5, kernel_width: float = 1.0) -> dict:
    """v_f (lab frame), its co-moving estimate, P, P_bed, L_d and the theory numbers of a run
    file with dense snapshots (see the module docstring). Units: d, tau_c."""
    from .analysis.network import Participation
    from .analysis.spacetime import SpaceTime
    from .dem.runfile import load_run

    run = load_run(path)
    c = run.config
    k, alpha, v0 = float(c["contact"]["stiffness"]), float(c["contact"]["alpha"]), float(c["intruder"]["v0"])
    tc = float(collision_time(k, alpha, 0.5, v0))
    fc = collision_force(k, alpha, v0)
    frames = run_frames(run)
    f0 = frames[0]
    y_bottom0 = float(f0.intruder_pos[1] - f0.intruder_radius)
    depth = y_bottom0 - 0.5 * float(c["bed"]["wall_diameter"])
    r_max = depth - WALL_MARGIN
    r_hi = min(r_max, r_fit_max) if r_fit_max is not None else r_max
    row = {"file": str(path), "v0": v0, "stiffness": k, "alpha": alpha, "t_c": tc,
           "m_prime": v0 * tc, "v_b": float(v_b_dem(k)), "d_over_t_c": 1.0 / tc, "F_c": fc,
           "n_frames": len(frames), "frame_dt": float(np.median(np.diff([f.t for f in frames]))),
           "t_last": frames[-1].t, "r_fit": f"{R_FIT_MIN:g}-{r_hi:.1f}",
           "grains": int(run.summary.get("grains", 0)), "steps": int(run.summary.get("steps", 0)),
           "dt": float(c["run"]["dt"]), "wall_s": float(run.summary.get("wall_s", math.nan)),
           "seed": int(c["bed"]["seed"]), "z_max": float(run.summary.get("z_max", math.nan))}
    nan = {"v_f": math.nan, "v_f_err": math.nan, "n_fit": 0, "t0": math.nan}
    try:
        st = SpaceTime(slice_width=math.pi / 8, r_max=r_max, dr=0.5, kernel_width=kernel_width,
                       origin="fixed").compute(frames)
        fr = st.front(threshold=front_threshold, r_range=(R_FIT_MIN, r_hi))
        row.update({"v_f": fr.v_f, "v_f_err": fr.v_f_err, "n_fit": fr.n_fit, "t0": fr.t0})
    except InputError as exc:
        row.update(nan)
        row["error"] = f"front: {exc}"
        fr = None
    row["vf_tc"] = row["v_f"] * tc
    row["vf_tc_err"] = row["v_f_err"] * tc
    row["v_f_over_v_b"] = row["v_f"] / row["v_b"]
    row["v0_over_v_b"] = v0 / row["v_b"]
    try:
        stc = SpaceTime(slice_width=math.pi / 8, r_max=r_hi, dr=0.5, kernel_width=kernel_width,
                        origin="intruder").compute(frames)
        frc = stc.front(threshold=front_threshold, r_range=(R_FIT_MIN, r_hi))
        t_fit = (frc.t0 + R_FIT_MIN / frc.v_f, frc.t0 + r_hi / frc.v_f)
        u = stc.intruder_speed(t_fit)
        row["v_f_comoving"] = frc.v_f + u
        row["intruder_speed_fit"] = u
        dec = stc.decay(r_range=(R_FIT_MIN, r_hi))
        row["L_d"], row["L_d_err"] = dec.L_d, dec.L_d_err
    except InputError as exc:
        row.update({"v_f_comoving": math.nan, "intruder_speed_fit": math.nan,
                    "L_d": math.nan, "L_d_err": math.nan})
        row.setdefault("error", f"co-moving map: {exc}")
    # gravity prestress: the static force sum of a grain, over the bed, against F_c
    row["static_over_F_c"] = float(np.mean(f0.value)) / fc
    if fr is not None:
        ts = np.array([f.t for f in frames])
        disp = np.array([y_bottom0 - (f.intruder_pos[1] - f.intruder_radius) for f in frames])
        r_front = np.minimum(fr.front_distance(ts), r_hi) - disp  # in the intruder frame
        dyn = dynamic_frames(frames)
        for key, thr, ref, fr_ in (("P", p_threshold, fc, dyn), ("P_bed", 2.0, "bed", frames)):
            pa = Participation(threshold=thr, reference=ref, r_max=r_hi).compute(fr_, r_front)
            row[key] = pa.P_pooled
            row[f"{key}_mean"] = pa.P_mean
    else:
        row.update({"P": math.nan, "P_mean": math.nan, "P_bed": math.nan, "P_bed_mean": math.nan})
    return row


# -- the study -----------------------------------------------------------------------------------
def _same_config(path: Path, cfg: ImpactConfig) -> bool:
    """True when ``path`` is a finished run file of exactly ``cfg``."""
    if not path.exists():
        return False
    try:
        from .dem.runfile import load_run

        stored = load_run(path).config
    except (InputError, OSError, KeyError, ValueError):
        return False
    return json.dumps(stored, sort_keys=True) == json.dumps(json.loads(cfg.model_dump_json()),
                                                             sort_keys=True)


def run_propagation(out: Path, quick: bool = False, seeds: int | None = None,
                    threads: int | None = None,
                    cache_dir=None, progress: Callable[[int, int, str], None] | None = None,
                    size: str | None = None, keep_runs: bool = True) -> dict:
    """Run (or resume) the propagation study and write its figures, table and report.

    Parameters
    ----------
    out : folder for the outputs: ``propagation.csv`` (one row per run), ``report.md``,
        ``summary.json``, figures ``propagation-mprime``, ``propagation-scaling``,
        ``propagation-spacetime``, ``propagation-snapshots`` (``.png`` and ``.pdf``), and the run
        files in ``runs/`` (reused when their config matches, so a second call only analyses).
    quick : the 'quick' size (1500 grains, 2 materials x 3 speeds, ~2 min) instead of 'full'
        (6000 grains, 3 materials x 5 speeds).
    seeds : beds per material (bed seeds 0 .. seeds-1); every bed gets every speed. None: 2 for
        'full' (the bed-to-bed scatter of v_f, ~5 %, exceeds the fit errors), 1 otherwise.
    threads : numba threads (None: the config's, 0 = all cores).
    cache_dir : settled-bed cache (None: ``$GRANIMPACT_CACHE`` or ~/.cache/granimpact/beds).
    progress : called as ``progress(done, total, label)`` after each bed and run.
    size : 'tiny' | 'quick' | 'full'; overrides ``quick`` ('tiny' is for tests).
    keep_runs : False deletes the run files after the analysis, except the three shown in the
        space-time and snapshot figures.

    Returns a summary dict: size, out, files, runs (the table as records), checks, all_passed,
    constants (v_f t_c/d below M' = 0.4 in every convention), wall_s.
    """
    from .dem.bed import prepare_bed
    from .dem.impact import run_impact

    t_start = time.perf_counter()
    size = _size(size, quick)
    seeds = (2 if size == "full" else 1) if seeds is None else int(seeds)
    out = Path(out)
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    planned = plan(size, seeds)
    beds: dict[str, object] = {}
    info_path = runs_dir / "beds.json"
    try:
        bed_info = json.loads(info_path.read_text()) if info_path.exists() else {}
    except ValueError:
        bed_info = {}
    total = len(planned) + len({p.bed_config.bed_key() for p in planned})
    done = 0
    rows = []
    bed_wall = 0.0
    for p in planned:
        path = runs_dir / f"{p.run_id}.h5"
        if not _same_config(path, p.config):
            key = p.bed_config.bed_key()
            if key not in beds:
                t0 = time.perf_counter()
                beds[key] = prepare_bed(p.bed_config, cache_dir=cache_dir,
                                        threads=threads if threads is not None else 0)
                bed_wall += time.perf_counter() - t0
                st = beds[key].stats
                bed_info[f"{p.material}_s{p.seed}"] = {
                    "material": p.material, "seed": p.seed, "stiffness": p.stiffness,
                    "key": key, **{k: st.get(k) for k in ("packing_fraction", "coordination",
                                                          "surface_height", "rattler_fraction",
                                                          "settle_wall_s")}}
                write_text_atomic(info_path, json.dumps(bed_info, indent=1))
                done += 1
                if progress:
                    progress(done, total, f"bed {p.material} seed {p.seed}")
            run_impact(p.config, out=path, bed=beds[key], threads=threads, csv=False)
        row = analyse_run(path, r_fit_max=p.r_fit_max)
        row.update({"run_id": p.run_id, "material": p.material, "file": str(path.relative_to(out))})
        rows.append(row)
        done += 1
        if progress:
            progress(done, total, p.run_id)
    first = ["run_id", "material", "seed", "stiffness", "v0", "t_c", "m_prime", "v_b",
             "d_over_t_c", "v_f", "v_f_err", "vf_tc", "vf_tc_err", "v_f_comoving", "P", "P_bed",
             "L_d", "n_fit", "n_frames", "dt", "steps", "wall_s"]
    table = pd.DataFrame(rows)
    table = table[[c for c in first if c in table] + [c for c in table if c not in first]]
    checks = propagation_checks(table)
    show = showcase(table)
    files = write_propagation_outputs(out, table, checks, show, size)
    if not keep_runs:
        keep = {table.loc[i, "file"] for i in show.values()}
        for f in table["file"]:
            if f not in keep:
                (out / f).unlink(missing_ok=True)
    t = _ok(table, "vf_tc", "m_prime")
    low = t[t["m_prime"] < M_SPLIT]
    const = float(low["vf_tc"].mean()) if len(low) else math.nan
    main = [c for c in checks if not c.informational]
    wall = time.perf_counter() - t_start
    summary = {"study": "propagation", "size": size, "seeds": int(seeds), "out": str(out),
               **files, "n_runs": len(table), "wall_s": wall, "bed_wall_s": bed_wall,
               "run_wall_s": float(np.nansum(table["wall_s"])),
               "constants": convention_table(const) if np.isfinite(const) else {},
               "checks": [c.as_dict() for c in checks],
               "all_passed": bool(main) and all(c.passed for c in main),
               "runs": json.loads(table.to_json(orient="records"))}
    summary["beds"] = bed_info
    write_text_atomic(out / "report.md", propagation_report(table, checks, size, seeds, wall,
                                                            bed_wall, files, bed_info))
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=1, default=str))
    summary["report"] = str(out / "report.md")
    return summary


def showcase(table: pd.DataFrame, targets=(0.1, 0.3, 0.6)) -> dict:
    """Row index of the run nearest (in log M') to each target M' (the paper's Fig. vary-M:
    M' ~ 0.1, 0.3, 0.6); runs without a front are skipped."""
    t = _ok(table, "v_f", "m_prime")
    out = {}
    used = set()
    for m in targets:
        if not len(t):
            break
        d = np.abs(np.log(t["m_prime"].to_numpy(float) / m))
        for i in np.argsort(d):
            idx = t.index[i]
            if idx not in used:
                out[m] = idx
                used.add(idx)
                break
    return out


# -- figures and report -------------------------------------------------------------------------
def _fig(figsize):
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout="constrained")


def _save(fig, base: Path) -> dict:
    paths = {}
    for fmt in ("png", "pdf"):
        target = base.with_suffix("." + fmt)
        with atomic_path(target, suffix="." + fmt) as tmp:
            fig.savefig(tmp, format=fmt, dpi=150)
        paths[fmt] = str(target)
    return paths


_MARK = {"hard": ("s", "tab:blue"), "medium": ("^", "tab:green"), "soft": ("o", "tab:red")}


def _style(mat):
    return _MARK.get(mat, ("D", "k"))


def plot_m_prime(table: pd.DataFrame):
    """Fig. M-prime-scaling: (a) v_f/(d/t_c) against M', (b) P against M'."""
    fig = _fig((10, 4))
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
    fig = _fig((10, 4))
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
    from .analysis.spacetime import SpaceTime
    from .dem.runfile import load_run

    fig = _fig((12, 3.6))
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
    from .dem.runfile import load_run
    from .plots import plot_grains

    fig = _fig((12, 4.2))
    axes = np.atleast_1d(fig.subplots(1, max(1, len(show))))
    for ax, (m, idx) in zip(axes, show.items()):
        r = table.loc[idx]
        run = load_run(out / r["file"])
        lo, hi = (float(x) for x in r["r_fit"].split("-"))
        t_star = r["t0"] + 0.6 * hi / r["v_f"] if np.isfinite(r["v_f"]) else run.snapshot_times[-1] / 2
        k = int(np.argmin(np.abs(run.snapshot_times - t_star)))
        s = run.snapshot(k)
        static = run.snapshot(0).force
        ii = s.intruder_index
        x0 = s.pos[ii, 0]
        half = min(0.5 * s.width, 30.0)
        g = s.kind == 0
        top = max(float((s.pos[g, 1] + s.radius[g]).max()), s.pos[ii, 1] + s.radius[ii]) + 0.5
        pos = s.pos.copy()
        pos[:, 0] = (pos[:, 0] - x0 + 0.5 * s.width) % s.width - 0.5 * s.width  # centre on intruder
        plot_grains(pos, s.radius, s.kind, np.maximum(s.force - static, 0.0) / r["F_c"],
                    width=s.width, ax=ax, vmax=1.0,
                    label=r"$(\sum|f| - \sum|f|_{static}) / F_c$",
                    window=(-half, half, -1.0, top), cmap="inferno")
        ax.set_title(f"M′ = {r['m_prime']:.2f} ({r['material']}, v0 = {r['v0']:g}), "
                     f"t = {s.t / r['t_c']:.1f} t_c", fontsize=9)
        ax.set_xlabel(r"$x - x_{intruder}$ [d]")
    return fig


def write_propagation_outputs(out: Path, table: pd.DataFrame, checks, show: dict, size) -> dict:
    files = {}
    with atomic_path(out / "propagation.csv") as tmp:
        table.to_csv(tmp, index=False, float_format="%.6g")
    files["table"] = str(out / "propagation.csv")
    for name, maker in (("mprime", lambda: plot_m_prime(table)),
                        ("scaling", lambda: plot_scaling(table)),
                        ("spacetime", lambda: plot_spacetime(out, table, show)),
                        ("snapshots", lambda: plot_snapshots(out, table, show))):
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


def propagation_report(table, checks, size, seeds, wall, bed_wall, files, beds=None) -> str:
    sz = SIZES[size]
    mats = ", ".join(f"{m} (M′(v0=1) = {MATERIALS[m]:g}, k = {material_stiffness(m):.4g})"
                     for m in sz["materials"])
    lines = [f"# Force propagation at α = {ALPHA:g} ({size}) — paper Figs. M-prime-scaling, "
             "spacetime-plots, vary-M", "",
             f"- bed: {sz['n']} grains, {sz['width']:g} x {sz['height']:g} d placement box, "
             f"r = 0.2, {seeds} seed(s) per material; e = 0.5, μ = 0.5, k_t = 0 (scale-free "
             f"damping: e at every speed); k_n = {K_N:g} (g = {math.pi**2 / (2 * K_N):.4g} d/τ_c²)",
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
             f"- wall time: {wall:.0f} s (beds {bed_wall:.0f} s, runs "
             f"{np.nansum(table['wall_s']):.0f} s, the rest analysis and figures)"]
    for name, b in sorted((beds or {}).items()):
        lines.append(f"- bed {name}: packing fraction {_f(b.get('packing_fraction'))}, "
                     f"coordination {_f(b.get('coordination'), '.2f')}, surface "
                     f"{_f(b.get('surface_height'), '.1f')} d")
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


# -- force fluctuations, tau_d, PDF of eta, L_d -------------------------------------------------
def check_ld_tau(groups: pd.DataFrame) -> list[Check]:
    """§3 item 20: the intruder speed < L_d/tau_d < v_f. ``groups``: one row per v0 with
    columns v0, v_intruder (mean descent speed over the analysed window), ld_over_tau, v_f."""
    g = _ok(groups, "ld_over_tau", "v_f", "v_intruder")
    if not len(g):
        return [Check("ld_over_tau", "the intruder speed < L_d/τ_d < v_f", False,
                      "no speed with both L_d (dense snapshots) and τ_d")]
    ok = (g["v_intruder"] < g["ld_over_tau"]) & (g["ld_over_tau"] < g["v_f"])
    detail = "; ".join(f"v0 = {r['v0']:g}: v_int = {r['v_intruder']:.3f} < L_d/τ_d = "
                       f"{r['ld_over_tau']:.3f} < v_f = {r['v_f']:.3f}: {'yes' if o else 'no'}"
                       for (_, r), o in zip(g.iterrows(), ok))
    return [Check("ld_over_tau", "L_d/τ_d lies between the intruder speed and v_f (docs/theory.md §3 "
                  "item 20)", bool(ok.all()), detail)]


def check_exponential_tail(rate: float, err: float, tol: float = 0.3) -> list[Check]:
    """The paper's P(eta) ~ exp(-eta): fitted tail rate within ``tol`` of 1 (informational)."""
    return [Check("eta_tail", f"P(η) ∝ e^(−η) above η = 1: tail rate 1/η0 within {tol:g} of 1",
                  bool(np.isfinite(rate) and abs(rate - 1) < tol),
                  f"rate = {rate:.3f} ± {err:.3f}", informational=True)]


def pulse_decay_lengths(st, t_force, force, tau_d: float, v_f: float, r_range,
                        n_pulses: int = 4) -> list[dict]:
    """Decay length of individual pulses (the paper's procedure: the largest pulses of a run).

    ``st``: a computed co-moving :class:`~granimpact.analysis.spacetime.SpaceTime`; ``t_force``,
    ``force``: the force on the intruder (e.g. fy). Pulses are the ``n_pulses`` largest local
    maxima of the force, at least 2 tau_d apart, whose window [t_p - tau_d/2, t_p + r_hi/v_f +
    tau_d] lies inside the frames (r_hi = r_range[1]). For each, the pulse amplitude per
    distance bin is the largest rise of the map over its value in the window's first frame
    (``fit_decay(..., intensity='peak', baseline='first')`` on that window), fitted to
    A exp(-r/L_d) over ``r_range``. Returns one dict per pulse (t_peak, L_d, L_d_err, n_fit or
    error)."""
    from scipy.signal import find_peaks

    from .analysis.spacetime import fit_decay

    t, r, field = st.t, st.r, st.field
    t_force, force = np.asarray(t_force, float), np.asarray(force, float)
    if not (np.isfinite(tau_d) and tau_d > 0 and np.isfinite(v_f) and v_f > 0) or t_force.size < 3:
        return []
    dt = float(np.median(np.diff(t_force)))
    idx, _ = find_peaks(force, distance=max(1, int(round(2 * tau_d / dt))))
    travel = r_range[1] / v_f
    cand = [i for i in idx
            if t_force[i] - 0.5 * tau_d >= t[0] and t_force[i] + travel + tau_d <= t[-1]]
    cand = sorted(cand, key=lambda i: -force[i])[:n_pulses]
    out = []
    for i in sorted(cand):
        tp = float(t_force[i])
        keep = (t >= tp - 0.5 * tau_d) & (t <= tp + travel + tau_d)
        rec = {"t_peak": tp, "force": float(force[i])}
        try:
            dec = fit_decay(t[keep], r, field[keep], None, r_range, "peak", "first",
                            st.correlation_length)
            rec.update({"L_d": dec.L_d, "L_d_err": dec.L_d_err, "n_fit": int(dec.used.sum())})
        except InputError as exc:
            rec.update({"L_d": math.nan, "L_d_err": math.nan, "error": str(exc)})
        out.append(rec)
    return out


def fluctuation_statistics(runs: Sequence, out=None, tail_min: float = 1.0, order: int = 3,
                           min_frames: int = 20, max_frame_spacing: float = 1.0,
                           r_fit: tuple[float, float] = (R_FIT_MIN, 20.0),
                           n_pulses: int = 8) -> dict:
    """Force-fluctuation statistics of a list of run files (docs/theory.md §3 items 10, 20).

    * tau_d (``ForceFluctuations``, 1/e crossing of the pooled autocorrelation of
      eta = F/F_slow, F_slow a cubic fit; F = fy for t >= 0 until the intruder first stops),
      pooled per impact speed v0, and over all runs;
    * the PDF of eta pooled over all runs, with the maximum-likelihood exponential tail above
      ``tail_min`` (rate 1/eta0; the paper's law is rate 1);
    * for runs with at least ``min_frames`` snapshots spaced <= ``max_frame_spacing`` tau_c
      ("dense"): v_f (lab-frame map, as in `analyse_run`) and L_d, the mean decay length of the
      ``n_pulses`` largest pulses (`pulse_decay_lengths`, co-moving map in the slice pi/8, fit
      over ``r_fit``, with the tau_d of the run's v0 group); ``L_d_window``, the decay of the
      intensity integrated over the whole run, is kept for comparison;
    * per v0: L_d/tau_d against the mean descent speed of the intruder over the analysed
      window and v_f (`check_ld_tau`).

    Runs must share one sampling interval (the autocorrelation needs it); runs with another
    one than the most common are skipped and listed. Writes ``fluctuations.csv`` (per run),
    ``fluctuations-by-v0.csv``, ``fluctuations.png/.pdf`` and ``fluctuations.md`` into ``out``
    when given. Returns a dict with the pooled summary, the per-v0 table (records), the per-run
    table and the checks. Units: tau_c, d.
    """
    from .analysis.signals import ForceFluctuations, force_signal
    from .analysis.spacetime import SpaceTime
    from .dem.runfile import load_run

    paths = [Path(p) for p in runs]
    if not paths:
        raise InputError("runs: need at least one run file")
    loaded = [load_run(p) for p in paths]
    dts = [round(float(r.dt) * max(1, int(r.config["run"].get("record_every", 1))), 12)
           for r in loaded]
    common = max(set(dts), key=dts.count)
    skipped = [str(p) for p, d in zip(paths, dts) if d != common]
    per_run, signals, maps = [], {}, {}
    for n_, (p, r, d) in enumerate(zip(paths, loaded, dts)):
        if d != common:
            continue
        t, F = force_signal(r)
        vz = r.series[r.series["t"] >= 0]["vz"].to_numpy(float)
        row = {"file": str(p), "v0": float(r.config["intruder"]["v0"]),
               "alpha": float(r.config["contact"]["alpha"]),
               "stiffness": float(r.config["contact"]["stiffness"]),
               "t_window": float(t[-1] - t[0]) if t.size else math.nan,
               "v_intruder": float(np.mean(vz[:t.size])) if t.size else math.nan,
               "n_snapshots": r.n_snapshots}
        try:
            one = ForceFluctuations(order=order, tail_min=tail_min).compute(t, F)
            row.update({"own_tau_d": one.tau_d, "own_eta_std": one.eta_std})
            signals[n_] = (t, F)
        except InputError as exc:
            row["error"] = f"fluctuations: {exc}"
        times = np.asarray(r.snapshot_times, float)
        dense = times.size >= min_frames and float(np.median(np.diff(times))) <= max_frame_spacing
        row["dense"] = bool(dense)
        if dense:
            try:
                frames = run_frames(r)
                f0 = frames[0]
                depth = (f0.intruder_pos[1] - f0.intruder_radius
                         - 0.5 * float(r.config["bed"]["wall_diameter"]))
                hi = min(r_fit[1], depth - WALL_MARGIN)
                stc = SpaceTime(slice_width=math.pi / 8, r_max=hi, dr=0.5,
                                origin="intruder").compute(frames)
                row["L_d_window"] = stc.decay(r_range=(r_fit[0], hi)).L_d
                stl = SpaceTime(slice_width=math.pi / 8, r_max=depth - WALL_MARGIN, dr=0.5,
                                origin="fixed").compute(frames)
                fr = stl.front(r_range=(r_fit[0], hi))
                row["v_f"], row["v_f_err"] = fr.v_f, fr.v_f_err
                maps[n_] = (stc, (r_fit[0], hi))
            except InputError as exc:
                row["error"] = f"space-time: {exc}"
        row["_n"] = n_
        per_run.append(row)
    table = pd.DataFrame(per_run)
    for col in ("L_d", "L_d_err", "L_d_window", "v_f", "v_f_err", "n_pulses"):
        if col not in table:
            table[col] = math.nan
    if not signals:
        raise InputError("runs: no run has a usable force signal")
    allf = ForceFluctuations(order=order, tail_min=tail_min).compute_runs(
        [signals[n_] for n_ in sorted(signals)])
    pooled = allf.summary()
    groups = []
    for v0, g in table.groupby("v0"):
        ns = [n_ for n_ in g["_n"] if n_ in signals]
        if not ns:
            continue
        ff = ForceFluctuations(order=order, tail_min=tail_min).compute_runs([signals[n_] for n_ in ns])
        for i, row in g.iterrows():
            n_ = row["_n"]
            if n_ not in maps or n_ not in signals:
                continue
            stc, rr = maps[n_]
            pulses = pulse_decay_lengths(stc, *signals[n_], ff.tau_d, row["v_f"], rr, n_pulses)
            lds = np.array([q["L_d"] for q in pulses if np.isfinite(q["L_d"]) and q["L_d"] > 0])
            table.loc[i, "n_pulses"] = lds.size
            if lds.size:
                table.loc[i, "L_d"] = float(lds.mean())
                table.loc[i, "L_d_err"] = (float(lds.std(ddof=1) / math.sqrt(lds.size))
                                           if lds.size > 1 else math.nan)
        gg = table.loc[g.index]
        dense = gg[np.isfinite(gg["L_d"].astype(float))]
        ld = float(dense["L_d"].mean()) if len(dense) else math.nan
        vf = float(np.nanmean(dense["v_f"])) if len(dense) else math.nan
        groups.append({"v0": v0, "n_runs": len(ns), "n_dense": len(dense), "tau_d": ff.tau_d,
                       "tau_fit": ff.tau_fit, "tau_integral": ff.tau_integral,
                       "eta_std": ff.eta_std, "tail_rate": ff.tail_rate,
                       "v_intruder": float(g["v_intruder"].mean()), "L_d": ld,
                       "L_d_window": float(np.nanmean(gg["L_d_window"])) if len(dense) else math.nan,
                       "ld_over_tau": ld / ff.tau_d if ff.tau_d > 0 else math.nan, "v_f": vf})
    table = table.drop(columns="_n")
    gt = pd.DataFrame(groups)
    checks = check_ld_tau(gt) + check_exponential_tail(
        pooled["tail_rate"], pooled["tail_rate"] ** 2 * pooled["tail_scale_err"])
    result = {"pooled": pooled, "by_v0": json.loads(gt.to_json(orient="records")),
              "runs": json.loads(table.to_json(orient="records")), "skipped": skipped,
              "checks": [c.as_dict() for c in checks]}
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        with atomic_path(out / "fluctuations.csv") as tmp:
            table.to_csv(tmp, index=False, float_format="%.6g")
        with atomic_path(out / "fluctuations-by-v0.csv") as tmp:
            gt.to_csv(tmp, index=False, float_format="%.6g")
        fig = _fig((12, 3.6))
        allf.plot(fig.subplots(1, 3))
        result["figure"] = _save(fig, out / "fluctuations")["png"]
        lines = ["# Force fluctuations, τ_d, P(η) and L_d", "",
                 f"- {len(signals)} runs pooled (sampling {common:g} τ_c); skipped (other "
                 f"sampling): {len(skipped)}; dense runs (space-time maps): {len(maps)}",
                 f"- pooled: τ_d = {pooled['tau_d']:.3f} τ_c (e-fold; fit {pooled['tau_fit']:.3f}, "
                 f"integral {pooled['tau_integral']:.3f}), std(η) = {pooled['eta_std']:.3f}, "
                 f"tail rate above η = {tail_min:g}: {pooled['tail_rate']:.3f} (least squares "
                 f"{pooled['tail_rate_lsq']:.3f}), {pooled['n_samples']} samples",
                 f"- L_d: mean over the {n_pulses} largest pulses of each dense run (peak rise "
                 f"per bin over the pulse window, co-moving map); L_d(window): the whole run's "
                 f"time-integrated intensity", "",
                 "## Checks", ""]
        lines += [ch.markdown() for ch in checks]
        lines += ["", "## By impact speed (d/τ_c, τ_c, d)", "",
                  "| v0 | runs | dense | τ_d | std η | tail rate | v_int | L_d | L_d(window) | "
                  "L_d/τ_d | v_f |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        for _, r in gt.iterrows():
            lines.append(f"| {r['v0']:g} | {int(r['n_runs'])} | {int(r['n_dense'])} | "
                         f"{_f(r['tau_d'])} | {_f(r['eta_std'])} | {_f(r['tail_rate'])} | "
                         f"{_f(r['v_intruder'])} | {_f(r['L_d'], '.2f')} | "
                         f"{_f(r['L_d_window'], '.2f')} | {_f(r['ld_over_tau'])} | "
                         f"{_f(r['v_f'])} |")
        lines.append("")
        write_text_atomic(out / "fluctuations.md", "\n".join(lines))
        result["report"] = str(out / "fluctuations.md")
    return result


def make_fluctuation_runs(out, speeds=(0.3, 0.7, 1.0), t_max: float = 30.0,
                          snapshot_every: float = 0.5, cache_dir=None, threads=None,
                          base: ImpactConfig | None = None) -> list[Path]:
    """Short impacts with dense snapshots on the default bed (6000 grains, alpha = 1), for L_d
    and v_f when the available runs have sparse snapshots. Existing files of the same config
    are reused."""
    from .dem.impact import run_impact

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    base = base or ImpactConfig()
    paths = []
    for v0 in speeds:
        cfg = apply_params(base, {"intruder.v0": float(v0), "run.t_max": float(t_max),
                                  "run.snapshot_every": float(snapshot_every),
                                  "run.checkpoint_every": 1e9})
        path = out / f"dense_v0={v0:g}.h5"
        if not _same_config(path, cfg):
            run_impact(cfg, out=path, cache_dir=cache_dir, threads=threads, csv=False)
        paths.append(path)
    return paths
