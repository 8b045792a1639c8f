"""The closed-loop check: simulate an impact, film it synthetically, analyse the film like an
experiment, and compare every measurement with the simulation's own truth.

Steps: a small bed and impact (DEM) with a snapshot every ``frame_every`` tau_c; every snapshot
rendered (SI through ``UnitSystem``, blur and noise on); the intruder tracked; z(t) compared with
the run's z; the Poncelet law with constant f0 and h fitted (:func:`drag_fit`) to the filtered
v, a of the tracked and of the true trajectory, the same filter for both; the summed intensity under the intruder compared with the true contact force on
it (both filtered the same way); and a few grains of the most loaded frame, re-rendered at a
higher resolution, inverted and compared with their true contact forces.

Thresholds are fixed below, before any run, from the error each step is allowed to add.
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..units import UnitSystem
from ._runs import load_run
from .frames import Calibration
from .invert import invert_frame, problems_from_snapshot
from .render import Optics, render_snapshot, view_for
from .shapes import Outline
from .signals import intensity_signal, rescale
from .track import track

# thresholds (fixed before the run; see docs/photoelastic.md)
MAX_Z_RMS_PX = 0.5          # tracked vs true depth: a synthetic film is tracked to < 0.1 px without
                            # noise; 0.5 px allows the fringes and 2 % noise next to the edge
MAX_F0_REL = 0.15           # Poncelet f0 and h from the film vs from the true trajectory; the
MAX_H_REL = 0.25            # h error is larger: it comes from the curvature of v(z)
MIN_SIGNAL_CORR = 0.8       # filtered intensity vs filtered true force on the intruder
MAX_FORCE_ERR_MEDIAN = 0.10  # inverted forces, relative, median over the resolved contacts
MAX_ANGLE_ERR_MEDIAN = 5.0   # degrees
SIGNAL_DEPTH_D = 1.0         # the intensity region: the first layer of grains under the intruder,
SIGNAL_HALF_ANGLE_DEG = 45.0  # within 45 degrees of straight down (they carry its vertical load)


def drag_fit(t, v, a, mass: float, g: float, v_min_frac: float = 0.1) -> dict:
    """The Poncelet law with constant f0 and h, m a = m g - f0 - h v^2, fitted by linear least
    squares to the filtered (v, a) of one descent (t >= 0, v > v_min_frac max v): SI in, f0 in
    N and h in kg/m out. One trajectory suffices because v sweeps from v0 down."""
    t, v, a = (np.asarray(x, float) for x in (t, v, a))
    sel = (t >= 0) & (v > v_min_frac * np.max(v))
    first_stop = np.flatnonzero((t >= 0) & (v <= 0))
    if first_stop.size:
        sel &= t < t[first_stop[0]]
    A = np.column_stack([np.ones(sel.sum()), v[sel] ** 2])
    (c0, c1), *_ = np.linalg.lstsq(A, a[sel], rcond=None)
    return {"f0": float(mass * (g - c0)), "h": float(-mass * c1), "n": int(sel.sum())}


@dataclass
class Check:
    name: str
    value: float
    threshold: float
    sense: str  # "<=" or ">="

    @property
    def passed(self) -> bool:
        if not math.isfinite(self.value):
            return False
        return self.value <= self.threshold if self.sense == "<=" else self.value >= self.threshold

    def as_dict(self) -> dict:
        return {"name": self.name, "value": self.value, "threshold": self.threshold,
                "sense": self.sense, "passed": self.passed}


@dataclass
class ClosedLoopResult:
    """``summary`` (numbers), ``checks`` (PASS/FAIL), ``report`` (text), ``figures`` (name ->
    matplotlib Figure, made on demand by :meth:`plot`), and the intermediate results."""

    summary: dict
    checks: list
    data: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    def to_frame(self):
        import pandas as pd

        return pd.DataFrame([c.as_dict() for c in self.checks])

    @property
    def report(self) -> str:
        lines = ["closed-loop photoelastic check", ""]
        w = max(len(c.name) for c in self.checks)
        for c in self.checks:
            lines.append(f"{c.name:<{w}}  {c.value:10.4g}  {c.sense} {c.threshold:<8g} "
                         f"{'PASS' if c.passed else 'FAIL'}")
        lines += ["", *(f"{k}: {v}" for k, v in self.summary.items() if not isinstance(v, (dict, list)))]
        return "\n".join(lines)

    def plot(self) -> dict:
        from .._util.plotting import new_figure

        d = self.data
        figs = {}
        fig = new_figure((6, 6))
        ax = fig.subplots(2, 1, sharex=True)
        ax[0].plot(d["t"] * 1e3, d["z_true"] * 1e3, "k-", label="simulation")
        ax[0].plot(d["t"] * 1e3, d["track"].z * 1e3, "r.", ms=3, label="tracked from frames")
        ax[0].set_ylabel("z [mm]")
        ax[0].legend()
        s = d["signal_scaled"]
        ax[1].plot(d["t_sig"] * 1e3, d["force_filtered"], "k-", label="true force (filtered)")
        ax[1].plot(d["t_sig"] * 1e3, s, "r-", label="intensity, rescaled")
        ax[1].set_xlabel("t [ms]")
        ax[1].set_ylabel("F [N]")
        ax[1].legend()
        figs["closed_loop"] = fig
        fig2 = new_figure((4, 4))
        a2 = fig2.add_subplot()
        a2.imshow(d["frame_max"], cmap="gray", vmin=0, vmax=1)
        a2.set_title("most loaded frame")
        a2.axis("off")
        figs["frame"] = fig2
        return figs

    def save(self, out) -> list:
        from ..fileio import atomic_path

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        files = []
        with atomic_path(out / "report.txt") as tmp:
            tmp.write_text(self.report + "\n")
        files.append(out / "report.txt")
        for name, fig in self.plot().items():
            with atomic_path(out / f"{name}.png", suffix=".png") as tmp:
                fig.savefig(tmp, dpi=110)
            files.append(out / f"{name}.png")
        return files


def _front_speeds(run, snaps, frames, view, units, optics, tr, px_per_d):
    """v_f (d/tau_c) and its error from the space-time map of per-grain G^2 forces in the film,
    and from the run's own grain forces, over the first 6 tau_c. The grain centres are the
    run's (an experiment would detect them in each frame)."""
    from ..analysis.frames import frames_from_run
    from ..analysis.spacetime import SpaceTime
    from .signals import calibrate_g2, g2_spacetime_frames

    sel = [k for k, s in enumerate(snaps) if -0.5 <= s.t <= 6.0]
    g = np.flatnonzero(snaps[0].kind == 0)
    centres = np.stack([np.column_stack(view.to_pixel(snaps[k].pos[g, 0] * units.d,
                                                      snaps[k].pos[g, 1] * units.d)) for k in sel])
    radii = run.radius[g] * px_per_d
    cal = calibrate_g2(float(np.median(radii)), view.pixel, optics)
    sub = type(tr)(**{**tr.__dict__, "col": tr.col[sel], "row": tr.row[sel]})
    film = g2_spacetime_frames([frames[k] for k in sel], [snaps[k].t * units.tau_c for k in sel],
                               centres, radii, cal, sub, view.pixel, units,
                               width=float(run.box["width"]) * units.d)
    truth = frames_from_run(run, "force", indices=[int(np.flatnonzero(np.isclose(run.snapshot_times, snaps[k].t))[0]) for k in sel])
    depth = 0.6 * float(run.config["bed"]["height"])
    st = dict(slice_width=np.pi / 4, r_max=depth + 2, dr=0.5)
    out = []
    for fr in (film, truth):
        front = SpaceTime(**st).compute(fr).front(r_range=(1.0, depth))
        out += [front.v_f, front.v_f_err]
    return tuple(out)


