"""Geometric initial packing of a bed in O(N): random centres, overlaps removed in place.

Grains get random centres in the placement region; overlaps are then removed by sweeps of
pairwise projections over a cell grid (Gauss-Seidel: a pair pushed apart moves at once, so a
sweep costs O(N) and few sweeps are needed at the placement's packing fraction of ~0.8). The
top is left free so the packing can loosen upward; a grain's centre never goes below its
floor. Sequential sweeps in a fixed order make it deterministic for a seed.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .neighbors import tile_order


@njit(cache=True)
def _sweep(pos, rad, floor, width, cell):
    """One Gauss-Seidel sweep of overlap projections; returns the largest overlap met (d)."""
    n = pos.shape[0]
    nx = max(1, int(width / cell))
    cw = width / nx
    y0 = pos[0, 1]
    y1 = pos[0, 1]
    for i in range(n):
        y0 = min(y0, pos[i, 1])
        y1 = max(y1, pos[i, 1])
    ny = int((y1 - y0) / cw) + 1
    head = -np.ones(nx * ny, np.int64)
    nxt = -np.ones(n, np.int64)
    cx = np.empty(n, np.int64)
    cy = np.empty(n, np.int64)
    for i in range(n):
        a = int(pos[i, 0] / cw) % nx
        b = min(ny - 1, int((pos[i, 1] - y0) / cw))
        cx[i] = a
        cy[i] = b
        nxt[i] = head[b * nx + a]
        head[b * nx + a] = i
    worst = 0.0
    for i in range(n):
        for db in range(-1, 2):
            b = cy[i] + db
            if b < 0 or b >= ny:
                continue
            for k in range(min(3, nx)):  # fewer than three columns: each once
                a = (cx[i] + k - 1) % nx if nx >= 3 else k
                j = head[b * nx + a]
                while j >= 0:
                    if j > i:
                        dx = pos[i, 0] - pos[j, 0]
                        dx -= width * np.round(dx / width)
                        dy = pos[i, 1] - pos[j, 1]
                        r = np.sqrt(dx * dx + dy * dy)
                        ov = rad[i] + rad[j] - r
                        if ov > 0.0:
                            worst = max(worst, ov)
                            if r < 1e-9:  # coincident centres: split vertically
                                dx, dy, r = 0.0, 1.0, 1.0
                            s = 0.5 * 1.02 * ov / r  # a little past contact, to converge
                            pos[i, 0] = (pos[i, 0] + s * dx) % width
                            pos[i, 1] = max(floor[i], pos[i, 1] + s * dy)
                            pos[j, 0] = (pos[j, 0] - s * dx) % width
                            pos[j, 1] = max(floor[j], pos[j, 1] - s * dy)
                    j = nxt[j]
    return worst


def remove_overlaps(pos: np.ndarray, rad: np.ndarray, floor: np.ndarray, width: float,
                    tol: float = 1e-3, max_sweeps: int = 2000) -> tuple[int, float]:
    """Push overlapping disks apart in place until no overlap exceeds ``tol`` (d) or after
    ``max_sweeps`` sweeps; centres stay at or above ``floor`` (per grain, d) and in
    [0, width). Returns (sweeps done, largest overlap of the last sweep)."""
    cell = 2.0 * float(rad.max()) + 1e-6
    worst = np.inf
    k = 0
    while k < max_sweeps and worst >= tol:
        worst = _sweep(pos, rad, floor, float(width), cell)
        k += 1
    return k, float(worst)


def random_packing(n: int, width: float, y_floor: float, height: float, polydispersity: float,
                   seed: int, tol: float = 1e-3) -> tuple[np.ndarray, np.ndarray, dict]:
    """``n`` disks with diameters uniform in d(1 +- polydispersity) and random centres in
    [0, width) x [floor, height], overlaps removed (`remove_overlaps`); ``y_floor`` is the top
    of the bottom wall (d). The diameters are the same draws as the settle method's for a
    seed. Returns (positions, diameters, log)."""
    rng = np.random.default_rng(seed)
    diam = 1.0 + polydispersity * (2.0 * rng.random(n) - 1.0)
    rad = 0.5 * diam
    floor = y_floor + rad
    pos = np.column_stack([rng.random(n) * width,
                           floor + rng.random(n) * np.maximum(height - floor, 0.1)])
    sweeps, worst = remove_overlaps(pos, rad, floor, width, tol)
    return pos, diam, {"place_sweeps": sweeps, "place_overlap": worst}


# -- the 'compact' preparation ----------------------------------------------------------
#: drag rate times depth, d/tau_c: the drag rate of the damping phases is this over the
#: placement height, about critical for the slowest (vertical, quarter-wave) mode of the
#: pile (period ~150 tau_c for the 56 d deep default bed at k_n = 4000: 2 omega ~ 0.08); a
#: stronger drag overdamps that mode and slows the approach to rest, a weaker one lets it ring
DRAG_DEPTH = 6.0
#: packing fraction the fall aims at (the settled beds' bulk 0.84-0.86)
PHI_SETTLED = 0.85
#: the fall lasts this many times the top grain's free-fall time to the settled height. It
#: runs under the settle method's drag, so the grains come down at about its terminal speed
#: g / bed.settle_drag; the default bed's top grain needs about 2 of the three at that speed
FALL_TIMES = 3.0
#: each phase's step is at most this fraction of the stability bound of the bed's stiffest
#: contact mode under its law: the default bed's damping at bed.compact_damp_dt = 0.2 runs at
#: 0.59 of it, the largest fraction whose beds were checked against settled ones (impact
#: depths); the fall and relaxation (0.05 by default) meet it only with very light grains
DAMP_DT_FRACTION = 0.6
#: the frictionless damping phase ends when the kinetic energy per grain is below this
#: multiple of bed.settle_ke: below it a frictionless pile only creeps (bursts of 1e-8 to
#: 1e-6 m d^2/tau_c^2 for over 1000 tau_c in the default bed) without changing its statistics
COMPACT_KE_FACTOR = 100.0


def placed_state(bed):
    """The compact method's starting state for ``bed``: the grains of `random_packing`
    (overlaps to 0.1 d) in `tile_order`, then the wall rows, all at rest. Returns (state,
    log), the log with the placement's wall time ``place_wall_s``."""
    import time

    from ..kinds import GRAIN, WALL
    from .bed import wall_rows
    from .state import State

    t0 = time.perf_counter()
    gpos, diam, log = random_packing(bed.n, bed.width, 0.5 * bed.wall_diameter, bed.height,
                                     bed.polydispersity, bed.seed, tol=0.1)
    log["place_wall_s"] = time.perf_counter() - t0
    order = tile_order(gpos)
    wpos, _, _ = wall_rows(bed)
    nw = len(wpos)
    pos = np.concatenate([gpos[order], wpos])
    radius = np.concatenate([0.5 * diam[order], np.full(nw, 0.5 * bed.wall_diameter)])
    kind = np.concatenate([np.full(bed.n, GRAIN), np.full(nw, WALL)]).astype(np.int8)
    state = State(pos=pos, vel=np.zeros_like(pos), omega=np.zeros(len(pos)), radius=radius,
                  mass=radius_mass(radius), kind=kind, width=bed.width)
    return state, log


