"""A granimpact state and contact law as LAMMPS input (``pair_style granular``, 2d, periodic x).

`write_data` writes the bodies (``atom_style sphere``: grains type 1, fixed wall particles type
2, intruders type 3, with velocities) and `input_script` the commands that integrate the same
model: ``hooke`` normal spring with ``mass_velocity`` damping (damping 'paper' or 'exact') or
``coeff_restitution`` ('exact_pair'), tangential ``linear_history k_t x_t mu`` (k_t > 0) or
``linear_nohistory x_t mu`` with x_t = eta_t / eta_n = 1/2, ``limit_damping`` for the clamp,
``fix nve/sphere disc`` (disk inertia m d^2/8), ``fix enforce2d``, gravity on the mobile bodies
and ``fix freeze`` on the walls (a frozen body counts as infinite mass in m_eff, as here).

LAMMPS fixes three conventions that granimpact makes configurable; only the matching choices
can be written: lever arm ``contact_point``, spring ``rotate``, slide reset ``with_damping``.
Units are granimpact's DEM units (LAMMPS ``units lj``): d, m, tau_c.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..config import ContactConfig
from ..dem.contact import (ETA_T_RATIO, GRAIN, INTRUDER, MODE_MASS_VELOCITY, WALL, ContactTable,
                           P_DAMP, P_KT, P_MODE, P_MU)
from ..errors import InputError
from ..fileio import atomic_path

TYPE_OF_KIND = {GRAIN: 1, WALL: 2, INTRUDER: 3}
DUMP_COLUMNS = ("id", "type", "x", "y", "vx", "vy", "omegaz")


def write_data_arrays(path, pos, vel, omega, radius, mass, types, box, title="granimpact") -> None:
    """LAMMPS data file (atom_style sphere) from plain arrays; box = (xlo, xhi, ylo, yhi).

    read_data turns the density column into a mass with the sphere volume 4/3 pi r^3, also in
    2d, so that is what is inverted here (masses come back to within an ulp).
    """
    pos = np.asarray(pos, float)
    radius = np.asarray(radius, float)
    n = len(radius)
    rho = np.asarray(mass, float) / (4.0 / 3.0 * math.pi * radius**3)
    ids = np.arange(1, n + 1)
    xlo, xhi, ylo, yhi = box
    vel = np.zeros((n, 2)) if vel is None else np.asarray(vel, float)
    omega = np.zeros(n) if omega is None else np.asarray(omega, float)
    with atomic_path(path) as tmp, open(tmp, "w") as f:
        f.write(f"{title} (DEM units: d, m, tau_c)\n\n{n} atoms\n3 atom types\n\n")
        f.write(f"{xlo:.17g} {xhi:.17g} xlo xhi\n{ylo:.17g} {yhi:.17g} ylo yhi\n"
                "-0.5 0.5 zlo zhi\n\nAtoms # sphere\n\n")
        block = np.column_stack([ids, types, 2.0 * radius, rho, pos[:, 0], pos[:, 1], np.zeros(n)])
        np.savetxt(f, block, fmt=["%d", "%d", "%.17g", "%.17g", "%.17g", "%.17g", "%.1f"])
        f.write("\nVelocities\n\n")
        zeros = np.zeros(n)
        block = np.column_stack([ids, vel[:, 0], vel[:, 1], zeros, zeros, zeros, omega])
        np.savetxt(f, block, fmt=["%d"] + ["%.17g"] * 6)


def write_data(path, state, margin: float = 2.0) -> tuple[float, float]:
    """Write a `State` (grains, wall particles, intruders) as a LAMMPS data file; x is periodic
    on [0, width). Returns the box's (ylo, yhi): ``margin`` d beyond the outermost bodies."""
    types = np.array([TYPE_OF_KIND[int(k)] for k in state.kind])
    ylo = float(np.min(state.pos[:, 1] - state.radius)) - margin
    yhi = float(np.max(state.pos[:, 1] + state.radius)) + margin
    vel = np.where(state.mobile[:, None], state.vel, 0.0)
    omega = np.where(state.mobile, state.omega, 0.0)
    write_data_arrays(path, np.column_stack([np.mod(state.pos[:, 0], state.width), state.pos[:, 1]]),
                      vel, omega, state.radius, state.mass, types, (0.0, state.width, ylo, yhi))
    return ylo, yhi


