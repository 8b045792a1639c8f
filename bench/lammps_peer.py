"""LAMMPS peer for the granimpact speed benchmark.

Runs the same intruder impact that granimpact runs -- a disk intruder launched into a bed of
polydisperse frictional disks above a floor of frozen wall particles, periodic in x -- in LAMMPS
(the PyPI wheel ``pip install "lammps[mpi]"``, which ships the ``lmp`` executable, the GRANULAR
package and MPICH with ``mpiexec``), and reports particle-steps per second.

Everything runs in a child process (``lmp`` or ``mpiexec -n N lmp``), so a LAMMPS crash cannot
take the caller down. Units are granimpact's dimensionless ones: length d, mass m, time tau_c.

Model mapping (granimpact -> LAMMPS):

* atom types: 1 = mobile grain, 2 = wall particle (frozen), 3 = intruder; wall-wall pairs are
  excluded from the neighbour list.
* ``pair_style granular``, per type pair: ``hooke k_n gamma_n damping mass_velocity`` gives
  F_n = k_n x - gamma_n m_eff v_n (no clipping of the attractive tail, like granimpact);
  tangential ``linear_history k_t x_t mu`` (k_t > 0) or ``linear_nohistory x_t mu``
  (k_t = 0), where LAMMPS's tangential damping is x_t times the normal damping prefactor
  gamma_n m_eff, so x_t = gamma_t / gamma_n gives F_t,damp = -gamma_t m_eff v_t. The Coulomb
  limit is mu |F_n,total| (elastic + damping) in both codes.
* ``pair_style gran/hooke/history`` (the older style): one parameter set for all pairs, the
  grain values; its damping is also gamma * m_eff * v. With k_t = 0 its sliding branch divides
  by k_t (NaN), so k_t = 0 runs ``gran/hooke`` (same kernel without the spring history), which
  is exactly the k_t = 0 model; ``pair_style_used`` in the result says which ran.
* ``fix nve/sphere disc`` (disc inertia I = m r^2 / 2 = m d^2 / 8), ``fix enforce2d``,
  ``fix gravity`` on the mobile atoms. Walls are kept out of the integrator and put in a
  ``fix freeze`` group (zero force and torque). LAMMPS then uses m_eff = m_grain for a contact
  with a frozen particle (an immovable wall has infinite mass); ``wall_meff="reduced"`` drops
  the ``fix freeze`` so that m_eff = m_i m_w / (m_i + m_w) with the wall particle's own mass.
* Per-atom masses are set through the data file's density column, which read_data converts
  with the sphere volume (mass = rho 4/3 pi r^3) even in 2d; the input prints the total mass
  and the Python side checks it against the given masses.
* The intruder's y and v_y are written every step (``fix print``), like granimpact's recorder.

Command line::

    python bench/lammps_peer.py --selftest      # synthetic bed, 1 and 2 ranks, both styles,
                                                # plus the two-grain damping check
    python bench/lammps_peer.py --two-grain     # only the two-grain check
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from granimpact.interop.lammps import pair_coeff, write_data_arrays

K_N = math.pi**2 / 2.0  # k in DEM units (two mean grains collide for tau_c = 1)
G_DEFAULT = math.pi**2 / (2.0 * 4000.0)  # gravity for k_n = 4000
DT_DEFAULT = 0.02

T_GRAIN, T_WALL, T_INTRUDER = 1, 2, 3
_KIND_OF_TYPE = {T_GRAIN: "grain", T_WALL: "wall", T_INTRUDER: "intruder"}


# --------------------------------------------------------------------------- locating LAMMPS
def lammps_paths() -> dict:
    """Paths of the wheel's ``lmp`` binary, MPICH's ``mpiexec`` and the MPI library folder.

    The ``lammps`` wheel links against ``libmpi.so.12`` from the ``mpich`` wheel, which lives in
    ``<venv>/lib`` and is not on the loader path: the child gets ``LD_LIBRARY_PATH`` set to it.
    Importing the ``lammps`` Python module in-process fails for the same reason (unless
    ``LD_LIBRARY_PATH`` is set before Python starts), so this module never imports it.
    """
    from importlib import metadata
    from importlib.util import find_spec

    spec = find_spec("lammps")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError('LAMMPS is not installed: pip install "lammps[mpi]"')
    pkg = Path(list(spec.submodule_search_locations)[0])
    lmp = pkg / "lmp"
    if not lmp.exists():
        raise RuntimeError(f"no lmp executable in {pkg}")
    libdir = None
    try:
        libs = [p for p in (metadata.files("mpich") or []) if "libmpi.so" in str(p)]
        if libs:
            libdir = Path(libs[0].locate()).parent.resolve()
    except metadata.PackageNotFoundError:
        pass
    bindir = Path(sys.executable).parent
    mpiexec = bindir / "mpiexec"
    if not mpiexec.exists():
        found = shutil.which("mpiexec")
        mpiexec = Path(found) if found else None
    return {"lmp": lmp, "mpiexec": mpiexec, "mpi_libdir": libdir}


def lammps_version() -> str:
    """'22 Jul 2025 - Update 4'-style version string of the installed ``lmp``."""
    p = lammps_paths()
    out = subprocess.run([str(p["lmp"]), "-h"], capture_output=True, text=True,
                         env=_child_env(p, 1), timeout=60).stdout
    m = re.search(r"Simulator - (.+)", out)
    return m.group(1).strip() if m else "unknown"


def _child_env(paths: dict, nprocs: int) -> dict:
    env = dict(os.environ)
    if paths["mpi_libdir"] is not None:
        old = env.get("LD_LIBRARY_PATH", "")
        env["LD_LIBRARY_PATH"] = f"{paths['mpi_libdir']}:{old}" if old else str(paths["mpi_libdir"])
    env["OMP_NUM_THREADS"] = "1"  # pure MPI: one thread per rank
    return env


def _run_lmp(workdir: Path, infile: str, nprocs: int, timeout: float | None) -> float:
    """Run ``lmp -in infile`` in workdir on nprocs MPI ranks; return the process wall time."""
    paths = lammps_paths()
    cmd = [str(paths["lmp"]), "-in", infile, "-log", "log.lammps", "-screen", "none",
           "-nocite"]
    if nprocs > 1:
        if paths["mpiexec"] is None:
            raise RuntimeError("nprocs > 1 needs mpiexec (pip install mpich)")
        cmd = [str(paths["mpiexec"]), "-n", str(nprocs), "-bind-to", "core"] + cmd
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=workdir, env=_child_env(paths, nprocs), capture_output=True,
                          text=True, timeout=timeout)
    elapsed = time.perf_counter() - t0
    if proc.returncode != 0:
        log = workdir / "log.lammps"
        tail = log.read_text()[-3000:] if log.exists() else ""
        raise RuntimeError(f"LAMMPS failed (rc={proc.returncode}) in {workdir}:\n"
                           f"{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}\n--- log tail ---\n{tail}")
    return elapsed


# --------------------------------------------------------------------------- log parsing
_LOOP = re.compile(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms")
_SECTION = re.compile(r"^(Pair|Neigh|Comm|Output|Modify|Other)\s*\|\s*(.+)$")


def parse_log(text: str) -> list[dict]:
    """Each run's loop time, step and atom counts, and timing breakdown (avg s, % of total)."""
    runs = []
    lines = text.splitlines()
    for i, line in enumerate(lines):
        m = _LOOP.search(line)
        if not m:
            continue
        run = {"loop_s": float(m.group(1)), "procs": int(m.group(2)), "steps": int(m.group(3)),
               "atoms": int(m.group(4)), "breakdown": {}}
        for line2 in lines[i + 1:i + 40]:
            s = _SECTION.match(line2.strip())
            if s:
                cols = [c.strip() for c in s.group(2).split("|")]
                # single proc: time | %total; several: min | avg | max | %varavg | %total
                avg = float(cols[1] if len(cols) >= 5 else cols[0])
                run["breakdown"][s.group(1).lower()] = {"s": avg, "pct": float(cols[-1])}
            if line2.startswith("Nlocal") or "Total wall time" in line2:
                break
        runs.append(run)
    return runs


