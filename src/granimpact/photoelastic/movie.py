"""Photoelastic films of run files: every evenly spaced snapshot rendered as a frame.

`render_run` writes the frames (16-bit PNG or TIFF), an optional MP4 (8-bit H.264 through
imageio's ffmpeg plugin), ``calibration.json`` (pixel size in m, frame rate in Hz, time of the
first frame, surface row) and ``truth.csv`` (the simulation's own intruder track and force in SI,
for comparing what is measured from the film). Every file is written atomically.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import InputError
from ..fileio import atomic_path
from ..units import UnitSystem
from ._runs import intruder_outline, load_run
from .frames import Calibration, write_frame
from .render import Optics, render_snapshot, view_for


def run_units(run, d: float | None = None) -> UnitSystem:
    """The run's unit system, or the same grains scaled to diameter ``d`` (m; mass ~ d^2)."""
    ref = UnitSystem(d=float(run.units["d_m"]), k_n=float(run.units["k_n"]),
                     g=float(run.units["g_m_s2"]), grain_mass=float(run.units["grain_mass_kg"]))
    if d is None:
        return ref
    return UnitSystem(d=d, k_n=ref.k_n, g=ref.g, grain_mass=ref.grain_mass * (d / ref.d) ** 2)


def render_run(run_path: str | Path, out: str | Path | None, movie: str | Path | None = None,
               fps: float = 25.0, px_per_d: float = 10.0, d: float | None = None,
               fmt: str = "png", optics: Optics | None = None, frames: bool = True,
               progress: Callable[[int, int], None] | None = None) -> dict:
    """Render the evenly spaced snapshots of ``run_path``; returns a summary (frames, shape,
    pixel_size_m, frame_rate_hz, intruder_radius_px, render_s_per_frame, out, movie, optics).

    ``out``: folder for frames/, calibration.json and truth.csv (None with ``frames=False``:
    only the movie). ``px_per_d``: pixels per mean grain diameter. ``d``: grain diameter in m
    (default the run's). ``progress(done, total)`` is called after each frame.
    """
    optics = optics or Optics()
    r = load_run(run_path)
    units = run_units(r, d)
    times = np.asarray(r.snapshot_times)
    if times.size < 2:
        raise InputError(f"run: {run_path} has {times.size} snapshot(s); rerun with a smaller "
                         "--snapshot-every")
    if out is None and (frames or movie is None):
        raise InputError("out: a folder is needed for the frames")
    step = float(np.median(np.diff(times)))
    keep = np.concatenate([[True], np.abs(np.diff(times) - step) < 1e-6 * max(step, 1)])
    idx = np.flatnonzero(np.cumprod(keep).astype(bool))       # the evenly spaced ones
    first = r.snapshot(int(idx[0]))
    ii = first.intruder_index
    view = view_for(first, units, px_per_d,
                    y_max=float(first.pos[ii, 1] + r.radius[ii]) if ii >= 0 else None)
    out = Path(out) if out is not None else None
    s = r.series
    rows, t_render = [], 0.0
    writer = movie_ctx = None
    if movie is not None:
        import imageio.v2 as iio2

        movie = Path(movie)
        movie_ctx = atomic_path(movie, suffix=movie.suffix or ".mp4")
        writer = iio2.get_writer(movie_ctx.__enter__(), fps=fps, codec="libx264", quality=8,
                                 macro_block_size=2, format="FFMPEG")
    try:
        for n, k in enumerate(idx):
            snap = r.snapshot(int(k))
            t0 = time.perf_counter()
            fr = render_snapshot(snap, units, optics, view, n, outline=intruder_outline(r, snap))
            t_render += time.perf_counter() - t0
            if frames:
                write_frame(out / "frames" / f"frame_{n:05d}.{fmt}", fr.image)
            if writer is not None:
                img8 = np.round(fr.image * 255).astype(np.uint8)
                writer.append_data(np.pad(img8, ((0, img8.shape[0] % 2), (0, img8.shape[1] % 2))))
            if ii >= 0:
                col, row = view.to_pixel(snap.pos[ii, 0] * units.d, snap.pos[ii, 1] * units.d)
                rows.append((snap.t * units.tau_c, float(col), float(row),
                             float(np.interp(snap.t, s["t"], s["z"])) * units.d,
                             float(np.interp(snap.t, s["t"], s["fy"])) * units.force))
            if progress:
                progress(n + 1, len(idx))
    except BaseException as exc:
        if writer is not None:
            writer.close()
            movie_ctx.__exit__(type(exc), exc, None)
        raise
    if writer is not None:
        writer.close()
        movie_ctx.__exit__(None, None, None)
    frame_rate = 1.0 / (step * units.tau_c)
    if out is not None and rows:
        import pandas as pd

        y_low0 = (float(np.interp(0.0, s["t"], s["y"])) - float(r.radius[ii])) * units.d
        cal = Calibration(pixel_size=view.pixel, frame_rate=frame_rate, t0=float(rows[0][0]),
                          surface_row=float(view.to_pixel(0.0, y_low0)[1]))
        cal.save(out / "calibration.json")
        with atomic_path(out / "truth.csv") as tmp:
            pd.DataFrame(rows, columns=["t", "col", "row", "z", "force"]).to_csv(
                tmp, index=False, float_format="%.10g")
    return {"frames": len(idx), "shape": list(view.shape), "pixel_size_m": view.pixel,
            "frame_rate_hz": frame_rate,
            "intruder_radius_px": float(r.radius[ii]) * px_per_d if ii >= 0 else None,
            "render_s_per_frame": t_render / len(idx), "out": str(out) if out else None,
            "movie": str(movie) if movie else None, "optics": optics.as_dict()}
