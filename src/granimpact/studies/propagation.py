"""The force-propagation study: alpha = 1.4 impacts spanning M' from ~0.04 to 1.

The seed paper (section "Impacts at higher speed") measures the speed v_f of the force front below the intruder and the participation ratio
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

* t_c = ``collision_time(k, alpha, 1/2, v0)`` (convention 'a' of two mean grains at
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
checks (L_d/tau_d between the intruder speed and v_f).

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

from ..config import ImpactConfig, config_hash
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
from .propagation_checks import GRAVITY_RAMP, VARIANTS
from .propagation_checks import ALPHA, BED_DT, DT_MAX, DT_PER_TC, K_N, MATERIALS, M_SPLIT, P_THRESHOLD, R_FIT_MIN, SIZES, SNAPSHOTS_PER_TC, V_SLOW, WALL_MARGIN, _ok, convention_table, material_stiffness, propagation_checks, run_frames
from .propagation_report import propagation_report, write_propagation_outputs
from .registry import register
from .propagation_checks import (CONST_CV, EXPONENT_TOL, GROWTH_SIGMAS, LOW_PRESTRESS,  # noqa: F401
                                 RHO_MIN, check_high_m_faster, check_low_m_constant,
                                 check_preload, check_resolution,
                                 check_material_collapse, check_p_rises, check_tc_long,
                                 check_v0_exponent)
from .fluctuations import (check_exponential_tail, check_ld_tau,  # noqa: F401
                           fluctuation_statistics, make_fluctuation_runs, pulse_decay_lengths)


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


def drop_positions(n: int) -> list[float]:
    """``n`` drop positions (fractions of the box width) spread evenly around the centre:
    x_j = 0.5 + (j - (n-1)/2)/n, so 1 gives 0.5 and 3 gives 1/6, 1/2, 5/6."""
    if int(n) < 1:
        raise InputError(f"positions must be >= 1, got {n}")
    n = int(n)
    return [0.5 + (j - 0.5 * (n - 1)) / n for j in range(n)]


def plan(size: str = "quick", seeds: int = 1, materials: Sequence[str] | None = None,
         speeds: Sequence[float] | None = None, variant: str = "low_preload",
         positions: int = 1) -> list[PlannedRun]:
    """The runs of the study at ``size`` ('tiny', 'quick' or 'full'), ``seeds`` beds per
    material (bed.seed = 0 .. seeds-1), ``positions`` drop positions per bed
    (`drop_positions`), in ``variant`` (a key of `VARIANTS`: the bed's gravity fraction)."""
    size = _size(size, False)
    if int(seeds) < 1:
        raise InputError(f"seeds must be >= 1, got {seeds}")
    if variant not in VARIANTS:
        raise InputError(f"variant must be one of {sorted(VARIANTS)}, got {variant!r}")
    g_after = VARIANTS[variant]
    xs = drop_positions(positions)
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
                    "intruder.x": 0.5, "intruder.gap": 0.0, "run.dt": BED_DT,
                    "bed.gravity_after": g_after, "bed.gravity_ramp": GRAVITY_RAMP}
            bed_cfg = apply_params(ImpactConfig(), base)
            for x, v0 in ((x, v0) for x in xs for v0 in speeds):
                tc = float(collision_time(k, ALPHA, 0.5, v0))
                dt = min(DT_MAX, tc / DT_PER_TC)
                t_max = (sz["r_fit_max"] + WALL_MARGIN + 1.0) / V_SLOW * tc
                cfg = apply_params(bed_cfg, {
                    "intruder.v0": float(v0), "run.dt": dt, "run.t_max": t_max,
                    "run.snapshot_every": tc / SNAPSHOTS_PER_TC, "run.checkpoint_every": 1e9,
                    "run.record_every": 1, "intruder.x": float(x)})
                rid = f"{mat}_s{seed}_v0={v0:g}"
                if x != 0.5:  # the centre keeps the plain id, so 1 and 3 positions share it
                    rid = f"{mat}_s{seed}_x{x:.3f}_v0={v0:g}"
                if g_after != 1.0:
                    rid = f"g{g_after:g}_{rid}"
                runs.append(PlannedRun(rid, mat, seed, k, float(v0), tc, float(v0) * tc,
                                       float(v_b_dem(k)), cfg, bed_cfg, sz["r_fit_max"],
                                       {"variant": variant, "x": float(x),
                                        "gravity_scale": g_after}))
    return runs