def _parse_tagged(text: str, tag: str) -> float | None:
    m = re.findall(rf"^{tag}\s+([0-9.eE+-]+)", text, flags=re.M)
    return float(m[-1]) if m else None


# --------------------------------------------------------------------------- input writing
def _pair_lines(contact: dict, pair_style: str) -> tuple[list[str], str]:
    """pair_style / pair_coeff lines for the three types, and the style actually used."""
    def prm(kind: str) -> dict:
        p = dict(contact[kind])
        for key in ("k_n", "gamma_n", "k_t", "gamma_t", "mu"):
            if key not in p:
                raise KeyError(f"contact[{kind!r}] lacks {key!r}")
        return p

    # which parameter set each type pair uses (granimpact's table: intruder-wall = wall)
    table = {(1, 1): "grain", (1, 2): "wall", (1, 3): "intruder", (2, 2): "wall",
             (2, 3): "wall", (3, 3): "intruder"}
    if pair_style == "granular":
        lines = ["pair_style granular"]
        for (i, j), kind in table.items():
            p = prm(kind)
            xt = p["gamma_t"] / p["gamma_n"] if p["gamma_n"] > 0 else 0.0
            if p["gamma_n"] == 0 and p["gamma_t"] > 0:
                raise ValueError("pair_style granular scales tangential damping by gamma_n: "
                                 "gamma_t > 0 with gamma_n = 0 cannot be expressed")
            lines.append(pair_coeff(i, j, p["k_n"], p["gamma_n"], p["k_t"], p["mu"], x_t=xt))
        return lines, "granular"
    if pair_style in ("gran/hooke/history", "gran/hooke"):
        p = prm("grain")
        style = pair_style
        if p["k_t"] == 0 and pair_style == "gran/hooke/history":
            style = "gran/hooke"  # identical model for k_t = 0; the history style NaNs on sliding
        damp = 1 if p["gamma_t"] > 0 else 0
        kt = p["k_t"] if style == "gran/hooke/history" else 0.0
        return [f"pair_style {style} {p['k_n']:.17g} {kt:.17g} {p['gamma_n']:.17g} "
                f"{p['gamma_t']:.17g} {p['mu']:.17g} {damp}", "pair_coeff * *"], style
    raise ValueError(f"unknown pair_style {pair_style!r}")