def _impact(out: Path, quick: bool, frame_every: float):
    from ..config import ImpactConfig
    from ..dem import prepare_bed, run_impact

    n, width, height = (200, 16.0, 16.0) if quick else (400, 24.0, 24.0)
    cfg = ImpactConfig.model_validate(dict(
        bed=dict(n=n, width=width, height=height, settle_ke=1e-6, relax_time=20.0),
        intruder=dict(diameter=5.0, v0=0.7, gap=1.0),
        run=dict(t_max=12.0, threads=1, snapshot_every=frame_every)))
    bed = prepare_bed(cfg, cache_dir=out / "beds", threads=1)
    path = out / "impact.h5"
    run_impact(cfg, out=path, bed=bed)
    return load_run(path)


def run_closed_loop(quick: bool = False, out=None, units: UnitSystem | None = None,
                    optics: Optics | None = None, px_per_d: float = 12.0, frame_every: float = 0.1,
                    n_invert: int | None = None, progress=None) -> ClosedLoopResult:
    """Run the whole check (about 20 s with ``quick``, a minute without); ``out`` keeps the run
    file and beds (default: a temporary folder)."""
    t_wall = time.perf_counter()
    units = units or UnitSystem()
    optics = optics or Optics(noise=0.02, seed=1)
    tmp = None
    if out is None:
        tmp = tempfile.TemporaryDirectory(prefix="granimpact-pe-")
        out = tmp.name
    out = Path(out)
    say = progress or (lambda msg: None)
    try:
        say("simulating the impact")
        run = _impact(out, quick, frame_every)
        times = np.asarray(run.snapshot_times)
        uniform = np.abs(np.diff(times) - frame_every) < 1e-6
        keep = np.concatenate([[True], np.cumprod(uniform).astype(bool)])  # drop the final extra
        snaps = [run.snapshot(k) for k in np.flatnonzero(keep)]
        ii = snaps[0].intruder_index
        R_d = float(run.radius[ii])
        y_top = float(snaps[0].pos[ii, 1]) + R_d + 0.5
        view = view_for(snaps[0], units, px_per_d, y_max=y_top)
        say(f"rendering {len(snaps)} frames of {view.shape[1]} x {view.shape[0]} px")
        t0 = time.perf_counter()
        frames = [render_snapshot(s, units, optics, view, k).image for k, s in enumerate(snaps)]
        render_s = (time.perf_counter() - t0) / len(snaps)
        t = np.array([s.t for s in snaps]) * units.tau_c
        s = run.series
        z_true = np.interp(t / units.tau_c, s["t"], s["z"]) * units.d
        # the bed surface is where the lowest point of the intruder is at first contact
        y_low0 = (np.interp(0.0, s["t"], s["y"]) - R_d) * units.d
        surface_row = float(view.to_pixel(0.0, y_low0)[1])
        fps = 1.0 / (frame_every * units.tau_c)
        cutoff = 0.5 / units.tau_c  # the DEM's force fluctuations live on tau_c; keep the slower part
        cal = Calibration(pixel_size=view.pixel, frame_rate=fps, t0=float(t[0]), surface_row=surface_row)
        outline = Outline.disk(R_d * px_per_d)
        say("tracking")
        tr = track(frames, outline, cal, cutoff=cutoff)
        z_rms_px = float(np.sqrt(np.mean((tr.z - z_true) ** 2)) / view.pixel)

        say("fitting the Poncelet law")
        from .filters import derivatives, lowpass

        m_kg = run.intruder_mass * units.grain_mass
        g_si = run.g * units.acceleration
        dt = 1.0 / fps
        _, v_true, a_true = derivatives(z_true, dt, cutoff)
        fit_tr = drag_fit(tr.t, tr.v, tr.a, m_kg, g_si)
        fit_true = drag_fit(t, v_true, a_true, m_kg, g_si)
        f0_rel = abs(fit_tr["f0"] - fit_true["f0"]) / abs(fit_true["f0"])
        h_rel = abs(fit_tr["h"] - fit_true["h"]) / abs(fit_true["h"])

        say("force signal")
        sig = intensity_signal(frames, tr, depth=SIGNAL_DEPTH_D * px_per_d,
                               half_angle=math.radians(SIGNAL_HALF_ANGLE_DEG), cutoff=cutoff)
        F_true = np.interp(t / units.tau_c, s["t"], s["fy"]) * units.force
        F_f = lowpass(F_true, dt, cutoff)
        stop = float(run.summary.get("t_stop", np.nan)) * units.tau_c
        win = (t >= 0) & (t <= (stop if math.isfinite(stop) else t[-1]))
        a, b, corr = rescale(sig.filtered["all"][win], F_f[win])

        say("front speed from G^2")
        vf_film, vf_film_err, vf_true, vf_true_err = _front_speeds(run, snaps, frames, view, units,
                                                                   optics, tr, px_per_d)
        vf_rel = abs(vf_film - vf_true) / vf_true

        say("inverting grains")
        k_max = int(np.argmax(np.interp(t / units.tau_c, s["t"], s["fy"])))
        snap = snaps[k_max]
        start = np.zeros(len(snap.radius) + 1, int)
        c = snap.contacts
        for arr in (c["i"], c["j"]):
            np.add.at(start, np.asarray(arr) + 1, 1)
        deg = np.diff(np.cumsum(start))
        load = np.asarray(snap.load)
        # grains partly hidden by the intruder or a wall are left out; the grains are accelerating
        # during the impact, so force balance is not imposed (balance = 0)
        dark = np.flatnonzero(snap.kind != 0)
        hidden = np.zeros(len(snap.radius), bool)
        hidden[np.asarray(c["i"])[np.isin(c["j"], dark)]] = True
        hidden[np.asarray(c["j"])[np.isin(c["i"], dark)]] = True
        cand = np.flatnonzero((snap.kind == 0) & (deg >= 2) & (deg <= 5) & ~hidden)
        n_inv = n_invert or (4 if quick else 10)
        bodies = cand[np.argsort(-load[cand])][:n_inv]
        zoom = 30.0
        zview = view_for(snap, units, zoom, y_max=y_top)
        zimg = render_snapshot(snap, units, optics, zview, 999).image
        probs = problems_from_snapshot(snap, zview, units, bodies)
        fits = invert_frame(zimg, probs, zview.pixel, optics, balance=0.0)
        ferr, aerr, secs, ferr_strong, aerr_strong, ferr_of_max = [], [], [], [], [], []
        for ft in fits:
            e = ft.errors()
            fmax = ft.problem.true_f.max()
            ok = ft.problem.true_f >= 0.1 * fmax  # weaker contacts leave almost no fringes
            strong = ft.problem.true_f >= 0.3 * fmax
            ferr += list(e["force_rel_err"][ok])
            aerr += list(e["angle_err_deg"][ok])
            ferr_strong += list(e["force_rel_err"][strong])
            aerr_strong += list(e["angle_err_deg"][strong])
            ferr_of_max += list(np.abs(ft.f - ft.problem.true_f)[ok] / fmax)
            secs.append(ft.seconds)
        checks = [
            Check("z rms tracked vs true [px]", z_rms_px, MAX_Z_RMS_PX, "<="),
            Check("f0 relative error", f0_rel, MAX_F0_REL, "<="),
            Check("h relative error", h_rel, MAX_H_REL, "<="),
            Check("signal-force correlation", corr, MIN_SIGNAL_CORR, ">="),
            Check("inverted force error, median", float(np.median(ferr)), MAX_FORCE_ERR_MEDIAN, "<="),
            Check("inverted angle error, median [deg]", float(np.median(aerr)), MAX_ANGLE_ERR_MEDIAN, "<="),
        ]
        summary = {
            "quick": quick, "grains": int(np.sum(run.kind == 0)), "frames": len(frames),
            "frame_px": list(view.shape), "frame_rate_hz": fps, "cutoff_hz": cutoff,
            "render_s_per_frame": render_s, "z_rms_px": z_rms_px,
            "z_max_err_px": float(np.max(np.abs(tr.z - z_true)) / view.pixel),
            "f0_tracked_N": fit_tr["f0"], "f0_true_N": fit_true["f0"],
            "h_tracked_kg_m": fit_tr["h"], "h_true_kg_m": fit_true["h"],
            "v_f_film_d_tau": vf_film, "v_f_film_err": vf_film_err, "v_f_true_d_tau": vf_true,
            "v_f_true_err": vf_true_err, "v_f_rel_diff": vf_rel,
            "signal_force_corr": corr, "signal_scale_N": a, "signal_offset_N": b,
            "inverted_grains": len(fits), "inverted_contacts": len(ferr),
            "force_err_median": float(np.median(ferr)), "force_err_max": float(np.max(ferr)),
            "angle_err_median_deg": float(np.median(aerr)), "angle_err_max_deg": float(np.max(aerr)),
            "force_err_of_grain_max_max": float(np.max(ferr_of_max)),
            "strong_contacts": len(ferr_strong), "strong_force_err_max": float(np.max(ferr_strong)),
            "strong_angle_err_max_deg": float(np.max(aerr_strong)),
            "seconds_per_grain": float(np.mean(secs)), "wall_s": time.perf_counter() - t_wall,
            "passed": None,
        }
        res = ClosedLoopResult(summary, checks, data={
            "t": t, "z_true": z_true, "track": tr, "t_sig": t[win], "force_filtered": F_f[win],
            "signal_scaled": a * sig.filtered["all"][win] + b, "frame_max": frames[k_max],
            "fits": fits})
        res.summary["passed"] = res.passed
        return res
    finally:
        if tmp is not None:
            tmp.cleanup()
