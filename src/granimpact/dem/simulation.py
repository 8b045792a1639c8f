"""The time-stepping driver: a state, a contact law, neighbour search and the kernels.

`Simulation` knows nothing about beds or intruders; callers (bed settling, impacts, the
collision check) drive it with `run(nsteps, writers, stops)`: writers and stop conditions with
triggers (`granimpact.dem.writers`); `run` returns why it stopped.
"""

from __future__ import annotations

import warnings
from typing import Sequence

import numba
import numpy as np

from ..config import ContactConfig
from .._util.logs import compile_notice, compiled
from ..errors import InputError, SimulationBlowup
from . import kernels
from ..kinds import GRAIN
from .contact import LAW_NO_SPRING, P_ROTATE, ContactTable, law_flags, law_tag
from .contact.timestep import check_timestep
from .neighbors import (NeighborSearch, carry_permuted, pair_history, pair_index_span,
                        place_history, tile_order)
from .state import State


#: how a checkpoint's springs are stored: 1, every spring a vector; 2, a ``rotate`` spring as
#: its component along the slot's tangent (`Simulation.spring_vectors`)
SPRING_FORM = 2
#: the memory order of the bodies is checked from this many bodies on: below it their data
#: fits a core's cache and a random order costs nothing (0.97x measured at 6,200 bodies)
ORDER_CHECK_BODIES = 20_000
#: a median index distance of the listed pairs above this fraction of the bodies means a
#: scattered order (random: ~0.29; rows of a bed: its width over N, 0.005 at 40k, 0.017
#: for a 10^6-grain bed 60 d deep; tiles of 32 d: ~30 bodies)
ORDER_SPAN_FRACTION = 0.05
#: ... and above this many places: a span this short is cache-local at any N
ORDER_SPAN_MIN = 100
#: with ``reorder`` on, the order is measured again every this many neighbour builds
ORDER_CHECK_BUILDS = 20
#: at a rebuild, up to FAST_GRAINS of the fastest grains that would reach their limit
#: (skin/2) within FAST_STEPS steps at their present speed are searched with the large skin
#: (`NeighborSearch`): in an impact a few ejecta, not the bed, set how often the list is
#: rebuilt. On the default bed at v0 = 0.7 (model 2, 100 tau_c, 5,004 steps): 218 rebuilds
#: with none searched apart, 108 with 16, 77 with 64, 64 with 256 (62 with 512); on the
#: 40,200-grain bed (30 tau_c) 36 with 64 and 27 with 256, for 1 % more pair slots. The
#: trajectories do not change (a listed pair that does not touch adds an exact 0); the
#: elastic energy's last bit may (`kernels.energy_sums`).
FAST_GRAINS = 256
FAST_STEPS = 100
#: ``reorder``: "auto" re-sorts scattered bodies from ORDER_CHECK_BODIES on, "on" at any size,
#: "off" keeps the order given (and warns when it is scattered)
REORDER_MODES = ("auto", "on", "off")
#: the per-body fields of `State` that a step changes
_DYNAMIC = ("pos", "vel", "omega", "theta", "force", "torque")
#: what `Simulation._use_list` makes for each contact list (`kernels.slot_tables`)
_SLOT_TABLES = ("prow", "pi", "ridx", "sslots", "m_eff", "loads", "order")


def set_threads(threads: int | None) -> int:
    """Use ``threads`` numba threads (0 or None: all cores); returns the number in use."""
    if threads:
        numba.set_num_threads(min(int(threads), numba.config.NUMBA_NUM_THREADS))
    else:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    return numba.get_num_threads()