def _snapshot_lines(every: int, first: int, steps: int) -> list[str]:
    """Dumps of the bodies and of the contacts with their forces (none for ``every`` 0) on
    the steps of the timed run (after step ``first``, ``steps`` long) on which granimpact
    takes its snapshots: the launch state (here the run's first step), every ``every`` steps
    from the launch, and the final state. A plain ``dump ... every`` would write the launch
    dump in the run's setup, outside the loop time, and no final one: fewer snapshots timed
    than granimpact's. ``dump_modify every v_`` takes the next dump step from a variable."""
    if every <= 0:
        return []
    a, e = first + 1, first + steps
    return [
        "compute cpl all pair/local dist fx fy",
        "compute ppl all property/local patom1 patom2",
        f'variable dper equal "stride({first + every},{e},{every})"',
        f'variable dnext equal "ternary(step<{a},{a},ternary(v_dper<{e},v_dper,'
        f'ternary(step<{e},{e},{e + every})))"',
        f"dump snap all custom {every} snap.*.txt id type x y vx vy omegaz fx fy",
        f"dump cont all local {every} contacts.*.txt c_ppl[1] c_ppl[2] c_cpl[1] c_cpl[2] c_cpl[3]",
        "dump_modify snap every v_dnext",
        "dump_modify cont every v_dnext",
    ]


def _write_data(path: Path, pos, radius, mass, types, xlo, xhi, ylo, yhi) -> None:
    write_data_arrays(path, pos, None, None, radius, mass, types, (xlo, xhi, ylo, yhi),
                      title="granimpact bed for the LAMMPS peer")


