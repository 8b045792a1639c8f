"""CLI of shaped intruders: bad flags exit 2 naming the flag; `shape ... --dem` prints the DEM
body (checked against closed forms)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from granimpact.cli import app

runner = CliRunner()


def run_main(*args):
    """The installed entry point (its error handler sets the exit code)."""
    return subprocess.run([sys.executable, "-c", "from granimpact.cli import main; main()",
                           *args], capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("args, flag", [
    (["--shape", "triangle", "--slope", "-1"], "--slope"),
    (["--shape", "polygon", "--vertices", "[[0, 0], [1]]"], "--vertices"),
    (["--shape", "triangle", "--tilt", "9"], "--tilt"),
])
def test_impact_bad_shape_flags_exit_2(args, flag):
    res = run_main("impact", *args, "--json")
    assert res.returncode == 2
    assert flag in res.stderr


def test_impact_help_states_units():
    res = runner.invoke(app, ["impact", "--help"], terminal_width=200)
    assert res.exit_code == 0
    for opt in ("--shape", "--slope", "--tip-radius", "--tilt", "--omega0", "--fixed-rotation",
                "--vertices", "--rounding"):
        assert opt in res.output


def test_shape_dem_geometry_of_a_sharp_triangle():
    """A sharp slope-1 triangle 16 mm wide with a 4 mm tail and 4 mm grains: W = 4 d, nose
    height s W / 2 = 2 d, tail 1 d; area W (H/2 + L) = 8 d^2; mass 4/pi of it."""
    res = runner.invoke(app, ["shape", "triangle", "--slope", "1", "--width", "0.016",
                              "--tail", "0.004", "--tip-radius", "0", "--dem",
                              "--grain-diameter", "0.004", "--json"])
    assert res.exit_code == 0, res.output
    dem = json.loads(res.stdout)["dem"]
    assert dem["area"] == pytest.approx(8.0, rel=1e-12)
    assert dem["mass"] == pytest.approx(8.0 * 4 / math.pi, rel=1e-12)
    assert dem["width"] == pytest.approx(4.0, rel=1e-12)
    assert dem["regions"] == ["left", "right", "tip", "tail"]
    assert len(dem["core_vertices"]) == 5


def test_shape_dem_rejects_bad_grain_diameter():
    res = run_main("shape", "circle", "--diameter", "0.04", "--dem", "--grain-diameter", "0",
                   "--json")
    assert res.returncode == 2
    assert "--grain-diameter" in res.stderr
