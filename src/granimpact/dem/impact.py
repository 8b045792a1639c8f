"""One impact: a disk intruder dropped on a settled bed, recorded into a run file."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..config import ImpactConfig
from ..errors import SimulationBlowup
from ..fileio import atomic_path
from ..units import UnitSystem
from .bed import Bed, prepare_bed
from .contact import GRAIN, INTRUDER
from ..io.runfile import SERIES_COLUMNS, RunWriter
from .simulation import Simulation
from .state import State


@dataclass
class ImpactResult:
    """Summary and intruder time series of one impact (DEM units)."""

    summary: dict
    series: pd.DataFrame
    path: Path | None = None

    def plot(self, ax=None):
        """z(t): depth of the intruder's lowest point below the surface against time."""
        import matplotlib.pyplot as plt

        fig = ax.figure if ax is not None else plt.figure(figsize=(5, 3.5))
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


def run_impact(cfg: ImpactConfig, out=None, bed: Bed | None = None, cache_dir=None,
               threads: int | None = None, progress=None, csv: bool = True) -> ImpactResult:
    """Drop the intruder of ``cfg`` on its bed and integrate until ``cfg.run.t_max`` after
    first contact (or rest, if ``cfg.run.stop_at_rest``).

    ``out``: run-file path (``.h5``; a CSV of the series is written beside it) or None to keep
    the result in memory. ``progress(fraction)`` is called now and then. On a blow-up
    (SimulationBlowup) the run file is not written and the last good checkpoint is kept in
    ``<out>.checkpoint.h5``.
    """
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

    rows: list[tuple] = []
    st = {"t_contact": None, "y_ref": None, "rest_since": None, "next_snap": 0.0,
          "next_ckpt": 0.0, "last_good": None}

    def snapshot():
        ct = sim.contacts()
        load, stress = sim.body_loads(ct)
        writer.snapshot(state.time, sim.steps, state.pos, state.vel, state.omega, load, stress, ct)

    def record(sim_):
        t = state.time
        f = state.force[idx]
        y_low = state.pos[idx, 1] - R
        if st["t_contact"] is None and (f[0] != 0.0 or f[1] != 0.0):
            st["t_contact"], st["y_ref"] = t, y_low
        e = sim_.energies()
        v = state.vel[idx]
        rows.append((t, y_low, -v[1], sim.gravity - f[1] / m_i, state.pos[idx, 0], state.pos[idx, 1],
                     v[0], v[1], state.omega[idx], state.theta[idx], f[0], f[1], state.torque[idx],
                     e["e_kin"], e["e_el"], e["e_pot"], e0 - (e["e_kin"] + e["e_el"] + e["e_pot"])))
        if writer is not None and t >= st["next_snap"] - 1e-9:
            snapshot()
            st["next_snap"] += rc.snapshot_every
        if t >= st["next_ckpt"] - 1e-9:
            sim_.check_health()
            st["last_good"] = _checkpoint_arrays(sim_)
            if ckpt_path is not None:
                _write_checkpoint(ckpt_path, st["last_good"], cfg)
            st["next_ckpt"] += rc.checkpoint_every
        tc = st["t_contact"]
        if tc is None:
            return t > rc.t_contact_max
        if rc.stop_at_rest:
            if math.hypot(*v) < rc.rest_speed:
                st["rest_since"] = st["rest_since"] if st["rest_since"] is not None else t
                if t - st["rest_since"] >= rc.rest_time:
                    return True
            else:
                st["rest_since"] = None
        return t - tc >= rc.t_max - 0.5 * rc.dt

    wall0 = time.perf_counter()
    chunk = max(rc.record_every, int(round(5.0 / rc.dt)) // rc.record_every * rc.record_every)
    expected = (rc.t_max + 2 * ic.gap / max(ic.v0, 1e-3)) / rc.dt
    try:
        record(sim)  # the launch state
        stop = False
        while not stop:
            before = len(rows)
            sim.run(chunk, every=rc.record_every, callback=record)
            stop = (len(rows) - before) < chunk // rc.record_every
            if progress:
                progress(min(1.0, sim.steps / expected))
    except SimulationBlowup as exc:
        if writer is not None:
            writer.abort(exc)
        if ckpt_path is not None and st["last_good"] is not None:
            _write_checkpoint(ckpt_path, st["last_good"], cfg)
            raise SimulationBlowup(f"{exc}; last good checkpoint kept in {ckpt_path}") from None
        raise
    except BaseException as exc:
        if writer is not None:
            writer.abort(exc)
        raise
    wall = time.perf_counter() - wall0

    arr = np.array(rows)
    series = {k: arr[:, n] for n, k in enumerate(SERIES_COLUMNS)}
    tc = st["t_contact"] if st["t_contact"] is not None else math.nan
    y_ref = st["y_ref"] if st["y_ref"] is not None else surface
    series["t"] = series["t"] - tc
    series["z"] = y_ref - series["z"]
    summary = _summary(series, sim, wall, cfg, bed, tc, m_i, surface)
    if writer is not None:
        snapshot()  # the final state
        timing = {k: summary[k] for k in ("wall_s", "particle_steps_per_s", "threads")}
        writer.close(series, {k: v for k, v in summary.items() if k not in timing},
                     csv=csv, t_offset=tc if not math.isnan(tc) else 0.0, timing=timing)
        if ckpt_path is not None:
            ckpt_path.unlink(missing_ok=True)
    frame = pd.DataFrame(series)
    return ImpactResult(summary, frame, out)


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


def _checkpoint_arrays(sim) -> dict:
    s, c = sim.state, sim.clist
    return {"pos": s.pos.copy(), "vel": s.vel.copy(), "omega": s.omega.copy(),
            "theta": s.theta.copy(), "radius": s.radius.copy(), "mass": s.mass.copy(),
            "kind": s.kind.copy(), "force": s.force.copy(), "torque": s.torque.copy(),
            "start": c.start.copy(), "j": c.j.copy(), "spring": c.spring.copy(),
            "time": s.time, "steps": sim.steps, "width": s.width}


def _write_checkpoint(path: Path, arrays: dict, cfg: ImpactConfig) -> None:
    import h5py

    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"] = "granimpact-checkpoint"
        f.attrs["config"] = cfg.model_dump_json()
        g = f.create_group("checkpoint")
        for k, v in arrays.items():
            if isinstance(v, np.ndarray):
                g.create_dataset(k, data=v, track_times=False)
            else:
                g.attrs[k] = v
