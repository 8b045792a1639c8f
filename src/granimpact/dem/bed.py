"""Bed preparation: random placement, overlap removal, settling under gravity, statistics.

A bed is N polydisperse grains (diameters uniform in d(1 +- r), mass proportional to d^2) in a
box periodic in x, between a bottom and a top wall of fixed monodisperse particles. Settled beds
are cached by the hash of everything they depend on, so sweeps and repeated runs reuse them.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from ..config import BedConfig, ContactConfig, ImpactConfig
from ..errors import InputError
from ..io.bedfile import BED_ARRAYS, bed_path, default_cache_dir, read_bed, write_bed
from ..kinds import GRAIN, WALL
from .simulation import Simulation
from .state import State

@dataclass
class Bed:
    """A settled bed: grains and wall particles, with its statistics."""

    state: State
    config: BedConfig
    contact: ContactConfig
    stats: dict = field(default_factory=dict)
    key: str = ""
    #: contact history {"i", "j", "spring"} (pairs i < j with a nonzero tangential spring, d);
    #: None for a bed read from a file without one (bed files before version 2)
    history: dict | None = None
    cached: bool = False  #: True when `prepare_bed` took it from the cache (not rebuilt)

    @property
    def surface_height(self) -> float:
        return self.stats["surface_height"]

    def save(self, path: str | Path) -> Path:
        st = self.state
        return write_bed(path, {k: getattr(st, k) for k in BED_ARRAYS}, st.width,
                         self.config.stored(), self.contact.model_dump(), self.stats, self.key,
                         self.history)

    @classmethod
    def load(cls, path: str | Path) -> "Bed":
        d = read_bed(path)
        state = State(width=d["width"], **d["arrays"])
        # a settled bed's file has no method field (`BedConfig.stored`)
        return cls(state, BedConfig.model_validate({"method": "settle", **d["bed_config"]}),
                   ContactConfig.model_validate(d["contact_config"]), d["stats"], d["key"],
                   d["history"])

    @property
    def needs_history(self) -> bool:
        """Whether the bed's springs matter (a tangential spring on some pair kind) but were
        not stored (a bed file before version 2)."""
        kt = max(self.contact.pair(k).kt_ratio for k in ("grain", "wall"))
        return self.history is None and kt > 0


# -- placement --------------------------------------------------------------------------
def wall_rows(cfg: BedConfig) -> tuple[np.ndarray, float, float]:
    """Centres of the bottom and top wall particles; returns (positions, y_bottom, y_top)."""
    nw = max(3, int(round(cfg.width / cfg.wall_diameter)))
    xs = (np.arange(nw) + 0.5) * cfg.width / nw
    y_bot = 0.0
    y_top = cfg.height + cfg.top_gap
    pos = np.concatenate([np.column_stack([xs, np.full(nw, y_bot)]),
                          np.column_stack([xs, np.full(nw, y_top)])])
    return pos, y_bot, y_top


def place_grains(cfg: BedConfig) -> tuple[np.ndarray, np.ndarray]:
    """Random grain centres in the placement region, then overlaps pushed apart.

    Returns (positions, diameters). Positions are drawn uniformly in [0, L) x [floor, W];
    overlaps are removed by repeated pairwise projections (the top is left free, so the
    packing can loosen upward), which is deterministic for a given seed.
    """
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(cfg.seed)
    diam = 1.0 + cfg.polydispersity * (2.0 * rng.random(cfg.n) - 1.0)
    rad = 0.5 * diam
    floor = 0.5 * cfg.wall_diameter + rad
    pos = np.column_stack([rng.random(cfg.n) * cfg.width,
                           floor + rng.random(cfg.n) * np.maximum(cfg.height - floor, 0.1)])
    rmax = rad.max()
    ybox = 1e6
    for _ in range(2000):
        pos[:, 0] %= cfg.width
        tree = cKDTree(np.column_stack([pos[:, 0], pos[:, 1]]), boxsize=[cfg.width, ybox])
        pairs = tree.query_pairs(2 * rmax, output_type="ndarray")
        i, j = pairs[:, 0], pairs[:, 1]
        d = pos[i] - pos[j]
        d[:, 0] -= cfg.width * np.round(d[:, 0] / cfg.width)
        r = np.hypot(d[:, 0], d[:, 1])
        ov = rad[i] + rad[j] - r
        hit = ov > 0
        worst = ov[hit].max() if hit.any() else 0.0
        below = floor - pos[:, 1]
        if worst < 1e-3 and below.max() <= 0:
            break
        i, j, d, r, ov = i[hit], j[hit], d[hit], np.maximum(r[hit], 1e-9), ov[hit]
        push = (0.5 * np.minimum(ov, 0.25) * 1.05 / r)[:, None] * d
        disp = np.zeros_like(pos)
        np.add.at(disp, i, push)
        np.add.at(disp, j, -push)
        pos += disp
        pos[:, 1] = np.maximum(pos[:, 1], floor)
    return pos, diam


def initial_state(cfg: BedConfig) -> State:
    gpos, diam = place_grains(cfg)
    wpos, _, _ = wall_rows(cfg)
    nw = len(wpos)
    pos = np.concatenate([gpos, wpos])
    radius = np.concatenate([0.5 * diam, np.full(nw, 0.5 * cfg.wall_diameter)])
    mass = (2 * radius) ** 2  # one areal density: a grain of diameter d has mass m = 1
    kind = np.concatenate([np.full(cfg.n, GRAIN), np.full(nw, WALL)]).astype(np.int8)
    # sort grains by row then column so that neighbours are close in memory
    order = np.lexsort((gpos[:, 0], np.floor(gpos[:, 1])))
    perm = np.concatenate([order, np.arange(cfg.n, cfg.n + nw)])
    return State(pos=pos[perm], vel=np.zeros_like(pos), omega=np.zeros(len(pos)),
                 radius=radius[perm], mass=mass[perm], kind=kind[perm], width=cfg.width)


# -- settling ---------------------------------------------------------------------------
def settle(state: State, bed: BedConfig, contact: ContactConfig, dt: float = 0.02,
           skin: float = 0.3, threads: int | None = 0, progress=None,
           history_out: dict | None = None) -> dict:
    """Settle under gravity: with a temporary global drag until the kinetic energy per grain is
    below ``bed.settle_ke``, then without drag for ``bed.relax_time``. Returns a log; the
    final contact history (`Simulation.history`) is put into ``history_out`` if given."""
    settle_contact = contact
    if bed.settle_mu is not None:
        settle_contact = contact.model_copy(update={
            k: contact.pair(k).model_copy(update={"mu": bed.settle_mu})
            for k in ("grain", "wall", "intruder")})
    sim = Simulation(state, settle_contact, dt=dt, skin=skin, threads=threads, drag=bed.settle_drag)
    grains = state.kind == GRAIN
    ng = int(grains.sum())
    chunk = max(1, int(round(5.0 / dt)))
    t0 = time.perf_counter()
    ke = math.inf
    min_time = math.sqrt(2.0 * bed.height / sim.gravity)  # free-fall time from the top
    while state.time < bed.max_settle_time:
        sim.run(chunk)
        ke = _ke_per_grain(state, grains, ng)
        if progress:
            progress(state.time, ke)
        if state.time > min_time and ke < bed.settle_ke:
            break
    ke_drag = ke
    t_drag = state.time
    sim.drag = 0.0
    sim.set_contact(contact)  # the material's own friction from here on
    nrelax = int(round(bed.relax_time / dt))
    while nrelax > 0:
        k = min(chunk, nrelax)
        sim.run(k)
        nrelax -= k
        if progress:
            progress(state.time, _ke_per_grain(state, grains, ng))
    if history_out is not None:
        history_out.update(sim.history())
    return {"t_settle": t_drag, "ke_after_drag": ke_drag,
            "ke_final": _ke_per_grain(state, grains, ng), "t_total": state.time,
            "settle_wall_s": time.perf_counter() - t0, "steps": sim.steps,
            "settled": bool(ke_drag < bed.settle_ke)}


def _frictionless(bed: BedConfig, contact: ContactConfig) -> ContactConfig:
    """The contact of the drag phase: every pair kind with friction ``bed.settle_mu``."""
    if bed.settle_mu is None:
        return contact
    return contact.model_copy(update={
        k: contact.pair(k).model_copy(update={"mu": bed.settle_mu})
        for k in ("grain", "wall", "intruder")})


def _ke_per_grain(state, grains, ng) -> float:
    v2 = np.sum(state.vel[grains] ** 2, axis=1)
    return float(0.5 * np.sum(state.mass[grains] * v2) / ng)


# -- statistics -------------------------------------------------------------------------
def _area_below(yc, r, h):
    """Area of each disk (centre height yc, radius r) below the line y = h."""
    u = np.clip((h - yc) / r, -1.0, 1.0)
    return r**2 * (np.arcsin(u) + u * np.sqrt(1 - u**2) + np.pi / 2)


def surface_profile(state: State, bin_width: float = 2.0):
    """Top of the highest grain (y + r) in each x bin of ``bin_width`` d; returns (x, top)."""
    g = state.kind == GRAIN
    x, top = state.pos[g, 0], state.pos[g, 1] + state.radius[g]
    nb = max(1, int(state.width // bin_width))
    b = np.minimum((x / state.width * nb).astype(int), nb - 1)
    tops = np.full(nb, -np.inf)
    np.maximum.at(tops, b, top)
    return (np.arange(nb) + 0.5) * state.width / nb, tops


def bed_statistics(state: State, contacts: dict, wall_diameter: float = 1.0,
                   margin: float = 3.0) -> dict:
    """Surface height (mean over 2-d-wide columns of the highest grain top), bulk packing
    fraction (exact disk areas inside a horizontal slab that excludes ``margin`` d above the
    bottom wall and below the surface) and mean coordination (contacts per grain, grains in
    that slab, wall contacts included)."""
    g = state.kind == GRAIN
    _, tops = surface_profile(state)
    tops = tops[np.isfinite(tops)]
    surface = float(tops.mean())
    y_lo = 0.5 * wall_diameter + margin
    y_hi = surface - margin
    yc, r = state.pos[g, 1], state.radius[g]
    area = _area_below(yc, r, y_hi) - _area_below(yc, r, y_lo)
    packing = float(area.sum() / (state.width * (y_hi - y_lo)))
    z = np.zeros(state.n)
    np.add.at(z, contacts["i"], 1)
    np.add.at(z, contacts["j"], 1)
    inside = g & (state.pos[:, 1] > y_lo) & (state.pos[:, 1] < y_hi)
    coordination = float(z[inside].mean())
    rattlers = float(np.mean(z[inside] < 2))
    return {"surface_height": surface, "surface_rms": float(tops.std()),
            "packing_fraction": packing, "coordination": coordination,
            "rattler_fraction": rattlers, "slab": [y_lo, y_hi], "grains": int(g.sum())}


# -- the cached entry point -------------------------------------------------------------
def prepare_bed(cfg: ImpactConfig, cache_dir: str | Path | None = None, threads: int | None = 0, progress=None,
                use_cache: bool = True) -> Bed:
    """The settled bed for ``cfg`` (bed, contact, dt, skin), from the cache when present."""
    from .checks import check_setup

    check_setup(cfg, intruder=False)  # before placement and settling
    key = cfg.bed_key()
    path = bed_path(cache_dir, key)
    if use_cache:
        bed = _cached_bed(path, cfg, key)
        if bed is not None and not bed.needs_history:  # an old file of a frictional bed: settle again
            return bed
    if cfg.bed.gravity_after != 1.0:  # preload control: the bed settled at g, relaxed to less
        from .preload import relaxed_bed
        bed = relaxed_bed(cfg, prepare_bed(cfg.model_copy(update={"bed": cfg.bed.model_copy(
            update={"gravity_after": 1.0})}), cache_dir, threads, progress, use_cache), threads)
        if use_cache:
            bed.save(path)
        return bed
    history: dict = {}
    if cfg.bed.method == "compact":
        from .packing import compacted_state

        state, log = compacted_state(cfg.bed, cfg.contact, skin=cfg.run.skin,
                                     threads=threads or cfg.run.threads, progress=progress,
                                     history_out=history)
    else:
        state = initial_state(cfg.bed)
        log = settle(state, cfg.bed, cfg.contact, dt=cfg.run.dt, skin=cfg.run.skin,
                     threads=threads or cfg.run.threads, progress=progress, history_out=history)
    state.vel[:] = 0.0  # the bed starts at rest; residual motion is reported in the stats
    state.omega[:] = 0.0
    state.time = 0.0
    sim = Simulation(state, cfg.contact, dt=cfg.run.dt, skin=cfg.run.skin,
                     threads=threads or cfg.run.threads, history=history)
    stats = bed_statistics(state, sim.contacts(), cfg.bed.wall_diameter)
    stats.update(log)
    if cfg.bed.method == "compact":  # at rest: the bottom wall carries the weight
        from .preload import wall_load_ratio

        stats["wall_load_ratio"] = wall_load_ratio(sim)
    bed = Bed(state, cfg.bed, cfg.contact, stats, key, history)
    if use_cache:
        try:
            bed.save(path)  # atomic: a reader sees the old entry or the new one, never half
        except OSError as exc:
            raise InputError(f"bed cache {path.parent} is not writable: "
                             f"{exc.strerror or exc}") from None
    return bed


def _cached_bed(path: Path, cfg: ImpactConfig, key: str) -> Bed | None:
    """The cache entry at ``path`` if it is the bed of ``cfg`` (`io.bedfile.validate_bed`);
    None when it is missing or fails validation (it is then rebuilt and replaced). A
    directory or other non-file in its place is moved aside to ``<path>.invalid``."""
    import warnings

    from ..io.bedfile import validate_bed

    if not path.exists() and not path.is_symlink():
        return None
    if not path.is_file():
        aside = path.with_name(path.name + ".invalid")
        try:
            if aside.is_dir() and not aside.is_symlink():
                import shutil

                shutil.rmtree(aside)
            else:
                aside.unlink(missing_ok=True)
            os.replace(path, aside)
        except OSError as exc:
            raise InputError(f"bed cache entry {path} is not a file and cannot be moved aside: "
                             f"{exc.strerror or exc}; remove it") from None
        warnings.warn(f"bed cache entry {path} was not a file: moved to {aside}, rebuilding",
                      RuntimeWarning, stacklevel=3)
        return None
    try:
        d = read_bed(path)
        walls = len(wall_rows(cfg.bed)[0])
        validate_bed(d, key, cfg.bed.stored(), cfg.contact.model_dump(), cfg.bed.n, walls)
        bed = Bed.load(path)
    except (InputError, OSError, ValueError, KeyError, TypeError, RuntimeError) as exc:
        warnings.warn(f"bed cache entry {path} rejected ({exc}); rebuilding", RuntimeWarning,
                      stacklevel=3)
        return None
    bed.cached = True
    return bed
