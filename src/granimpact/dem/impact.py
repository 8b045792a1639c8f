"""One impact: a disk intruder dropped on a settled bed, recorded into a run file."""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..config import ImpactConfig
from ..errors import InputError, SimulationBlowup
from ..io.checkpoint import SnapshotSpool, checkpoint_path, read_checkpoint, spool_path
from ..units import UnitSystem
from .bed import Bed, prepare_bed
from ..kinds import GRAIN, INTRUDER, WALL
from ..io.runfile import SERIES_COLUMNS, RunWriter
from .simulation import Simulation
from .writers import (CheckpointWriter, ContactWatcher, ImpactRecorder, Periodic, SnapshotWriter, StopAfterContact,
                      StopAtRest, StopWithoutContact, TimeInterval, series_arrays)
from .spheropolygon import Spheropolygon
from .state import State

log = logging.getLogger(__name__)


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


def intruder_body(ic) -> Spheropolygon | None:
    """The rigid body of a shaped intruder config (`IntruderConfig`, DEM units), or None for a
    disk. Mass: ``ic.mass`` (m), else the grains' areal density (4/pi m/d^2) times the area."""
    from ..models.collisional import shapes as ms

    if not ic.shaped:
        return None
    W = ic.width_value
    kw = dict(mass=ic.mass)
    if ic.shape == "triangle":
        return Spheropolygon.triangle(ic.slope, W, ic.tail, ic.tip_radius, **kw)
    if ic.shape == "rectangle":
        return Spheropolygon.rectangle(W, ic.height if ic.height is not None else W,
                                       ic.rounding, **kw)
    if ic.shape == "polygon":
        return Spheropolygon.polygon(np.asarray(ic.vertices, float), ic.rounding, **kw)
    # ogive: the collisional model's outline, 1 m = 1 d
    return Spheropolygon.from_shape(ms.Ogive(ic.aspect, W, ic.tail), 1.0, rounding=ic.rounding,
                                    n_vertices=ic.n_vertices, mass=ic.mass)




def place_body(state: State, x0: float, body: Spheropolygon, phi: float,
               gap: float) -> tuple[float, float]:
    """COM height that puts ``body`` (orientation phi) at x0 just ``gap`` above the grains, and
    the local surface height (mean column top within the body's width).

    Starts above everything and lowers the body by the smallest grain clearance until it is
    ``gap`` (within 1e-9 d): a convex body moved by less than its distance to a grain cannot
    touch it, so the descent never overshoots."""
    from .bed import surface_profile
    from .contact_polygon import core_distances

    g = state.kind == GRAIN
    gx, gy, gr = state.pos[g, 0], state.pos[g, 1], state.radius[g]
    dx = gx - x0
    dx -= state.width * np.round(dx / state.width)
    near = np.abs(dx) < body.bounding_radius + gr
    xs = body.outline(phi)[:, 0]
    xb, tops = surface_profile(state)
    dxb = xb - x0
    dxb -= state.width * np.round(dxb / state.width)
    under = (dxb > xs.min()) & (dxb < xs.max()) & np.isfinite(tops)
    surface = float(np.mean(tops[under])) if under.any() else float(np.max(gy + gr))
    yc = float(np.max(gy + gr)) + body.bounding_radius + gap + 1.0
    if not near.any():
        return yc, surface
    dxn, yn, rn = dx[near], gy[near], gr[near]
    for _ in range(200):
        clear = core_distances(dxn, yn - yc, phi, body.vertices, body.normals) - body.rounding - rn
        step = float(clear.min()) - gap
        if step < 1e-9:
            break
        yc -= step
    return float(yc), surface




def rest_depth(t, speed, z, rest_speed: float, rest_time: float) -> tuple[float, float]:
    """Time and depth once the speed has stayed below ``rest_speed`` (d/tau_c) for
    ``rest_time`` (tau_c), judged on the samples with t >= 0 (after first contact): the end
    of the first such stretch of samples. (NaN, NaN) if the intruder never rests that long."""
    t, speed, z = map(np.asarray, (t, speed, z))
    slow = (speed < rest_speed) & (t >= 0)
    since = math.nan
    for k in range(len(t)):
        if not slow[k]:
            since = math.nan
            continue
        if math.isnan(since):
            since = t[k]
        if t[k] - since >= rest_time - 1e-9:
            return float(t[k]), float(z[k])
    return math.nan, math.nan