# -- analysis of one run ------------------------------------------------------------------------
def dynamic_frames(frames):
    """The same frames with each grain's value minus its value in the first frame (the static
    gravity load before impact): the force the impact added. Grains keep their order in every
    snapshot, so the subtraction is per grain."""
    from ..analysis.spacetime import Frame

    base = frames[0].value
    return [Frame(f.t, f.pos, f.value - base, f.intruder_pos, f.intruder_radius, f.width)
            for f in frames]


def collision_force(k: float, alpha: float, v0: float) -> float:
    """F_c = k x_m^alpha: the peak force of an undamped collision of two mean grains at v0."""
    return float(k * max_overlap(k, alpha, 0.5, v0) ** alpha)


def analyse_run(path: str | Path, r_fit_max: float | None = None, p_threshold: float = P_THRESHOLD,
                front_threshold: float = 0.5, kernel_width: float = 1.0) -> dict:
    """v_f (lab frame), its co-moving estimate, P, P_bed, L_d and the theory numbers of a run
    file with dense snapshots (see the module docstring). Units: d, tau_c."""
    from ..analysis.network import Participation
    from ..analysis.spacetime import SpaceTime
    from ..io.runfile import load_run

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
    row["preload_ratio"] = row["static_over_F_c"]
    row["gravity_scale"] = float(c["bed"].get("gravity_after", 1.0))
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
class _CallbackProgress(SweepProgress):
    """Adapts ``progress(done, total, label)`` to the sweep's progress interface."""

    def __init__(self, fn: Callable[[int, int, str], None]):
        self.fn, self.done, self.total = fn, 0, 0

    def start(self, title: str, total: int, beds: int) -> None:
        self.total = total

    def advance(self) -> None:
        self.done += 1
        self.fn(self.done, self.total, f"run {self.done}/{self.total}")


def study_jobs(planned: Sequence[PlannedRun]) -> list[Job]:
    """The sweep jobs of a plan. The run id carries a hash of the config, so a finished run
    file is reused only for exactly the same config; beds are settled with the bed config's
    time step, whatever the impact's."""
    return [Job(f"{p.run_id}-{config_hash(p.config.model_dump())[:8]}", p.run_id, k,
                {"material": p.material, "bed.seed": p.seed, "intruder.v0": p.v0,
                 "intruder.x": p.config.intruder.x,
                 "bed.gravity_after": p.config.bed.gravity_after},
                p.config, p.bed_config) for k, p in enumerate(planned)]