class Simulation:
    """Velocity-Verlet integration of frictional disks in a box periodic in x.

    Parameters (DEM units): ``dt`` in tau_c (below the stability bound of the state's pairs,
    a RuntimeWarning above their accuracy bound: `contact.timestep`), ``gravity`` in
    d/tau_c^2 (default from ``contact.k_n``), ``skin`` and ``skin_big`` (pairs with a large body) in d, ``drag`` a
    global velocity damping rate in 1/tau_c (bed settling only), ``rebuild_every`` 0 for
    rebuilds on displacement only, or k > 0 for a rebuild every k steps and, in between,
    whenever a body moved further than its limit since the last build (so no contact is
    missed). ``history``: tangential springs to start from, as from `Simulation.history`
    (e.g. a bed file's), matched to the contact list by pair of body ids.

    ``reorder``: the kernels run fastest when bodies that are neighbours in space are near
    each other in memory (a random order made each step of a 40,000-grain bed 2-3.6x slower).
    With "auto" (from 20,000 bodies) or "on" (any size), a simulation whose bodies are
    scattered keeps them in memory in a spatial order (`neighbors.tile_order`), measured
    when it is made and every 20 neighbour builds. The order is internal: ``state``,
    `contacts`, `history`, checkpoints and every index argument stay in the caller's order
    (body ids); ``state`` is brought up to date when `run` returns and before writers and
    stop conditions are called, and changes made to it take effect at the next `run` (or
    `refresh`). A re-sorted run is as deterministic as any other, but its sums are taken in
    another order, so its bits differ from a run in the given order. "off" keeps the given
    order and warns when it is scattered.
    """

    def __init__(self, state: State, contact: ContactConfig, dt: float = 0.02,
                 gravity: float | None = None, skin: float = 0.3, skin_big: float = 1.0,
                 rebuild_every: int = 0, threads: int | None = 0, drag: float = 0.0,
                 check_every: int = 100, history: dict | None = None, reorder: str = "auto"):
        if not dt > 0:
            raise InputError(f"run.dt = {dt} tau_c must be > 0")
        if reorder not in REORDER_MODES:
            raise InputError(f"run.reorder = {reorder!r} must be one of "
                             + ", ".join(repr(m) for m in REORDER_MODES))
        check_timestep(float(dt), state, contact)
        self.state = state  # the caller's view, in body-id order
        self._s = state     # what the kernels step: the same object until a re-sort
        self.tag = None     # memory position -> body id, once the bodies were re-sorted
        self._rtag = None   # body id -> memory position
        self.reorder = reorder
        self.sorts = 0      # re-sorts so far
        self._sort_due = False
        self._synced = True  # ``state`` holds the latest step
        self.clist = None
        self._load_rows = None  # `_use_list`: the load rows' buffer, shared by every list
        self._use_contact(contact)
        self.dt = float(dt)
        self.gravity = contact.gravity if gravity is None else float(gravity)
        self.drag = float(drag)
        self.rebuild_every = int(rebuild_every)
        self.check_every = int(check_every)
        self.threads = set_threads(threads)
        grains = state.radius[state.kind == GRAIN]
        big = max(1.0, 3.0 * float(np.median(grains))) if grains.size else 1.0
        self.search = NeighborSearch(skin, skin_big, big_radius=big)
        self.steps = 0
        self.t_start = state.time  # time = t_start + steps * dt, free of accumulated round-off
        self.history_dropped = 0  # history pairs no longer within the list's cut-off
        with compile_notice("forces"):  # the first force pass compiles the kernels
            self.refresh(history)

    # -- set-up -------------------------------------------------------------------------
    def refresh(self, history: dict | None = None) -> None:
        """Recompute derived per-body arrays and the contact list (after appending a body:
        the springs of the existing pairs are kept); ``history`` (see `history`) replaces the
        springs of its pairs."""
        self._pull(full=True)
        s = self._s
        self._derive()
        for name in ("fix_x", "fix_rot"):  # appended bodies are last in memory too
            old = getattr(self, name, np.zeros(0, bool))
            new = np.zeros(s.n, bool)
            new[: min(len(old), s.n)] = old[: s.n]
            setattr(self, name, new)
        self._use_list(self.search.build(s, self.clist))
        self.epair = np.zeros(self.clist.n_pairs)
        if self._scattered(at_refresh=True):
            self._sort()
        if history is not None:
            self.history_dropped = place_history(self.clist, self._memory_pairs(history),
                                                 self._line_slots(), self._tangents())
        # forces of the current state: springs must not advance (no time passes here)
        self._forces(want_energy=True, spring_dt=0.0)
        self._synced = False
        self._push()

    def _derive(self) -> None:
        """The per-body arrays the kernels take besides the state's, in memory order."""
        s = self._s
        self.inv_mass = s.inv_mass
        self.inv_inertia = s.inv_inertia
        t = s.shape_table()
        self._shape_args = (s.shape_id, t.vstart, t.verts, t.normals, t.rounding)
        self.region_of = t.region

    # -- memory order -------------------------------------------------------------------
    def _scattered(self, at_refresh: bool) -> bool:
        """Whether the bodies should be re-sorted: the median index distance of the listed
        pairs (`neighbors.pair_index_span`) is above ORDER_SPAN_FRACTION of the bodies. With
        ``reorder`` "off" this only warns, when the simulation is made or a body appended."""
        n = self._s.n
        if self.reorder == "off" and not at_refresh:
            return False
        if self.reorder != "on" and n < ORDER_CHECK_BODIES:
            return False
        span = pair_index_span(self.clist)
        if span <= max(ORDER_SPAN_FRACTION * n, ORDER_SPAN_MIN):
            return False
        if self.reorder == "off":
            warnings.warn(
                f"the {n} bodies are not in a spatial order (neighbours are a median "
                f"{span:.0f} places apart in memory): each step can take several times longer; "
                "list them in a spatial order, e.g. granimpact.dem.neighbors.tile_order(pos), "
                "or leave run.reorder at 'auto'", RuntimeWarning, stacklevel=4)
            return False
        return True

    def _sort(self) -> None:
        """Put the bodies in memory in `tile_order` of their positions, with a new contact
        list that carries every pair's spring, last force and energy (a rebuild: the same
        pairs touch, so the forces are those of the old order up to the order of the sums)."""
        self._sort_due = False
        perm = tile_order(self._s.pos)
        if np.array_equal(perm, np.arange(len(perm))):
            return
        # a new object: the caller's state keeps its order
        s, old = self._s.take(perm), self.clist
        self._s = s
        self.fix_x, self.fix_rot = self.fix_x[perm], self.fix_rot[perm]
        self._set_tag(perm if self.tag is None else self.tag[perm])
        self._derive()
        new = self.search.build(s)
        new.spring, new.fpair, self.epair = carry_permuted(new.start, new.j, perm, old.start,
                                                           old.j, old.spring, old.fpair,
                                                           self.epair, self._line_slots())
        new.builds = old.builds + 1
        self._use_list(new)
        self.sorts += 1

    def _sorted_if_due(self) -> State:
        """The stepped state, re-sorted first if a rebuild found it scattered (at a segment's
        start: never inside a kernel call or between a segment's mark and its replay)."""
        if self._sort_due:
            self._sort()
        return self._s

    def _set_tag(self, tag) -> None:
        self.tag = np.ascontiguousarray(tag, dtype=np.int64)
        self._rtag = np.empty_like(self.tag)
        self._rtag[self.tag] = np.arange(len(self.tag))

    def _mem(self, index: int) -> int:
        """The memory position of body ``index`` (a body id)."""
        return int(index) if self.tag is None or index < 0 else int(self._rtag[index])

    def _pull(self, full: bool = False) -> None:
        """The caller's changes to ``state`` into the stepped copy (``full``: every per-body
        field, with bodies appended since put last in memory)."""
        if self.tag is None:
            return
        pub, tag = self.state, self.tag
        if full:
            if pub.n > len(tag):
                self._set_tag(np.concatenate([tag, np.arange(len(tag), pub.n)]))
                tag = self.tag
            self._s = pub.take(tag)
            return
        s = self._s
        for k in _DYNAMIC:
            getattr(s, k)[...] = getattr(pub, k)[tag]
        s.time = pub.time

    def _push(self) -> None:
        """The latest step into the caller's ``state`` (in place, in body-id order)."""
        if self.tag is None or self._synced:
            return
        pub, s = self.state, self._s
        for k in _DYNAMIC:
            getattr(pub, k)[self.tag] = getattr(s, k)
        pub.time = s.time
        self._synced = True

    def _memory_pairs(self, history: dict) -> dict:
        """``history`` (pairs of body ids) in memory positions, i < j (a disk pair whose
        order flips takes its spring negated: it is the spring of i relative to j)."""
        if self.tag is None:
            return history
        i = self._rtag[np.asarray(history["i"], np.int64)]
        j = self._rtag[np.asarray(history["j"], np.int64)]
        return _ordered_pairs(i, j, history["spring"], self._s.shape_id)

    def _use_list(self, clist) -> None:
        """Make ``clist`` the contact list, with its per-slot tables and load rows."""
        s = self._s
        self.clist = clist
        self.prow, self.pi, self.ridx, self.sslots, self.m_eff = kernels.slot_tables(
            s.kind, s.shape_id, clist.start, clist.j, clist.rstart, clist.rev, self.inv_mass)
        # a row per slot, and a second for each slot with a shaped member (`slot_tables`).
        # Each force pass writes every row before the sums read them, so one buffer serves
        # every list: on a large bed the rows are tens of MB, which a fresh allocation at
        # each rebuild pays for in page faults (grown with some room when it is short)
        rows = clist.n_pairs + len(self.sslots)
        buf = self._load_rows
        if buf is None or len(buf) < rows:
            buf = self._load_rows = np.empty((rows + rows // 8 + 64, 4))
        self.loads = buf[:rows]
        self.order = kernels.disk_order(s.pos, s.radius, self.pi, clist.j, self.prow, s.width)

    def _fast_grains(self) -> np.ndarray:
        """The grains searched with the large skin at this build (`FAST_GRAINS`)."""
        s = self._s
        v2 = np.einsum("ij,ij->i", s.vel, s.vel)
        v2[(s.kind != GRAIN) | (s.shape_id >= 0)] = 0.0
        v_min = 0.5 * self.search.skin / (FAST_STEPS * self.dt)
        fast = np.zeros(s.n, bool)
        k = min(FAST_GRAINS, s.n)
        if k == 0:
            return fast
        top = np.argpartition(v2, -k)[-k:]
        fast[top[v2[top] > v_min * v_min]] = True
        return fast

    def _rebuild(self) -> None:
        # a law without tangential springs keeps every spring at zero: nothing to carry over
        carry = not self._law_bits & LAW_NO_SPRING
        self._use_list(self.search.build(self._s, self.clist, carry=carry,
                                         fast=self._fast_grains()))
        self.epair = np.zeros(self.clist.n_pairs)
        if self.clist.builds % ORDER_CHECK_BUILDS == 0 and self._scattered(at_refresh=False):
            self._sort_due = True  # at the next segment's start (`_sorted_if_due`)

    def _forces(self, want_energy: bool, half_dt: float = 0.0, spring_dt: float | None = None) -> None:
        s, c = self._s, self.clist
        kernels.pair_forces(s.pos, s.vel, s.omega, s.radius, self.pi, c.j,
                            self.prow, c.spring, c.fpair, self.epair, self.table.rows,
                            s.width, self.dt if spring_dt is None else spring_dt,
                            want_energy, s.theta, *self._shape_args, self.loads, self.law, True,
                            self.sslots, self.m_eff, self.order)
        kernels.sum_kick(s.vel, s.omega, s.radius, self.inv_mass, self.inv_inertia, s.kind,
                         c.start, c.rstart, self.loads, self.ridx, s.force, s.torque, self.gravity,
                         self.drag, half_dt, self.fix_x, self.fix_rot)

    def _needs_rebuild(self, moved: int) -> bool:
        # the displacement test holds with a fixed period too: a body beyond its limit could
        # reach a partner that is not in the list
        return moved > 0 or (self.rebuild_every > 0 and self.steps % self.rebuild_every == 0)

    def history(self) -> dict:
        """The contact history: pairs (i < j, body ids) with a nonzero tangential spring and
        their springs (d); give it to a later `Simulation` to continue with the same springs."""
        h = pair_history(self.clist, self.spring_vectors())
        if self.tag is None:
            return h
        return _ordered_pairs(self.tag[h["i"]], self.tag[h["j"]], h["spring"], self.state.shape_id)

    def spring_vectors(self) -> np.ndarray:
        """(n_pairs, 2) the tangential springs of the contact list's slots as vectors (d; a
        disk pair's is the spring of its first member relative to its second). A ``rotate``
        spring is stored as its component along the slot's tangent (`contact.tangential`),
        which this multiplies out."""
        return self._spring_vectors(self._line_slots())

    def _spring_vectors(self, line: np.ndarray) -> np.ndarray:
        vec = self.clist.spring.copy()
        if line.any():
            vec[line] = vec[line, :1] * self._tangents()[line]
        return vec

    def _line_slots(self) -> np.ndarray:
        """Which slots store their spring as its component along the tangent (the rows of
        the ``rotate`` carry)."""
        row = np.where(self.prow >= kernels.SHAPED, self.prow - kernels.SHAPED, self.prow)
        return self.table.rows[row, P_ROTATE] != 0.0

    def _tangents(self) -> np.ndarray:
        """The tangent t = (-n_y, n_x) of each slot's normal as the force pass takes it: a
        disk pair's from its second member to its first, a pair with a shaped body's from
        the body to the grain (0 for two shaped bodies, which do not interact)."""
        s = self._s
        i, j = self.pi, self.clist.j
        d = s.pos[i] - s.pos[j]
        d[:, 0] -= s.width * np.round(d[:, 0] / s.width)
        n = d / np.hypot(d[:, 0], d[:, 1])[:, None]
        k, geo = self._shaped_slot_geometry()
        n[k] = geo[:, 1:3]  # the polygon's normal, from the body to the grain
        n[~np.isfinite(n)] = 0.0  # two disks at one point: no direction (and no spring)
        return np.column_stack([-n[:, 1], n[:, 0]])

    def _shaped_slot_geometry(self) -> tuple[np.ndarray, np.ndarray]:
        """The slots with a shaped member (`kernels.slot_tables`) and their
        `kernels.shaped_pairs_geometry` rows."""
        s, k = self._s, self.sslots
        if not k.size:
            return k, np.zeros((0, 6))
        return k, kernels.shaped_pairs_geometry(self.pi[k], self.clist.j[k], s.pos, s.radius,
                                                s.theta, s.width, *self._shape_args)

    def _set_spring_vectors(self, vec: np.ndarray) -> None:
        """Store the spring vectors ``vec`` of the slots in each slot's own form."""
        line = self._line_slots()
        spring = vec.copy()
        if line.any():
            spring[line, 0] = np.einsum("ij,ij->i", vec[line], self._tangents()[line])
            spring[line, 1] = 0.0
        self.clist.spring[...] = spring

    def constrain(self, index: int, fixed_x: bool = False, fixed_rotation: bool = False) -> None:
        """Hold body ``index``'s x velocity and/or angular velocity at their current values
        (e.g. a shaped intruder dropped straight, or kept from rotating)."""
        self.fix_x[self._mem(index)] = bool(fixed_x)
        self.fix_rot[self._mem(index)] = bool(fixed_rotation)

    def set_contact(self, contact: ContactConfig) -> None:
        """Use the contact law of ``contact`` from the next step on (e.g. a bed settled with
        extra friction gets the material's own friction back)."""
        self._use_contact(contact)

    def _use_contact(self, contact: ContactConfig) -> None:
        """The contact law, its parameter table and what holds for all the table's rows
        (`contact.law_flags`; ``law``: their `contact.law_tag`, which selects the kernels'
        compiled variant). Made once per law rather than per step: an edit of
        ``table.params`` must not change what the flags say."""
        # a change of the spring's carry changes the form its slots store it in
        line = self._line_slots() if self.clist is not None else None
        self.contact = contact
        self.table = ContactTable(contact)
        self._law_bits = law_flags(self.table.rows)
        self.law = law_tag(self._law_bits)
        if self._law_bits & LAW_NO_SPRING and self.clist is not None:
            self.clist.spring[...] = 0.0  # such a law neither reads nor writes them
        elif line is not None and not np.array_equal(line, self._line_slots()):
            self._set_spring_vectors(self._spring_vectors(line))

    # -- stepping -----------------------------------------------------------------------
    def run(self, nsteps: int, writers: Sequence = (), stops: Sequence = ()) -> str | None:
        """Advance up to ``nsteps`` steps; returns the reason of the stop condition that ended
        the run early, or None when all ``nsteps`` were done.

        ``writers`` have ``trigger(step, time)`` and ``write(sim)``; ``stops`` have ``trigger``
        and ``check(sim) -> reason or None`` (see `granimpact.dem.writers`). On a step where
        any of them fires, the elastic energy of that step is computed (``self.epair``) before
        they are called (unless all of them have ``needs_energy = False``): writers first,
        then the stop conditions.
        """
        self._pull()
        try:
            if int(nsteps) > 0 and not compiled("step"):
                with compile_notice("step"):  # the first step of a process compiles the integrator
                    reason = self._steps(1, writers, stops)
                if reason is not None or int(nsteps) == 1:
                    return reason
                nsteps = int(nsteps) - 1
            return self._steps(nsteps, writers, stops)
        finally:
            self._push()

    def _thresholds(self) -> tuple[float, float]:
        # A pair is missed only if its two bodies together moved more than its skin: small
        # bodies may move skin/2 each, a large body skin_big - skin/2 (`ContactList.big`;
        # two large bodies have the skin 2 skin_big - skin).
        return (0.5 * self.search.skin) ** 2, (self.search.skin_big - 0.5 * self.search.skin) ** 2

    def _steps(self, nsteps: int, writers: Sequence, stops: Sequence) -> str | None:
        plan = _RowPlan.of(writers, stops)
        if plan is None:
            return self._steps_each(nsteps, writers, stops)
        return self._steps_fused(int(nsteps), writers, stops, plan)

    def _steps_each(self, nsteps: int, writers: Sequence, stops: Sequence) -> str | None:
        """One step at a time, every trigger asked on every step (any writer or stop)."""
        s = self._s
        thr2, thr2_big = self._thresholds()
        actions = bool(writers) or bool(stops)
        for _ in range(int(nsteps)):
            s = self._sorted_if_due()
            moved = kernels.kick_drift(s.pos, s.vel, s.omega, s.theta, self.inv_mass,
                                       self.inv_inertia, s.kind, s.force, s.torque,
                                       self.gravity, self.drag, self.dt, s.width,
                                       self.clist.pos_at_build, self.clist.big, thr2, thr2_big,
                                       s.shape_id, s.radius, self.clist.theta_at_build,
                                       self.fix_x, self.fix_rot)
            self.steps += 1
            s.time = self.t_start + self.steps * self.dt
            if self._needs_rebuild(moved):
                self._rebuild()
            if actions:
                fw = [w for w in writers if w.trigger(self.steps, s.time)]
                fs = [c for c in stops if c.trigger(self.steps, s.time)]
            else:
                fw = fs = ()
            energy = any(getattr(a, "needs_energy", True) for a in (*fw, *fs))
            self._forces(energy, 0.5 * self.dt)
            self._synced = False
            if self.check_every and self.steps % self.check_every == 0:
                self.check_health()
            reason = self._act(fw, fs)
            if reason is not None:
                return reason
        return None

    def _time_of(self, step: int) -> float:
        return self.t_start + step * self.dt

    def _steps_fused(self, nsteps: int, writers, stops, plan: "_RowPlan") -> str | None:
        """Segments of steps in one kernel call each (`kernels.advance`), the same steps as
        `_steps_each` to the bit: a segment ends where a writer or stop that needs the whole
        state fires (their triggers say when: ``peek``), at the health checks and at a
        rebuild; the writers and stops that read one body's row (``takes_rows``,
        ``reads_recorder``) get the rows recorded on the way. When one of those stops the run
        inside a segment, the segment is run again from its start up to that step."""
        s = self._s
        others_w = [w for w in writers if w not in plan.takers]
        others_s = [c for c in stops if c not in plan.row_stops]
        end = self.steps + nsteps
        while self.steps < end:
            mark = None  # the last segment's copies go before the next are taken
            s = self._sorted_if_due()
            s0 = self.steps
            stop_at = end
            if self.check_every:
                stop_at = min(stop_at, (s0 // self.check_every + 1) * self.check_every)
            for a in (*others_w, *others_s):
                stop_at = min(stop_at, a.trigger.peek(s0 + 1, self._time_of))
            n = stop_at - s0
            fw = [w for w in others_w if w.trigger.peek(stop_at, self._time_of) == stop_at]
            fs = [c for c in others_s if c.trigger.peek(stop_at, self._time_of) == stop_at]
            energy_last = any(getattr(a, "needs_energy", True) for a in (*fw, *fs))
            mark = self._mark() if plan.row_stops else None
            rows = np.zeros((n, kernels.ROW_COLUMNS + 2 * plan.n_regions)) if plan.index >= 0 else None
            self._advance(n, plan, rows, energy_last)
            # rows of the segment's steps before its last: the row readers only
            for k in range(n - 1 if rows is not None else 0):
                reason = plan.feed(self, rows[k])
                if reason is not None:
                    self._back_to(mark, s0 + k + 1, plan)
                    return reason
            if self.check_every and self.steps % self.check_every == 0:
                self.check_health()
            # the last step: everything that fires, in the given order
            last = rows[n - 1].tolist() if rows is not None else None
            if fw or fs:
                self._push()
            for w in writers:
                if w in plan.takers:
                    plan.give(self, w, last)
                elif w in fw and w.trigger(self.steps, s.time):
                    w.write(self)
            reason = None
            for c in stops:
                if c in plan.row_stops:
                    r = c.check(self) if plan.recorded(self.steps) else None
                elif c in fs and c.trigger(self.steps, s.time):
                    r = c.check(self)
                else:
                    r = None
                reason = reason if reason is not None else r
            if reason is not None:
                return reason
        return None

    def _advance(self, n: int, plan: "_RowPlan", rows, energy_last: bool) -> None:
        """``n`` steps through `kernels.advance`, rebuilding the contact list when it asks."""
        s = self._s
        thr2, thr2_big = self._thresholds()
        sid, vstart, verts, normals, rounding = self._shape_args
        out = rows if rows is not None else np.zeros((n, kernels.ROW_COLUMNS + 2 * plan.n_regions))
        k = 0
        pending = False
        while k < n:
            c = self.clist
            base = self.steps - 1 if pending else self.steps
            done, rebuild = kernels.advance(
                n - k, pending, self.rebuild_every, base, self.t_start, self.dt, self.gravity,
                self.drag, s.width, s.pos, s.vel, s.omega, s.theta, s.radius, s.mass,
                self.inv_mass, self.inv_inertia, s.kind, s.force, s.torque, self.fix_x,
                self.fix_rot, c.big, thr2, thr2_big, sid, vstart, verts, normals,
                rounding, c.start, self.pi, c.j, self.prow, c.spring, c.fpair,
                self.epair, c.rstart, c.rev, self.ridx, self.loads, c.pos_at_build,
                c.theta_at_build, self.table.rows, self.law, self._mem(plan.index), plan.every,
                plan.feature_region, plan.n_regions, out[k:], energy_last, self.sslots,
                self.m_eff, self.order)
            self.steps = base + done
            k += done
            pending = False
            if rebuild:
                self.steps += 1
                pending = True
                self._rebuild()
        s.time = self._time_of(self.steps)
        self._synced = False

    def _mark(self) -> dict:
        """What a segment changes, to go back to its start (`_back_to`)."""
        s = self._s
        return {"steps": self.steps, "time": s.time, "clist": self.clist,
                "tables": {k: getattr(self, k) for k in _SLOT_TABLES},
                "spring": self.clist.spring.copy(), "epair": self.epair.copy(),
                **{k: getattr(s, k).copy() for k in _DYNAMIC}}

    def _back_to(self, mark: dict, step: int, plan: "_RowPlan") -> None:
        """Go back to ``mark`` and run again up to ``step`` (same steps, same bits)."""
        s = self._s
        for k in _DYNAMIC:
            getattr(s, k)[...] = mark[k]
        s.time = mark["time"]
        self.steps = mark["steps"]
        self.clist = mark["clist"]
        for k, v in mark["tables"].items():
            setattr(self, k, v)
        self.clist.spring[...] = mark["spring"]
        self.epair = mark["epair"]
        self._advance(step - self.steps, plan, None, False)

    def fire(self, writers: Sequence = (), stops: Sequence = ()) -> str | None:
        """Call the writers and stop conditions whose triggers fire at the current step (e.g.
        to record the launch state before the first step); returns a stop reason or None."""
        s = self._s
        fw = [w for w in writers if w.trigger(self.steps, s.time)]
        fs = [c for c in stops if c.trigger(self.steps, s.time)]
        return self._act(fw, fs)

    def _act(self, writers, stops) -> str | None:
        if writers or stops:
            self._push()
        for w in writers:
            w.write(self)
        reason = None
        for c in stops:
            r = c.check(self)
            reason = reason if reason is not None else r
        return reason

    def check_health(self) -> None:
        s, c = self._s, self.clist
        worst, bad = kernels.max_overlap_ratio(s.pos, s.radius, c.start, c.j, s.width, s.theta,
                                               *self._shape_args)
        if bad or not np.all(np.isfinite(s.vel)):
            raise SimulationBlowup(f"non-finite positions or velocities at t = {s.time:.3f} tau_c")
        if worst > 0.5:
            raise SimulationBlowup(
                f"overlap of {worst:.2f} diameters (limit 0.5) at t = {s.time:.3f} tau_c: "
                "the contacts are too soft for this impact speed (lower the speed or raise "
                "contact.stiffness) or the time step is too large")

    # -- observables --------------------------------------------------------------------
    def energies(self) -> dict:
        """Kinetic, gravitational and elastic energy (m d^2/tau_c^2), valid in a callback."""
        s = self._s
        ek, ep, ee = kernels.energies(s.pos, s.vel, s.omega, s.mass, self.inv_inertia, s.kind,
                                      self.gravity, self.epair, self.clist.start)
        return {"e_kin": ek, "e_pot": ep, "e_el": ee}

    def contacts(self) -> dict:
        """The touching pairs: i, j, normal force fn, tangential force ft (along
        t = (-n_y, n_x)), unit normal n (from j to i) and contact point c.

        A pair with a shaped body takes its overlap, normal and contact point (midway in the
        overlap) from the polygon distance; ``feature`` is its feature id (-1 for disk pairs)
        and ``region`` the region index of that feature (-1 for disk pairs)."""
        s, c = self._s, self.clist
        k, geo = self._shaped_slot_geometry()
        ids, v = kernels.touching_contacts(c.start, c.j, s.pos, s.radius, s.width,
                                           s.shape_id, c.fpair, k, geo,
                                           s.shape_table().vstart, self.region_of)
        out = {"i": ids[:, 0].astype(np.int32), "j": ids[:, 1].astype(np.int32),
               "fn": v[:, kernels.TC_FN], "ft": v[:, kernels.TC_FT], "nx": v[:, kernels.TC_NX],
               "ny": v[:, kernels.TC_NY], "cx": v[:, kernels.TC_CX], "cy": v[:, kernels.TC_CY],
               "overlap": v[:, kernels.TC_OVERLAP], "fx": v[:, kernels.TC_FX],
               "fy": v[:, kernels.TC_FY], "feature": ids[:, 2], "region": ids[:, 3]}
        return out if self.tag is None else _id_contacts(out, self.tag)

    def region_forces(self, index: int) -> np.ndarray:
        """(n_regions, 2) contact force on shaped body ``index`` summed by surface region (its
        shape's ``region_names``), m d/tau_c^2."""
        s = self.state
        sid = int(s.shape_id[index])
        if sid < 0:
            raise InputError(f"body {index} is a disk: it has no surface regions")
        sh = s.shapes[sid]
        c = self.clist
        return kernels.region_forces(self._mem(index), c.start, c.rstart, c.rev, c.fpair,
                                     np.ascontiguousarray(sh.feature_region),
                                     len(sh.region_names))

    def body_loads(self, contacts: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Per body: the sum of contact-force magnitudes, and the Love-Weber stress
        [sxx, syy, sxy] (compression positive, force/length) over the disk area."""
        s = self.state
        ct = contacts if contacts is not None else self.contacts()
        i, j = (np.asarray(ct[k], dtype=np.int64) for k in ("i", "j"))
        f = [np.asarray(ct[k], dtype=np.float64) for k in ("fx", "fy", "nx", "ny", "overlap")]
        return kernels.contact_loads(i, j, *f, s.radius)

    def pair_forces(self) -> np.ndarray:
        """(n_pairs, 4) forces of the candidate pairs of the current step, one row per pair of
        the contact list (pairs of memory positions: body ids unless the bodies were re-sorted,
        see ``reorder``): fx, fy on the first body, normal fn and tangential ft."""
        return self.clist.fpair[: self.clist.n_pairs]

    def checkpoint_arrays(self) -> dict:
        """Copies of everything a bit-identical restart needs: every field of the state and
        of the contact list (springs, last pair forces, positions at the last build, build
        count), the elastic energies of the last step, the step count and the time origin.
        The state is in body-id order; after a re-sort the contact list is in memory
        positions and ``tag`` (memory position -> body id) says which."""
        from dataclasses import fields

        self._push()
        out = {}
        for obj in (self.state, self.clist):
            for f in fields(obj):
                if f.name == "shapes":  # rigid shapes are rebuilt from the config on restart
                    continue
                v = getattr(obj, f.name)
                out[f.name] = v.copy() if isinstance(v, np.ndarray) else v
        out.update(epair=self.epair.copy(), steps=self.steps, t_start=self.t_start,
                   spring_form=SPRING_FORM)
        if self.tag is not None:
            out.update(tag=self.tag.copy(), sorts=self.sorts)
        return out

    def restore(self, arrays: dict) -> None:
        """Put the state, contact list and counters of `checkpoint_arrays` back (the
        simulation must have been made for the same bodies and settings)."""
        from dataclasses import fields

        from .state import ContactList

        s = self.state
        for f in fields(s):
            if f.name == "shapes":  # the simulation was made for the same bodies
                continue
            v = arrays[f.name]
            setattr(s, f.name, np.array(v) if isinstance(getattr(s, f.name), np.ndarray) else type(getattr(s, f.name))(v))
        # the checkpoint's memory order (its contact list is in those positions)
        fix = [a if self.tag is None else a[self._rtag] for a in (self.fix_x, self.fix_rot)]
        if arrays.get("tag") is None:
            self.tag = self._rtag = None
            self._s = s
        else:
            self._set_tag(arrays["tag"])
            self._s = s.take(self.tag)
        self.fix_x, self.fix_rot = (a if self.tag is None else a[self.tag] for a in fix)
        self.sorts = int(arrays.get("sorts", 0))
        self._derive()
        self._sort_due = False
        self._synced = True
        # a checkpoint from before the fast grains: its large bodies by size and shape
        arrays = dict(arrays)
        if arrays.get("big") is None:
            arrays["big"] = self.search.large(self._s)
        self._use_list(ContactList(**{f.name: (np.array(arrays[f.name]) if f.name != "builds"
                                               else int(arrays[f.name]))
                                      for f in fields(ContactList)}))
        if int(arrays.get("spring_form", 1)) < SPRING_FORM:
            # an older checkpoint holds every spring as a vector
            self._set_spring_vectors(self.clist.spring)
        self.epair = np.array(arrays["epair"])
        self.steps = int(arrays["steps"])
        self.t_start = float(arrays["t_start"])


def _ordered_pairs(i, j, spring, shape_id) -> dict:
    """Pairs (i, j) as the contact history holds them: i < j, sorted; a disk pair put the
    other way round takes its spring negated (the spring of i relative to j), a pair with a
    shaped body keeps it (its spring is in the grain-body frame)."""
    i = np.asarray(i, np.int64)
    j = np.asarray(j, np.int64)
    spring = np.array(spring, dtype=np.float64).reshape(-1, 2)
    flip = i > j
    disk = (shape_id[i] < 0) & (shape_id[j] < 0)
    spring[flip & disk] *= -1.0
    i, j = np.where(flip, j, i), np.where(flip, i, j)
    order = np.lexsort((j, i))
    return {"i": i[order].astype(np.int32), "j": j[order].astype(np.int32),
            "spring": spring[order]}


def _id_contacts(ct: dict, tag: np.ndarray) -> dict:
    """`Simulation.contacts` of memory positions in body ids: i < j (a pair put the other way
    round has its normal and its force on i negated), sorted by (i, j)."""
    i = tag[ct["i"]]
    j = tag[ct["j"]]
    flip = i > j
    sign = np.where(flip, -1.0, 1.0)
    out = dict(ct)
    for k in ("nx", "ny", "fx", "fy"):
        out[k] = ct[k] * sign
    out["i"], out["j"] = np.where(flip, j, i), np.where(flip, i, j)
    order = np.lexsort((out["j"], out["i"]))
    out = {k: v[order] for k, v in out.items()}
    out["i"] = out["i"].astype(np.int32)
    out["j"] = out["j"].astype(np.int32)
    return out


class _RowPlan:
    """Which writers and stops of a run read only one body's row, so that `Simulation.run`
    can step without returning to Python between their firings (see `_steps_fused`)."""

    def __init__(self, takers, row_stops, index, every, n_regions, feature_region):
        self.takers, self.row_stops = takers, row_stops
        self.index, self.every, self.n_regions = index, every, n_regions
        self.feature_region = feature_region

    @classmethod
    def of(cls, writers, stops) -> "_RowPlan | None":
        """The plan, or None when a trigger cannot say ahead on which step it fires."""
        from .writers import ContactWatcher, ImpactRecorder, Periodic

        takers = [w for w in writers if getattr(w, "takes_rows", False)]
        recorders = [w for w in takers if isinstance(w, ImpactRecorder)]
        watchers = [w for w in takers if isinstance(w, ContactWatcher)]
        if len(recorders) > 1 or len(watchers) > 1 or len(takers) != len(recorders) + len(watchers):
            return None
        if len({w.index for w in takers}) > 1:
            return None
        rec = recorders[0] if recorders else None
        if rec is not None and not isinstance(rec.trigger, Periodic):
            return None
        row_stops = [c for c in stops if getattr(c, "reads_recorder", False)]
        if any(rec is None or c.rec is not rec or c.trigger is not rec.trigger for c in row_stops):
            return None
        for a in (*writers, *stops):
            if a not in takers and a not in row_stops and not hasattr(a.trigger, "peek"):
                return None
        index = takers[0].index if takers else -1
        n_regions = rec.n_regions if rec is not None else 0
        if n_regions:
            fr = np.ascontiguousarray(rec.body.feature_region, dtype=np.int64)
        else:
            fr = np.zeros(1, np.int64)
        return cls(takers, row_stops, index, rec.trigger.period if rec is not None else 0,
                   n_regions, fr)

    def recorded(self, step: int) -> bool:
        return self.every > 0 and step % self.every == 0

    def give(self, sim: Simulation, w, row) -> None:
        """Hand ``row`` (the step's row, a list) to writer ``w`` if its trigger fires."""
        if w.trigger(int(row[0]), row[1]):
            w.take(row, sim.gravity)

    def feed(self, sim: Simulation, row_array) -> str | None:
        """A step inside a segment: its row to the readers, then the recorder's stops."""
        row = row_array.tolist()
        for w in self.takers:
            self.give(sim, w, row)
        if not self.row_stops or not self.recorded(int(row[0])):
            return None
        reason = None
        for c in self.row_stops:
            r = c.check(sim)
            reason = reason if reason is not None else r
        return reason