def first_zero_crossing(t, v, z, t_from=0.0):
    """Time and depth where v first changes sign from > 0 to <= 0 after ``t_from``."""
    t, v, z = map(np.asarray, (t, v, z))
    ok = np.flatnonzero((t[:-1] >= t_from) & (v[:-1] > 0) & (v[1:] <= 0))
    if ok.size == 0:
        return math.nan, math.nan
    k = ok[0]
    w = v[k] / (v[k] - v[k + 1])
    return float(t[k] + w * (t[k + 1] - t[k])), float(z[k] + w * (z[k + 1] - z[k]))


@dataclass
class _Session:
    """One impact being integrated: the driver, its writers and stop conditions, and what the
    summary needs besides the series."""

    cfg: ImpactConfig
    sim: Simulation
    recorder: ImpactRecorder
    writers: list
    stops: list
    checkpoints: CheckpointWriter
    snapshots: SnapshotWriter | None
    run_writer: RunWriter | None
    out: Path | None
    context: dict  # index, radius, mass, surface, box, bed_key, surface_height (JSON values)
    resumed: bool = False

    @property
    def ckpt_path(self) -> Path | None:
        return checkpoint_path(self.out) if self.out is not None else None


def run_impact(cfg: ImpactConfig | None = None, out: str | Path | None = None, bed: Bed | None = None,
               cache_dir: str | Path | None = None, threads: int | None = None, progress=None,
               csv: bool = True, resume: str | Path | None = None,
               start_from: tuple[str | Path, int] | None = None) -> ImpactResult:
    """Drop the intruder of ``cfg`` on its bed and integrate until ``cfg.run.t_max`` after
    first contact (or rest, if ``cfg.run.stop_at_rest``).

    ``out``: run-file path (``.h5``; a CSV of the series is written beside it) or None to keep
    the result in memory. ``progress(fraction)`` is called now and then. While the run goes on,
    ``<out>.checkpoint.h5`` (every ``cfg.run.checkpoint_every`` tau_c) and the snapshots taken
    so far (``<out>.checkpoint.d/``) are kept; they are removed when the run file is written.
    On a blow-up (SimulationBlowup) the run file is not written and the last good checkpoint
    is kept.

    ``resume``: the run file (or its ``.checkpoint.h5``) of an interrupted run: carry on from
    its latest checkpoint, with the checkpoint's config (``cfg`` and ``bed`` are not used);
    the finished run file is bit-identical to that of an uninterrupted run, apart from the
    ``created``, ``timing`` and ``provenance`` attributes. ``start_from``: (run file, snapshot
    index): a new run from the bodies of that snapshot, with ``cfg`` (default: the run's own
    config). Snapshots hold no tangential springs, so this starts with every spring at zero:
    a new run, not a continuation.
    """
    if resume is not None:
        if start_from is not None:
            raise InputError("resume and start_from exclude each other")
        return _drive(_resumed_session(resume, threads), progress, csv)
    if start_from is not None:
        return _drive(_seeded_session(start_from, cfg, out, threads), progress, csv)
    if cfg is None:
        raise InputError("run_impact needs a config (or resume=...)")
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
    body = intruder_body(ic)
    if body is None:
        R = 0.5 * ic.diameter
        yc, surface = place_intruder(state, x0, R, ic.gap)
        m_i = ic.mass_value
        idx = state.append(pos=(x0, yc), vel=(0.0, -ic.v0), omega=0.0, radius=R, mass=m_i,
                           kind=INTRUDER)
        R_top = R
    else:
        yc, surface = place_body(state, x0, body, ic.theta0, ic.gap)
        R_top = body.bounding_radius
        m_i = body.mass
        R = body.bounding_radius
        idx = state.append(pos=(x0, yc), vel=(0.0, -ic.v0), omega=ic.omega0, radius=R,
                           mass=m_i, kind=INTRUDER, shape=body, theta=ic.theta0)
    walls = (state.kind == WALL) & (state.pos[:, 1] > surface)  # the top wall, if any
    if walls.any():
        y_top = float(np.min(state.pos[walls, 1] - state.radius[walls]))
        if yc + R_top >= y_top:
            raise InputError(
                f"the intruder (intruder.diameter = {ic.diameter:g} d, intruder.gap = "
                f"{ic.gap:g} d) launched above the bed surface at {surface:.1f} d reaches the "
                f"top wall at {y_top:.1f} d: raise bed.top_gap or lower intruder.diameter")
    # the bed's springs (pairs of bed bodies, whose ids the appended intruder leaves alone)
    sim = _simulation(cfg, state, threads, history=bed.history)
    if body is not None:
        sim.constrain(idx, fixed_x=ic.fixed_x, fixed_rotation=ic.fixed_rotation)
    box = {"width": L, "surface_local": surface, "surface_height": bed.stats.get("surface_height"),
           "x0": x0}
    if body is not None:
        box["intruder_shape"] = {**body.summary(), "theta0": ic.theta0,
                                 "vertices_xy": body.vertices.tolist()}
    context = {"index": idx, "radius": R, "mass": m_i, "surface": surface, "box": box,
               "bed_key": bed.key, "surface_height": bed.stats.get("surface_height")}
    return _drive(_compose(cfg, sim, context, out), progress, csv)


