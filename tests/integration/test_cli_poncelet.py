"""``granimpact poncelet predict`` and ``fit``: JSON output, files, and exit codes.

Exit codes go through the console entry point ``granimpact.cli.main`` (bad input -> 2), so those
tests run it in a subprocess; the others use typer's CliRunner in-process (faster).
"""

import json
import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from scipy.integrate import solve_ivp
from typer.testing import CliRunner

from granimpact.cli import app

M, F0, K, B, G = 0.2, 2.65, 30.0, 0.5, 9.81


def run_main(*args):
    return subprocess.run([sys.executable, "-c", "from granimpact.cli import main; main()", *args],
                          capture_output=True, text=True, timeout=120)


def drop_csv(path, v0, rng, noise=5e-4, fs=1e4):
    """Synthetic drop (free fall, then solve_ivp of the linear law, then rest) as a CSV file."""
    rhs = lambda t, y: [y[1], G - (F0 + K * y[0]) / M - B / M * y[1] * abs(y[1])]  # noqa: E731
    stop = lambda t, y: y[1]  # noqa: E731
    stop.terminal, stop.direction = True, -1
    sol = solve_ivp(rhs, (0, 5), [0.0, v0], method="DOP853", rtol=1e-11, atol=1e-13,
                    events=stop, dense_output=True)
    ts, zs = sol.t_events[0][0], sol.y_events[0][0][0]
    t = np.arange(-0.02, ts + 0.02, 1 / fs)
    z = np.where(t < 0, v0 * t + 0.5 * G * t**2, zs)
    z[(t >= 0) & (t <= ts)] = sol.sol(t[(t >= 0) & (t <= ts)])[0]
    z = z + rng.normal(0, noise, t.size)
    pd.DataFrame({"time": t, "depth": z}).to_csv(path, index=False)
    return t, z


@pytest.fixture(scope="module")
def csv_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("drops")
    rng = np.random.default_rng(21)
    for v0 in np.linspace(1.0, 6.0, 6):
        drop_csv(folder / f"drop_{v0:.1f}.csv", v0, rng)
    return folder


def test_predict_json_matches_closed_form():
    r = run_main("poncelet", "predict", "--mass", "0.2", "--f0", "2.65", "--b", "0.5", "--v0", "3",
                 "--json")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 1  # exactly one JSON object on stdout
    out = json.loads(lines[0])
    A = F0 - M * G
    z_ref = M / (2 * B) * math.log(1 + B * 9 / A)  # docs/theory.md 1.2 item 6
    t_ref = M / math.sqrt(B * A) * math.atan(3 * math.sqrt(B / A))
    assert out["z_stop"] == pytest.approx(z_ref, rel=1e-12)
    assert out["t_stop"] == pytest.approx(t_ref, rel=1e-12)
    assert out["unit_system"] == "SI" and out["units"]["z_stop"] == "m" and out["stops"] is True


def test_predict_several_speeds_and_trajectory_file(tmp_path):
    out_csv = tmp_path / "traj.csv"
    res = CliRunner().invoke(app, ["poncelet", "predict", "--mass", "0.2", "--f0", "2.65", "--k", "30",
                                   "--b", "0.5", "--v0", "1", "--v0", "6", "--trajectory",
                                   str(out_csv), "--n", "101", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert len(out["z_stop"]) == 2 and out["z_stop"][0] < out["z_stop"][1]
    df = pd.read_csv(out_csv)
    assert list(df.columns) == ["t [s]", "z [m]", "v [m/s]", "a [m/s^2]"] and len(df) == 101
    assert df["z [m]"].iloc[-1] == pytest.approx(out["z_stop"][0], rel=1e-8)
    # never stops: inf becomes null in JSON
    res = CliRunner().invoke(app, ["poncelet", "predict", "--mass", "0.2", "--f0", "1", "--b", "0.5",
                                   "--v0", "3", "--json"])
    out = json.loads(res.stdout)
    assert out["z_stop"] is None and out["stops"] is False


def test_help_explains_units():
    res = CliRunner().invoke(app, ["poncelet", "fit", "--help"])
    assert res.exit_code == 0
    for word in ("--mass", "kg", "--cutoff", "Hz", "--window", "tau_c", "--columns"):
        assert word in res.output


def test_fit_folder_of_csv_files(csv_folder, tmp_path):
    out_dir = tmp_path / "fit"
    res = CliRunner().invoke(app, ["poncelet", "fit", str(csv_folder), "--mass", "0.2", "--g",
                                   "9.81", "--window", "0.02", "--n-boot", "20", "--out",
                                   str(out_dir), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["n_trajectories"] == 6 and out["unit_system"] == "SI" and out["units"]["f0"] == "N"
    assert set(out["methods"]) == {"acceleration", "energy", "global", "stop_depth"}
    g = out["methods"]["global"]
    # 6 noisy drops: the global fit is good to ~1 % here (see test_poncelet_fit for the study)
    assert g["b"] == pytest.approx(B, rel=0.03) and g["f0"] == pytest.approx(F0, rel=0.05)
    assert g["k"] == pytest.approx(K, rel=0.05)
    for f in out["files"]:
        assert (out_dir / f.split("/")[-1]).exists()
    table = pd.read_csv(out_dir / "poncelet_fit.csv")
    assert "b [kg/m]" in table.columns


def test_bad_input_exits_with_code_2(csv_folder, tmp_path):
    # NaN in a CSV
    bad = tmp_path / "bad"
    bad.mkdir()
    for p in sorted(csv_folder.glob("*.csv"))[:3]:
        df = pd.read_csv(p)
        if p.name.startswith("drop_1.0"):
            df.loc[100, "depth"] = np.nan
        df.to_csv(bad / p.name, index=False)
    r = run_main("poncelet", "fit", str(bad), "--mass", "0.2", "--g", "9.81", "--out",
                 str(tmp_path / "o1"))
    assert r.returncode == 2 and "NaN" in r.stderr
    # CSV input without the intruder mass
    r = run_main("poncelet", "fit", str(csv_folder), "--out", str(tmp_path / "o2"))
    assert r.returncode == 2 and "mass" in r.stderr
    # time not increasing
    p = tmp_path / "back.csv"
    df = pd.read_csv(next(csv_folder.glob("*.csv")))
    df.loc[10, "time"] = df.loc[5, "time"]
    df.to_csv(p, index=False)
    r = run_main("poncelet", "fit", str(p), "--mass", "0.2", "--g", "9.81", "--out",
                 str(tmp_path / "o3"))
    assert r.returncode == 2 and "increasing" in r.stderr
    # bad law parameter
    r = run_main("poncelet", "predict", "--mass", "0.2", "--b", "-1", "--v0", "3")
    assert r.returncode == 2 and "b" in r.stderr