def run_propagation(out: Path, quick: bool = False, seeds: int | None = None,
                    threads: int | None = None, cache_dir: str | Path | None = None,
                    progress: Callable[[int, int, str], None] | SweepProgress | None = None,
                    size: str | None = None, keep_runs: bool = True,
                    scheduler: str | None = None, workers: int | None = None,
                    positions: int | None = None,
                    variants: Sequence[str] | None = None) -> dict:
    """Run (or resume) the propagation study through the sweep runner and write its figures,
    table and report.

    Parameters
    ----------
    out : folder for the outputs: ``propagation.csv`` (one row per run, all variants),
        ``report.md`` (every variant), ``summary.json``, figures ``propagation-mprime``,
        ``propagation-scaling``, ``propagation-spacetime``, ``propagation-snapshots`` (``.png``
        and ``.pdf``, of the first variant; ``<variant>/`` holds those of the others), and the
        sweep in ``sweep/`` (run files in ``sweep/runs/``, reused when their config matches,
        so a second call only analyses).
    quick : the 'quick' size (1500 grains, 2 materials x 3 speeds) instead of 'full'
        (6000 grains, 3 materials x 5 speeds).
    seeds : beds per material (bed seeds 0 .. seeds-1). None: 2 for 'full', 1 otherwise.
    positions : drop positions per bed (`drop_positions`). None: 3 for 'full', 1 otherwise.
        Every bed and position gets every speed.
    variants : keys of `VARIANTS` (the gravity of bed and impact); the first one's checks
        decide ``all_passed``. None: ('low_preload', 'gravity') for 'full' (the gravity-bound
        variant reuses the settled beds, so it costs only runs), ('low_preload',) otherwise.
    threads : numba threads per worker (None: cores / workers).
    cache_dir : settled-bed cache (None: ``$GRANIMPACT_CACHE`` or ~/.cache/granimpact/beds).
    progress : a `SweepProgress`, or a function called as ``progress(done, total, label)``
        after each run.
    size : 'tiny' | 'quick' | 'full'; overrides ``quick`` ('tiny' is for tests).
    keep_runs : False deletes the run files after the analysis, except the three shown in the
        space-time and snapshot figures.
    scheduler, workers : as for `granimpact.sweep.run_sweep`.

    Returns a summary dict: size, out, files, runs (the table as records), checks (of the first
    variant; ``variants`` holds every variant's), all_passed, constants (v_f t_c/d below
    M' = 0.4 in every C(alpha) convention), wall_s.
    """
    t_start = time.perf_counter()
    size = _size(size, quick)
    full = size == "full"
    seeds = (2 if full else 1) if seeds is None else int(seeds)
    positions = (3 if full else 1) if positions is None else int(positions)
    variants = tuple(variants) if variants is not None else (
        ("low_preload", "gravity") if full else ("low_preload",))
    out = Path(out)
    planned = [p for v in variants for p in plan(size, seeds, variant=v, positions=positions)]
    jobs = study_jobs(planned)
    spec = SweepSpec(name=f"propagation-{size}", base=planned[0].config, jobs=jobs, retries=2,
                     description=f"granimpact reproduce propagation ({size})")
    if progress is not None and not isinstance(progress, SweepProgress):
        progress = _CallbackProgress(progress)
    outcome = run_sweep(spec, out / "sweep", scheduler=scheduler, workers=workers,
                        threads=threads, cache_dir=cache_dir, progress=progress)
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    bed_info = {}
    for p in planned:
        name = f"{p.material}_s{p.seed}" + ("" if p.extra["gravity_scale"] == 1.0
                                            else f"_g{p.extra['gravity_scale']:g}")
        if name in bed_info:
            continue
        key = p.bed_config.bed_key()
        st = read_bed(bed_path(cache, key))["stats"] if bed_path(cache, key).exists() else {}
        bed_info[name] = {"material": p.material, "seed": p.seed, "stiffness": p.stiffness,
                          "key": key, "variant": p.extra["variant"], **{k: st.get(k) for k in (
                              "packing_fraction", "coordination", "surface_height",
                              "rattler_fraction", "settle_wall_s", "ramp_wall_s", "at_rest",
                              "wall_load_ratio", "ke_quenched")}}
    bed_wall = outcome.bed_wall_s
    status = dict(zip(outcome.results["run_id"], outcome.results["status"]))
    rows = []
    for p, job in zip(planned, jobs):
        path = out / "sweep" / "runs" / f"{job.run_id}.h5"
        if status.get(job.run_id) != "ok":
            continue
        row = analyse_run(path, r_fit_max=p.r_fit_max)
        row.update({"run_id": p.run_id, "material": p.material,
                    "file": str(path.relative_to(out)), **p.extra})
        rows.append(row)
    if not rows:
        raise SimulationBlowup(f"propagation: no run finished ({outcome.counts}); see "
                               f"{out / 'sweep' / 'runs'} for the error records")
    first = ["run_id", "variant", "material", "seed", "x", "stiffness", "v0", "t_c", "m_prime",
             "v_b", "d_over_t_c", "v_f", "v_f_err", "vf_tc", "vf_tc_err", "v_f_comoving", "P",
             "P_bed", "preload_ratio", "L_d", "n_fit", "n_frames", "dt", "steps", "wall_s"]
    table = pd.DataFrame(rows)
    table = table[[c for c in first if c in table] + [c for c in table if c not in first]]
    per_variant, reports, files = {}, [], {}
    for v in variants:
        sub = table[table["variant"] == v]
        if not len(sub):
            continue
        checks = propagation_checks(sub, preload_bound=v == "low_preload")
        show = showcase(sub)
        vout = out if v == variants[0] else out / v
        vfiles = write_propagation_outputs(vout, sub, checks, show, size, root=out)
        if v == variants[0]:
            files = vfiles
            keep = {sub.loc[i, "file"] for i in show.values()}
        t = _ok(sub, "vf_tc", "m_prime")
        low = t[t["m_prime"] < M_SPLIT]
        const = float(low["vf_tc"].mean()) if len(low) else math.nan
        main = [c for c in checks if not c.informational]
        per_variant[v] = {"gravity_scale": VARIANTS[v], "n_runs": len(sub),
                          "checks": [c.as_dict() for c in checks],
                          "all_passed": bool(main) and all(c.passed for c in main),
                          "constants": convention_table(const) if np.isfinite(const) else {},
                          "files": vfiles}
        reports.append(propagation_report(sub, checks, size, seeds, math.nan, bed_wall, vfiles,
                                          {k: b for k, b in bed_info.items()
                                           if b["variant"] == v}, variant=v,
                                          positions=positions))
    with atomic_path(out / "propagation.csv") as tmp:
        table.to_csv(tmp, index=False, float_format="%.6g")
    if not keep_runs:
        for f in table["file"]:
            if f not in keep:
                (out / f).unlink(missing_ok=True)
    wall = time.perf_counter() - t_start
    head = per_variant[variants[0]]
    summary = {"study": "propagation", "size": size, "seeds": int(seeds),
               "positions": positions, "variants": per_variant, "out": str(out),
               **files, "n_runs": len(table), "wall_s": wall, "bed_wall_s": bed_wall,
               "run_wall_s": float(np.nansum(table["wall_s"])),
               "constants": head["constants"], "checks": head["checks"],
               "all_passed": head["all_passed"],
               "runs": json.loads(table.to_json(orient="records"))}
    summary["beds"] = bed_info
    summary["failed"] = int(outcome.counts.get("error", 0) + outcome.counts.get("killed", 0))
    timing = (f"Wall time of this call: {wall:.0f} s (beds {bed_wall:.0f} s, runs "
              f"{summary['run_wall_s']:.0f} s, the rest analysis and figures).")
    write_text_atomic(out / "report.md", "\n\n".join([timing] + reports))
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=1, default=str))
    summary["report"] = str(out / "report.md")
    return summary