def _simulation(cfg: ImpactConfig, state: State, threads: int | None,
                history: dict | None = None) -> Simulation:
    rc = cfg.run
    threads = rc.threads if threads is None else threads
    # gravity: the default times bed.gravity_after (the intruder's weight scaled with the bed's)
    return Simulation(state, cfg.contact, dt=rc.dt, gravity=cfg.gravity, skin=rc.skin,
                      skin_big=max(1.0, rc.skin), rebuild_every=rc.rebuild_every,
                      threads=threads, history=history, reorder=rc.reorder)


def _compose(cfg: ImpactConfig, sim: Simulation, context: dict, out, e0: float | None = None) -> _Session:
    """The writers and stop conditions of an impact around ``sim``."""
    rc = cfg.run
    state = sim.state
    out = Path(out) if out is not None else None
    units = UnitSystem(k_n=cfg.contact.k_n)
    e0 = sum(sim.energies().values()) if e0 is None else e0
    writer = None
    if out is not None:
        writer = RunWriter(out, cfg.model_dump(), units.as_dict(), state.radius, state.mass,
                           state.kind, context["box"])
    body = intruder_body(cfg.intruder)
    # first contact is watched on every step, not just on the recorded ones
    watcher = ContactWatcher(context["index"], context["radius"], body)
    recorder = ImpactRecorder(context["index"], context["radius"], context["mass"], e0,
                              Periodic(rc.record_every), watcher, body=body)
    writers: list = [watcher, recorder]
    snapshots = None
    if writer is not None:
        snapshots = SnapshotWriter(writer, TimeInterval(rc.snapshot_every, Periodic(rc.record_every)),
                                   spool=SnapshotSpool(spool_path(out)))
        writers.append(snapshots)
    stops: list = [StopWithoutContact(recorder, rc.t_contact_max)]
    if rc.stop_at_rest:
        stops.append(StopAtRest(recorder, rc.rest_speed, rc.rest_time))
    stops.append(StopAfterContact(recorder, rc.t_max, rc.dt))

    def resume_state() -> dict:
        rec = recorder.state_dict()
        return {"rows": rec.pop("rows"), "recorder": rec, "context": context,
                "snapshots": snapshots.state_dict() if snapshots is not None else None,
                "checkpoints": checkpoints.trigger.state_dict(),
                "stops": [c.state_dict() if hasattr(c, "state_dict") else {} for c in stops]}

    checkpoints = CheckpointWriter(checkpoint_path(out) if out is not None else None,
                                   cfg.model_dump_json(),
                                   TimeInterval(rc.checkpoint_every, Periodic(rc.record_every)),
                                   resume=resume_state)
    writers.append(checkpoints)
    return _Session(cfg, sim, recorder, writers, stops, checkpoints, snapshots, writer, out, context)


