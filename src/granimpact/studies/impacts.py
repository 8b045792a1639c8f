"""The paper's DEM studies ("Simulation results for penetration depth at large M'").

Each study is a sweep (`granimpact.sweep`) of conditions times repeats (drop positions or bed
seeds), followed by an analysis that writes, into the study folder:

- ``<name>.png`` and ``<name>.pdf``: z(t), mean over the repeats with a ±1 std band;
- ``<name>.csv``: one row per condition (mean, std, min, max of z_max, z_final, rebound, ...);
- ``<name>-curves.csv``: the mean and std z(t) curves on a common time grid;
- ``report.md``: the trend checks (PASS/FAIL with their numbers) and the table;
- ``sweep/``: the sweep folder (run files, results.parquet/csv).

The figure and the report are written by `granimpact.studies.impacts_report`.

Studies live in a registry (`STUDIES`, `register`) so that new ones can be added. The check
functions take the per-condition table and return `Check` objects; their thresholds are the
module constants below (depths in d, speeds in d/tau_c).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from ..config import ImpactConfig
from ..errors import InputError
from .registry import STUDIES, Check, register
from ..fileio import write_text_atomic
from ..sweep import SweepSpec, apply_params, build_jobs, run_sweep

#: Impacts with v0 <= SLOW_V count as slow, v0 >= FAST_V as fast (d/tau_c).
SLOW_V = 0.1
FAST_V = 0.7
#: A mean rebound z_max - z_final above this (d) counts as an overshoot.
OVERSHOOT_MIN = 0.1
#: "Much shallower": static-friction depth below (1 - MUCH) times the kinetic one.
MUCH = 0.15
#: "Close": relative depth difference below CLOSE.
CLOSE = 0.10
#: "Strongly reduced" overshoot: rebound at most REDUCED times the kinetic-friction rebound.
REDUCED = 0.5

#: Grains of a box W x H: fill 0.8 of the placement region (the config's upper limit), which
#: settles to a packing of about 0.85 just below H; 100 x 60 gives 6000.
def grains_for(width: float, height: float, r: float = 0.2) -> int:
    a = math.pi / 4 * (1 + r * r / 3)
    return int(0.8 * width * height / a // 100 * 100) if width * height > 2000 else \
        int(0.8 * width * height / a // 10 * 10)


# -- checks --------------------------------------------------------------------------------
def _pm(row, col) -> str:
    m, s = row[f"{col}_mean"], row.get(f"{col}_std", math.nan)
    return f"{m:.2f} ± {s:.2f}" if np.isfinite(s) else f"{m:.2f}"


def check_speeds(stats: pd.DataFrame, diameter: float) -> list[Check]:
    """Paper Fig. 'basic'. ``stats``: one row per speed, columns
    v0, z_max_mean, z_max_std, rebound_mean, rebound_std."""
    s = stats.sort_values("v0")
    v, z = s["v0"].to_numpy(float), s["z_max_mean"].to_numpy(float)
    steps = np.diff(z)
    rising = bool(len(z) >= 2 and np.all(steps > 0))
    pairs = ", ".join(f"{a:g}: {b:.2f}" for a, b in zip(v, z))
    out = [Check("depth_rises", "the maximum depth z_max rises with v0", rising,
                 f"mean z_max [d] by v0: {pairs}; smallest step {steps.min():+.2f} d"
                 if len(steps) else "fewer than two speeds")]
    slow = s[s["v0"] <= SLOW_V + 1e-12]
    out.append(Check(
        "slow_shallow", f"slow impacts (v0 <= {SLOW_V:g}) stop shallower than D_i = {diameter:g} d",
        bool(len(slow) and (slow["z_max_mean"] < diameter).all()),
        "; ".join(f"v0 = {r['v0']:g}: z_max = {_pm(r, 'z_max')} d" for _, r in slow.iterrows())
        or "no slow speed in the study"))
    fast = s[s["v0"] >= FAST_V - 1e-12]
    out.append(Check(
        "fast_buried", f"fast impacts (v0 >= {FAST_V:g}) are fully buried, z_max > D_i = {diameter:g} d",
        bool(len(fast) and (fast["z_max_mean"] > diameter).all()),
        "; ".join(f"v0 = {r['v0']:g}: z_max = {_pm(r, 'z_max')} d, z_final = {_pm(r, 'z_final')} d"
                  for _, r in fast.iterrows()) or "no fast speed in the study"))
    out.append(Check(
        "fast_overshoot", f"fast impacts overshoot: mean rebound z_max - z_final > {OVERSHOOT_MIN:g} d",
        bool(len(fast) and (fast["rebound_mean"] > OVERSHOOT_MIN).all()),
        "; ".join(f"v0 = {r['v0']:g}: rebound = {_pm(r, 'rebound')} d" for _, r in fast.iterrows())
        or "no fast speed in the study"))
    return out


def check_restitution(stats: pd.DataFrame) -> list[Check]:
    """Paper Fig. '200x200_en0.9' (§3 item 23). ``stats``: one row per e, columns e,
    z_max_mean, rebound_mean (and _std)."""
    s = stats.sort_values("e", ascending=False)
    z = s["z_max_mean"].to_numpy(float)
    order = bool(len(z) >= 2 and np.all(np.diff(z) < 0))
    out = [Check("depth_order", "the depth is ordered z(e = 0.9) > z(0.5) > z(0.1)", order,
                 ", ".join(f"e = {r['e']:g}: z_max = {_pm(r, 'z_max')} d" for _, r in s.iterrows()))]
    out.append(Check(
        "all_overshoot", f"all overshoot: mean rebound > {OVERSHOOT_MIN:g} d for every e",
        bool(len(s) and (s["rebound_mean"] > OVERSHOOT_MIN).all()),
        ", ".join(f"e = {r['e']:g}: rebound = {_pm(r, 'rebound')} d" for _, r in s.iterrows())))
    return out


FRICTION_ORDER = ["mu0", "mu0.1-kin", "mu0.1-stat", "mu0.5-kin", "mu0.5-stat"]


#: Suffix of the friction conditions whose bed was settled with the material's own friction
#: (``bed.settle_mu = None``); the others are settled frictionless (the default,
#: ``bed.settle_mu = 0``). mu = 0 gives the same bed either way, so it has no own variant.
OWN = "-own"


def check_friction(stats: pd.DataFrame) -> list[Check]:
    """Paper Fig. 'friction' (§3 items 24-26). ``stats`` indexed by condition key
    (`FRICTION_ORDER`, and optionally the same keys + `OWN` for beds settled with the
    material's friction), columns z_max_mean, rebound_mean (and _std).

    The checks on the frictionless-settled beds (same packing for both friction models, as
    in the paper) decide; those on the own-friction beds (names ending in `OWN`) are reported
    as informational: there the static-friction bed is looser, so bed structure and the
    contact law change together."""
    frictionless = stats.loc[[k for k in stats.index if not str(k).endswith(OWN)]]
    out = _friction_checks(frictionless)
    own = [k for k in stats.index if str(k).endswith(OWN)]
    if own:
        sub = stats.loc[own].rename(index=lambda k: k[: -len(OWN)])
        if "mu0" in frictionless.index:  # the mu = 0 bed does not depend on the preparation
            sub = pd.concat([frictionless.loc[["mu0"]], sub])
        for c in _friction_checks(sub):
            out.append(Check(c.name + OWN, "beds settled with the material's friction: "
                             + c.statement, c.passed, c.detail, informational=True))
    return out


def _friction_checks(stats: pd.DataFrame) -> list[Check]:
    need = set(FRICTION_ORDER[1:])
    missing = need - set(stats.index)
    if missing:
        return [Check("conditions", "all friction conditions ran", False,
                      f"missing or failed: {sorted(missing)}")]
    z = stats["z_max_mean"]
    reb = stats["rebound_mean"]
    k5, s5, k1, s1 = (z["mu0.5-kin"], z["mu0.5-stat"], z["mu0.1-kin"], z["mu0.1-stat"])
    r5, r1 = 1 - s5 / k5, abs(s1 - k1) / k1
    out = [Check(
        "static_much_shallower_mu0.5",
        f"at mu = 0.5 static friction (k_t = 0.8 k_n) gives a much shallower depth than kinetic "
        f"friction (k_t = 0): z_static < (1 - {MUCH:g}) z_kinetic",
        bool(s5 < (1 - MUCH) * k5),
        f"z_max kinetic = {_pm(stats.loc['mu0.5-kin'], 'z_max')} d, static = "
        f"{_pm(stats.loc['mu0.5-stat'], 'z_max')} d: {100 * r5:.1f} % shallower")]
    out.append(Check(
        "close_mu0.1",
        f"at mu = 0.1 the two friction models are close: |z_static - z_kinetic| / z_kinetic < "
        f"{CLOSE:g}, and closer than at mu = 0.5",
        bool(r1 < CLOSE and r1 < abs(r5)),
        f"z_max kinetic = {_pm(stats.loc['mu0.1-kin'], 'z_max')} d, static = "
        f"{_pm(stats.loc['mu0.1-stat'], 'z_max')} d: difference {100 * r1:.1f} % "
        f"(mu = 0.5: {100 * abs(r5):.1f} %)"))
    rs, rk = reb["mu0.5-stat"], reb["mu0.5-kin"]
    out.append(Check(
        "overshoot_removed",
        f"the strongest static friction (mu = 0.5, k_t = 0.8 k_n) removes the overshoot "
        f"(rebound < {OVERSHOOT_MIN:g} d) or strongly reduces it (<= {REDUCED:g} x kinetic)",
        bool(rs < OVERSHOOT_MIN or rs <= REDUCED * rk),
        f"rebound static = {_pm(stats.loc['mu0.5-stat'], 'rebound')} d, kinetic = "
        f"{_pm(stats.loc['mu0.5-kin'], 'rebound')} d (ratio {rs / rk if rk else math.nan:.2f})"))
    if "rebound_first_mean" in stats:
        fs, fk = stats["rebound_first_mean"]["mu0.5-stat"], stats["rebound_first_mean"]["mu0.5-kin"]
        out.append(Check(
            "first_stop_rebound_reduced",
            "the same at the first stop: the rise after the first stop, z_stop - min z(t > "
            f"t_stop), is < {OVERSHOOT_MIN:g} d or <= {REDUCED:g} x kinetic at mu = 0.5",
            bool(fs < OVERSHOOT_MIN or fs <= REDUCED * fk),
            f"rise after the first stop: static = {_pm(stats.loc['mu0.5-stat'], 'rebound_first')} d, "
            f"kinetic = {_pm(stats.loc['mu0.5-kin'], 'rebound_first')} d", informational=True))
    if "mu0" in stats.index:
        zs = [z[k] for k in FRICTION_ORDER]
        out.append(Check(
            "caption_order",
            "caption order read as depth order, deepest first: mu = 0; 0.1 kin; 0.1 static; "
            "0.5 kin; 0.5 static",
            bool(np.all(np.diff(zs) < 0)),
            ", ".join(f"{k}: {v:.2f}" for k, v in zip(FRICTION_ORDER, zs)),
            informational=True))
    return out


# -- the registry --------------------------------------------------------------------------
@dataclass
class Condition:
    """One curve of a study figure."""

    key: str
    label: str
    params: dict
    style: dict = field(default_factory=dict)


@dataclass
class Study:
    name: str
    title: str
    paper_figure: str
    base: Callable[[bool], ImpactConfig]
    conditions: Callable[[bool], list[Condition]]
    checks: Callable[[pd.DataFrame, ImpactConfig], list[Check]]
    condition_columns: dict = field(default_factory=dict)  # stats column -> dotted key
    colorbar: str | None = None

    def run(self, out: str | Path | None = None, *, quick: bool = False, repeats: int | None = None,
            vary: str | None = None, scheduler: str | None = None, workers: int | None = None,
            threads: int | None = None, cache_dir: str | Path | None = None, progress=None) -> dict:
        """Run (or resume) this study through the sweep runner; see `run_depth_study`."""
        return run_depth_study(self.name, out, quick=quick, repeats=repeats, vary=vary or "x",
                               scheduler=scheduler, workers=workers, threads=threads,
                               cache_dir=cache_dir, progress=progress)


def _base(width, height, quick_t_max=None, **extra) -> ImpactConfig:
    params = {"bed.width": float(width), "bed.height": float(height),
              "bed.n": grains_for(width, height), "intruder.diameter": 10.0,
              "contact.k_n": 4000.0, "contact.alpha": 1.0, "bed.polydispersity": 0.2,
              "contact.grain.e": 0.5, "contact.grain.mu": 0.5, "contact.grain.kt_ratio": 0.0,
              "run.snapshot_every": 100.0, "run.t_max": 400.0}
    if quick_t_max:
        params["run.t_max"] = float(quick_t_max)
    params.update(extra)
    return apply_params(ImpactConfig(), params)


SPEEDS = (0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0)
SPEEDS_QUICK = (0.05, 0.3, 1.0)


def _speed_conditions(quick):
    import matplotlib

    speeds = SPEEDS_QUICK if quick else SPEEDS
    cmap = matplotlib.colormaps["viridis"]
    return [Condition(f"v0={v:g}", f"v0 = {v:g}", {"intruder.v0": v},
                      {"color": cmap(0.9 * k / max(1, len(speeds) - 1))})
            for k, v in enumerate(speeds)]


register(Study(
    "speeds", "Penetration depth for seven impact speeds", "Fig. basic",
    base=lambda quick: _base(40, 24, 150) if quick else _base(100, 60),
    conditions=_speed_conditions,
    checks=lambda stats, cfg: check_speeds(stats, cfg.intruder.diameter),
    condition_columns={"v0": "intruder.v0"}, colorbar="v0"))


def _e_conditions(quick):
    styles = [{"color": "red", "ls": "-"}, {"color": "green", "ls": "--"},
              {"color": "blue", "ls": "-."}]
    return [Condition(f"e={e:g}", f"e = {e:g}", {"contact.grain.e": e, "contact.intruder.e": e}, st)
            for e, st in zip((0.9, 0.5, 0.1), styles)]


register(Study(
    "restitution", "Penetration depth for e = 0.9, 0.5, 0.1 at v0 = 0.7 (paper: 200 x 200 box)",
    "Fig. 200x200_en0.9",
    base=lambda quick: (_base(60, 40, 200, **{"intruder.v0": 0.7}) if quick
                        else _base(200, 200, **{"intruder.v0": 0.7})),
    conditions=_e_conditions,
    checks=lambda stats, cfg: check_restitution(stats),
    condition_columns={"e": "contact.grain.e"}))


def _friction_conditions(quick):
    spec = [("mu0", "μ = 0", 0.0, 0.0, {"color": "red", "ls": "--"}),
            ("mu0.1-kin", "μ = 0.1, k_t = 0", 0.1, 0.0, {"color": "green", "ls": ":"}),
            ("mu0.1-stat", "μ = 0.1, k_t = 0.8 k_n", 0.1, 0.8,
             {"color": "magenta", "ls": (0, (6, 2, 1, 2, 1, 2))}),
            ("mu0.5-kin", "μ = 0.5, k_t = 0", 0.5, 0.0, {"color": "black", "ls": "-"}),
            ("mu0.5-stat", "μ = 0.5, k_t = 0.8 k_n", 0.5, 0.8, {"color": "blue", "ls": "-."})]
    out = []
    for suffix, settle_mu, note, extra in (("", 0.0, "", {}),
                                           (OWN, None, ", bed settled with μ", {"lw": 0.9})):
        out += [Condition(k + suffix, lab + note,
                          {"contact.grain.mu": mu, "contact.grain.kt_ratio": kt,
                           "contact.intruder.mu": mu, "contact.intruder.kt_ratio": kt,
                           "bed.settle_mu": settle_mu}, {**st, **extra})
                for k, lab, mu, kt, st in spec if not (suffix and mu == 0.0)]
    return out


register(Study(
    "friction", "Penetration depth for friction models and Coulomb thresholds at v0 = 0.7, "
    "beds settled frictionless and with the material's friction",
    "Fig. friction",
    base=lambda quick: (_base(40, 24, 150, **{"intruder.v0": 0.7}) if quick
                        else _base(100, 60, **{"intruder.v0": 0.7})),
    conditions=_friction_conditions,
    checks=lambda stats, cfg: check_friction(stats),
    condition_columns={"mu": "contact.grain.mu", "kt_ratio": "contact.grain.kt_ratio",
                       "settle_mu": "bed.settle_mu"}))


# -- running a study -----------------------------------------------------------------------
def study_spec(name: str, quick: bool = False, repeats: int | None = None, vary: str = "x"
               ) -> tuple[Study, SweepSpec, list[Condition]]:
    """The sweep of a study: every condition times ``repeats`` drop positions (``vary='x'``,
    x = (k + 1/2)/repeats of the box width, one bed) or bed seeds (``vary='seed'``)."""
    if name not in STUDIES:
        raise InputError(f"unknown study {name!r}; known: {', '.join(STUDIES)}")
    study = STUDIES[name]
    repeats = repeats if repeats is not None else (1 if quick else 3)
    if repeats < 1:
        raise InputError(f"repeats must be >= 1, got {repeats}")
    if vary not in ("x", "seed"):
        raise InputError(f"vary must be 'x' (drop positions) or 'seed' (bed seeds), got {vary!r}")
    base = study.base(quick)
    conds = study.conditions(quick)
    if vary == "x":
        grid = {"intruder.x": [round((k + 0.5) / repeats, 6) for k in range(repeats)]}
    else:
        grid = {"bed.seed": list(range(repeats))}
    runs = [{"name": c.key, **c.params} for c in conds]
    jobs = build_jobs(base, grid, runs)
    spec = SweepSpec(name=f"{name}{'-quick' if quick else ''}", base=base, jobs=jobs, retries=2,
                     description=f"granimpact reproduce {name}{' --quick' if quick else ''}")
    return study, spec, conds


def run_depth_study(name: str, out: str | Path | None = None, quick: bool = False, repeats: int | None = None,
                    vary: str = "x", scheduler: str | None = None, workers: int | None = None,
              threads: int | None = None, cache_dir: str | Path | None = None, progress=None) -> dict:
    """Run (or resume) a study and write its figure, tables and report; returns a summary."""
    t0 = time.perf_counter()
    study, spec, conds = study_spec(name, quick, repeats, vary)
    out = Path(out) if out is not None else Path("reproduce") / spec.name
    out.mkdir(parents=True, exist_ok=True)
    outcome = run_sweep(spec, out / "sweep", scheduler=scheduler, workers=workers,
                        threads=threads, cache_dir=cache_dir, progress=progress)
    res = outcome.results
    key_of = {j.run_id: j.name.split("_")[0] for j in spec.jobs}
    res = res.assign(condition=res["run_id"].map(key_of))
    curves, first = mean_curves(res, out / "sweep", conds, spec.base.run.t_max)
    res = res.assign(rebound_first=res["run_id"].map(first).astype(float),
                     packing=res["bed_key"].map(lambda k: _bed_stat(cache_dir, k, "packing_fraction")))
    stats = condition_stats(res, conds, study)
    checks = study.checks(stats, spec.base) if len(stats) else [
        Check("runs", "the study's runs finished", False, "no run finished")]
    timing = _log_invocation(out, time.perf_counter() - t0, outcome.counts.get("done", 0))
    from .impacts_report import write_outputs

    files = write_outputs(out, study, spec, conds, stats, curves, checks, res,
                          wall_s=time.perf_counter() - t0, quick=quick, vary=vary, timing=timing)
    main = [c for c in checks if not c.informational]
    return {"study": name, "quick": quick, "out": str(out), **files,
            "runs": len(res), "ok": int((res["status"] == "ok").sum()),
            "failed": int(res["status"].isin(["error", "killed"]).sum()),
            "wall_s": time.perf_counter() - t0, "run_wall_s": float(res["wall_s"].sum()),
            "checks": [c.as_dict() for c in checks],
            "all_passed": bool(main) and all(c.passed for c in main)}


def _bed_stat(cache_dir, key: str, name: str) -> float:
    """A statistic of the cached bed ``key`` (NaN if the bed file is gone)."""
    from ..io.bedfile import bed_path, read_bed

    path = bed_path(cache_dir, key)
    try:
        return float(read_bed(path)["stats"].get(name, math.nan))
    except (OSError, KeyError, ValueError, InputError):
        return math.nan


def _log_invocation(out: Path, wall_s: float, done: int) -> list[dict]:
    """Append this invocation to out/timing.json (a resumed study keeps the earlier times)."""
    import json

    path = out / "timing.json"
    try:
        log = json.loads(path.read_text())
    except (FileNotFoundError, ValueError):
        log = []
    log.append({"wall_s": round(wall_s, 1), "runs_done": int(done),
                "at": time.strftime("%Y-%m-%dT%H:%M:%S")})
    write_text_atomic(path, json.dumps(log, indent=1))
    return log


def condition_stats(res: pd.DataFrame, conds: list[Condition], study: Study) -> pd.DataFrame:
    """Per condition: n runs ok, mean/std/min/max of the depth metrics, its parameters."""
    rows = []
    ok = res[res["status"] == "ok"]
    for c in conds:
        g = ok[ok["condition"] == c.key]
        if g.empty:
            continue
        row = {"condition": c.key, "label": c.label, "n": len(g),
               "n_failed": int(((res["condition"] == c.key) & (res["status"] != "ok")).sum())}
        for col, dotted in study.condition_columns.items():
            row[col] = g[dotted].iloc[0]
        for m in ("z_max", "z_final", "rebound", "rebound_first", "z_stop", "z_rest", "t_at_z_max",
                  "t_stop", "t_rest", "packing"):
            if m not in g:
                continue
            x = g[m].astype(float)
            row[f"{m}_mean"], row[f"{m}_std"] = x.mean(), x.std(ddof=1) if len(x) > 1 else math.nan
            row[f"{m}_min"], row[f"{m}_max"] = x.min(), x.max()
        row["overshoot_frac"] = float(g["overshoot"].astype(float).mean())
        row["wall_s_mean"] = float(g["wall_s"].mean())
        rows.append(row)
    return pd.DataFrame(rows).set_index("condition") if rows else pd.DataFrame()


def mean_curves(res, sweep_dir, conds, t_max, n: int = 801) -> pd.DataFrame:
    """z(t) of every condition on a common grid t = 0 .. t_max: mean and std over repeats."""
    from ..io.runfile import load_run

    t = np.linspace(0.0, t_max, n)
    cols = {"t": t}
    first = {}
    for c in conds:
        zs = []
        for _, r in res[(res["condition"] == c.key) & (res["status"] == "ok")].iterrows():
            s = load_run(Path(sweep_dir) / r["file"]).series
            s = s[s["t"] >= -1e-9]
            zs.append(np.interp(t, s["t"].to_numpy(), s["z"].to_numpy(), right=np.nan))
            first[r["run_id"]] = first_rebound(s["t"].to_numpy(), s["z"].to_numpy(),
                                               r["t_stop"], r["z_stop"])
        if zs:
            z = np.vstack(zs)
            cols[f"{c.key}:mean"] = np.nanmean(z, axis=0)
            cols[f"{c.key}:std"] = np.nanstd(z, axis=0, ddof=1) if len(zs) > 1 else np.zeros(n)
    return pd.DataFrame(cols), first


def first_rebound(t, z, t_stop, z_stop) -> float:
    """How far the intruder rises after its first stop: z_stop - min z(t > t_stop) [d]
    (0 if it never rises; NaN if it never stops). Unlike z_max - z_final it also sees an
    overshoot that is followed by a later, deeper sinking."""
    if not np.isfinite(t_stop) or not np.isfinite(z_stop):
        return math.nan
    after = t > t_stop
    return float(max(0.0, z_stop - z[after].min())) if after.any() else 0.0
