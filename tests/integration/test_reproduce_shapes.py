"""`granimpact reproduce shapes --quick` end to end: outputs, checks in the JSON, and the
physics a small bed already shows (a positive drag, the flat nose dragging more than the
pointed one, on the whole body and on its sides)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pandas as pd
import pytest

pytestmark = pytest.mark.slow


def test_reproduce_shapes_quick(tmp_path):
    exe = os.path.join(os.path.dirname(sys.executable), "granimpact")
    env = dict(os.environ, GRANIMPACT_CACHE=str(tmp_path / "beds"))
    r = subprocess.run([exe, "reproduce", "shapes", "--quick", "--out", str(tmp_path / "s"),
                        "--json"], capture_output=True, text=True, timeout=400, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    js = json.loads(r.stdout)
    for k in ("figure_png", "figure_pdf", "table", "report", "summary_json", "results"):
        assert os.path.getsize(js[k]) > 0, k
    assert open(js["figure_png"], "rb").read(4) == b"\x89PNG"
    assert open(js["figure_pdf"], "rb").read(4) == b"%PDF"
    assert js["runs"] == 11 and js["ok"] == 11 and js["failed"] == 0
    names = {c["name"] for c in js["checks"]}
    assert {"h0_positive", "methods_agree", "line_through_origin", "side_drag_order",
            "flat_stable", "pointed_unstable"} <= names
    report = open(js["report"]).read()
    for c in js["checks"]:
        info = " (informational)" if c["informational"] else ""
        assert (("**PASS**" if c["passed"] else "**FAIL**") + f"{info} `{c['name']}`") in report
    t = pd.read_csv(js["table"], index_col="shape")
    # the drag is positive, and a flat nose of the same width and mass drags more than a
    # slope-2 nose: on the whole body (Poncelet h) and on the sides (1/(1 + s^2) predicts 5x)
    assert t.loc["circle-D6", "h_global"] > 0
    assert t.loc["triangle-s0", "h_global"] > 1.5 * t.loc["triangle-s2", "h_global"]
    assert t.loc["triangle-s0", "h_sides"] > 1.5 * t.loc["triangle-s2", "h_sides"]
    # the model's I[C]: circle 2D/3, triangles W/(1 + s^2)
    assert t.loc["circle-D6", "I"] == pytest.approx(4.0)
    assert t.loc["triangle-s2", "I"] == pytest.approx(6 / 5)
    # a rerun resumes: nothing is run again and the same numbers come out
    r2 = subprocess.run([exe, "reproduce", "shapes", "--quick", "--out", str(tmp_path / "s"),
                         "--json"], capture_output=True, text=True, timeout=200, env=env)
    assert r2.returncode == 0, r2.stderr[-3000:]
    js2 = json.loads(r2.stdout)
    assert js2["B0"] == js["B0"] and js2["run_wall_s"] == js["run_wall_s"]