def run_lammps_impact(pos, radius, mass, kind, width, y_top, intruder, contact, dt, steps,
                      nprocs=1, pair_style="granular", workdir=None, *, g=None, warmup=100,
                      neighbor="bin", wall_meff="grain", record_every=1, timeout=600.0,
                      keep=False, snapshot_every=0) -> dict:
    """Run the intruder impact in LAMMPS and time it.

    Parameters
    ----------
    pos, radius, mass, kind : arrays (N, 2), (N,), (N,), (N,)
        The settled bed in DEM units; kind 0 = mobile grain, 1 = fixed wall particle.
    width : periodic box width in x (x in [0, width)). y_top: upper y bound of the box.
    intruder : dict(x, y, radius, mass, vx, vy), a mobile disk.
    contact : dict with keys "grain", "wall", "intruder", each a dict(k_n, gamma_n, k_t,
        gamma_t, mu) for a grain's contact with that kind (damping rates per reduced mass:
        F = -gamma m_eff v). Optionally "g" (gravity), overridden by the ``g`` argument.
    dt, steps : time step and number of timed steps (after ``warmup`` untimed steps).
    nprocs : MPI ranks (``mpiexec -n nprocs``).
    pair_style : "granular" (per type pair), "gran/hooke/history" or "gran/hooke" (grain values
        for all pairs).
    workdir : folder for the data file, input and log (a temporary one if None; deleted
        afterwards unless ``keep``).
    neighbor : "bin" (``neighbor 0.3 bin``) or "multi" (``neighbor 0.3 multi`` with one
        collection per type, cheaper binning with the big intruder).
    wall_meff : "grain" (walls in ``fix freeze``: m_eff = grain mass) or "reduced".
    record_every : intruder y/vy written every this many steps (1 = every step).
    snapshot_every : every this many steps (0: never) a snapshot as granimpact's: ``dump custom``
        of every atom's id, type, x, y, vx, vy, omegaz, fx, fy, and ``compute pair/local`` (with
        ``property/local`` for the atom ids) through ``dump local`` of every contact's ids,
        distance and force (text files in the work folder); like granimpact's, the snapshots
        of the timed run are its first step (the launch), every ``snapshot_every`` steps from
        there and its last step, all inside the timed loop (`_snapshot_lines`).

    Returns
    -------
    dict(particles, mobile, steps, wall_s, particle_steps_per_s,
         mobile_particle_steps_per_s, nprocs, pair_style, pair_style_used, intruder_y_final,
         intruder_vy_final, breakdown {pair/neigh/comm/output/modify/other: {s, pct}},
         neighbor, wall_meff, process_wall_s (whole child process), workdir (kept only))
    """
    pos = np.asarray(pos, dtype=float).reshape(-1, 2)
    radius = np.asarray(radius, dtype=float).ravel()
    mass = np.asarray(mass, dtype=float).ravel()
    kind = np.asarray(kind).ravel().astype(int)
    if not (len(pos) == len(radius) == len(mass) == len(kind)):
        raise ValueError("pos, radius, mass, kind must have the same length")
    if g is None:
        g = float(contact.get("g", G_DEFAULT))
    if neighbor not in ("bin", "multi"):
        raise ValueError("neighbor must be 'bin' or 'multi'")
    if wall_meff not in ("grain", "reduced"):
        raise ValueError("wall_meff must be 'grain' or 'reduced'")

    ix = dict(intruder)
    allpos = np.vstack([pos, [[ix["x"], ix["y"]]]])
    allpos[:, 0] = np.mod(allpos[:, 0], width)
    allrad = np.append(radius, ix["radius"])
    allmass = np.append(mass, ix["mass"])
    types = np.append(np.where(kind == 1, T_WALL, T_GRAIN), T_INTRUDER)
    n_total = len(allrad)
    n_mobile = int(np.sum(kind == 0)) + 1
    ylo = float(np.min(allpos[:, 1] - allrad)) - 1.0
    yhi = float(y_top)
    if np.any(allpos[:, 1] + allrad > yhi):
        raise ValueError("a particle reaches above y_top")

    pair, style_used = _pair_lines(contact, pair_style)
    own = workdir is None
    wd = Path(tempfile.mkdtemp(prefix="lammps_peer_")) if own else Path(workdir)
    wd.mkdir(parents=True, exist_ok=True)
    try:
        _write_data(wd / "bed.data", allpos, allrad, allmass, types, 0.0, float(width), ylo, yhi)
        nid = n_total  # the intruder is the last atom
        neigh = ["neighbor 0.3 bin"] if neighbor == "bin" else [
            "neighbor 0.3 multi", "neigh_modify collection/type 3 1 2 3"]
        freeze = ["fix frz walls freeze"] if wall_meff == "grain" else []
        lines = [
            "units lj", "dimension 2", "boundary p f p", "atom_style sphere",
            "atom_modify map array", "comm_modify vel yes",
            # split the box along x only: along y (the longer side with the empty space above
            # the bed) one rank would get the bed and the other the air
            "processors * 1 1",
            "read_data bed.data",
            f"group walls type {T_WALL}", f"group intr type {T_INTRUDER}",
            "group mobile subtract all walls",
            "variable mtot equal mass(all)", 'print "MASS_TOTAL ${mtot}"',
            *pair,
            *neigh,
            "neigh_modify delay 0 every 1 check yes",
            f"neigh_modify exclude type {T_WALL} {T_WALL}",
            f"timestep {dt:.17g}",
            f"velocity intr set {ix.get('vx', 0.0):.17g} {ix['vy']:.17g} 0.0",
            "velocity walls set 0.0 0.0 0.0",
            "fix integ mobile nve/sphere disc",
            *freeze,
            f"fix grav mobile gravity {g:.17g} vector 0 -1 0",
            "fix e2d all enforce2d",
            f"variable yi equal y[{nid}]", f"variable vyi equal vy[{nid}]",
            f'fix rec all print {record_every} "${{yi}} ${{vyi}}" file intruder.txt screen no',
            "thermo_style custom step atoms ke v_yi cpu", "thermo 1000",
            f"run {int(warmup)}",
            *_snapshot_lines(int(snapshot_every), int(warmup), int(steps)),
            f"run {int(steps)}",
            'print "INTRUDER_Y ${yi}"', 'print "INTRUDER_VY ${vyi}"',
        ]
        (wd / "in.impact").write_text("\n".join(lines) + "\n")
        proc_s = _run_lmp(wd, "in.impact", nprocs, timeout)
        log = (wd / "log.lammps").read_text()
        runs = parse_log(log)
        if len(runs) < 2:
            raise RuntimeError(f"expected two runs in {wd}/log.lammps, found {len(runs)}")
        timed = runs[-1]
        mtot = _parse_tagged(log, "MASS_TOTAL")
        if mtot is None or abs(mtot - allmass.sum()) > 1e-9 * allmass.sum():
            raise RuntimeError(f"LAMMPS total mass {mtot} != {allmass.sum()}: density mapping")
        wall_s = timed["loop_s"]
        return {
            "particles": n_total, "mobile": n_mobile, "steps": timed["steps"], "wall_s": wall_s,
            "particle_steps_per_s": n_total * timed["steps"] / wall_s,
            "mobile_particle_steps_per_s": n_mobile * timed["steps"] / wall_s,
            "nprocs": timed["procs"], "pair_style": pair_style, "pair_style_used": style_used,
            "neighbor": neighbor, "wall_meff": wall_meff, "snapshot_every": int(snapshot_every),
            "intruder_y_final": _parse_tagged(log, "INTRUDER_Y"),
            "intruder_vy_final": _parse_tagged(log, "INTRUDER_VY"),
            "breakdown": timed["breakdown"], "process_wall_s": proc_s,
            "workdir": str(wd) if (keep or not own) else None,
        }
    finally:
        if own and not keep:
            shutil.rmtree(wd, ignore_errors=True)


