"""Force fluctuations on the intruder: tau_d, the PDF of eta and the pulse decay length L_d, pooled over run files, with their checks."""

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
from .propagation_checks import R_FIT_MIN, WALL_MARGIN, _ok, run_frames
from .propagation_report import _f, _save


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
    return [Check("ld_over_tau", "L_d/τ_d lies between the intruder speed and v_f", bool(ok.all()), detail)]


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

    from ..analysis.spacetime import fit_decay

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


def fluctuation_statistics(runs: Sequence, out: str | Path | None = None, tail_min: float = 1.0, order: int = 3,
                           min_frames: int = 20, max_frame_spacing: float = 1.0,
                           r_fit: tuple[float, float] = (R_FIT_MIN, 20.0),
                           n_pulses: int = 8) -> dict:
    """Force-fluctuation statistics of a list of run files.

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
    from ..analysis.signals import ForceFluctuations, force_signal
    from ..analysis.spacetime import SpaceTime
    from ..io.runfile import load_run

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
    pooled = allf.summary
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
        fig = new_figure((12, 3.6))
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


def make_fluctuation_runs(out: str | Path, speeds=(0.3, 0.7, 1.0), t_max: float = 30.0,
                          snapshot_every: float = 0.5, cache_dir: str | Path | None = None, threads=None,
                          base: ImpactConfig | None = None, scheduler: str | None = None,
                          workers: int | None = None, progress=None) -> list[Path]:
    """Short impacts with dense snapshots on the default bed (6000 grains, alpha = 1), for L_d
    and v_f when the available runs have sparse snapshots; run as a sweep in ``out`` (finished
    runs of the same config are reused). Returns the run files."""
    base = base or ImpactConfig()
    jobs = []
    for k, v0 in enumerate(speeds):
        params = {"intruder.v0": float(v0), "run.t_max": float(t_max),
                  "run.snapshot_every": float(snapshot_every), "run.checkpoint_every": 1e9}
        cfg = apply_params(base, params)
        jobs.append(Job(f"dense_v0={v0:g}-{config_hash(cfg.model_dump())[:8]}", f"v0={v0:g}",
                        k, params, cfg))
    spec = SweepSpec(name="fluctuation-runs", base=base, jobs=jobs, retries=2)
    run_sweep(spec, out, scheduler=scheduler, workers=workers, threads=threads,
              cache_dir=cache_dir, progress=progress)
    return [Path(out) / "runs" / f"{j.run_id}.h5" for j in jobs]
