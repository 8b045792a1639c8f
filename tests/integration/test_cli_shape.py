"""`granimpact shape ...`: JSON keys and values, help texts, series files, exit code 2."""

import json
import math
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from granimpact.cli.shape import app

runner = CliRunner()
KEYS = {"I", "h0", "h0_sides", "h0_tip", "mass", "inertia", "J_theta", "gamma2", "lambda_plus",
        "approximation"}


def run_main(*args):
    return subprocess.run([sys.executable, "-c", "from granimpact.cli import main; main()",
                           "shape", *args], capture_output=True, text=True, timeout=60)


def invoke_json(*args):
    res = runner.invoke(app, [*args, "--json"])
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


def test_circle_json():
    d = invoke_json("circle", "--diameter", "0.1", "--mass", "0.2")
    assert KEYS <= set(d)
    assert d["I"] == pytest.approx(2 * 0.1 / 3, rel=1e-12)  # closed form 2D/3
    assert d["h0"] == pytest.approx(7.6 * 2 * 0.1 / 3, rel=1e-12)
    assert d["inertia"] == pytest.approx(0.2 * 0.1**2 / 8, rel=1e-12)  # disk m D^2/8
    assert d["gamma2"] == 0 and d["approximation"] == "constant-speed"


def test_ogive_and_triangle_json():
    d = invoke_json("ogive", "--aspect", "2", "--width", "0.093", "--tail", "0.05", "--mass", "0.3")
    assert d["I"] / 0.0465 == pytest.approx(0.94560, abs=6e-6)  # docs/theory.md 1.3 table
    t = invoke_json("triangle", "--slope", "1", "--width", "0.0965", "--area", "0.0107",
                    "--mass", "0.219")
    assert KEYS <= set(t)
    assert t["h0_sides"] == pytest.approx(7.6 * 0.0965 / 2, rel=1e-12)
    assert t["h0_tip"] == pytest.approx(0.2 * (1 - math.exp(-2)), rel=1e-12)
    assert t["gamma2"] > 0 and t["lambda_plus"] == pytest.approx(math.sqrt(t["gamma2"]))
    n = invoke_json("triangle", "--slope", "1", "--width", "0.0965", "--area", "0.0107",
                    "--mass", "0.219", "--no-tip", "--approximation", "drag-deceleration")
    assert n["h0_tip"] == 0 and n["gamma2"] < t["gamma2"]
    assert n["approximation"] == "drag-deceleration"


def test_critical_slope_json():
    a = invoke_json("critical-slope", "--width", "0.0965", "--area", "0.0107", "--mass", "0.219")
    b = invoke_json("critical-slope", "--width", "0.0965", "--area", "0.0107", "--mass", "0.219",
                    "--no-tip")
    assert 0.12 < a["s_c"] < 0.25 and 0.35 < b["s_c"] < 0.5  # docs/theory.md 1.4: ~0.2 and ~0.4


def test_help_names_units():
    for cmd in ("circle", "ogive", "triangle", "critical-slope", "series"):
        res = runner.invoke(app, [cmd, "--help"], env={"COLUMNS": "200"})
        assert res.exit_code == 0
        assert " m" in res.output and ("kg" in res.output or cmd == "series")


def test_series_paper_writes_files(tmp_path):
    out = tmp_path / "ser"
    res = run_main("series", "paper", "--out", str(out), "--json")
    assert res.returncode == 0, res.stderr
    d = json.loads(res.stdout)  # exactly one JSON object on stdout
    assert len(d["rows"]) == 15
    for name in ("series.csv", "series.json", "h0_vs_I.png", "h0_vs_s.png", "lambda_vs_s.png",
                 "shapes.png"):
        assert (out / name).stat().st_size > 0
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary leftovers
    og = {r["param"]: r["h0"] for r in d["rows"] if r["label"].startswith("ogive a/b=") and
          "small" not in r["label"]}
    # docs/theory.md 3 item 7: 1 : 0.709 : 0.547 at fixed width
    assert og[2.0] / og[1.0] == pytest.approx(0.709, abs=5e-4)
    assert og[3.0] / og[1.0] == pytest.approx(0.547, abs=5e-4)


@pytest.mark.parametrize(
    "args",
    [
        ["circle", "--diameter", "-0.1"],
        ["triangle", "--slope", "-1", "--width", "0.0965", "--area", "0.0107"],
        ["triangle", "--slope", "6", "--width", "0.0965", "--area", "0.0107"],
        ["series", "nope"],
    ],
    ids=["negative-size", "negative-slope", "tail-cannot-fit", "unknown-series"],
)
def test_bad_input_exit_2(args):
    res = run_main(*args)
    assert res.returncode == 2, (res.stdout, res.stderr)
    assert "error:" in res.stderr and "Traceback" not in res.stderr
