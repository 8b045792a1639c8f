"""What the driver does between steps: writers and stop conditions, each with a trigger.

A trigger says on which steps an action fires (``trigger(step, time) -> bool``). On a step
where any action fires the driver computes the elastic energy of that step first, then calls
every firing writer (``write(sim)``) and every firing stop condition (``check(sim)``, which
returns a reason string to stop, or None). `Simulation.run` returns the first reason.

A writer or stop condition with ``needs_energy = False`` does not ask for the elastic energy.

The impact writers (`ContactWatcher`, `ImpactRecorder`, `SnapshotWriter`, `CheckpointWriter`) and stop
conditions (`StopAfterContact`, `StopAtRest`, `StopWithoutContact`) are composed by
`granimpact.dem.impact.run_impact`; `Callback` and `StopWhen` wrap plain functions.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Protocol

import numpy as np

from ..io.checkpoint import write_checkpoint
from . import kernels as K

if TYPE_CHECKING:
    from .simulation import Simulation

TIME_EPS = 1e-9  # tau_c: a time threshold counts as reached within round-off


class Trigger(Protocol):
    def __call__(self, step: int, time: float) -> bool: ...


class Periodic:
    """Fires on every step that is a multiple of ``period`` (step 0 included)."""

    def __init__(self, period: int):
        if int(period) < 1:
            raise ValueError(f"trigger period must be >= 1 step, got {period}")
        self.period = int(period)

    def __call__(self, step: int, time: float) -> bool:
        return step % self.period == 0

    def peek(self, step: int, time_of: Callable[[int], float]) -> int:
        """The first step >= ``step`` on which this trigger fires (it holds no state)."""
        return -(-int(step) // self.period) * self.period


class TimeInterval:
    """Fires on the steps of ``on`` (a trigger) once ``interval`` (tau_c) has passed since the
    last firing; the first firing is at ``start``."""

    def __init__(self, interval: float, on: Trigger, start: float = 0.0):
        self.interval = float(interval)
        self.on = on
        self.next = float(start)

    def __call__(self, step: int, time: float) -> bool:
        if not self.on(step, time) or time < self.next - TIME_EPS:
            return False
        self.next += self.interval
        return True

    def peek(self, step: int, time_of: Callable[[int], float]) -> int:
        """The first step >= ``step`` on which a call would fire (``time_of(step)``: the time
        of a step), without firing; the same test as a call, so the two cannot disagree."""
        s = self.on.peek(step, time_of)
        t0, t1 = time_of(0), time_of(1)
        if t1 > t0:  # jump close to the threshold, then step onto it with the exact test
            guess = int(math.floor((self.next - TIME_EPS - t0) / (t1 - t0))) - 2
            if guess > s:
                s = self.on.peek(guess, time_of)
        while time_of(s) < self.next - TIME_EPS:
            s = self.on.peek(s + 1, time_of)
        return s

    def state_dict(self) -> dict:
        return {"next": self.next}

    def load_state(self, d: dict) -> None:
        self.next = float(d["next"])


class Callback:
    """A writer calling ``fn(sim)`` on the steps of ``trigger`` (an int: every that many)."""

    def __init__(self, fn: Callable, trigger: Trigger | int = 1):
        self.fn = fn
        self.trigger = Periodic(trigger) if isinstance(trigger, int) else trigger

    def write(self, sim: Simulation) -> None:
        self.fn(sim)


class StopWhen:
    """A stop condition: stop when ``fn(sim)`` is true, checked on the steps of ``trigger``."""

    def __init__(self, fn: Callable, trigger: Trigger | int = 1, reason: str = "condition"):
        self.fn, self.reason = fn, reason
        self.trigger = Periodic(trigger) if isinstance(trigger, int) else trigger

    def check(self, sim: Simulation) -> str | None:
        return self.reason if self.fn(sim) else None


# -- the impact's writers --------------------------------------------------------------------
def body_row(sim: Simulation, index: int, energies: bool = True, regions: bool = False) -> list:
    """One body's state after the current step in the column layout of the rows that
    `Simulation.run` records without returning to Python (`kernels.ROW_*`): step, time,
    position, velocity, omega, theta, force, torque, then the system's energies and (shaped
    body) the force on each surface region."""
    s, i = sim.state, index
    e = sim.energies() if energies else {"e_kin": math.nan, "e_pot": math.nan, "e_el": math.nan}
    row = [sim.steps, s.time, s.pos[i, 0], s.pos[i, 1], s.vel[i, 0], s.vel[i, 1], s.omega[i],
           s.theta[i], s.force[i, 0], s.force[i, 1], s.torque[i], e["e_kin"], e["e_pot"],
           e["e_el"]]
    if regions:
        row.extend(sim.region_forces(i).ravel())
    return row


class ContactWatcher:
    """Notes the first step with a nonzero contact force on body ``index``: its time
    ``t_contact`` (tau_c) and the height ``y_ref`` (d) of the body's lowest point then.

    It fires on every step until the contact is found, whatever the recording period, and
    reads only that body's force (no energy), so it costs next to nothing; list it before the
    writers and stops that use it."""

    needs_energy = False
    #: reads one body's row (`take`): `Simulation.run` can hand it rows recorded in the kernels
    takes_rows = True

    def __init__(self, index: int, radius: float, body=None):
        self.index, self.radius, self.body = int(index), float(radius), body
        self.t_contact: float | None = None
        self.y_ref: float | None = None

    def lowest(self, sim: Simulation) -> float:
        """Height (d) of the body's lowest point: a disk's bottom, or a shaped body's lowest
        vertex after rotation."""
        s, i = sim.state, self.index
        return self.lowest_at(s.pos[i, 1], s.theta[i])

    def lowest_at(self, y: float, theta: float) -> float:
        """`lowest` of the body at centre height y (d) and angle theta (rad)."""
        if self.body is None:
            return y - self.radius
        return y + self.body.lowest_point(theta)

    def trigger(self, step: int, time: float) -> bool:
        return self.t_contact is None

    def write(self, sim: Simulation) -> None:
        self.take(body_row(sim, self.index, energies=False), sim.gravity)

    def take(self, row, gravity: float) -> None:
        """`write` from a body row (`body_row`)."""
        if row[K.ROW_FX] != 0.0 or row[K.ROW_FY] != 0.0:
            self.t_contact = row[K.ROW_T]
            self.y_ref = self.lowest_at(row[K.ROW_Y], row[K.ROW_THETA])


class ImpactRecorder:
    """One row of the intruder time series per firing (see `granimpact.io.runfile.SERIES_COLUMNS`).

    First contact comes from ``watcher`` (a `ContactWatcher`, checked on every step); without
    one it is noted on the recorded steps only."""

    takes_rows = True  # see `ContactWatcher`

    def __init__(self, index: int, radius: float, mass: float, e0: float, trigger: Trigger,
                 watcher: ContactWatcher | None = None, body=None):
        self.index, self.radius, self.mass, self.e0 = index, float(radius), float(mass), e0
        self.trigger = trigger
        #: a shaped intruder (`Spheropolygon`): z from its lowest point, force by region
        self.body = body
        self.extra_columns = () if body is None else tuple(
            f"f{c}_{r}" for r in body.region_names for c in "xy")
        self.rows: list[tuple] = []
        self.watcher = watcher if watcher is not None else ContactWatcher(index, radius, body)
        self._own_watcher = watcher is None

    @property
    def t_contact(self) -> float | None:
        """Time of first contact (tau_c), None before."""
        return self.watcher.t_contact

    @t_contact.setter
    def t_contact(self, value: float | None) -> None:
        self.watcher.t_contact = value

    @property
    def y_ref(self) -> float | None:
        """Height of the intruder's lowest point at first contact (d), None before."""
        return self.watcher.y_ref

    @y_ref.setter
    def y_ref(self, value: float | None) -> None:
        self.watcher.y_ref = value

    @property
    def n_regions(self) -> int:
        """Surface regions whose forces are recorded (0 for a disk)."""
        return 0 if self.body is None else len(self.body.region_names)

    def write(self, sim: Simulation) -> None:
        self.take(body_row(sim, self.index, regions=self.body is not None), sim.gravity)

    def take(self, row, gravity: float) -> None:
        """`write` from a body row (`body_row`), ``gravity`` in d/tau_c^2."""
        if self._own_watcher and self.watcher.t_contact is None:
            self.watcher.take(row, gravity)
        ek, ep, ee = row[K.ROW_EKIN], row[K.ROW_EPOT], row[K.ROW_EEL]
        self.rows.append((row[K.ROW_T], self.watcher.lowest_at(row[K.ROW_Y], row[K.ROW_THETA]),
                          -row[K.ROW_VY], gravity - row[K.ROW_FY] / self.mass, row[K.ROW_X],
                          row[K.ROW_Y], row[K.ROW_VX], row[K.ROW_VY], row[K.ROW_OMEGA],
                          row[K.ROW_THETA], row[K.ROW_FX], row[K.ROW_FY], row[K.ROW_TORQUE],
                          ek, ee, ep, self.e0 - (ek + ee + ep))
                         + tuple(row[K.ROW_COLUMNS:K.ROW_COLUMNS + 2 * self.n_regions]))

    def state_dict(self) -> dict:
        """What a restart needs: the rows so far (an array) and the contact origin."""
        return {"rows": np.array(self.rows, np.float64), "t_contact": self.t_contact,
                "y_ref": self.y_ref, "e0": self.e0}

    def load_state(self, d: dict) -> None:
        self.rows = [tuple(r) for r in np.asarray(d["rows"], np.float64).tolist()]
        self.t_contact, self.y_ref, self.e0 = d["t_contact"], d["y_ref"], d["e0"]

    @property
    def speed(self) -> float:
        """Speed of the intruder in the last row (d/tau_c)."""
        r = self.rows[-1]
        return math.hypot(r[6], r[7])

    @property
    def time(self) -> float:
        return self.rows[-1][0]


