"""Export a run file's snapshots to formats that other tools read.

Formats (see docs/exports.md for how to open each one):

- ``extxyz``: extended XYZ, one frame per snapshot (OVITO, ASE).
- ``lammps-dump``: LAMMPS text ``dump custom``, one timestep per snapshot (OVITO, LAMMPS tools).
- ``gsd``: HOOMD-blue's GSD, with the contact network as bonds (HOOMD, OVITO).
- ``xdmf``: an XDMF sidecar (XML) over an HDF5 file; particles as a Polyvertex, contacts as a
  Polyline (ParaView, VisIt).

Every format carries, per body: id (body index + 1), kind (grain, wall particle, intruder: the
intruder is a type of its own), radius [d], mass [m], position [d], velocity [d/tau_c],
angular velocity omega [1/tau_c, counter-clockwise], force magnitude fmag (sum of the contact
force magnitudes on the body) [m d/tau_c^2] and the Love-Weber stress sxx, syy, sxy
(compression positive) [m/tau_c^2, force per length]; and the box: x periodic in [0, L), y from
the lowest to the highest body edge of the frame. The 2D bed lies in the z = 0 plane.

A shaped (spheropolygon) intruder keeps its bounding radius as ``radius`` (the neighbour
search's), and its frames carry its outline (`IntruderShape`): GSD writes it as a HOOMD
``Polygon`` type shape (core vertices and rounding radius) with the intruder's orientation
quaternion, extended XYZ as the comment keys ``intruder_theta`` and ``intruder_outline``
(closed world outline x1 y1 x2 y2 ... in d), and `intruder_outline` gives it to the
photoelastic renderer, which draws the polygon instead of a disk.

Adding a format is one entry in `FORMATS`: a writer ``write(path, frames) -> list[Path]``
taking an iterable of `Frame` objects.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

# The one place where this module reads run files.
from .runfile import Run, load_run
from ..errors import InputError
from ..fileio import atomic_path

KIND_NAMES = ("grain", "wall", "intruder")


@dataclass(frozen=True)
class IntruderShape:
    """A shaped intruder's geometry in its body frame: core vertices (K, 2) [d],
    counter-clockwise about the centre of mass, and the rounding radius [d]."""

    vertices: np.ndarray
    rounding: float

    @classmethod
    def of_run(cls, run: Run) -> "IntruderShape | None":
        """The shape recorded in a run file's box (None for a disk intruder)."""
        info = run.box.get("intruder_shape")
        if not info or "vertices_xy" not in info:
            return None
        return cls(np.asarray(info["vertices_xy"], float), float(info.get("rounding", 0.0)))

    def outline(self, centre, theta: float, per_arc: int = 8) -> np.ndarray:
        """Closed outline (M, 2) in the world [d] at COM ``centre`` and orientation theta [rad]:
        the core's edges offset by the rounding, joined by arcs round the vertices."""
        v, r = np.asarray(self.vertices, float), float(self.rounding)
        n = len(v)
        if n >= 2:
            e = np.roll(v, -1, axis=0) - v
            nrm = np.stack([e[:, 1], -e[:, 0]], axis=1) / np.hypot(e[:, 0], e[:, 1])[:, None]
        pts = []
        for k in range(n):
            if r > 0 and n == 1:
                a = 2 * math.pi * np.linspace(0.0, 1.0, 4 * per_arc)
            elif r > 0:  # the arc from the normal of edge k - 1 to that of edge k
                a0 = math.atan2(nrm[k - 1, 1], nrm[k - 1, 0])
                da = (math.atan2(nrm[k, 1], nrm[k, 0]) - a0) % (2 * math.pi)
                a = a0 + da * np.linspace(0.0, 1.0, per_arc)
            else:
                pts.append(v[k][None, :])
                continue
            pts.append(v[k] + r * np.stack([np.cos(a), np.sin(a)], axis=1))
        c, s = math.cos(theta), math.sin(theta)
        out = np.concatenate(pts) @ np.array([[c, -s], [s, c]]).T + np.asarray(centre, float)
        return np.vstack([out, out[:1]])


