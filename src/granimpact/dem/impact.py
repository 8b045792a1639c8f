"""One impact: a disk intruder dropped on a settled bed, recorded into a run file."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..config import ImpactConfig
from ..errors import InputError, SimulationBlowup
from ..units import UnitSystem
from .bed import Bed, prepare_bed
from ..kinds import GRAIN, INTRUDER, WALL
from ..io.runfile import SERIES_COLUMNS, RunWriter
from .simulation import Simulation
from .writers import (CheckpointWriter, ImpactRecorder, Periodic, SnapshotWriter, StopAfterContact,
                      StopAtRest, StopWithoutContact, TimeInterval, series_arrays)
from .state import State


@dataclass
class ImpactResult:
    """Summary and intruder time series of one impact (DEM units)."""

    summary: dict
    series: pd.DataFrame
    path: Path | None = None
    stop_reason: str | None = None  #: 't_max', 'rest' or 'no_contact'

    def to_frame(self) -> pd.DataFrame:
        """The intruder time series (one row per recorded step; columns as in the run file)."""
        return self.series

    def plot(self, ax=None):
        """z(t): depth of the intruder's lowest point below the surface against time."""
        from .._util.plotting import new_figure

        fig = ax.figure if ax is not None else new_figure((5, 3.5), layout=None)
        ax = ax or fig.add_subplot()
        s = self.series
        ax.plot(s["t"], s["z"], lw=1.2, label=f"v0 = {self.summary['v0']:g} d/tau_c")
        ax.axhline(0, color="0.6", lw=0.6)
        ax.set_xlabel("t [tau_c]")
        ax.set_ylabel("z [d] (down)")
        ax.invert_yaxis()
        ax.legend(frameon=False)
        return fig


def place_intruder(state: State, x0: float, radius: float, gap: float) -> tuple[float, float]:
    """Centre height that puts a disk of ``radius`` at x0 just ``gap`` above the grains under it,
    and the local surface height (mean of the column tops of `surface_profile` within the
    disk's width)."""
    from .bed import surface_profile

    g = state.kind == GRAIN
    dx = state.pos[g, 0] - x0
    dx -= state.width * np.round(dx / state.width)
    y, r = state.pos[g, 1], state.radius[g]
    near = np.abs(dx) < radius + r
    touch = y[near] + np.sqrt((radius + r[near]) ** 2 - dx[near] ** 2)
    xb, tops = surface_profile(state)
    dxb = xb - x0
    dxb -= state.width * np.round(dxb / state.width)
    under = (np.abs(dxb) < radius) & np.isfinite(tops)
    surface = float(np.mean(tops[under])) if under.any() else float(np.max(y + r))
    yc = (touch.max() if touch.size else surface + radius) + gap
    return float(yc), surface


def first_zero_crossing(t, v, z, t_from=0.0):
    """Time and depth where v first changes sign from > 0 to <= 0 after ``t_from``."""
    t, v, z = map(np.asarray, (t, v, z))
    ok = np.flatnonzero((t[:-1] >= t_from) & (v[:-1] > 0) & (v[1:] <= 0))
    if ok.size == 0:
        return math.nan, math.nan
    k = ok[0]
    w = v[k] / (v[k] - v[k + 1])
    return float(t[k] + w * (t[k + 1] - t[k])), float(z[k] + w * (z[k + 1] - z[k]))