def compacted_state(bed, contact, skin: float = 0.3,
                    threads: int | None = 0, progress=None,
                    history_out: dict | None = None):
    """The 'compact' preparation of ``bed`` (`granimpact.config.BedConfig`): a dense random
    packing (`random_packing`, overlaps to 0.1 d); at the step ``bed.compact_dt`` (tau_c; as
    every phase's step, at most `DAMP_DT_FRACTION` of the stability bound of its law) a
    fall under gravity with friction ``bed.settle_mu`` and the settle drag
    ``bed.settle_drag``, for `FALL_TIMES` free-fall times of the top grain to the settled
    height (`PHI_SETTLED`); at the step ``bed.compact_damp_dt`` (at most `DAMP_DT_FRACTION`
    of the stability bound), the drag `DRAG_DEPTH` /
    ``bed.height`` until at rest: the kinetic energy per grain below `COMPACT_KE_FACTOR` x
    ``bed.settle_ke`` and the floor carrying the weight to within
    `granimpact.dem.preload.LOAD_TOL`; then, at ``bed.compact_dt`` again, at least
    ``bed.relax_time`` with the material's own friction and the same drag, until at rest
    again (each phase ends at ``bed.max_settle_time`` at the latest). Returns (state, log);
    the final contact history goes into ``history_out`` if given."""
    import math
    import time
    import warnings

    from ..kinds import GRAIN
    from .bed import _frictionless, _ke_per_grain
    from .contact.timestep import pair_masses, timestep_bounds
    from .preload import LOAD_TOL, wall_load_ratio
    from .simulation import Simulation

    t0 = time.perf_counter()
    y_floor = 0.5 * bed.wall_diameter
    state, log = placed_state(bed)
    radius = state.radius
    grains = state.kind == GRAIN
    ng = bed.n
    drag = DRAG_DEPTH / bed.height
    frictionless = _frictionless(bed, contact)
    if all(frictionless.pair(k).mu == 0.0 for k in ("grain", "wall", "intruder")):
        # with mu = 0 the Coulomb cap holds every tangential force at 0 whatever k_t is, so
        # the frictionless phases run the same to the bit with k_t = 0 (model 2's law), which
        # skips the spring's arithmetic (a tenth of a 40k fall step) and its stiffer mode
        frictionless = frictionless.with_model(2)
    # every phase's step at most DAMP_DT_FRACTION of its law's stability bound: beds of very
    # light grains step more finely than asked instead of being refused by the engine
    masses = pair_masses(state)
    cap = DAMP_DT_FRACTION * timestep_bounds(frictionless, masses).stability
    fall_dt = min(bed.compact_dt, cap)
    damp_dt = min(bed.compact_damp_dt, cap)
    relax_dt = min(bed.compact_dt, DAMP_DT_FRACTION * timestep_bounds(contact, masses).stability)

    def simulation(law, dt, drag, history=None):
        # the restitution's accuracy at these steps does not matter for the packing
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return Simulation(state, law, dt=dt, skin=skin, threads=threads, drag=drag,
                              history=history)

    fall = simulation(frictionless, fall_dt, bed.settle_drag)
    h_settled = y_floor + float(np.sum(np.pi * radius[grains] ** 2)) / (PHI_SETTLED * bed.width)
    drop = max(1.0, float(np.max(state.pos[grains, 1] + radius[grains])) - h_settled)
    t_fall = FALL_TIMES * math.sqrt(2.0 * drop / fall.gravity)

    ke_rest = COMPACT_KE_FACTOR * bed.settle_ke

    def at_rest(s, ke):  # the preload's criterion: the floor carries the weight
        return ke < ke_rest and abs(wall_load_ratio(s) - 1.0) < LOAD_TOL

    def phase(s, until, steps=0):
        """Run chunks of 5 tau_c (at least ``steps`` steps) until ``until(ke)`` or
        max_settle_time."""
        ke = math.inf
        done = 0
        chunk = max(1, int(round(5.0 / s.dt)))
        while state.time < bed.max_settle_time:
            s.run(chunk)
            done += chunk
            ke = _ke_per_grain(state, grains, ng)
            if progress:
                progress(state.time, ke)
            if done >= steps and until(ke):
                break
        return ke

    # the fall under the settle drag: a free fall (no drag) collapses the loose placement
    # into a bed that holds more lateral stress (sigma_xx / sigma_yy 1.03-1.06 below 12 d,
    # against 0.96-0.99 settled) and stops a kinetic-friction impact ~4 % shallower
    phase(fall, lambda ke: state.time >= t_fall)
    log["t_fall"] = state.time
    # the damping phase at its own (larger) step: the fall has built the bed's structure,
    # and what is left is the slow approach to rest of a dense pile
    # each phase's simulation is let go once the next has its springs: a contact list weighs
    # about as much as the bodies (0.3 GB at 10^6 grains)
    steps = fall.steps
    damp = simulation(frictionless, damp_dt, drag, fall.history())
    del fall
    log["ke_frictionless"] = phase(damp, lambda ke: at_rest(damp, ke))
    log["t_settle"] = state.time
    log.update(fall_dt=fall_dt, damp_dt=damp_dt, relax_dt=relax_dt)
    steps += damp.steps
    relax = simulation(contact, relax_dt, drag, damp.history())
    del damp
    ke = phase(relax, lambda ke: at_rest(relax, ke),
               steps=int(round(bed.relax_time / relax_dt)))
    if history_out is not None:
        history_out.update(relax.history())
    log.update({"ke_final": ke, "settled": bool(at_rest(relax, ke)),
                "t_total": state.time, "drag": drag, "settle_wall_s": time.perf_counter() - t0,
                "steps": steps + relax.steps})
    return state, log


def radius_mass(radius: np.ndarray) -> np.ndarray:
    """Mass of a disk of radius ``radius`` (d) at one areal density: a grain of diameter d
    has mass m = 1."""
    return (2.0 * radius) ** 2