# --------------------------------------------------------------------------- checks
def two_grain_check(pair_style="granular", gamma_n=1.386, k_n=K_N, dt=DT_DEFAULT, v_rel=0.1,
                    nprocs=1) -> dict:
    """Head-on collision of two mean grains (m = 1, d = 1), mu = 0, no gravity.

    Returns the measured contact duration (from the overlap's sign changes, interpolated
    within a step) and restitution, with the linear spring-dashpot values
    t_c = pi / sqrt(w0^2 - (gamma_n/2)^2), w0^2 = k / m_eff, e = exp(-gamma_n t_c / 2).
    """
    contact = {kk: dict(k_n=k_n, gamma_n=gamma_n, k_t=0.0, gamma_t=gamma_n / 2, mu=0.0)
               for kk in ("grain", "wall", "intruder")}
    pair, style_used = _pair_lines(contact, pair_style)
    wd = Path(tempfile.mkdtemp(prefix="lammps_2grain_"))
    try:
        # grain 1 at x = 10, grain 2 at x = 11.05 moving towards each other with v_rel
        data = wd / "two.data"
        _write_data(data, np.array([[10.0, 5.0], [11.05, 5.0]]), np.array([0.5, 0.5]),
                    np.array([1.0, 1.0]), np.array([1, 1]), 0.0, 30.0, 0.0, 10.0)
        nsteps = int(round((0.05 / v_rel + 3.0) / dt))
        lines = [
            "units lj", "dimension 2", "boundary p f p", "atom_style sphere",
            "atom_modify map array", "comm_modify vel yes", "read_data two.data",
            *pair, "neighbor 0.3 bin", "neigh_modify delay 0 every 1 check yes",
            f"timestep {dt:.17g}",
            "velocity all set 0 0 0", "group a id 1", "group b id 2",
            f"velocity a set {v_rel / 2:.17g} 0 0", f"velocity b set {-v_rel / 2:.17g} 0 0",
            "fix integ all nve/sphere disc", "fix e2d all enforce2d",
            "variable gap equal x[2]-x[1]-1.0", "variable dv equal vx[2]-vx[1]",
            'fix rec all print 1 "${gap} ${dv}" file gap.txt screen no',
            "thermo 100000", f"run {nsteps}",
        ]
        (wd / "in.two").write_text("\n".join(lines) + "\n")
        _run_lmp(wd, "in.two", nprocs, 120)
        rows = np.loadtxt(wd / "gap.txt", comments="#")
        gap, dv = rows[:, 0], rows[:, 1]
        # fix print writes at the end of each step 1..nsteps; step 0 is the initial state
        t = dt * np.arange(1, len(gap) + 1)
        neg = np.where(gap < 0)[0]
        if len(neg) == 0:
            raise RuntimeError("the grains never touched")
        i0, i1 = neg[0], neg[-1]
        t_in = t[i0 - 1] + dt * gap[i0 - 1] / (gap[i0 - 1] - gap[i0])
        t_out = t[i1] + dt * gap[i1] / (gap[i1] - gap[i1 + 1])
        e = -dv[-1] / (-v_rel)
        w0 = math.sqrt(k_n / 0.5)
        tc = math.pi / math.sqrt(w0**2 - (gamma_n / 2) ** 2)
        return {"pair_style_used": style_used, "dt": dt, "duration": t_out - t_in,
                "duration_expected": tc, "restitution": e,
                "restitution_expected": math.exp(-gamma_n / 2 * tc)}
    finally:
        shutil.rmtree(wd, ignore_errors=True)


