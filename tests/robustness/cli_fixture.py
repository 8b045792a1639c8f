"""The CLI run in-process through its one error handler (a fixture the modules import)."""

from __future__ import annotations

import sys

import pytest


class CliResult:
    def __init__(self, code, out, err):
        self.code, self.out, self.err = code, out, err


@pytest.fixture
def cli(capsys, monkeypatch):
    """``cli(*args)`` runs ``granimpact.cli.main`` with ``args`` and returns its exit code,
    stdout and stderr (the console-script path, so the error handler is the one tested)."""
    from granimpact import cli as cli_mod

    def run(*args):
        monkeypatch.setattr(sys, "argv", ["granimpact", *map(str, args)])
        if hasattr(cli_mod, "STATE"):
            cli_mod.STATE["verbose"] = 0
        code = 0
        try:
            cli_mod.main()
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        cap = capsys.readouterr()
        return CliResult(code, cap.out, cap.err)

    return run