def pair_coeff(i: int, j: int, k: float, damp: float, k_t: float, mu: float,
               damping: str = "mass_velocity", x_t: float = ETA_T_RATIO,
               limit_damping: bool = False) -> str:
    """One ``pair_coeff`` line of ``pair_style granular``: hooke normal with damping ``damping``
    (``damp`` is gamma_n for mass_velocity, e for coeff_restitution), tangential damping x_t
    times the normal one, linear_history (k_t > 0) or linear_nohistory."""
    normal = f"hooke {k:.17g} {damp:.17g} damping {damping}"
    if k_t > 0:
        tang = f"tangential linear_history {k_t:.17g} {x_t:.17g} {mu:.17g}"
    else:
        tang = f"tangential linear_nohistory {x_t:.17g} {mu:.17g}"
    return f"pair_coeff {i} {j} {normal} {tang}" + (" limit_damping" if limit_damping else "")


def pair_lines(contact: ContactConfig) -> list[str]:
    """``pair_style granular`` and a ``pair_coeff`` per type pair for ``contact``."""
    bad = {"lever_arm": ("contact_point", contact.lever_arm),
           "spring": ("rotate", contact.spring), "slide_reset": ("with_damping", contact.slide_reset)}
    for field, (needed, got) in bad.items():
        if got != needed:
            raise InputError(f"contact.{field} = {got!r} cannot be expressed in LAMMPS "
                             f"pair_style granular (it uses {needed!r})")
    if contact.alpha != 1.0:
        raise InputError(f"contact.alpha = {contact.alpha}: only the linear law (alpha = 1) is "
                         "written for LAMMPS (its hooke normal model)")
    table = ContactTable(contact).params
    pe = {(GRAIN, GRAIN): contact.grain, (GRAIN, WALL): contact.wall,
          (GRAIN, INTRUDER): contact.pair("intruder"), (WALL, INTRUDER): contact.wall,
          (INTRUDER, INTRUDER): contact.pair("intruder"),
          (WALL, WALL): contact.wall}  # LAMMPS wants every pair set; wall-wall is excluded
    lines = ["pair_style granular"]
    for (a, b), pp in pe.items():
        row = table[a, b] if (a, b) != (WALL, WALL) else table[GRAIN, WALL]
        if row[P_MODE] == MODE_MASS_VELOCITY:
            damping, damp = "mass_velocity", row[P_DAMP]
        else:
            damping, damp = "coeff_restitution", pp.e
        ta, tb = sorted((TYPE_OF_KIND[a], TYPE_OF_KIND[b]))
        lines.append(pair_coeff(ta, tb, contact.stiffness, damp, row[P_KT], row[P_MU],
                                damping, ETA_T_RATIO, contact.clamp_damping))
    return lines


def input_script(contact: ContactConfig, data_file: str, dt: float, steps: int,
                 gravity: float | None = None, skin: float = 1.0, dump_file: str = "bodies.dump",
                 dump_every: int | None = None) -> str:
    """LAMMPS input that reads ``data_file`` and integrates ``steps`` steps of ``dt`` (tau_c)
    with ``contact``'s law; bodies (id type x y vx vy omegaz, %.17g) are dumped to
    ``dump_file`` at step 0 and every ``dump_every`` steps (default: only the last)."""
    g = contact.gravity if gravity is None else float(gravity)
    every = int(dump_every or steps)
    lines = [
        "units lj", "dimension 2", "boundary p f p", "atom_style sphere",
        "atom_modify map array", "comm_modify vel yes",
        f"read_data {data_file}",
        "group walls type 2", "group mobile subtract all walls",
        *pair_lines(contact),
        f"neighbor {skin:.17g} bin", "neigh_modify delay 0 every 1 check yes exclude type 2 2",
        f"timestep {dt:.17g}",
        "fix integ mobile nve/sphere disc", "fix frz walls freeze",
        f"fix grav mobile gravity {g:.17g} vector 0 -1 0", "fix e2d all enforce2d",
        f"dump bodies all custom {every} {dump_file} {' '.join(DUMP_COLUMNS)} mass",
        "dump_modify bodies sort id format float %.17g",
        "thermo 0", f"run {int(steps)}",
    ]
    return "\n".join(lines) + "\n"


