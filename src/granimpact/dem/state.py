"""Particle state (structure of arrays) and the contact list with its tangential history."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from ..kinds import GRAIN, INTRUDER, WALL


@dataclass
class State:
    """All bodies of a simulation: grains, wall particles and intruders, in DEM units.

    Wall particles (kind 1) are fixed: their inverse mass and inertia are 0 and they are never
    integrated. Disks have moment of inertia m d^2 / 8.
    """

    pos: np.ndarray          # (N, 2) in d, x wrapped into [0, width)
    vel: np.ndarray          # (N, 2) in d/tau_c
    omega: np.ndarray        # (N,) in 1/tau_c, counter-clockwise
    radius: np.ndarray       # (N,) in d
    mass: np.ndarray         # (N,) in m (a fixed wall particle keeps its nominal mass)
    kind: np.ndarray         # (N,) int8: 0 grain, 1 wall, 2 intruder
    width: float             # periodic box width L in d
    time: float = 0.0        # in tau_c
    force: np.ndarray = field(default=None)   # (N, 2) contact force (no gravity), m d/tau_c^2
    torque: np.ndarray = field(default=None)  # (N,) contact torque
    theta: np.ndarray = field(default=None)   # (N,) rotation angle, integrated from omega

    def __post_init__(self):
        n = len(self.radius)
        self.pos = np.ascontiguousarray(self.pos, dtype=np.float64)
        self.vel = np.ascontiguousarray(self.vel, dtype=np.float64)
        self.omega = np.ascontiguousarray(self.omega, dtype=np.float64)
        self.radius = np.ascontiguousarray(self.radius, dtype=np.float64)
        self.mass = np.ascontiguousarray(self.mass, dtype=np.float64)
        self.kind = np.ascontiguousarray(self.kind, dtype=np.int8)
        if self.force is None:
            self.force = np.zeros((n, 2))
        if self.torque is None:
            self.torque = np.zeros(n)
        if self.theta is None:
            self.theta = np.zeros(n)

    @property
    def n(self) -> int:
        return len(self.radius)

    @property
    def mobile(self) -> np.ndarray:
        return self.kind != WALL

    @property
    def inv_mass(self) -> np.ndarray:
        return np.where(self.mobile, 1.0 / self.mass, 0.0)

    @property
    def inv_inertia(self) -> np.ndarray:
        return np.where(self.mobile, 8.0 / (self.mass * (2 * self.radius) ** 2), 0.0)

    def copy(self) -> "State":
        kw = {f.name: getattr(self, f.name) for f in fields(self)}
        return State(**{k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in kw.items()})

    def append(self, pos, vel, omega, radius, mass, kind) -> int:
        """Add one body (e.g. an intruder); returns its index."""
        self.pos = np.vstack([self.pos, np.asarray(pos, float).reshape(1, 2)])
        self.vel = np.vstack([self.vel, np.asarray(vel, float).reshape(1, 2)])
        self.omega = np.append(self.omega, float(omega))
        self.radius = np.append(self.radius, float(radius))
        self.mass = np.append(self.mass, float(mass))
        self.kind = np.append(self.kind, np.int8(kind)).astype(np.int8)
        self.force = np.vstack([self.force, np.zeros((1, 2))])
        self.torque = np.append(self.torque, 0.0)
        self.theta = np.append(self.theta, 0.0)
        return self.n - 1

    def count(self, kind: int) -> int:
        return int(np.count_nonzero(self.kind == kind))


@dataclass
class ContactList:
    """Half neighbour list in CSR form (pairs i < j) with the state of each pair.

    Row i holds partners ``j[start[i]:start[i+1]]`` sorted by index; the tangential spring and
    the last pair force live in the same slots. ``rev`` lists, for each body, the pair slots
    where it is the second member, in slot order, so that force sums need no atomics and are
    deterministic for any thread count.
    """

    start: np.ndarray     # (N+1,) int64
    j: np.ndarray         # (P,) int32
    spring: np.ndarray    # (P, 2) tangential spring xi
    fpair: np.ndarray     # (P, 5): fx, fy (on i), fn, ft, torque shift (contact.law)
    rstart: np.ndarray    # (N+1,) int64
    rev: np.ndarray       # (P,) int64 slot indices
    pos_at_build: np.ndarray  # (N, 2)
    builds: int = 0

    @property
    def n_pairs(self) -> int:
        return len(self.j)

    def first(self) -> np.ndarray:
        """The first member i of every pair slot."""
        return np.repeat(np.arange(len(self.start) - 1, dtype=np.int32), np.diff(self.start))


__all__ = ["State", "ContactList", "GRAIN", "WALL", "INTRUDER"]