def intruder_theta(run: Run, t: float) -> float:
    """The intruder's orientation [rad] at time t [tau_c] (the series, interpolated)."""
    s = run.series
    if "theta" not in s:
        return 0.0
    return float(np.interp(t, s["t"].to_numpy(), s["theta"].to_numpy()))


def intruder_outline(run: Run, snap, per_arc: int = 8) -> np.ndarray | None:
    """World outline (M, 2) [d] of a run's shaped intruder in snapshot ``snap``, or None for a
    disk intruder (or a snapshot without one)."""
    shape = IntruderShape.of_run(run)
    i = snap.intruder_index
    if shape is None or i < 0:
        return None
    return shape.outline(snap.pos[i], intruder_theta(run, snap.t), per_arc)


@dataclass
class Frame:
    """One snapshot as flat per-body arrays, in DEM units (d, m, tau_c)."""

    index: int                  # snapshot number in the run file
    t: float                    # time since first contact [tau_c]
    step: int                   # integration step
    kind: np.ndarray            # (N,) 0 grain, 1 wall, 2 intruder
    radius: np.ndarray          # (N,) [d]
    mass: np.ndarray            # (N,) [m]
    pos: np.ndarray             # (N, 2) [d]
    vel: np.ndarray             # (N, 2) [d/tau_c]
    omega: np.ndarray           # (N,) [1/tau_c]
    fmag: np.ndarray            # (N,) [m d/tau_c^2]
    stress: np.ndarray          # (N, 3) sxx, syy, sxy [m/tau_c^2]
    bonds: np.ndarray           # (M, 2) body indices of touching pairs
    fn: np.ndarray              # (M,) normal force, positive = repulsive [m d/tau_c^2]
    ft: np.ndarray              # (M,) tangential force on the first body [m d/tau_c^2]
    box_lo: np.ndarray          # (2,) lower box corner [d]
    box_hi: np.ndarray          # (2,) upper box corner [d]
    shape: IntruderShape | None = None  # a shaped intruder's geometry (None: a disk)
    theta: float = 0.0          # the intruder's orientation [rad]

    @property
    def intruder(self) -> int:
        idx = np.flatnonzero(self.kind == 2)
        return int(idx[0]) if idx.size else -1

    def outline(self) -> np.ndarray | None:
        """The shaped intruder's world outline [d] (None for a disk)."""
        i = self.intruder
        return None if self.shape is None or i < 0 else self.shape.outline(self.pos[i], self.theta)

    @property
    def n(self) -> int:
        return len(self.radius)

    @property
    def ids(self) -> np.ndarray:
        return np.arange(1, self.n + 1)

    @property
    def inertia(self) -> np.ndarray:
        """Moment of inertia of each disk, m r^2 / 2 [m d^2]."""
        return 0.5 * self.mass * self.radius**2

    @classmethod
    def from_snapshot(cls, index: int, snap, shape: IntruderShape | None = None,
                      theta: float = 0.0) -> "Frame":
        c = snap.contacts
        y_lo = float(np.min(snap.pos[:, 1] - snap.radius))
        y_hi = float(np.max(snap.pos[:, 1] + snap.radius))
        return cls(index=index, t=snap.t, step=snap.step, kind=np.asarray(snap.kind, np.int64),
                   radius=snap.radius, mass=snap.mass, pos=snap.pos, vel=snap.vel,
                   omega=snap.omega, fmag=snap.load, stress=snap.stress,
                   bonds=np.stack([c["i"], c["j"]], axis=1).astype(np.int64).reshape(-1, 2),
                   fn=c["fn"], ft=c["ft"], box_lo=np.array([0.0, y_lo]),
                   box_hi=np.array([snap.width, y_hi]), shape=shape, theta=float(theta))


Writer = Callable[[Path, Iterable[Frame]], list]


@dataclass(frozen=True)
class Format:
    """An export format: the default file suffix and the writer."""

    suffix: str
    write: Writer
    description: str