def _resumed_session(path: str | Path, threads: int | None) -> _Session:
    from dataclasses import fields

    path = Path(path)
    suffix = ".checkpoint.h5"
    run_path = path.with_name(path.name[: -len(suffix)] + ".h5") if path.name.endswith(suffix) else path
    ckpt = checkpoint_path(run_path)
    if not ckpt.exists():
        done = " (the run file exists: that run finished)" if run_path.exists() else ""
        raise InputError(f"--resume: no checkpoint {ckpt} to resume from{done}")
    arrays, cfg_json = read_checkpoint(ckpt)
    res = arrays.pop("resume", None)
    if res is None or res.get("snapshots") is None:
        raise InputError(f"--resume: {ckpt} holds no writer state (not written by a run with a "
                         "run file, or by an older granimpact)")
    cfg = ImpactConfig.model_validate_json(cfg_json)
    # copies: building the simulation recomputes forces in place, the checkpoint's stay
    body = intruder_body(cfg.intruder)
    state = State(**{f.name: (np.copy(v) if isinstance(v := arrays[f.name], np.ndarray) else v.item())
                     for f in fields(State) if f.name != "shapes"},
                  shapes=[body] if body is not None else [])
    sim = _simulation(cfg, state, threads)
    sim.restore(arrays)
    if body is not None:
        idx = int(res["context"]["index"])
        sim.constrain(idx, fixed_x=cfg.intruder.fixed_x, fixed_rotation=cfg.intruder.fixed_rotation)
    remove_temporaries(run_path)
    sess = _compose(cfg, sim, res["context"], run_path, e0=res["recorder"]["e0"])
    sess.recorder.load_state({**res["recorder"], "rows": res["rows"]})
    sess.snapshots.trigger.load_state(res["snapshots"])
    sess.snapshots.replay(int(res["snapshots"]["count"]))
    sess.checkpoints.trigger.load_state(res["checkpoints"])
    for stop, d in zip(sess.stops, res["stops"]):
        if d:
            stop.load_state(d)
    sess.checkpoints.last_good, sess.checkpoints.last_resume = arrays, res
    sess.resumed = True
    log.info("resuming %s from its checkpoint at t = %.6g tau_c (step %d, %d snapshots so far)",
             run_path, state.time, sim.steps, sess.snapshots.count)
    return sess


def remove_temporaries(run_path: Path) -> None:
    """Delete what a killed run left half-written: the temporary run file and the temporaries
    of its checkpoint and snapshot spool (`granimpact.fileio.atomic_path` names)."""
    for folder, name in ((run_path.parent, run_path.name),
                         (run_path.parent, checkpoint_path(run_path).name)):
        for tmp in folder.glob(f".{name}.*.tmp"):
            tmp.unlink(missing_ok=True)
    for tmp in spool_path(run_path).glob(".*.tmp"):
        tmp.unlink(missing_ok=True)


def _seeded_session(start_from, cfg: ImpactConfig | None, out, threads: int | None) -> _Session:
    from ..io.runfile import load_run

    run_path, k = start_from
    run = load_run(run_path)
    if not 0 <= int(k) < run.n_snapshots:
        raise InputError(f"--snapshot must be in [0, {run.n_snapshots - 1}] for {run_path}, got {k}")
    snap = run.snapshot(int(k))
    cfg = cfg if cfg is not None else ImpactConfig.model_validate(run.config)
    tc = float(run.summary.get("t_contact", math.nan))
    t_abs = snap.t + (tc if not math.isnan(tc) else 0.0)  # snapshot times count from contact
    state = State(pos=snap.pos, vel=snap.vel, omega=snap.omega, radius=snap.radius,
                  mass=snap.mass, kind=snap.kind, width=snap.width, time=t_abs)
    idx = snap.intruder_index
    if idx < 0:
        raise InputError(f"{run_path} snapshot {k} holds no intruder")
    sim = _simulation(cfg, state, threads)
    box = dict(run.box)
    context = {"index": idx, "radius": float(snap.radius[idx]), "mass": float(snap.mass[idx]),
               "surface": float(box["surface_local"]), "box": box,
               "bed_key": run.summary.get("bed_key"), "surface_height": box.get("surface_height"),
               "seeded_from": f"{run_path}#snapshot{int(k)}"}
    sess = _compose(cfg, sim, context, out)
    if not math.isnan(tc) and snap.t >= 0:  # keep the source's contact origin and depth zero
        ser = run.series
        sess.recorder.t_contact = tc
        sess.recorder.y_ref = float(ser["z"].iloc[0] + ser["y"].iloc[0] - context["radius"])
    return sess