class SnapshotWriter:
    """All bodies and touching pairs into the run file (``writer.snapshot``); with a
    ``spool`` (`granimpact.io.checkpoint.SnapshotSpool`) each snapshot is also kept in a file
    of its own, for a restart after the process was killed."""

    def __init__(self, run_writer, trigger: Trigger, spool=None):
        self.out, self.trigger, self.spool = run_writer, trigger, spool
        self.count = 0

    def write(self, sim: Simulation) -> None:
        s = sim.state
        ct = sim.contacts()
        load, stress = sim.body_loads(ct)
        fields = dict(t=s.time, step=sim.steps, pos=s.pos, vel=s.vel, omega=s.omega, load=load,
                      stress=stress, contacts=ct)
        self.out.snapshot(**fields)
        if self.spool is not None:
            self.spool.put(self.count, fields)
        self.count += 1

    def replay(self, n: int) -> None:
        """Write the first ``n`` spooled snapshots into the run file again (a restart)."""
        for k in range(n):
            self.out.snapshot(**self.spool.get(k))
        self.count = n

    def state_dict(self) -> dict:
        return {"count": self.count, **self.trigger.state_dict()}


class CheckpointWriter:
    """Checks the state's health and keeps it as the last good checkpoint, written to ``path``
    (None: kept in memory only) so a blow-up leaves an inspectable file and a killed run a
    restartable one. ``resume()`` returns the writers' and stop conditions' state (a dict of
    arrays and JSON values) stored with it; it is taken after the writers of the step and
    before its stop conditions, which a restart checks again."""

    def __init__(self, path: Path | None, config_json: str, trigger: Trigger,
                 resume: Callable[[], dict] | None = None):
        self.path, self.config_json, self.trigger = path, config_json, trigger
        self.resume = resume
        self.last_good: dict | None = None
        self.last_resume: dict | None = None

    def write(self, sim: Simulation) -> None:
        sim.check_health()
        self.last_good = sim.checkpoint_arrays()
        self.last_resume = self.resume() if self.resume is not None else None
        self.save()

    def save(self) -> None:
        if self.path is not None and self.last_good is not None:
            write_checkpoint(self.path, self.last_good, self.config_json, self.last_resume)