@dataclass
class ExportResult:
    """What `export_run` wrote."""

    path: Path
    format: str
    frames: list[int]
    particles: int
    files: list[Path] = field(default_factory=list)

    @property
    def summary(self) -> dict:
        return {"out": str(self.path), "format": self.format, "frames": self.frames,
                "n_frames": len(self.frames), "particles": self.particles,
                "files": [str(p) for p in self.files]}


def parse_frames(frames, n: int) -> list[int]:
    """Snapshot indices selected by ``frames``: None or "all"; an int; a list of ints; a
    ``slice``; or a string "3", "0,2,-1" or a slice "start:stop:step" (Python semantics,
    negative indices count from the end). Raises InputError naming ``--frames``."""
    if frames is None or (isinstance(frames, str) and frames.strip().lower() == "all"):
        return list(range(n))
    if isinstance(frames, slice):
        return list(range(n))[frames]
    if isinstance(frames, (int, np.integer)):
        frames = [int(frames)]
    if isinstance(frames, str):
        text = frames.strip()
        if ":" in text:
            if not re.fullmatch(r"\s*-?\d*\s*(:\s*-?\d*\s*){1,2}", text):
                raise InputError(f"--frames: cannot read {frames!r}; use all, a list such as "
                                 "0,2,-1 or a slice start:stop:step")
            parts = [int(p) if p.strip() else None for p in text.split(":")]
            if len(parts) == 3 and parts[2] == 0:
                raise InputError("--frames: the slice step must not be 0")
            out = list(range(n))[slice(*parts)]
            if not out:
                raise InputError(f"--frames: {frames!r} selects no snapshot of the {n} in the run")
            return out
        try:
            frames = [int(p) for p in text.split(",")]
        except ValueError:
            raise InputError(f"--frames: cannot read {frames!r}; use all, a list such as "
                             "0,2,-1 or a slice start:stop:step") from None
    out = []
    for k in frames:
        if not isinstance(k, (int, np.integer)) or not -n <= int(k) < n:
            raise InputError(f"--frames: snapshot {k!r} is out of range; the run has {n} "
                             f"snapshots (indices 0..{n - 1}, or -{n}..-1)")
        out.append(int(k) % n)
    if not out:
        raise InputError("--frames: the list is empty")
    return out


def iter_frames(run: Run, indices: Sequence[int]):
    """Frames of the selected snapshots, read one at a time."""
    shape = IntruderShape.of_run(run)
    for k in indices:
        snap = run.snapshot(k)
        yield Frame.from_snapshot(k, snap, shape,
                                  intruder_theta(run, snap.t) if shape is not None else 0.0)


def _vec3(a2: np.ndarray) -> np.ndarray:
    return np.column_stack([a2, np.zeros(len(a2))])


def _kind_name(kind: np.ndarray) -> np.ndarray:
    return np.asarray(KIND_NAMES, dtype=object)[kind]


def _columns(frame: Frame) -> np.ndarray:
    """The numeric per-body table shared by the text formats (after id and type)."""
    z = np.zeros(frame.n)
    return np.column_stack([frame.mass, frame.radius, frame.pos, z, frame.vel, z, z, z,
                            frame.omega, frame.fmag, frame.stress])


_NUM = "%.17g"  # round-trips float64 exactly


def _f(x) -> str:
    return _NUM % float(x)