def showcase(table: pd.DataFrame, targets=(0.05, 0.3, 1.0)) -> dict:
    """Row index of the run nearest (in log M') to each target M' (the paper's Fig. vary-M
    shows M' ~ 0.1, 0.3, 0.6; the study's ends, 0.05 and 1, show the contrast between a
    filamentary and a dense front more clearly); runs without a front are skipped."""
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




class PropagationStudy:
    """The registry entry of the propagation study (`granimpact reproduce propagation`)."""

    name = "propagation"
    title = "Front speed and participation of alpha = 1.4 impacts against M'"

    def run(self, out: str | Path | None = None, *, quick: bool = False, repeats: int | None = None,
            vary: str | None = None, scheduler: str | None = None, workers: int | None = None,
            threads: int | None = None, cache_dir: str | Path | None = None, progress=None) -> dict:
        """Run (or resume) the study; ``repeats`` are bed seeds per material (``vary`` None or
        'seed') or drop positions per bed (``vary`` 'x')."""
        if vary not in (None, "seed", "x"):
            raise InputError(f"vary: the propagation study repeats over bed seeds (--vary seed) "
                             f"or drop positions (--vary x), got {vary!r}")
        if repeats is not None and repeats < 1:
            raise InputError(f"repeats must be >= 1, got {repeats}")
        out = Path(out) if out is not None else Path("reproduce") / (
            f"propagation{'-quick' if quick else ''}")
        seeds, positions = (None, repeats) if vary == "x" else (repeats, None)
        return run_propagation(out, quick=quick, seeds=seeds, positions=positions,
                               threads=threads, cache_dir=cache_dir, progress=progress,
                               scheduler=scheduler, workers=workers)


register(PropagationStudy())