def run_impact(cfg: ImpactConfig, out: str | Path | None = None, bed: Bed | None = None, cache_dir: str | Path | None = None,
               threads: int | None = None, progress=None, csv: bool = True) -> ImpactResult:
    """Drop the intruder of ``cfg`` on its bed and integrate until ``cfg.run.t_max`` after
    first contact (or rest, if ``cfg.run.stop_at_rest``).

    ``out``: run-file path (``.h5``; a CSV of the series is written beside it) or None to keep
    the result in memory. ``progress(fraction)`` is called now and then. On a blow-up
    (SimulationBlowup) the run file is not written and the last good checkpoint is kept in
    ``<out>.checkpoint.h5``.
    """
    from .checks import check_setup

    check_setup(cfg)  # before the bed is prepared: a run that cannot work fails at once
    threads = cfg.run.threads if threads is None else threads
    if bed is None:
        bed = prepare_bed(cfg, cache_dir=cache_dir, threads=threads)
    state = bed.state.copy()
    state.time = 0.0
    ic, rc = cfg.intruder, cfg.run
    L = state.width
    x0 = (ic.x * L) % L
    R = 0.5 * ic.diameter
    yc, surface = place_intruder(state, x0, R, ic.gap)
    walls = state.kind == WALL
    if walls.any():
        y_top = float(np.max(state.pos[walls, 1] - state.radius[walls]))
        if yc + R >= y_top:
            raise InputError(
                f"the intruder (intruder.diameter = {ic.diameter:g} d, intruder.gap = "
                f"{ic.gap:g} d) launched above the bed surface at {surface:.1f} d reaches the "
                f"top wall at {y_top:.1f} d: raise bed.top_gap or lower intruder.diameter")
    m_i = ic.mass_value
    idx = state.append(pos=(x0, yc), vel=(0.0, -ic.v0), omega=0.0, radius=R, mass=m_i,
                       kind=INTRUDER)
    sim = Simulation(state, cfg.contact, dt=rc.dt, skin=rc.skin, skin_big=max(1.0, rc.skin),
                     rebuild_every=rc.rebuild_every, threads=threads)
    units = UnitSystem(k_n=cfg.contact.k_n)
    e0 = sum(sim.energies().values())
    box = {"width": L, "surface_local": surface, "surface_height": bed.stats.get("surface_height"),
           "x0": x0}
    out = Path(out) if out is not None else None
    writer = None
    if out is not None:
        writer = RunWriter(out, cfg.model_dump(), units.as_dict(), state.radius, state.mass,
                           state.kind, box)
    ckpt_path = out.with_suffix(".checkpoint.h5") if out is not None else None

    every = Periodic(rc.record_every)
    recorder = ImpactRecorder(idx, R, m_i, e0, every)
    checkpoints = CheckpointWriter(ckpt_path, cfg.model_dump_json(),
                                   TimeInterval(rc.checkpoint_every, Periodic(rc.record_every)))
    writers = [recorder]
    if writer is not None:
        snapshots = SnapshotWriter(writer, TimeInterval(rc.snapshot_every, Periodic(rc.record_every)))
        writers.append(snapshots)
    writers.append(checkpoints)
    stops = [StopWithoutContact(recorder, rc.t_contact_max)]
    if rc.stop_at_rest:
        stops.append(StopAtRest(recorder, rc.rest_speed, rc.rest_time))
    stops.append(StopAfterContact(recorder, rc.t_max, rc.dt))

    wall0 = time.perf_counter()
    chunk = max(rc.record_every, int(round(5.0 / rc.dt)) // rc.record_every * rc.record_every)
    expected = (rc.t_max + 2 * ic.gap / max(ic.v0, 1e-3)) / rc.dt
    try:
        sim.fire(writers)  # the launch state (no stop is decided before the first step)
        stop = None
        while stop is None:
            stop = sim.run(chunk, writers, stops)
            if progress:
                progress(min(1.0, sim.steps / expected))
    except SimulationBlowup as exc:
        if writer is not None:
            writer.abort(exc)
        if ckpt_path is not None and checkpoints.last_good is not None:
            checkpoints.save()
            raise SimulationBlowup(f"{exc}; last good checkpoint kept in {ckpt_path}") from None
        raise
    except BaseException as exc:
        if writer is not None:
            writer.abort(exc)
        raise
    wall = time.perf_counter() - wall0

    series = series_arrays(recorder.rows, SERIES_COLUMNS)
    tc = recorder.t_contact if recorder.t_contact is not None else math.nan
    y_ref = recorder.y_ref if recorder.y_ref is not None else surface
    series["t"] = series["t"] - tc
    series["z"] = y_ref - series["z"]
    summary = _summary(series, sim, wall, cfg, bed, tc, m_i, surface)
    if writer is not None:
        snapshots.write(sim)  # the final state
        timing = {k: summary[k] for k in ("wall_s", "particle_steps_per_s", "threads")}
        writer.close(series, {k: v for k, v in summary.items() if k not in timing},
                     csv=csv, t_offset=tc if not math.isnan(tc) else 0.0, timing=timing)
        if ckpt_path is not None:
            ckpt_path.unlink(missing_ok=True)
    frame = pd.DataFrame(series)
    return ImpactResult(summary, frame, out, stop_reason=stop)


def _summary(series, sim, wall, cfg, bed, tc, m_i, surface) -> dict:
    t, z, vz = series["t"], series["z"], series["vz"]
    after = t >= 0
    t_stop, z_stop = first_zero_crossing(t, vz, z)
    if after.any():
        k = np.argmax(np.where(after, z, -np.inf))
        z_max, t_max, z_final = float(z[k]), float(t[k]), float(z[-1])
    else:
        z_max = t_max = z_final = math.nan
    n = sim.state.n
    return {
        "z_stop": z_stop, "t_stop": t_stop, "z_max": z_max, "t_max": t_max, "z_final": z_final,
        "rebound": z_max - z_final, "overshoot": bool(z_max - z_final > 0.05),
        "steps": sim.steps, "particles": n, "grains": int(np.count_nonzero(sim.state.kind == GRAIN)),
        "wall_s": wall, "particle_steps_per_s": n * sim.steps / wall if wall > 0 else math.nan,
        "threads": sim.threads, "t_contact": tc, "surface_local": surface,
        "surface_height": bed.stats.get("surface_height"), "intruder_mass": m_i,
        "gravity": sim.gravity, "v0": cfg.intruder.v0, "x0": cfg.intruder.x * sim.state.width,
        "neighbor_builds": sim.clist.builds, "bed_key": bed.key, "status": "ok",
        "contacted": not math.isnan(tc),
    }
