"""``export --format lammps-data``: a bed file and a run-file snapshot, read and run by LAMMPS
itself (``read_data`` and the input script written beside the data file).

The bodies are made here (a lattice of grains on a wall row, no simulation), so the expected
positions and masses come from this module. LAMMPS reads %.17g text back exactly; masses go
through LAMMPS's density x 4/3 pi r^3, hence 1e-14 relative.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("lammps")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "engine"))
import lammps_case as lc  # noqa: E402  (how the cross-check finds lmp)

from granimpact.config import ImpactConfig  # noqa: E402
from granimpact.interop.lammps import read_dump  # noqa: E402
from granimpact.io.bedfile import write_bed  # noqa: E402
from granimpact.io.runfile import RunWriter  # noqa: E402

WIDTH = 10.0
STEPS = 10


def bodies():
    """10 wall particles at y = 0.5, 20 grains (d 0.9 or 1.1) in two rows above, and one grain
    far above the others, falling freely."""
    wall = np.column_stack([np.arange(10) + 0.5, np.full(10, 0.5)])
    grains = np.vstack([np.column_stack([np.arange(10) + 0.5 + 0.5 * r, np.full(10, 1.6 + 1.1 * r)])
                        for r in range(2)] + [np.array([[5.0, 20.0]])])
    pos = np.vstack([wall, grains])
    d = np.concatenate([np.ones(10), np.where(np.arange(21) % 2, 0.9, 1.1)])
    kind = np.concatenate([np.ones(10, np.int8), np.zeros(21, np.int8)])
    return {"pos": pos, "vel": np.zeros_like(pos), "omega": np.zeros(len(d)), "radius": d / 2,
            "mass": d**2, "kind": kind}


def lmp(workdir: Path, script: str):
    cmd, env = lc.lammps_command()
    proc = subprocess.run(cmd + ["-in", script, "-log", "log.lammps", "-screen", "none", "-nocite"],
                          cwd=workdir, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr + (workdir / "log.lammps").read_text()[-2000:]
    return read_dump(workdir / Path(script).with_suffix(".dump"))


def check_frames(frames, arrays, g=None, dt=None):
    first = frames[0]
    idx = first["id"].astype(int) - 1
    assert sorted(idx) == list(range(len(arrays["radius"])))
    # x is periodic: the data file wraps it into [0, L) (the second row ends on x = L)
    np.testing.assert_allclose(first["x"], arrays["pos"][idx, 0] % WIDTH, rtol=0, atol=1e-12)
    np.testing.assert_allclose(first["y"], arrays["pos"][idx, 1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(first["mass"], arrays["mass"][idx], rtol=1e-14)
    if g is None:
        return
    # the lone grain falls freely: v = -g t after STEPS steps (velocity Verlet is exact here)
    last = frames[STEPS]
    k = int(np.flatnonzero(last["id"].astype(int) == len(arrays["radius"]))[0])
    assert last["vy"][k] == pytest.approx(-g * STEPS * dt, rel=1e-12)


def test_bed_file_runs_in_lammps(tmp_path):
    from granimpact.cli import app
    from typer.testing import CliRunner

    cfg = ImpactConfig()
    arrays = bodies()
    bed = write_bed(tmp_path / "bed-x.h5", arrays, WIDTH, cfg.bed.model_dump(),
                    cfg.contact.model_dump(), {"grains": 21}, "x")
    r = CliRunner().invoke(app, ["export", str(bed), "--format", "lammps-data",
                                 "--out", str(tmp_path / "bed.data"), "--json"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert s["input"] == str(tmp_path / "bed.in") and s["particles"] == 31
    check_frames(lmp(tmp_path, "bed.in"), arrays)  # the script as written: read and dump


def test_run_snapshot_runs_in_lammps(tmp_path):
    from granimpact.interop.lammps import export_data

    cfg = ImpactConfig.model_validate({"run": {"dt": 0.01}})
    arrays = bodies()
    w = RunWriter(tmp_path / "r.h5", cfg.model_dump(), {}, arrays["radius"], arrays["mass"],
                  arrays["kind"], {"width": WIDTH})
    empty = {k: np.zeros(0) for k in ("i", "j", "fn", "ft", "nx", "ny", "cx", "cy")}
    moved = dict(arrays, pos=arrays["pos"] + [0.0, 0.25])
    for a in (arrays, moved):
        w.snapshot(0.0, 0, a["pos"], a["vel"], a["omega"], np.zeros(31), np.zeros((31, 3)), empty)
    series = {k: np.zeros(1) for k in __import__("granimpact.io.runfile", fromlist=["x"]).SERIES_COLUMNS}
    w.close(series, {}, csv=False)
    s = export_data(tmp_path / "r.h5", frames="-1", steps=STEPS)
    assert s["snapshot"] == 1 and s["out"] == str(tmp_path / "r.data")
    check_frames(lmp(tmp_path, "r.in"), moved, cfg.contact.gravity, 0.01)


def test_run_needs_one_snapshot(tmp_path):
    from granimpact.errors import InputError
    from granimpact.interop.lammps import export_data

    cfg = ImpactConfig()
    a = bodies()
    w = RunWriter(tmp_path / "r.h5", cfg.model_dump(), {}, a["radius"], a["mass"], a["kind"],
                  {"width": WIDTH})
    empty = {k: np.zeros(0) for k in ("i", "j", "fn", "ft", "nx", "ny", "cx", "cy")}
    for _ in range(2):
        w.snapshot(0.0, 0, a["pos"], a["vel"], a["omega"], np.zeros(31), np.zeros((31, 3)), empty)
    from granimpact.io.runfile import SERIES_COLUMNS

    w.close({k: np.zeros(1) for k in SERIES_COLUMNS}, {}, csv=False)
    with pytest.raises(InputError, match="--frames"):
        export_data(tmp_path / "r.h5")