def write_extxyz(path: Path, frames: Iterable[Frame]) -> list[Path]:
    """Extended XYZ: per frame the count, a key=value comment line (Lattice, Origin, pbc,
    Time, Step, Properties) and one line per body."""
    props = ("Properties=id:I:1:type:S:1:mass:R:1:radius:R:1:pos:R:3:velo:R:3:omega:R:3:"
             "fmag:R:1:sxx:R:1:syy:R:1:sxy:R:1")
    with atomic_path(path) as tmp, open(tmp, "w") as fh:
        for fr in frames:
            (lx, ly), (x0, y0) = fr.box_hi - fr.box_lo, fr.box_lo
            fh.write(f"{fr.n}\n")
            shaped = ""
            if fr.shape is not None and fr.intruder >= 0:
                xy = " ".join(_NUM % v for v in fr.outline().ravel())
                shaped = f'intruder_theta={_f(fr.theta)} intruder_outline="{xy}" '
            fh.write(f'Lattice="{_f(lx)} 0 0 0 {_f(ly)} 0 0 0 1" Origin="{_f(x0)} {_f(y0)} -0.5" '
                     f'pbc="T F F" Time={_f(fr.t)} Step={fr.step} Snapshot={fr.index} {shaped}'
                     f'{props}\n')
            table = _columns(fr)
            names = _kind_name(fr.kind)
            for i in range(fr.n):
                fh.write(f"{i + 1} {names[i]} " + " ".join(_NUM % v for v in table[i]) + "\n")
    return [path]


def write_lammps_dump(path: Path, frames: Iterable[Frame]) -> list[Path]:
    """LAMMPS text ``dump custom`` with the time, timestep = integration step, box bounds
    ``pp ff pp`` (x periodic, y bounded, z a unit slab around the plane); type = kind + 1."""
    cols = "id type mass radius x y z vx vy vz omegax omegay omegaz fmag sxx syy sxy"
    with atomic_path(path) as tmp, open(tmp, "w") as fh:
        for fr in frames:
            fh.write(f"ITEM: TIME\n{_f(fr.t)}\nITEM: TIMESTEP\n{fr.step}\n")
            fh.write(f"ITEM: NUMBER OF ATOMS\n{fr.n}\nITEM: BOX BOUNDS pp ff pp\n")
            for lo, hi in zip(fr.box_lo, fr.box_hi):
                fh.write(f"{_f(lo)} {_f(hi)}\n")
            fh.write("-0.5 0.5\n")
            fh.write(f"ITEM: ATOMS {cols}\n")
            table = np.column_stack([fr.ids, fr.kind + 1, _columns(fr)])
            np.savetxt(fh, table, fmt=["%d", "%d"] + [_NUM] * (table.shape[1] - 2))
    return [path]


def _write_gsd(path: Path, frames: Iterable[Frame]) -> list[Path]:
    from .export_binary import write_gsd

    return write_gsd(path, frames)


def _write_xdmf(path: Path, frames: Iterable[Frame]) -> list[Path]:
    from .export_binary import write_xdmf

    return write_xdmf(path, frames)


FORMATS: dict[str, Format] = {
    "extxyz": Format(".xyz", write_extxyz, "extended XYZ (OVITO, ASE)"),
    "lammps-dump": Format(".lammpstrj", write_lammps_dump, "LAMMPS text dump custom (OVITO)"),
    "gsd": Format(".gsd", _write_gsd, "HOOMD-blue GSD with contacts as bonds (HOOMD, OVITO)"),
    "xdmf": Format(".xdmf", _write_xdmf, "XDMF over HDF5, contacts as lines (ParaView)"),
}


def export_run(run, format: str, out=None, frames="all") -> ExportResult:
    """Write the selected snapshots of ``run`` (a run-file path or a loaded `Run`) in
    ``format`` (a key of `FORMATS`) to ``out`` (default: the run file's name with the format's
    suffix). ``frames`` as in `parse_frames`."""
    if format not in FORMATS:
        raise InputError(f"--format: unknown format {format!r}; choose one of "
                         f"{', '.join(FORMATS)}")
    fmt = FORMATS[format]
    if not isinstance(run, Run):
        run = load_run(run)
    if run.n_snapshots == 0:
        raise InputError(f"{run.path} holds no snapshots to export")
    indices = parse_frames(frames, run.n_snapshots)
    path = Path(out) if out is not None else run.path.with_suffix(fmt.suffix)
    if path.resolve() == run.path.resolve():
        raise InputError(f"--out: {path} is the run file itself; choose another name")
    files = fmt.write(path, iter_frames(run, indices))
    return ExportResult(path=path, format=format, frames=indices, particles=len(run.radius),
                        files=[Path(p) for p in files])
