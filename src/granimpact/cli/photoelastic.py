"""CLI of the photoelastic pipeline: render, track, g2, invert, closed-loop.

``granimpact photoelastic render|g2|invert|closed-loop`` and ``granimpact track``. Images are in
SI: pixel size in m, f_sigma in N/m, frame rate in Hz; forces in N.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import typer

from .common import JSON_HELP, console, emit

Opt = typer.Option
Arg = typer.Argument

app = typer.Typer(help="Photoelastic images: render run files as films, measure forces from frames "
                  "(SI units: m, s, N; f_sigma in N/m).", no_args_is_help=True)


def register(root: typer.Typer) -> None:
    root.add_typer(app, name="photoelastic")
    root.command("track")(track_cmd)


def _pair(text: Optional[str], name: str):
    from ..errors import InputError

    if text is None:
        return None
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"{name}: expected two numbers A,B, got {text!r}") from None
    return a, b


def _optics(f_sigma, field, noise, blur, base, gap_level, light, gradient, seed):
    from ..photoelastic.render import Optics

    return Optics(f_sigma=f_sigma, field=field, noise=noise, blur=blur, base=base,
                  gap_level=gap_level, light=light, gradient=_pair(gradient, "--gradient") or (0.0, 0.0),
                  seed=seed)


F_SIGMA = Opt(500.0, "--f-sigma", help="Material fringe value f_sigma [N/m] (stress x thickness per fringe order), > 0.")
FIELD = Opt("dark", "--field", help="Polariscope: dark (sin^2) or bright (cos^2).")
BLUR = Opt(0.7, "--blur", help="Gaussian blur sigma [px], >= 0.")
BASE = Opt(0.25, "--base", help="Light of an unloaded grain in dark field [fraction of full scale], in [0, 1).")
GAP = Opt(0.4, "--gap-level", help="Light between grains [fraction of full scale], in [0, 1].")
LIGHT = Opt(1.0, "--light", help="Full-scale light level I0, in (0, 1].")


def _progress(description: str, total: int, enabled: bool = True):
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    prog = Progress(TextColumn(description), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                    console=console, disable=not enabled)
    return prog


@app.command("render")
def render_cmd(
    run: Path = Arg(..., help="Run file (.h5) with snapshots (granimpact impact --snapshot-every ...)."),
    out: Path = Opt(..., "--out", help="Folder for the frames, calibration.json and truth.csv."),
    movie: Optional[Path] = Opt(None, "--movie", help="Also write this MP4 (8-bit, H.264)."),
    fps: float = Opt(25.0, "--fps", help="Playback frame rate of the movie [frames/s], > 0."),
    px_per_d: float = Opt(10.0, "--px-per-d", help="Pixels per mean grain diameter d, > 0 (1000 px for a 100 d box at 10)."),
    d: Optional[float] = Opt(None, "--d", help="Mean grain diameter d [m], > 0; default the run's (4 mm). Grain mass scales as d^2."),
    fmt: str = Opt("png", "--format", help="Frame files: png or tif (16-bit grey)."),
    f_sigma: float = F_SIGMA, field: str = FIELD,
    noise: float = Opt(0.0, "--noise", help="Gaussian noise sigma [fraction of full scale], >= 0."),
    blur: float = BLUR, base: float = BASE, gap_level: float = GAP, light: float = LIGHT,
    gradient: Optional[str] = Opt(None, "--gradient", help="Lighting gradient GX,GY: fractional change across width and height."),
    seed: int = Opt(0, "--seed", help="Noise seed (frame k uses seed + k)."),
    as_json: bool = Opt(False, "--json", help=JSON_HELP),
):
    """Render every snapshot of a run file as a synthetic photoelastic frame (and an MP4)."""
    from ..errors import InputError
    from ..photoelastic.movie import render_run

    if fmt not in ("png", "tif"):
        raise InputError(f"--format: must be png or tif, got {fmt!r}")
    if not fps > 0:
        raise InputError(f"--fps: must be > 0, got {fps}")
    if d is not None and not d > 0:
        raise InputError(f"--d: must be > 0 m, got {d}")
    optics = _optics(f_sigma, field, noise, blur, base, gap_level, light, gradient, seed)
    with _progress("rendering", 0, not as_json) as prog:
        task = prog.add_task("frames", total=None)
        summary = render_run(run, out, movie=movie, fps=fps, px_per_d=px_per_d, d=d, fmt=fmt,
                             optics=optics,
                             progress=lambda n, total: prog.update(task, completed=n, total=total))
    summary["units"] = {"shape": "px (rows, columns)", "pixel_size_m": "m", "frame_rate_hz": "Hz",
                        "intruder_radius_px": "px", "render_s_per_frame": "s"}
    emit(summary, as_json, "photoelastic render")


#: Units of the tracking summary (the key names carry them too).
_TRACK_UNITS = {"cutoff_hz": "Hz", "pixel_size_m": "m", "z_max_m": "m", "v_max_m_s": "m/s",
                "a_max_m_s2": "m/s^2", "centre_err_px_median": "px", "theta_err_rad_median": "rad"}


def track_cmd(
    frames: Path = Arg(..., help="A folder of images, a multi-page TIFF or a video."),
    calibration: Optional[Path] = Opt(None, "--calibration", help="calibration.json (pixel_size, frame_rate, t0, surface_row, roi, background)."),
    pixel_size: Optional[float] = Opt(None, "--pixel-size", help="Pixel size [m], > 0 (overrides the calibration)."),
    frame_rate: Optional[float] = Opt(None, "--frame-rate", help="Frame rate [Hz], > 0 (overrides the calibration)."),
    surface_row: Optional[float] = Opt(None, "--surface-row", help="Image row of the bed surface [px]; default: the first frame's position."),
    radius_px: Optional[float] = Opt(None, "--radius-px", help="Disk intruder radius [px]."),
    diameter: Optional[float] = Opt(None, "--diameter", help="Disk intruder diameter [m] (instead of --radius-px)."),
    triangle: Optional[str] = Opt(None, "--triangle", help="Triangle intruder, tip down: WIDTH,HEIGHT [m]."),
    start: Optional[str] = Opt(None, "--start", help="COL,ROW [px] near the intruder in the first frame; default: searched."),
    cutoff: float = Opt(133.0, "--cutoff", help="Zero-phase low-pass cutoff for v and a [Hz]; 0 = no filter."),
    search: float = Opt(15.0, "--search", help="Search half-width around the predicted position [px]."),
    min_contrast: float = Opt(0.06, "--min-contrast", help="Light outside minus inside needed at an edge [fraction of full scale]."),
    out: Path = Opt(Path("track.csv"), "--out", help="CSV (t, z, v, a, errors, x, theta; SI) read by 'granimpact poncelet fit'."),
    as_json: bool = Opt(False, "--json", help=JSON_HELP),
):
    """Track the intruder in frames; write t, z, v, a (SI) for 'granimpact poncelet fit --mass M --g 9.81'."""
    from ..errors import InputError
    from ..photoelastic.frames import Calibration, open_frames
    from ..photoelastic.shapes import Outline
    from ..photoelastic.track import track

    if calibration is not None:
        cal = Calibration.load(calibration)
        upd = {k: v for k, v in (("pixel_size", pixel_size), ("frame_rate", frame_rate),
                                 ("surface_row", surface_row)) if v is not None}
        cal = Calibration(**{**cal.__dict__, **upd})
    else:
        if pixel_size is None or frame_rate is None:
            raise InputError("--pixel-size and --frame-rate: required without --calibration")
        cal = Calibration(pixel_size=pixel_size, frame_rate=frame_rate, surface_row=surface_row)
    given = [x is not None for x in (radius_px, diameter, triangle)]
    if sum(given) != 1:
        raise InputError("outline: give exactly one of --radius-px, --diameter, --triangle")
    if radius_px is not None:
        outline = Outline.disk(radius_px)
    elif diameter is not None:
        outline = Outline.disk(diameter / 2 / cal.pixel_size)
    else:
        w, h = _pair(triangle, "--triangle")
        outline = Outline.triangle(w / cal.pixel_size, h / cal.pixel_size)
    stack = open_frames(frames, cal)
    with _progress("tracking", len(stack), not as_json) as prog:
        task = prog.add_task("frames", total=len(stack))
        tr = track(stack, outline, cal, start=_pair(start, "--start"), cutoff=cutoff or None,
                   search=search, min_contrast=min_contrast, progress=lambda k: prog.update(task, advance=1))
    tr.save_csv(out)
    summary = {**tr.summary, "out": str(out)}
    summary["units"] = _TRACK_UNITS
    emit(summary, as_json, "track")


def _outline(radius_px, triangle, pixel_size):
    from ..errors import InputError
    from ..photoelastic.shapes import Outline

    if (radius_px is None) == (triangle is None):
        raise InputError("outline: give exactly one of --radius-px or --triangle")
    if radius_px is not None:
        return Outline.disk(radius_px)
    w, h = _pair(triangle, "--triangle")
    return Outline.triangle(w / pixel_size, h / pixel_size)


@app.command("signal")
def signal_cmd(
    frames: Path = Arg(..., help="A folder of images, a multi-page TIFF or a video."),
    track_csv: Path = Opt(..., "--track", help="The intruder track (CSV of 'granimpact track')."),
    calibration: Path = Opt(..., "--calibration", help="calibration.json; its background frame (if any) is subtracted, else the first frame."),
    radius_px: Optional[float] = Opt(None, "--radius-px", help="Disk intruder radius [px]."),
    triangle: Optional[str] = Opt(None, "--triangle", help="Triangle intruder, tip down: WIDTH,HEIGHT [m] (adds tip and sides regions)."),
    depth: float = Opt(..., "--depth", help="Width of the region outside the intruder [m], > 0 (about one grain diameter)."),
    half_angle: float = Opt(45.0, "--half-angle", help="Region within this angle of straight down [deg], in (0, 180]."),
    tip_size: Optional[float] = Opt(None, "--tip-size", help="Triangles: the tip region reaches this far from the tip [m]; default --depth."),
    flat: Optional[Path] = Opt(None, "--flat", help="Lighting frame to divide by (flat field), optional."),
    cutoff: float = Opt(133.0, "--cutoff", help="Zero-phase low-pass cutoff [Hz], as for the acceleration; 0 = none."),
    out: Path = Opt(Path("signal.csv"), "--out", help="CSV: t [s], I_<region> and I_<region>_filtered [intensity x px]."),
    as_json: bool = Opt(False, "--json", help=JSON_HELP),
):
    """Summed background-corrected intensity under the tracked intruder, filtered like a."""
    import numpy as np

    from ..errors import InputError
    from ..fileio import atomic_path
    from ..photoelastic.frames import Calibration, open_frames, read_image
    from ..photoelastic.signals import intensity_signal
    from ..photoelastic.track import Track

    if not 0 < half_angle <= 180:
        raise InputError(f"--half-angle: must be in (0, 180] degrees, got {half_angle}")
    cal = Calibration.load(calibration)
    outline = _outline(radius_px, triangle, cal.pixel_size)
    tr = Track.from_csv(track_csv, outline, cal.pixel_size, cutoff or math.nan)
    stack = open_frames(frames, cal)
    if len(stack) != tr.t.size:
        raise InputError(f"--track: has {tr.t.size} frames, the film has {len(stack)}")
    fl = None if flat is None else cal.crop(read_image(flat))
    sig = intensity_signal(stack, tr, depth / cal.pixel_size, background=cal.background_image(), flat=fl,
                           half_angle=np.deg2rad(half_angle),
                           tip_size=None if tip_size is None else tip_size / cal.pixel_size,
                           cutoff=cutoff or math.nan)
    with atomic_path(out) as tmp:
        sig.to_frame().to_csv(tmp, index=False, float_format="%.10g")
    emit({**sig.summary, "out": str(out),
          "units": {"cutoff_hz": "Hz", "max_filtered": "image intensity (frame units)"}},
         as_json, "signal")


@app.command("g2")
def g2_cmd(
    frames: Path = Arg(..., help="A folder of images, a multi-page TIFF or a video."),
    grains: Path = Opt(..., "--grains", help="CSV of grain centres: col, row, radius_px [px] (fixed over the film)."),
    track_csv: Path = Opt(..., "--track", help="The intruder track (CSV of 'granimpact track')."),
    calibration: Path = Opt(..., "--calibration", help="calibration.json of the frames."),
    radius_px: float = Opt(..., "--radius-px", help="Intruder radius [px]."),
    f_sigma: float = F_SIGMA, field: str = FIELD, blur: float = BLUR, base: float = BASE,
    gap_level: float = GAP, light: float = LIGHT,
    d: float = Opt(4e-3, "--d", help="Grain diameter d [m]: the output is in DEM units d, tau_c (force in m d/tau_c^2)."),
    out: Path = Opt(Path("g2.npz"), "--out", help="NPZ read by 'granimpact analyze spacetime'."),
    as_json: bool = Opt(False, "--json", help=JSON_HELP),
):
    """Per-grain forces from G^2 in every frame, for the space-time analysis (v_f from a film)."""
    import numpy as np
    import pandas as pd

    from ..photoelastic.frames import Calibration, open_frames
    from ..photoelastic.shapes import Outline
    from ..photoelastic.signals import calibrate_g2, g2_spacetime_frames, save_spacetime_npz
    from ..photoelastic.track import Track
    from ..units import UnitSystem

    cal = Calibration.load(calibration)
    optics = _optics(f_sigma, field, 0.0, blur, base, gap_level, light, None, 0)
    g = pd.read_csv(grains)
    stack = open_frames(frames, cal)
    n = min(len(stack), len(pd.read_csv(track_csv)))
    rad = g["radius_px"].to_numpy(float)
    calib = calibrate_g2(float(np.median(rad)), cal.pixel_size, optics)
    t_obj = Track.from_csv(track_csv, Outline.disk(radius_px), cal.pixel_size)
    fr = g2_spacetime_frames([stack[k] for k in range(n)], t_obj.t, g[["col", "row"]].to_numpy(float),
                             rad, calib, t_obj, cal.pixel_size, UnitSystem(d=d))
    save_spacetime_npz(out, fr)
    emit({"frames": n, "grains": len(g), "g2_calibration": calib.summary, "out": str(out),
          "units": {"g2_calibration.slope": "G^2 per N", "g2_calibration.intercept": "G^2",
                    "g2_calibration.radius_px": "px", "g2_calibration.f_max_N": "N"}},
         as_json, "g2")


@app.command("invert")
def invert_cmd(
    image: Path = Arg(..., help="One frame (PNG/TIFF)."),
    grains: Path = Opt(..., "--grains", help="CSV, one row per contact: grain, col, row, radius_px [px], beta_deg (contact angle, counter-clockwise from +x, y up)."),
    pixel_size: float = Opt(..., "--pixel-size", help="Pixel size [m], > 0."),
    f_sigma: float = F_SIGMA, field: str = FIELD, blur: float = BLUR, base: float = BASE,
    gap_level: float = GAP, light: float = LIGHT,
    balance: float = Opt(1.0, "--balance", help="Weight of the force and torque balance penalty, >= 0 (0 for accelerating grains)."),
    workers: int = Opt(1, "--workers", min=1, help="Grains inverted in parallel (Dask threads), >= 1."),
    out: Path = Opt(Path("forces.csv"), "--out", help="CSV: grain, beta_deg, f_N, alpha_deg (from the inward normal, counter-clockwise), rms, seconds."),
    as_json: bool = Opt(False, "--json", help=JSON_HELP),
):
    """Fit each grain's contact forces (N) to its fringe pattern."""
    import numpy as np
    import pandas as pd

    from ..errors import InputError
    from ..fileio import atomic_path
    from ..photoelastic.frames import read_image
    from ..photoelastic.invert import GrainProblem, invert_frame

    if balance < 0 or workers < 1:
        raise InputError("--balance must be >= 0 and --workers >= 1")
    optics = _optics(f_sigma, field, 0.0, blur, base, gap_level, light, None, 0)
    img = read_image(image)
    table = pd.read_csv(grains)
    need = {"grain", "col", "row", "radius_px", "beta_deg"}
    if not need <= set(table.columns):
        raise InputError(f"--grains: needs columns {sorted(need)}, has {list(table.columns)}")
    probs = [GrainProblem((float(gr["col"].iloc[0]), float(gr["row"].iloc[0])), float(gr["radius_px"].iloc[0]),
                          np.deg2rad(gr["beta_deg"].to_numpy(float)), label=str(name))
             for name, gr in table.groupby("grain", sort=False)]
    fits = invert_frame(img, probs, pixel_size, optics, workers=workers, balance=balance)
    rows = [(f.problem.label, float(np.rad2deg(b)), float(fv), float(np.rad2deg(a)), f.rms, f.seconds)
            for f in fits for b, fv, a in zip(f.problem.beta, f.f, f.alpha)]
    with atomic_path(out) as tmp:
        pd.DataFrame(rows, columns=["grain", "beta_deg", "f_N", "alpha_deg", "rms", "seconds"]).to_csv(tmp, index=False)
    emit({"grains": len(fits), "contacts": len(rows), "seconds_per_grain": float(np.mean([f.seconds for f in fits])),
          "out": str(out), "units": {"seconds_per_grain": "s"}}, as_json, "invert")


@app.command("closed-loop")
def closed_loop_cmd(
    quick: bool = Opt(False, "--quick", help="A 200-grain bed and 4 inverted grains (about 20 s) instead of 400 and 10."),
    out: Optional[Path] = Opt(None, "--out", help="Folder for report.txt, figures and the run file (default: nothing kept)."),
    as_json: bool = Opt(False, "--json", help=JSON_HELP),
):
    """Simulate, render, track, fit, measure and invert; compare each with the simulation (PASS/FAIL)."""
    from ..photoelastic.closed_loop import run_closed_loop

    res = run_closed_loop(quick=quick, out=out, progress=None if as_json else console.print)
    summary = {**res.summary, "checks": [c.as_dict() for c in res.checks]}
    if out is not None:
        summary["files"] = [str(p) for p in res.save(out)]
    if as_json:
        emit(summary, True)
    else:
        console.print(res.report)
    if not res.passed:
        raise typer.Exit(1)
