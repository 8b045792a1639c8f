"""docs/tutorial.ipynb runs from top to bottom (nbclient) in a kernel of this interpreter."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOK = Path(__file__).resolve().parents[2] / "docs" / "tutorial.ipynb"
SRC = str(NOTEBOOK.parents[1] / "src")


@pytest.mark.slow
def test_tutorial_runs(tmp_path, monkeypatch):
    monkeypatch.setenv("PYTHONPATH", SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("NUMBA_NUM_THREADS", os.environ.get("NUMBA_NUM_THREADS", "1"))
    nb = nbformat.read(NOTEBOOK, as_version=4)
    # ipykernel's python3 kernel is the interpreter it is installed in; make sure it is ours
    check = nbformat.v4.new_code_cell(
        "import os, sys\n"
        f"assert os.path.realpath(sys.prefix) == {os.path.realpath(sys.prefix)!r}, sys.prefix")
    nb.cells.insert(0, check)
    client = nbclient.NotebookClient(nb, timeout=600, startup_timeout=120, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()  # raises CellExecutionError on the first failing cell
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code"
                   for o in c.get("outputs", []))
    assert "z_stop" in text and text.rstrip().endswith(".xyz")
