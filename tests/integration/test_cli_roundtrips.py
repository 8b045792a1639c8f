"""Round trips and edges of the command line: `poncelet predict --trajectory` files read by
`poncelet fit` as they are, foreign files in folders skipped with a warning, physically
meaningless values refused naming the flag, and `reproduce` options refused where unused."""

from __future__ import annotations

import json
import subprocess
import sys

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from granimpact.cli import app

M, F0, K, B, G = 0.2, 2.65, 30.0, 0.5, 9.81  # a law that stops every speed below (f0 > m g)


def main(*args):
    return subprocess.run([sys.executable, "-c", "from granimpact.cli import main; main()", *args],
                          capture_output=True, text=True, timeout=120)


def test_predicted_trajectories_fit_back(tmp_path):
    folder = tmp_path / "pred"
    for v0 in (1.0, 2.5, 4.0, 5.5):
        r = CliRunner().invoke(app, ["poncelet", "predict", "--mass", str(M), "--f0", str(F0),
                                     "--k", str(K), "--b", str(B), "--g", str(G), "--v0", str(v0),
                                     "--trajectory", str(folder / f"v{v0}.csv"), "--n", "2001",
                                     "--json"])
        assert r.exit_code == 0, r.output
        assert json.loads(r.stdout)["trajectory"] == str(folder / f"v{v0}.csv")
    (folder / "notes.csv").write_text("comment,value\nlens,50 mm\n")  # a foreign CSV
    with h5py.File(tmp_path / "pred" / "bed.h5", "w") as f:  # a foreign HDF5 file
        f.attrs["format"] = "something else"
    r = CliRunner().invoke(app, ["poncelet", "fit", str(folder), "--mass", str(M), "--g", str(G),
                                 "--n-boot", "10", "--out", str(tmp_path / "fit"), "--json"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert s["n_trajectories"] == 4
    assert set(s["skipped_files"]) == {str(folder / "notes.csv"), str(folder / "bed.h5")}
    # noise-free closed-form trajectories: the global fit returns the law; 1 % covers the
    # Savitzky-Golay derivatives at the ends of each descent
    g = s["methods"]["global"]
    assert g["b"] == pytest.approx(B, rel=0.01) and g["f0"] == pytest.approx(F0, rel=0.01)
    assert g["k"] == pytest.approx(K, rel=0.01)


def test_trajectory_units_must_match(tmp_path):
    csv = tmp_path / "t.csv"
    r = CliRunner().invoke(app, ["poncelet", "predict", "--mass", "1", "--f0", "0.01", "--b", "0.1",
                                 "--g", "0.001", "--units", "DEM", "--v0", "0.5",
                                 "--trajectory", str(csv)])
    assert r.exit_code == 0, r.output
    r = main("poncelet", "fit", str(csv), "--mass", "1", "--g", "0.001", "--units", "SI",
             "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "--units" in r.stderr


BAD = [
    (["poncelet", "predict", "--mass", "0.2", "--f0", "2.65", "--v0", "3", "--g", "-9.81"], "--g"),
    (["poncelet", "predict", "--mass", "inf", "--f0", "2.65", "--v0", "3"], "--mass"),
    (["poncelet", "predict", "--mass", "0.2", "--f0", "nan", "--v0", "3"], "--f0"),
    (["poncelet", "predict", "--mass", "0.2", "--f0", "2.65", "--v0", "-1"], "--v0"),
    (["poncelet", "fit", "x.csv", "--mass", "0.2", "--g", "-1"], "--g"),
    (["impact", "--v0", "nan"], "--v0"),
    (["bed", "--threads", "-1"], "--threads"),
]

#: every bad call through the console entry point `main`, in one interpreter (each call's exit
#: code and stderr), to keep the test fast
MAIN_LOOP = """
import contextlib, io, json, sys
from granimpact.cli import main
out = []
for args in json.loads(sys.argv[1]):
    err, std = io.StringIO(), io.StringIO()
    sys.argv = ["granimpact", *args]
    code = 0
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
        try:
            main()
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
    out.append([code, err.getvalue(), std.getvalue()])
print(json.dumps(out))
"""


def test_meaningless_values_exit_2_naming_the_flag():
    r = subprocess.run([sys.executable, "-c", MAIN_LOOP, json.dumps([a for a, _ in BAD])],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    for (args, flag), (code, err, std) in zip(BAD, json.loads(r.stdout)):
        assert code == 2, (args, err)
        assert flag in err and std == "", (args, err)
        assert "Traceback" not in err