# -- the impact's stop conditions --------------------------------------------------------------
class StopWithoutContact:
    #: reads only the recorder, on its recorded steps (see `ContactWatcher.takes_rows`)
    reads_recorder = True
    """Stop when the intruder has not touched the bed by ``t_limit`` (tau_c)."""

    reason = "no_contact"

    def __init__(self, recorder: ImpactRecorder, t_limit: float):
        self.rec, self.t_limit, self.trigger = recorder, float(t_limit), recorder.trigger

    def check(self, sim: Simulation) -> str | None:
        if self.rec.t_contact is None and self.rec.time > self.t_limit:
            return self.reason
        return None


class StopAtRest:
    #: reads only the recorder, on its recorded steps (see `ContactWatcher.takes_rows`)
    reads_recorder = True
    """Stop when the intruder has moved slower than ``speed`` (d/tau_c) for ``duration``
    (tau_c) after first contact."""

    reason = "rest"

    def __init__(self, recorder: ImpactRecorder, speed: float, duration: float):
        self.rec, self.speed, self.duration = recorder, float(speed), float(duration)
        self.trigger = recorder.trigger
        self.since: float | None = None

    def state_dict(self) -> dict:
        return {"since": self.since}

    def load_state(self, d: dict) -> None:
        self.since = d["since"]

    def check(self, sim: Simulation) -> str | None:
        if self.rec.t_contact is None:
            return None
        t = self.rec.time
        if self.rec.speed < self.speed:
            self.since = self.since if self.since is not None else t
            if t - self.since >= self.duration:
                return self.reason
        else:
            self.since = None
        return None


class StopAfterContact:
    #: reads only the recorder, on its recorded steps (see `ContactWatcher.takes_rows`)
    reads_recorder = True
    """Stop ``t_max`` (tau_c) after first contact (within half a step ``dt``)."""

    reason = "t_max"

    def __init__(self, recorder: ImpactRecorder, t_max: float, dt: float):
        self.rec, self.t_max, self.dt, self.trigger = recorder, float(t_max), float(dt), recorder.trigger

    def check(self, sim: Simulation) -> str | None:
        tc = self.rec.t_contact
        if tc is not None and self.rec.time - tc >= self.t_max - 0.5 * self.dt:
            return self.reason
        return None


def series_arrays(rows: list[tuple], columns) -> dict:
    arr = np.array(rows)
    return {k: arr[:, n] for n, k in enumerate(columns)}
