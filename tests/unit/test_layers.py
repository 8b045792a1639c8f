"""The layer rule: imports inside granimpact point down only, and no private name crosses a
package boundary. Checked on the source (AST), so it also covers imports inside functions."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src" / "granimpact"

#: Layers from the bottom up; a module may import its own layer or a lower one.
#: Within the engine, `io` (files) sits below `dem` so that reading a run file never loads numba.
LAYERS = [
    {"errors", "units", "fileio", "kinds", "_util", "_version"},
    {"config"},
    {"io"},
    {"models"},
    {"dem"},   # the engine builds shaped intruders from the models' shapes
    {"analysis", "interop"},
    {"sweep", "photoelastic"},
    {"studies"},
    {"__init__"},   # the public API: lazy re-exports of everything below
    {"cli"},
]
RANK = {name: k for k, layer in enumerate(LAYERS) for name in layer}
#: pairs inside one layer that must not import each other
FORBIDDEN: set = set()


def _top(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path):
    """(line, imported module, names) for every import of a granimpact module in ``path``."""
    mod = _module_name(path)
    pkg = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] == "granimpact":
                yield node.lineno, target, [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "granimpact":
                    yield node.lineno, a.name, []


def _violations():
    out = []
    for path in sorted(SRC.rglob("*.py")):
        mod = _module_name(path)
        me = _top(mod) if mod != "granimpact" else "__init__"
        for line, target, names in _imports(path):
            other = _top(target) if target != "granimpact" else "__init__"
            where = f"{path.relative_to(SRC.parent)}:{line}"
            if other not in RANK or me not in RANK:
                out.append(f"{where}: {mod} -> {target}: package not in LAYERS")
            elif RANK[other] > RANK[me] or (me, other) in FORBIDDEN:
                out.append(f"{where}: {mod} ({me}) imports upward: {target} ({other})")
            # private names may be shared inside one package, never across packages
            same_pkg = target.rsplit(".", 1)[0] == mod.rsplit(".", 1)[0] or target.startswith(
                mod.rsplit(".", 1)[0] + ".")
            for n in names:
                if n.startswith("_") and not n.startswith("__") and not same_pkg:
                    out.append(f"{where}: {mod} imports the private name {n} of {target}")
    return out


def test_imports_point_down_only():
    assert _violations() == []


def test_the_check_catches_an_upward_import(tmp_path, monkeypatch):
    """The rule is not vacuous: a model importing the CLI, or a private name taken from
    another package, is reported."""
    fake = SRC / "models" / "_layer_probe.py"
    fake.write_text("from ..cli.common import emit\nfrom ..analysis.signals import _x\n")
    try:
        found = _violations()
    finally:
        fake.unlink()
    assert any("_layer_probe" in v and "imports upward" in v for v in found)
    assert any("_layer_probe" in v and "private name _x" in v for v in found)


@pytest.mark.parametrize("module", ["granimpact", "granimpact.io.runfile", "granimpact.analysis",
                                    "granimpact.models.poncelet", "granimpact.config"])
def test_light_modules_do_not_load_numba(module):
    code = (f"import sys, {module}\n"
            "assert 'numba' not in sys.modules, sorted(m for m in sys.modules if 'granimpact' in m)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def test_reading_a_run_file_does_not_load_numba(tmp_path):
    """load_run on a real run file (the stored golden file) without the engine."""
    golden = SRC.parents[1] / "tests" / "data" / "golden_model1.h5"
    code = ("import sys\nfrom granimpact.io.runfile import load_run\n"
            f"run = load_run({str(golden)!r})\nrun.snapshot(0)\n"
            "assert 'numba' not in sys.modules\nprint(run.n_snapshots)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert int(r.stdout) >= 3