def write_input(path, contact: ContactConfig, data_file: str, dt: float, steps: int,
                **kw) -> None:
    """Write `input_script` to ``path`` (atomically)."""
    with atomic_path(path) as tmp:
        Path(tmp).write_text(input_script(contact, data_file, dt, steps, **kw))


def read_dump(path) -> dict[int, dict[str, np.ndarray]]:
    """Frames of a ``dump custom`` text file: {step: {column: array}}."""
    frames: dict[int, dict[str, np.ndarray]] = {}
    lines = Path(path).read_text().splitlines()
    i = 0
    while i < len(lines):
        if lines[i].startswith("ITEM: TIMESTEP"):
            step = int(lines[i + 1])
            n = int(lines[i + 3])
            cols = lines[i + 8].split()[2:]
            data = np.array([ln.split() for ln in lines[i + 9:i + 9 + n]], dtype=float)
            frames[step] = {c: data[:, k] for k, c in enumerate(cols)}
            i += 9 + n
        else:
            i += 1
    return frames


def export_data(source, out=None, frames="all", steps: int = 0) -> dict:
    """A bed file or one snapshot of a run file as a LAMMPS data file that ``read_data``
    reads as is, with an input script beside it (``OUT.in``: the same contact law, gravity
    and time step of the source (0.02 tau_c for a bed), ``steps`` steps (0: just read and dump
    the bodies), dumping bodies to ``OUT.dump``) when the source's contact conventions can be
    written for LAMMPS.

    ``frames``: for a run file, the one snapshot to write (an index, or "all" when the run has
    exactly one; see `granimpact.io.exports.parse_frames`). Returns the summary: out (the
    data file), input (the script, or None), input_note (why not), source, snapshot, particles.
    """
    import h5py

    from ..config import ContactConfig, ImpactConfig
    from ..dem.state import State
    from ..io.bedfile import BED_FORMAT, read_bed
    from ..io.exports import parse_frames
    from ..io.runfile import RUN_FORMAT, load_run

    source = Path(source)
    try:
        with h5py.File(source, "r") as f:
            fmt = f.attrs.get("format")
    except (OSError, FileNotFoundError) as exc:
        raise InputError(f"cannot open {source}: {exc}") from None
    snapshot = None
    if fmt == BED_FORMAT:
        if frames not in (None, "all", "0", 0):
            raise InputError("--frames: a bed file holds one state; leave --frames out")
        d = read_bed(source)
        state = State(width=d["width"], **d["arrays"])
        contact = ContactConfig.model_validate(d["contact_config"])
        dt = None
    elif fmt == RUN_FORMAT:
        run = load_run(source)
        if run.n_snapshots == 0:
            raise InputError(f"{source} holds no snapshots to export")
        picked = parse_frames(frames, run.n_snapshots)
        if len(picked) != 1:
            raise InputError(f"--frames: lammps-data holds one snapshot; choose one index of "
                             f"the {run.n_snapshots} (e.g. --frames -1 for the last)")
        snapshot = picked[0]
        snap = run.snapshot(snapshot)
        state = State(pos=snap.pos, vel=snap.vel, omega=snap.omega, radius=snap.radius,
                      mass=snap.mass, kind=snap.kind, width=snap.width, time=snap.t)
        cfg = ImpactConfig.model_validate(run.config)
        contact, dt = cfg.contact, cfg.run.dt
    else:
        raise InputError(f"{source} is neither a granimpact bed file nor a run file")
    path = Path(out) if out is not None else source.with_suffix(".data")
    if path.resolve() == source.resolve():
        raise InputError(f"--out: {path} is the source file itself; choose another name")
    write_data(path, state)
    script, note = path.with_suffix(".in"), None
    try:
        write_input(script, contact, path.name, dt if dt is not None else 0.02, int(steps),
                    dump_file=path.with_suffix(".dump").name, dump_every=max(1, int(steps)))
    except InputError as exc:
        script, note = None, str(exc)
    return {"out": str(path), "format": "lammps-data", "input": None if script is None else str(script),
            "input_note": note, "source": str(source), "snapshot": snapshot, "particles": state.n,
            "files": [str(p) for p in (path, script) if p is not None]}