def synthetic_bed(n=2000, width=50.0, seed=1):
    """Bed without granimpact: grains d ~ U[0.8, 1.2], mass d^2, on a jittered triangular
    lattice (spacing 1.21, no overlaps) above a floor of wall particles (d = 1, spacing 1)."""
    rng = np.random.default_rng(seed)
    a = 1.21
    per_row = int(width // a)
    dx = width / per_row
    dy = a * math.sqrt(3) / 2
    rows = -(-n // per_row)
    pts = []
    for r in range(rows):
        xs = (np.arange(per_row) + 0.5 * (r % 2)) * dx
        pts.append(np.column_stack([xs, np.full(per_row, 1.0 + 0.6 + r * dy)]))
    gpos = np.vstack(pts)[:n]
    gpos += rng.uniform(-0.005, 0.005, gpos.shape)
    gd = rng.uniform(0.8, 1.2, n)
    nw = int(round(width))
    wpos = np.column_stack([np.arange(nw) + 0.5, np.full(nw, 0.5)])
    pos = np.vstack([wpos, gpos])
    diam = np.concatenate([np.ones(nw), gd])
    kind = np.concatenate([np.ones(nw, int), np.zeros(n, int)])
    top = float(gpos[:, 1].max() + 0.6)
    return pos, diam / 2, diam**2, kind, top


def paper_contact(kt_ratio=0.0, e_grain=0.5, e_wall=0.1, mu_grain=0.5, mu_wall=0.9):
    """contact dict with the paper's literal damping gamma_n = -2 ln e (tau_c = 1)."""
    def one(e, mu):
        gn = -2.0 * math.log(e)
        return dict(k_n=K_N, gamma_n=gn, k_t=kt_ratio * K_N, gamma_t=gn / 2, mu=mu)
    return {"grain": one(e_grain, mu_grain), "wall": one(e_wall, mu_wall),
            "intruder": one(e_grain, mu_grain), "g": G_DEFAULT}


def selftest(steps=2000, kt_ratio=0.0, repeats=1) -> list[dict]:
    """The synthetic impact on 1 and 2 ranks, both pair styles, both neighbour modes.

    Each configuration runs ``repeats`` times and the fastest run is kept (on a shared 2-core
    machine the 2-rank timings vary by up to 2x from run to run).
    """
    pos, radius, mass, kind, top = synthetic_bed()
    intr = dict(x=25.0, y=top + 5.5, radius=5.0, mass=100.0, vx=0.0, vy=-0.7)
    contact = paper_contact(kt_ratio)
    print(f"LAMMPS {lammps_version()}; synthetic bed: {int((kind == 0).sum())} grains, "
          f"{int((kind == 1).sum())} wall particles, 1 intruder; {steps} steps, "
          f"k_t = {kt_ratio} k_n; best of {repeats}")
    results = []
    for neighbor in ("bin", "multi"):
        for style in ("granular", "gran/hooke/history"):
            for nprocs in (1, 2):
                runs = [run_lammps_impact(pos, radius, mass, kind, 50.0, top + 40.0, intr,
                                          contact, DT_DEFAULT, steps, nprocs=nprocs,
                                          pair_style=style, neighbor=neighbor)
                        for _ in range(max(1, repeats))]
                r = max(runs, key=lambda q: q["particle_steps_per_s"])
                bd = " ".join(f"{k} {v['pct']:.0f}%" for k, v in r["breakdown"].items())
                print(f"  {neighbor:5s} {style:18s} ({r['pair_style_used']:18s}) {nprocs} rank(s): "
                      f"{r['particle_steps_per_s'] / 1e6:6.2f} M particle-steps/s "
                      f"(mobile {r['mobile_particle_steps_per_s'] / 1e6:5.2f} M), "
                      f"loop {r['wall_s']:.2f} s, intruder y {r['intruder_y_final']:.3f}  [{bd}]")
                results.append(r)
    return results


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--selftest", action="store_true")
    ap.add_argument("--two-grain", action="store_true")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--kt-ratio", type=float, default=0.0, help="k_t / k_n (0: model 2)")
    ap.add_argument("--repeats", type=int, default=1, help="runs per configuration (best kept)")
    ap.add_argument("--json", action="store_true", help="also print the result dicts as JSON")
    args = ap.parse_args(argv)
    if not (args.selftest or args.two_grain):
        ap.print_help()
        return 0
    out = {}
    if args.selftest:
        out["impact"] = selftest(args.steps, args.kt_ratio, args.repeats)
    print("two-grain head-on collision (m = 1, d = 1, k = pi^2/2, gamma_n = 1.386, mu = 0):")
    out["two_grain"] = []
    for style in ("granular", "gran/hooke/history"):
        for dt in (DT_DEFAULT, 0.001):
            c = two_grain_check(style, dt=dt)
            print(f"  {style:20s} dt {dt:<6}: duration {c['duration']:.4f} "
                  f"(expected {c['duration_expected']:.4f}), restitution {c['restitution']:.4f} "
                  f"(expected {c['restitution_expected']:.4f})")
            out["two_grain"].append(c)
    if args.json:
        print(json.dumps(out, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
