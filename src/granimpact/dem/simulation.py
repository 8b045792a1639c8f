"""The time-stepping driver: a state, a contact law, neighbour search and the kernels.

`Simulation` knows nothing about beds or intruders; callers (bed settling, impacts, the
collision check) drive it with `run(nsteps, writers, stops)`: writers and stop conditions with
triggers (`granimpact.dem.writers`); `run` returns why it stopped.
"""

from __future__ import annotations

from typing import Sequence

import numba
import numpy as np

from ..config import ContactConfig
from .._util.logs import compile_notice, compiled
from ..errors import InputError, SimulationBlowup
from . import kernels
from ..kinds import GRAIN
from .contact import ContactTable
from .contact.timestep import check_timestep
from .neighbors import NeighborSearch, pair_history, place_history
from .state import State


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
    """

    def __init__(self, state: State, contact: ContactConfig, dt: float = 0.02,
                 gravity: float | None = None, skin: float = 0.3, skin_big: float = 1.0,
                 rebuild_every: int = 0, threads: int | None = 0, drag: float = 0.0,
                 check_every: int = 100, history: dict | None = None):
        if not dt > 0:
            raise InputError(f"run.dt = {dt} tau_c must be > 0")
        check_timestep(float(dt), state, contact)
        self.state = state
        self.contact = contact
        self.table = ContactTable(contact)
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
        self.clist = None
        self.history_dropped = 0  # history pairs no longer within the list's cut-off
        with compile_notice("forces"):  # the first force pass compiles the kernels
            self.refresh(history)

    # -- set-up -------------------------------------------------------------------------
    def refresh(self, history: dict | None = None) -> None:
        """Recompute derived per-body arrays and the contact list (after appending a body:
        the springs of the existing pairs are kept); ``history`` (see `history`) replaces the
        springs of its pairs."""
        s = self.state
        self.inv_mass = s.inv_mass
        self.inv_inertia = s.inv_inertia
        self.is_big = (s.radius > self.search.big_radius) | (s.shape_id >= 0)
        t = s.shape_table()
        self._shape_args = (s.shape_id, t.vstart, t.verts, t.normals, t.rounding)
        self.region_of = t.region
        for name in ("fix_x", "fix_rot"):
            old = getattr(self, name, np.zeros(0, bool))
            new = np.zeros(s.n, bool)
            new[: min(len(old), s.n)] = old[: s.n]
            setattr(self, name, new)
        self.clist = self.search.build(s, self.clist)
        self.prow = kernels.pair_rows(s.kind, s.shape_id, self.clist.start, self.clist.j)
        if history is not None:
            self.history_dropped = place_history(self.clist, history)
        self.epair = np.zeros(self.clist.n_pairs)
        # forces of the current state: springs must not advance (no time passes here)
        self._forces(want_energy=True, spring_dt=0.0)

    def _rebuild(self) -> None:
        s = self.state
        self.clist = self.search.build(s, self.clist)
        self.prow = kernels.pair_rows(s.kind, s.shape_id, self.clist.start, self.clist.j)
        self.epair = np.zeros(self.clist.n_pairs)

    def _forces(self, want_energy: bool, half_dt: float = 0.0, spring_dt: float | None = None) -> None:
        s, c = self.state, self.clist
        kernels.pair_forces(s.pos, s.vel, s.omega, s.radius, self.inv_mass, c.start, c.j,
                            self.prow, c.spring, c.fpair, self.epair, self.table.rows, s.width,
                            self.dt if spring_dt is None else spring_dt, want_energy, s.theta,
                            *self._shape_args)
        kernels.sum_kick(s.vel, s.omega, s.radius, self.inv_mass, self.inv_inertia, s.kind,
                         c.start, c.rstart, c.rev, c.fpair, s.force, s.torque, self.gravity,
                         self.drag, half_dt, self.fix_x, self.fix_rot)

    def _needs_rebuild(self, moved: int) -> bool:
        # the displacement test holds with a fixed period too: a body beyond its limit could
        # reach a partner that is not in the list
        return moved > 0 or (self.rebuild_every > 0 and self.steps % self.rebuild_every == 0)

    def history(self) -> dict:
        """The contact history: pairs (i < j, body ids) with a nonzero tangential spring and
        their springs (d); give it to a later `Simulation` to continue with the same springs."""
        return pair_history(self.clist)

    def constrain(self, index: int, fixed_x: bool = False, fixed_rotation: bool = False) -> None:
        """Hold body ``index``'s x velocity and/or angular velocity at their current values
        (e.g. a shaped intruder dropped straight, or kept from rotating)."""
        self.fix_x[index] = bool(fixed_x)
        self.fix_rot[index] = bool(fixed_rotation)

    def set_contact(self, contact: ContactConfig) -> None:
        """Use the contact law of ``contact`` from the next step on (e.g. a bed settled with
        extra friction gets the material's own friction back)."""
        self.contact = contact
        self.table = ContactTable(contact)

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
        if int(nsteps) > 0 and not compiled("step"):
            with compile_notice("step"):  # the first step of the process compiles the integrator
                reason = self._steps(1, writers, stops)
            if reason is not None or int(nsteps) == 1:
                return reason
            nsteps = int(nsteps) - 1
        return self._steps(nsteps, writers, stops)

    def _steps(self, nsteps: int, writers: Sequence, stops: Sequence) -> str | None:
        s = self.state
        # A pair is missed only if its two bodies together moved more than its skin: small
        # bodies may move skin/2 each, a large body skin_big - skin/2.
        thr2 = (0.5 * self.search.skin) ** 2
        thr2_big = (self.search.skin_big - 0.5 * self.search.skin) ** 2
        actions = bool(writers) or bool(stops)
        for _ in range(int(nsteps)):
            moved = kernels.kick_drift(s.pos, s.vel, s.omega, s.theta, self.inv_mass,
                                       self.inv_inertia, s.kind, s.force, s.torque,
                                       self.gravity, self.drag, self.dt, s.width,
                                       self.clist.pos_at_build, self.is_big, thr2, thr2_big,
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
            if self.check_every and self.steps % self.check_every == 0:
                self.check_health()
            reason = self._act(fw, fs)
            if reason is not None:
                return reason
        return None

    def fire(self, writers: Sequence = (), stops: Sequence = ()) -> str | None:
        """Call the writers and stop conditions whose triggers fire at the current step (e.g.
        to record the launch state before the first step); returns a stop reason or None."""
        s = self.state
        fw = [w for w in writers if w.trigger(self.steps, s.time)]
        fs = [c for c in stops if c.trigger(self.steps, s.time)]
        return self._act(fw, fs)

    def _act(self, writers, stops) -> str | None:
        for w in writers:
            w.write(self)
        reason = None
        for c in stops:
            r = c.check(self)
            reason = reason if reason is not None else r
        return reason

    def check_health(self) -> None:
        s, c = self.state, self.clist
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
        s = self.state
        ek, ep, ee = kernels.energies(s.pos, s.vel, s.omega, s.mass, self.inv_inertia, s.kind,
                                      self.gravity, self.epair)
        return {"e_kin": ek, "e_pot": ep, "e_el": ee}

    def contacts(self) -> dict:
        """The touching pairs: i, j, normal force fn, tangential force ft (along
        t = (-n_y, n_x)), unit normal n (from j to i) and contact point c.

        A pair with a shaped body takes its overlap, normal and contact point (midway in the
        overlap) from the polygon distance; ``feature`` is its feature id (-1 for disk pairs)
        and ``region`` the region index of that feature (-1 for disk pairs)."""
        s, c = self.state, self.clist
        i = c.first()
        j = c.j.astype(np.int64)
        d = s.pos[i] - s.pos[j]
        d[:, 0] -= s.width * np.round(d[:, 0] / s.width)
        r = np.hypot(d[:, 0], d[:, 1])
        x = s.radius[i] + s.radius[j] - r
        shaped = (s.shape_id[i] >= 0) | (s.shape_id[j] >= 0)
        feature = np.full(len(i), -1, np.int64)
        cpt = None
        if shaped.any():
            k = np.flatnonzero(shaped)
            geo = kernels.shaped_pairs_geometry(i[k], j[k], s.pos, s.radius, s.theta, s.width,
                                                *self._shape_args)
            x[k] = geo[:, 0]
            # n from j to i: the polygon's normal points to the grain
            sgn = np.where(s.shape_id[i[k]] >= 0, -1.0, 1.0)
            d[k] = sgn[:, None] * geo[:, 1:3]
            r[k] = 1.0
            cpt_k = geo[:, 3:5]
            feature[k] = geo[:, 5].astype(np.int64)
        on = x > 0
        if shaped.any():
            on &= ~shaped | (c.fpair[:, 7] != 0.0)  # a shaped pair touches when it has a force
        n = d / r[:, None]
        cpt = s.pos[i] - (s.radius[i] - 0.5 * x)[:, None] * n
        if shaped.any():
            cpt[k] = cpt_k
        sid = np.maximum(np.where(s.shape_id[i] >= 0, s.shape_id[i], s.shape_id[j]), 0)
        vst = s.shape_table().vstart
        region = np.where(feature >= 0, self.region_of[np.clip(2 * vst[sid] + feature, 0,
                                                              len(self.region_of) - 1)], -1)
        i, j, n, cpt, x, feature, region = (a[on] for a in (i, j, n, cpt, x, feature, region))
        cpt[:, 0] %= s.width
        fp = c.fpair[on]
        return {"i": i.astype(np.int32), "j": j.astype(np.int32), "fn": fp[:, 2], "ft": fp[:, 3],
                "nx": n[:, 0], "ny": n[:, 1], "cx": cpt[:, 0], "cy": cpt[:, 1],
                "overlap": x, "fx": fp[:, 0], "fy": fp[:, 1], "feature": feature,
                "region": region}

    def region_forces(self, index: int) -> np.ndarray:
        """(n_regions, 2) contact force on shaped body ``index`` summed by surface region (its
        shape's ``region_names``), m d/tau_c^2."""
        s = self.state
        sid = int(s.shape_id[index])
        if sid < 0:
            raise InputError(f"body {index} is a disk: it has no surface regions")
        sh = s.shapes[sid]
        c = self.clist
        return kernels.region_forces(index, c.start, c.rstart, c.rev, c.fpair,
                                     np.ascontiguousarray(sh.feature_region),
                                     len(sh.region_names))

    def body_loads(self, contacts: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Per body: the sum of contact-force magnitudes, and the Love-Weber stress
        [sxx, syy, sxy] (compression positive, force/length) over the disk area."""
        s = self.state
        ct = contacts if contacts is not None else self.contacts()
        i, j = ct["i"], ct["j"]
        fmag = np.hypot(ct["fx"], ct["fy"])
        load = np.zeros(s.n)
        np.add.at(load, i, fmag)
        np.add.at(load, j, fmag)
        sig = np.zeros((s.n, 3))
        n = np.stack([ct["nx"], ct["ny"]], axis=1)
        f = np.stack([ct["fx"], ct["fy"]], axis=1)
        for idx, sign in ((i, -1.0), (j, 1.0)):
            b = sign * (s.radius[idx] - 0.5 * ct["overlap"])[:, None] * n  # centre -> contact
            fb = -sign * f  # force on this body: +f on i, -f on j
            np.add.at(sig[:, 0], idx, -b[:, 0] * fb[:, 0])
            np.add.at(sig[:, 1], idx, -b[:, 1] * fb[:, 1])
            np.add.at(sig[:, 2], idx, -0.5 * (b[:, 0] * fb[:, 1] + b[:, 1] * fb[:, 0]))
        sig /= (np.pi * s.radius**2)[:, None]
        return load, sig

    def pair_forces(self) -> np.ndarray:
        """(n_pairs, 4) forces of the candidate pairs of the current step, one row per pair of
        the contact list: fx, fy on the first body, normal fn and tangential ft."""
        return self.clist.fpair[: self.clist.n_pairs]

    def checkpoint_arrays(self) -> dict:
        """Copies of everything a bit-identical restart needs: every field of the state and
        of the contact list (springs, last pair forces, positions at the last build, build
        count), the elastic energies of the last step, the step count and the time origin."""
        from dataclasses import fields

        out = {}
        for obj in (self.state, self.clist):
            for f in fields(obj):
                if f.name == "shapes":  # rigid shapes are rebuilt from the config on restart
                    continue
                v = getattr(obj, f.name)
                out[f.name] = v.copy() if isinstance(v, np.ndarray) else v
        out.update(epair=self.epair.copy(), steps=self.steps, t_start=self.t_start)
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
        self.clist = ContactList(**{f.name: (np.array(arrays[f.name]) if f.name != "builds"
                                             else int(arrays[f.name])) for f in fields(ContactList)})
        self.epair = np.array(arrays["epair"])
        self.prow = kernels.pair_rows(s.kind, s.shape_id, self.clist.start, self.clist.j)
        self.steps = int(arrays["steps"])
        self.t_start = float(arrays["t_start"])
