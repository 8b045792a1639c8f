"""A small settled bed with an intruder, run in granimpact and in LAMMPS (helpers of the
cross-code test)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from granimpact.config import ContactConfig
from granimpact.dem.contact import GRAIN, INTRUDER, WALL
from granimpact.dem.simulation import Simulation
from granimpact.dem.state import State
from granimpact.interop import lammps as lmpio

WIDTH = 20.0
DT = 0.02


def settled_bed(contact: ContactConfig, n: int = 300, seed: int = 3) -> State:
    """n grains (d uniform in [0.8, 1.2], mass d^2) dropped on a row of wall particles and
    settled with a temporary drag; velocities zeroed at the end, plus an intruder (D = 4,
    mass 16) 0.3 d above the surface moving down at 0.7 d/tau_c."""
    rng = np.random.default_rng(seed)
    nw = int(WIDTH)
    wall = np.column_stack([np.arange(nw) + 0.5, np.full(nw, 0.5)])
    per_row = 16
    dx = WIDTH / per_row
    rows = -(-n // per_row)
    pts = [np.column_stack([(np.arange(per_row) + 0.5 * (r % 2)) * dx + 0.1,
                            np.full(per_row, 1.8 + 1.25 * r)]) for r in range(rows)]
    g = np.vstack(pts)[:n] + rng.uniform(-0.05, 0.05, (n, 2))
    d = rng.uniform(0.8, 1.2, n)
    pos = np.vstack([wall, g])
    diam = np.concatenate([np.ones(nw), d])
    kind = np.concatenate([np.full(nw, WALL), np.full(n, GRAIN)])
    s = State(pos=pos, vel=np.zeros_like(pos), omega=np.zeros(len(diam)), radius=diam / 2,
              mass=diam**2, kind=kind, width=WIDTH)
    s.vel[s.kind == GRAIN, 1] = -0.1  # gravity (1.2e-3 d/tau_c^2) alone is slow to pack
    sim = Simulation(s, contact, dt=DT, skin=0.3, skin_big=1.0, threads=1)
    sim.run(5000)  # 100 tau_c of falling and packing
    sim.drag = 0.05
    sim.run(10000)
    sim.drag = 1.0
    sim.run(5000)  # quench: kinetic energy per grain then 3e-10 (model 1), 5e-9 m d^2/tau_c^2
    s.vel[:] = 0.0
    s.omega[:] = 0.0
    top = float(np.max(s.pos[s.kind == GRAIN, 1] + s.radius[s.kind == GRAIN]))
    s.append([0.5 * WIDTH, top + 2.0 + 0.3], [0.0, -0.7], 0.0, 2.0, 16.0, INTRUDER)
    s.time = 0.0
    return s


def run_granimpact(state: State, contact: ContactConfig, steps: int) -> State:
    s = state.copy()
    sim = Simulation(s, contact, dt=DT, skin=0.3, skin_big=1.0, threads=1)
    sim.run(steps)
    return s


def lammps_command() -> tuple[list[str], dict]:
    """The ``lmp`` executable of the ``lammps`` wheel in this environment and its environment:
    the wheel links MPICH from <venv>/lib, which must be on LD_LIBRARY_PATH."""
    import lammps

    exe = Path(lammps.__file__).parent / "lmp"
    if not exe.exists():
        exe = Path(sys.prefix) / "bin" / "lmp"
    env = dict(os.environ)
    lib = str(Path(sys.prefix) / "lib")
    env["LD_LIBRARY_PATH"] = lib + (":" + env["LD_LIBRARY_PATH"] if env.get("LD_LIBRARY_PATH") else "")
    env["OMP_NUM_THREADS"] = "1"
    return [str(exe)], env


def run_lammps(state: State, contact: ContactConfig, steps: int, workdir: Path) -> dict:
    """Positions, velocities and masses (by body index) after ``steps`` in LAMMPS."""
    workdir.mkdir(parents=True, exist_ok=True)
    lmpio.write_data(workdir / "bodies.data", state)
    lmpio.write_input(workdir / "in.run", contact, "bodies.data", DT, steps)
    cmd, env = lammps_command()
    proc = subprocess.run(cmd + ["-in", "in.run", "-log", "log.lammps", "-screen", "none",
                                 "-nocite"], cwd=workdir, env=env, capture_output=True,
                          text=True, timeout=600)
    if proc.returncode != 0:
        log = (workdir / "log.lammps").read_text()[-2000:] if (workdir / "log.lammps").exists() else ""
        raise RuntimeError(f"LAMMPS failed: {proc.stderr[-2000:]}\n{log}")
    frames = lmpio.read_dump(workdir / "bodies.dump")
    return frames


def max_position_difference(s: State, frame: dict) -> tuple[float, int]:
    """Largest distance (d, minimum image in x) between a body in ``s`` and in the frame."""
    idx = frame["id"].astype(int) - 1
    dx = s.pos[idx, 0] - frame["x"]
    dx -= WIDTH * np.round(dx / WIDTH)
    dy = s.pos[idx, 1] - frame["y"]
    dist = np.hypot(dx, dy)
    k = int(np.argmax(dist))
    return float(dist[k]), int(idx[k])