def _drive(sess: _Session, progress, csv: bool) -> ImpactResult:
    cfg, sim = sess.cfg, sess.sim
    ic, rc = cfg.intruder, cfg.run
    writers, stops, checkpoints, writer = sess.writers, sess.stops, sess.checkpoints, sess.run_writer
    recorder, ckpt_path = sess.recorder, sess.ckpt_path
    wall0 = time.perf_counter()
    chunk = max(rc.record_every, int(round(5.0 / rc.dt)) // rc.record_every * rc.record_every)
    expected = (rc.t_max + 2 * ic.gap / max(ic.v0, 1e-3)) / rc.dt
    try:
        if sess.resumed:  # the checkpoint was taken before the stop conditions of its step
            stop = sim.fire((), stops) if sim.steps > 0 else None
        else:
            sim.fire(writers)  # the launch state (no stop is decided before the first step)
            stop = None
        while stop is None:
            stop = sim.run(chunk, writers, stops)
            if progress:
                progress(min(1.0, sim.steps / expected))
    except SimulationBlowup as exc:
        if writer is not None:
            writer.abort(exc)
            sess.snapshots.spool.remove()  # a blown-up run is kept for inspection, not resumed
        if ckpt_path is not None and checkpoints.last_good is not None:
            checkpoints.save()
            raise SimulationBlowup(f"{exc}; last good checkpoint kept in {ckpt_path}") from None
        raise
    except BaseException as exc:
        if writer is not None:
            writer.abort(exc)
        raise
    wall = time.perf_counter() - wall0

    ctx = sess.context
    series = series_arrays(recorder.rows, SERIES_COLUMNS + recorder.extra_columns)
    tc = recorder.t_contact if recorder.t_contact is not None else math.nan
    y_ref = recorder.y_ref if recorder.y_ref is not None else ctx["surface"]
    series["t"] = series["t"] - tc
    series["z"] = y_ref - series["z"]
    summary = _summary(series, sim, wall, cfg, ctx, tc, ctx["mass"], ctx["surface"])
    if writer is not None:
        sess.snapshots.write(sim)  # the final state
        timing = {k: summary[k] for k in ("wall_s", "particle_steps_per_s", "threads")}
        writer.close(series, {k: v for k, v in summary.items() if k not in timing},
                     csv=csv, t_offset=tc if not math.isnan(tc) else 0.0, timing=timing)
        ckpt_path.unlink(missing_ok=True)
        sess.snapshots.spool.remove()
    frame = pd.DataFrame(series)
    return ImpactResult(summary, frame, sess.out, stop_reason=stop)


def _summary(series, sim, wall, cfg, ctx, tc, m_i, surface) -> dict:
    """The run's summary. Depths (d, down, from the intruder's lowest point at first contact)
    and times (tau_c, from first contact), all from the recorded series:

    - ``z_stop``, ``t_stop``: the first zero of v_z (the first stop; NaN if v_z never turns);
    - ``z_rest``, ``t_rest``: once the speed has stayed below ``run.rest_speed`` for
      ``run.rest_time`` (`rest_depth`; NaN if never);
    - ``z_max``, ``t_at_z_max``: the deepest point after first contact; ``z_final``: the last
      row; ``rebound = z_max - z_final``.
    """
    t, z, vz = series["t"], series["z"], series["vz"]
    after = t >= 0
    t_stop, z_stop = first_zero_crossing(t, vz, z)
    t_rest, z_rest = rest_depth(t, np.hypot(series["vx"], series["vy"]), z,
                                cfg.run.rest_speed, cfg.run.rest_time)
    if after.any():
        k = np.argmax(np.where(after, z, -np.inf))
        z_max, t_at_z_max, z_final = float(z[k]), float(t[k]), float(z[-1])
    else:
        z_max = t_at_z_max = z_final = math.nan
    n = sim.state.n
    return {
        "z_stop": z_stop, "t_stop": t_stop, "z_rest": z_rest, "t_rest": t_rest, "z_max": z_max,
        "t_at_z_max": t_at_z_max, "z_final": z_final,
        "rebound": z_max - z_final, "overshoot": bool(z_max - z_final > 0.05),
        "steps": sim.steps, "particles": n, "grains": int(np.count_nonzero(sim.state.kind == GRAIN)),
        "wall_s": wall, "particle_steps_per_s": n * sim.steps / wall if wall > 0 else math.nan,
        "threads": sim.threads, "t_contact": tc, "surface_local": surface,
        "surface_height": ctx["surface_height"], "intruder_mass": m_i,
        "gravity": sim.gravity, "gravity_scale": cfg.bed.gravity_after, "v0": cfg.intruder.v0,
        "x0": cfg.intruder.x * sim.state.width,
        "neighbor_builds": sim.clist.builds, "memory_sorts": sim.sorts,
        "bed_key": ctx["bed_key"], "status": "ok",
        "contacted": not math.isnan(tc), "shape": cfg.intruder.shape,
        "theta_final": float(series["theta"][-1]),
        **({"seeded_from": ctx["seeded_from"]} if "seeded_from" in ctx else {}),
    }
