"""Particle state (structure of arrays) and the contact list with its tangential history."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from ..kinds import GRAIN, INTRUDER, WALL


@dataclass
class State:
    """All bodies of a simulation: grains, wall particles and intruders, in DEM units.

    Wall particles (kind 1) are fixed: their inverse mass and inertia are 0 and they are never
    integrated. Disks have moment of inertia m d^2 / 8. A rigid body may instead be a
    spheropolygon (`granimpact.dem.spheropolygon.Spheropolygon`): ``shape_id[i]`` indexes
    ``shapes`` (-1 for a disk), its ``radius`` is the bounding radius (used by the neighbour
    search only), its inertia that of the shape, and ``theta`` is its orientation (rad,
    counter-clockwise) mapping body-frame points b to ``pos + R(theta) b``.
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
    shape_id: np.ndarray = field(default=None)  # (N,) int32: index into shapes, -1 = disk
    inertia: np.ndarray = field(default=None)   # (N,) m d^2; NaN = disk (m (2r)^2 / 8)
    shapes: list = field(default_factory=list)  # Spheropolygon of each shape id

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
        if self.shape_id is None:
            self.shape_id = np.full(n, -1, np.int32)
        self.shape_id = np.ascontiguousarray(self.shape_id, dtype=np.int32)
        if self.inertia is None:
            self.inertia = np.full(n, np.nan)
        self.inertia = np.ascontiguousarray(self.inertia, dtype=np.float64)
        self.shapes = list(self.shapes)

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
    def has_shapes(self) -> bool:
        return bool(np.any(self.shape_id >= 0))

    @property
    def inv_inertia(self) -> np.ndarray:
        # disks: exactly the expression of the disk-only engine (bit-identical runs)
        disk = np.where(self.mobile, 8.0 / (self.mass * (2 * self.radius) ** 2), 0.0)
        if not self.has_shapes:
            return disk
        with np.errstate(divide="ignore", invalid="ignore"):
            shaped = np.where(self.mobile, 1.0 / self.inertia, 0.0)
        return np.where(self.shape_id >= 0, shaped, disk)

    def moment_of_inertia(self) -> np.ndarray:
        """(N,) moment of inertia of every body about its centre of mass (m d^2)."""
        return np.where(np.isnan(self.inertia), self.mass * (2 * self.radius) ** 2 / 8.0,
                        self.inertia)

    def shape_table(self) -> "ShapeTable":
        return ShapeTable.of(self.shapes)

    def _mapped(self, fn) -> "State":
        """A new state with ``fn`` applied to every per-body array (the box, time and shapes
        kept; shapes are immutable: shared)."""
        kw = {f.name: getattr(self, f.name) for f in fields(self)}
        out = {k: (fn(v) if isinstance(v, np.ndarray) else v) for k, v in kw.items()}
        out["shapes"] = list(self.shapes)
        return State(**out)

    def copy(self) -> "State":
        return self._mapped(np.copy)

    def take(self, order) -> "State":
        """The bodies ``order`` (indices), in that order, as a new state."""
        return self._mapped(lambda a: a[order])

    def append(self, pos, vel, omega, radius, mass, kind, shape=None, theta: float = 0.0) -> int:
        """Add one body (e.g. an intruder); returns its index. With ``shape`` (a
        `Spheropolygon`) the body is that rigid shape: ``radius`` is ignored (its bounding
        radius is used), ``mass`` is the given mass and the inertia scales with it."""
        sid, inertia = -1, np.nan
        if shape is not None:
            sid = len(self.shapes)
            self.shapes.append(shape)
            radius = shape.bounding_radius
            inertia = shape.inertia * float(mass) / shape.mass
        self.shape_id = np.append(self.shape_id, np.int32(sid)).astype(np.int32)
        self.inertia = np.append(self.inertia, inertia)
        self.pos = np.vstack([self.pos, np.asarray(pos, float).reshape(1, 2)])
        self.vel = np.vstack([self.vel, np.asarray(vel, float).reshape(1, 2)])
        self.omega = np.append(self.omega, float(omega))
        self.radius = np.append(self.radius, float(radius))
        self.mass = np.append(self.mass, float(mass))
        self.kind = np.append(self.kind, np.int8(kind)).astype(np.int8)
        self.force = np.vstack([self.force, np.zeros((1, 2))])
        self.torque = np.append(self.torque, 0.0)
        self.theta = np.append(self.theta, float(theta))
        return self.n - 1

    def count(self, kind: int) -> int:
        return int(np.count_nonzero(self.kind == kind))


@dataclass
class ShapeTable:
    """The shapes of a state packed for the numba kernels (one row per shape id).

    ``vstart[s]:vstart[s+1]`` are the rows of shape s in ``verts`` and ``normals`` (body frame,
    d); ``rounding`` (d) and ``core_radius`` (d) per shape; ``region`` (2 V) the region of each
    feature, feature f of shape s at ``2 vstart[s] + f``."""

    vstart: np.ndarray
    verts: np.ndarray
    normals: np.ndarray
    rounding: np.ndarray
    core_radius: np.ndarray
    region: np.ndarray

    @classmethod
    def of(cls, shapes) -> "ShapeTable":
        if not shapes:
            z2 = np.zeros((1, 2))
            return cls(np.zeros(1, np.int64), z2, z2, np.zeros(1), np.zeros(1),
                       np.zeros(2, np.int64))
        counts = [sh.n for sh in shapes]
        vstart = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        return cls(vstart, np.ascontiguousarray(np.vstack([sh.vertices for sh in shapes])),
                   np.ascontiguousarray(np.vstack([sh.normals for sh in shapes])),
                   np.array([sh.rounding for sh in shapes], float),
                   np.array([sh.core_radius for sh in shapes], float),
                   np.ascontiguousarray(np.concatenate([sh.feature_region for sh in shapes]),
                                        dtype=np.int64))


@dataclass
class ContactList:
    """Half neighbour list in CSR form (pairs i < j) with the state of each pair.

    Row i holds partners ``j[start[i]:start[i+1]]`` sorted by index; the tangential spring and
    the last pair force live in the same slots. ``rev`` lists, for each body, the pair slots
    where it is the second member, in slot order: the order in which the force sums add what
    those slots give the body (no atomics, so the sums are the same for any thread count).
    """

    start: np.ndarray     # (N+1,) int64
    j: np.ndarray         # (P,) int32
    spring: np.ndarray    # (P, 2) tangential spring xi
    fpair: np.ndarray     # (P, 8): fx, fy (on i), fn, ft, torque shift (contact.law), and for
    #                       a pair with a shaped body: torque on i, on j, feature id + 1 (0: disks)
    rstart: np.ndarray    # (N+1,) int64
    rev: np.ndarray       # (P,) int64 slot indices
    pos_at_build: np.ndarray  # (N, 2)
    builds: int = 0
    theta_at_build: np.ndarray = None  # (N,) orientation at the build (rotation rebuild test)
    big: np.ndarray = None  # (N,) bool: searched with the large skin (large, shaped or fast)

    @property
    def n_pairs(self) -> int:
        return len(self.j)

    def first(self) -> np.ndarray:
        """The first member i of every pair slot."""
        return np.repeat(np.arange(len(self.start) - 1, dtype=np.int32), np.diff(self.start))


__all__ = ["State", "ShapeTable", "ContactList", "GRAIN", "WALL", "INTRUDER"]
