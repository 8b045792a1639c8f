"""Preload control: lower gravity on a settled bed, so that the impact meets contacts loaded
mostly by itself and not by the bed's weight.

Settling a bed at a small gravity is slow (the settling speed is about g / drag), so a bed is
settled at the default gravity g0 = pi^2/(2 k_n) and then relaxed to ``scale * g0``: gravity
is ramped down linearly over ``ramp_time`` with the settling drag on (the contacts unload
quasi-statically), then the bed is quenched with a drag near critical damping of its slowest
mode until its kinetic energy is below the settling criterion and the bottom wall carries its
weight (checked by `is_at_rest`, recorded as ``at_rest``). Contact forces from the weight
fall by ``scale``; the packing keeps its geometry up to the elastic expansion of the contacts
(overlaps shrink by scale^(1/alpha)); soft deep beds take the longest (~800 tau_c).
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import numpy as np

from ..config import BedConfig, ContactConfig, ImpactConfig
from ..kinds import GRAIN, WALL
from .simulation import Simulation
from .state import State

if TYPE_CHECKING:
    from .bed import Bed

#: drag rate of the quench after the ramp, 1/tau_c: removes what the unloading released (the
#: static balance does not depend on it). 0.05 is about critical for the slowest mode of a
#: 60 d deep soft bed at 0.05 g (period ~250 tau_c): with 0.15 that bed was still 3x
#: overloaded after 300 tau_c, with 0.02 it rang (0.79 of its weight on the wall)
QUENCH_DRAG = 0.05
#: at rest also needs the bottom wall to carry the bed's weight to within this fraction
#: (statics of a bed at rest: periodic sides, a distant top wall)
LOAD_TOL = 0.03
#: longest quench, tau_c (the soft 60 d bed needs ~800)
MAX_QUENCH = 800.0


def gravity_schedule(t: float, g0: float, scale: float, ramp_time: float) -> float:
    """Gravity at time ``t`` (tau_c) after the ramp starts: linear from g0 to scale*g0 over
    ``ramp_time``, then constant (d/tau_c^2)."""
    if ramp_time <= 0 or t >= ramp_time:
        return g0 * scale
    return g0 * (1.0 - (1.0 - scale) * max(t, 0.0) / ramp_time)


def is_at_rest(ke_quenched: float, wall_load_ratio: float, settle_ke: float) -> bool:
    """A relaxed bed is at rest when its kinetic energy per grain is below the settling
    criterion ``settle_ke`` (m d^2/tau_c^2; what any settled bed meets) and the bottom wall
    carries its weight (|wall_load_ratio - 1| < `LOAD_TOL`)."""
    return bool(ke_quenched < settle_ke and abs(wall_load_ratio - 1.0) < LOAD_TOL)


def wall_load_ratio(sim: Simulation) -> float:
    """Upward contact force of the bottom wall on the grains over their weight m g (1 for a
    bed at rest)."""
    s = sim.state
    c = sim.contacts()
    bottom = (s.kind == WALL) & (s.pos[:, 1] < 0.5 * float(np.median(s.pos[s.kind == GRAIN, 1])))
    grain = s.kind == GRAIN
    up = float(np.sum(np.where(bottom[c["j"]] & grain[c["i"]], c["fy"], 0.0))
               - np.sum(np.where(bottom[c["i"]] & grain[c["j"]], c["fy"], 0.0)))
    return up / (float(s.mass[grain].sum()) * sim.gravity)


def _ke(state: State, grains: np.ndarray, ng: int) -> float:
    return float(0.5 * np.sum(state.mass[grains] * np.sum(state.vel[grains] ** 2, axis=1)) / ng)


def relax_to_gravity(state: State, bed: BedConfig, contact: ContactConfig, dt: float = 0.02,
                     skin: float = 0.3, threads: int | None = 0) -> dict:
    """Lower gravity on the settled ``state`` to ``bed.gravity_after`` x the default, ramped
    over ``bed.gravity_ramp`` tau_c with drag ``bed.settle_drag``, then quench with drag
    `QUENCH_DRAG` until at rest (at most `MAX_QUENCH` tau_c). Changes ``state`` in place;
    returns a log (DEM units): the kinetic energy per grain at the end (``ke_quenched``) and
    the quench's bound, ``wall_load_ratio`` (`wall_load_ratio`), ``load_ratio`` (mean
    contact-force sum of a grain after, over scale times before) and ``at_rest``."""
    scale = float(bed.gravity_after)
    g0 = contact.gravity
    t_start = state.time
    sim = Simulation(state, contact, dt=dt, gravity=g0, skin=skin, threads=threads,
                     drag=bed.settle_drag)
    grains = state.kind == GRAIN
    ng = int(grains.sum())
    chunk = max(1, int(round(1.0 / dt)))
    wall0 = time.perf_counter()
    load0 = float(np.mean(sim.body_loads()[0][grains]))
    nramp = int(round(bed.gravity_ramp / dt))
    done = 0
    while done < nramp:
        sim.gravity = gravity_schedule(state.time - t_start + 0.5 * chunk * dt, g0, scale,
                                       bed.gravity_ramp)
        k = min(chunk, nramp - done)
        sim.run(k)
        done += k
    sim.gravity = g0 * scale
    # quench until the kinetic energy per grain is below bed.settle_ke and the bottom wall
    # carries the weight to LOAD_TOL/2, or MAX_QUENCH has passed; at rest: `is_at_rest`
    g = g0 * scale
    ke_rest = bed.settle_ke
    sim.drag = QUENCH_DRAG
    nhold = int(round(MAX_QUENCH / dt))
    ke = math.inf
    wl = math.nan
    while nhold > 0 and not (ke < ke_rest and abs(wl - 1.0) < 0.5 * LOAD_TOL):
        k = min(5 * chunk, nhold)
        sim.run(k)
        nhold -= k
        ke = _ke(state, grains, ng)
        wl = wall_load_ratio(sim) if ke < ke_rest else math.nan
    v2 = np.sum(state.vel[grains] ** 2, axis=1)
    # force balance: the mean contact-force sum of a grain must follow gravity down
    load_ratio = float(np.mean(sim.body_loads()[0][grains])) / (scale * load0)
    wl = wall_load_ratio(sim)
    return {"gravity_scale": scale, "gravity": g, "gravity_ramp": float(bed.gravity_ramp),
            "ke_quenched": ke, "ke_rest": ke_rest, "load_ratio": load_ratio,
            "wall_load_ratio": wl, "at_rest": is_at_rest(ke, wl, bed.settle_ke),
            "t_quench": state.time - t_start - bed.gravity_ramp,
            "max_speed_quenched": float(math.sqrt(v2.max())) if ng else 0.0,
            "ramp_wall_s": time.perf_counter() - wall0, "ramp_steps": sim.steps}


def relaxed_bed(cfg: ImpactConfig, settled: Bed, threads: int | None = 0) -> Bed:
    """The bed of ``cfg`` (with ``bed.gravity_after`` < 1) made from ``settled``, the same bed
    settled at the default gravity: a copy relaxed by `relax_to_gravity`, velocities zeroed,
    with its statistics and the relaxation log (``at_rest`` among them) in ``stats``."""
    from .bed import Bed, bed_statistics

    state = settled.state.copy()
    log = relax_to_gravity(state, cfg.bed, cfg.contact, dt=cfg.run.dt, skin=cfg.run.skin,
                           threads=threads or cfg.run.threads)
    state.vel[:] = 0.0
    state.omega[:] = 0.0
    state.time = 0.0
    sim = Simulation(state, cfg.contact, dt=cfg.run.dt, gravity=cfg.gravity, skin=cfg.run.skin,
                     threads=threads or cfg.run.threads)
    stats = {k: v for k, v in settled.stats.items()}
    stats.update(bed_statistics(state, sim.contacts(), cfg.bed.wall_diameter))
    stats.update(log)
    stats["settled_key"] = settled.key
    return Bed(state, cfg.bed, cfg.contact, stats, cfg.bed_key())
