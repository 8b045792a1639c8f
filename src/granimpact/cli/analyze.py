"""``granimpact analyze``: grain-scale force analysis of runs (fluctuations, space-time, P).

Units: DEM run files are in d (length), m (grain mass) and tau_c (time), forces in m d/tau_c^2;
plain CSV/NPZ inputs keep their own units (the results are in the same units).
Every command prints a summary (``--json``: exactly one JSON object on stdout) and, with
``--out DIR``, writes its plot there (PNG, written atomically).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import List, Optional

import typer

from .common import JSON_HELP, emit

app = typer.Typer(
    help="Grain-scale force analysis: force fluctuations, space-time maps and front speed, "
    "participation ratio. DEM units: d, m, tau_c (forces m d/tau_c^2).",
    no_args_is_help=True,
)

OUT_HELP = "Folder for the plot (PNG); nothing is written without it."


def _save(fig, out: Optional[Path], name: str) -> Optional[str]:
    if out is None:
        return None
    from .._util.plotting import save

    return str(save(fig, Path(out) / name, ("png",), dpi=120)[0])


def _theory(path: Path, v_f: float) -> dict:
    """t_c, M' and v_f/(d/t_c) from a DEM run's contact config (empty for plain files)."""
    if path.suffix.lower() == ".npz":
        return {}
    try:
        from ..io.runfile import load_run
        from ..models.propagation import collision_time

        run = load_run(path)
        cfg = run.config
        k = float(cfg["contact"]["stiffness"])
        alpha = float(cfg["contact"]["alpha"])
        v0 = float(cfg["intruder"]["v0"])
        tc = collision_time(k, alpha, 0.5, v0)  # two mean grains: convention 'a' 
    except Exception:  # theory is a bonus; a run without these fields still gets its map
        return {}
    return {"alpha": alpha, "stiffness": k, "v0": v0, "t_c": tc, "m_prime": v0 * tc,
            "d_over_t_c": 1.0 / tc, "v_f_over_d_t_c": v_f * tc if math.isfinite(v_f) else None}


#: Units of the space-time summary (DEM run files and NPZ frames are both in DEM units).
_MAP_UNITS = {**dict.fromkeys(("v_f", "v_f_err", "v_f_err_ols", "v_f_lab", "intruder_speed",
                               "d_over_t_c"), "d/tau_c"),
              **dict.fromkeys(("t0", "t_c"), "tau_c"),
              **dict.fromkeys(("L_d", "L_d_err", "L_d_err_ols", "r_min", "r_max",
                               "dr", "kernel_width"), "d"),
              **dict.fromkeys(("m_prime", "v_f_over_d_t_c", "alpha"), "1"),
              "direction": "rad", "slice_width": "rad", "stiffness": "m g/d", "v0": "d/tau_c"}


@app.command("fluctuations")
def fluctuations_cmd(
    runs: List[Path] = typer.Argument(..., help="Run files (DEM .h5), or CSV (columns t,F) / NPZ (t, F) force signals; pooled."),
    slow: str = typer.Option("poly", help="F_slow: 'poly' (polynomial fit) or 'savgol' (smoothing)."),
    order: int = typer.Option(3, help="Polynomial degree of F_slow, in [0, 12]."),
    window: Optional[float] = typer.Option(None, help="Savgol window [tau_c]."),
    min_slow_fraction: float = typer.Option(0.1, help="Use samples with F_slow > this x max(F_slow), in [0, 1)."),
    max_lag: Optional[float] = typer.Option(None, help="Largest autocorrelation lag (tau_c); default half the first run."),
    tau_method: str = typer.Option("efold", help="tau_d: 'efold' (first 1/e crossing), 'fit' (exp fit) or 'integral'."),
    tail_min: float = typer.Option(1.0, help="Lower edge of the exponential tail fit of P(eta)."),
    bins: int = typer.Option(60, help="PDF bins, in [3, 10000]."),
    component: str = typer.Option("fy", help="Run files: force component 'fy' (vertical drag, default), 'fx' or 'magnitude'."),
    all_times: bool = typer.Option(False, "--all-times", help="Run files: keep samples after the intruder stops (vz <= 0)."),
    t_min: Optional[float] = typer.Option(None, help="Analyse only t >= t_min [tau_c]."),
    t_max: Optional[float] = typer.Option(None, help="Analyse only t <= t_max [tau_c]."),
    out: Optional[Path] = typer.Option(None, help=OUT_HELP),
    json_: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """Force fluctuations eta = F/F_slow pooled over RUNS: autocorrelation decay time tau_d (tau_c) and the exponential tail of P(eta)."""
    from ..analysis.signals import ForceFluctuations, read_signal
    from ..errors import InputError

    t_range = None
    if t_min is not None or t_max is not None:
        t_range = (-math.inf if t_min is None else t_min, math.inf if t_max is None else t_max)
    ff = ForceFluctuations(slow=slow, order=order, window=window,
                           min_slow_fraction=min_slow_fraction, max_lag=max_lag,
                           tau_method=tau_method, bins=bins, tail_min=tail_min, t_range=t_range)
    if not runs:
        raise InputError("runs: need at least one file")
    for p in runs:
        t, F = read_signal(p, component=component, until_stop=not all_times)
        ff.compute(t, F, reset=False)
    summary = ff.summary
    summary["plot"] = _save(ff.plot(), out, "fluctuations.png")
    # Run files are in DEM units; CSV/NPZ signals keep whatever time unit they were written in.
    tu = "tau_c" if all(Path(p).suffix.lower() == ".h5" for p in runs) else "time unit of the input"
    summary["units"] = {**dict.fromkeys(("dt", "tau_d", "tau_efold", "tau_fit", "tau_integral"), tu),
                        **dict.fromkeys(("eta_mean", "eta_std", "tail_min", "tail_scale",
                                         "tail_scale_err", "tail_rate", "tail_rate_lsq"), "1")}
    emit(summary, json_, title="force fluctuations")


def _spacetime(run, quantity, slice_width, direction, r_min, r_max, dr, kernel, kernel_width,
               normalize, origin, distance, t_min, t_max):
    from ..analysis.spacetime import SpaceTime, read_frames

    frames = read_frames(run, quantity, t_min, t_max)
    st = SpaceTime(slice_width=slice_width, direction=direction, r_min=r_min, r_max=r_max, dr=dr,
                   kernel=kernel, kernel_width=kernel_width, normalize=normalize, origin=origin,
                   distance=distance)
    return frames, st.compute(frames)


_Q = typer.Option("force", help="Per-grain scalar: 'force' (sum of |contact forces|, m d/tau_c^2), 'pressure' or 'shear' (Love-Weber stress, force/length).")
_SW = typer.Option(math.pi / 8, help="Full angle of the slice below the intruder (radians), in (0, 2 pi].")
_DIR = typer.Option(0.0, help="Slice centre, angle from straight down (radians).")
_RMIN = typer.Option(0.0, help="Smallest distance of the map (d).")
_RMAX = typer.Option(30.0, help="Largest distance of the map (d).")
_DR = typer.Option(0.5, help="Distance bin spacing (d).")
_K = typer.Option("gaussian", help="Coarse-graining kernel in distance: 'gaussian' or 'lucy'.")
_KW = typer.Option(1.0, help="Kernel width (d): Gaussian std, or Lucy support.")
_NORM = typer.Option("mean", help="'mean' (area-weighted mean per grain), 'area' (per unit area) or 'sum' (per unit distance).")
_ORIG = typer.Option("intruder", help="Distance origin: 'intruder' (co-moving) or 'fixed' (first frame).")
_DIST = typer.Option("surface", help="Distance from the intruder 'surface' or 'center'.")
_FM = typer.Option("threshold", help="Front arrival: 'threshold' (first crossing) or 'peak' (time of maximum).")
_FT = typer.Option(0.5, help="Arrival level as a fraction of each bin's amplitude, in (0, 1).")
_BL = typer.Option("first", help="Baseline per bin: 'first' frame, 'min' over time, or 'none'.")
_FRMIN = typer.Option(None, help="Fit the front / decay only for r >= this (d); default 2 kernel widths.")
_FRMAX = typer.Option(None, help="Fit the front / decay only for r <= this (d); default r_max.")
_MA = typer.Option(0.05, help="Drop bins whose amplitude is below this fraction of the largest, in [0, 1].")
_TMIN = typer.Option(None, help="Use frames with t >= t_min [tau_c].")
_TMAX = typer.Option(None, help="Use frames with t <= t_max [tau_c].")


@app.command("spacetime")
def spacetime_cmd(
    run: Path = typer.Argument(..., help="DEM run file, or NPZ frames (t, pos, value, intruder_pos[, intruder_radius, width])."),
    quantity: str = _Q, slice_width: float = _SW, direction: float = _DIR, r_min: float = _RMIN,
    r_max: float = _RMAX, dr: float = _DR, kernel: str = _K, kernel_width: float = _KW,
    normalize: str = _NORM, origin: str = _ORIG, distance: str = _DIST,
    front_method: str = _FM, threshold: float = _FT, baseline: str = _BL,
    fit_r_min: Optional[float] = _FRMIN, fit_r_max: Optional[float] = _FRMAX,
    min_amplitude: float = _MA, t_min: Optional[float] = _TMIN, t_max: Optional[float] = _TMAX,
    intensity: str = typer.Option("integral", help="Pulse intensity: 'integral' over time or 'peak'."),
    out: Optional[Path] = typer.Option(None, help=OUT_HELP),
    json_: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """Space-time map below the intruder: front speed v_f +- error (d/tau_c) and decay length L_d (d) of the pulse intensity."""
    from ..errors import InputError

    frames, st = _spacetime(run, quantity, slice_width, direction, r_min, r_max, dr, kernel,
                            kernel_width, normalize, origin, distance, t_min, t_max)
    r_range = (2 * kernel_width if fit_r_min is None else fit_r_min,
               r_max if fit_r_max is None else fit_r_max)
    front = st.front(front_method, threshold, baseline, r_range, min_amplitude)
    summary = {"n_frames": len(frames), **st.config(), **front.summary}
    t_fit = (float(front.t0 + r_range[0] / front.v_f), float(front.t0 + r_range[1] / front.v_f))
    u = st.intruder_speed(t_fit)
    summary["intruder_speed"] = u
    summary["v_f_lab"] = front.v_f + u if origin == "intruder" else front.v_f
    try:
        summary.update(st.decay(None, r_range, intensity, baseline).summary)
    except InputError as exc:
        summary.update({"L_d": None, "L_d_err": None, "decay_error": str(exc)})
    summary.update(_theory(Path(run), summary["v_f_lab"]))
    if out is not None:
        from .._util.plotting import new_figure

        fig = new_figure(figsize=(11, 3.8))
        a1, a2 = fig.subplots(1, 2)
        st.plot(a1, front=front)
        if summary.get("L_d") is not None:
            st.decay(None, r_range, intensity, baseline).plot(a2)
        summary["plot"] = _save(fig, out, "spacetime.png")
    else:
        summary["plot"] = None
    summary["units"] = _MAP_UNITS
    emit(summary, json_, title="space-time map")


@app.command("participation")
def participation_cmd(
    run: Path = typer.Argument(..., help="DEM run file, or NPZ frames (t, pos, value, intruder_pos[, intruder_radius, width])."),
    threshold: float = typer.Option(2.0, help="'Large' force: f > threshold x f_ref, > 0."),
    reference: str = typer.Option("bed", help="f_ref: 'bed' (mean over all grains of the frame), 'region', or a number (m d/tau_c^2)."),
    region_width: float = typer.Option(math.pi, help="Angle of the region below the intruder (radians), in (0, 2 pi]."),
    front_speed: Optional[float] = typer.Option(None, help="Use r_front = v_f (t - t0) with this v_f (d/tau_c) instead of measuring it."),
    front_t0: float = typer.Option(0.0, help="t0 of the given front [tau_c]."),
    min_grains: int = typer.Option(5, help="Frames with fewer grains in the region get P = NaN."),
    quantity: str = _Q, slice_width: float = _SW, r_max: float = _RMAX, dr: float = _DR,
    kernel: str = _K, kernel_width: float = _KW, front_method: str = _FM,
    front_threshold: float = typer.Option(0.5, help="Front arrival level (fraction of amplitude), in (0, 1)."),
    t_min: Optional[float] = _TMIN, t_max: Optional[float] = _TMAX,
    out: Optional[Path] = typer.Option(None, help=OUT_HELP),
    json_: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """Participation ratio P(t): fraction of grains with force > threshold x f_ref between the intruder and the front (measured from the space-time map unless --front-speed)."""
    from ..analysis.network import Participation
    from ..analysis.spacetime import read_frames
    from ..errors import InputError

    ref: object = reference
    if reference not in ("bed", "region"):
        try:
            ref = float(reference)
        except ValueError:
            raise InputError(
                f"reference: must be 'bed', 'region' or a number > 0, got {reference!r}"
            ) from None
    if front_speed is None:
        frames, st = _spacetime(run, quantity, slice_width, 0.0, 0.0, r_max, dr, kernel,
                                kernel_width, "mean", "intruder", "surface", t_min, t_max)
        front = st.front(front_method, front_threshold, "first", (2 * kernel_width, r_max))
        v_f, t0, source = front.v_f, front.t0, "measured"
        if quantity != "force":  # P always counts the per-grain contact force
            frames = read_frames(run, "force", t_min, t_max)
    else:
        if not front_speed > 0:
            raise InputError(f"front_speed: must be > 0 (d/tau_c), got {front_speed}")
        frames = read_frames(run, "force", t_min, t_max)
        v_f, t0, source = float(front_speed), float(front_t0), "given"
    pa = Participation(threshold=threshold, reference=ref, slice_width=region_width, r_max=r_max,
                       min_grains=min_grains)
    pa.compute(frames, lambda t: v_f * (t - t0))
    summary = {**pa.summary, "v_f": v_f, "t0": t0, "front_source": source,
               "n_frames": len(frames), "t": pa.t, "P": pa.P}
    summary["plot"] = _save(pa.plot(), out, "participation.png")
    summary["units"] = {**{k: _MAP_UNITS[k] for k in ("v_f", "t0", "slice_width")}, "t": "tau_c",
                        **dict.fromkeys(("P_mean", "P_max", "P_pooled", "P"), "1")}
    emit(summary, json_, title="participation ratio")
