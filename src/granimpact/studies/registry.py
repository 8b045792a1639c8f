"""The one study registry: every study of the paper is found by name and run the same way.

A study is an object with ``name``, ``title`` and ``run(out, *, quick, repeats, vary, scheduler,
workers, threads, cache_dir, progress) -> dict`` (the summary, with ``checks``, ``all_passed``
and ``failed``). Its trend checks are `Check` objects, written to its report as PASS or FAIL
with the numbers behind them. Every study runs its impacts through `granimpact.sweep.run_sweep`,
so resuming, Dask schedulers, workers and threads work the same for all of them; an option a
study cannot use is refused with InputError (exit 2), never ignored.
"""

from __future__ import annotations

from pathlib import Path

from dataclasses import dataclass
from typing import Protocol

from ..errors import InputError


@dataclass
class Check:
    """One trend check: its statement, result and the numbers behind it."""

    name: str
    statement: str
    passed: bool
    detail: str
    informational: bool = False

    def as_dict(self) -> dict:
        return {"name": self.name, "statement": self.statement, "passed": bool(self.passed),
                "detail": self.detail, "informational": self.informational}

    def markdown(self) -> str:
        """One report line: PASS/FAIL, name, statement and the numbers."""
        info = " (informational)" if self.informational else ""
        return f"- **{'PASS' if self.passed else 'FAIL'}**{info} `{self.name}`: {self.statement}. {self.detail}"


class Runnable(Protocol):
    name: str
    title: str

    def run(self, out: str | Path | None = None, *, quick: bool = False, repeats: int | None = None,
            vary: str | None = None, scheduler: str | None = None, workers: int | None = None,
            threads: int | None = None, cache_dir: str | Path | None = None, progress=None) -> dict: ...


STUDIES: dict[str, Runnable] = {}


def register(study):
    """Add a study to the registry (`granimpact reproduce NAME` finds it by name)."""
    STUDIES[study.name] = study
    return study


def get_study(name: str) -> Runnable:
    _load_all()
    if name not in STUDIES:
        raise InputError(f"unknown study {name!r}; known: {', '.join(STUDIES)}")
    return STUDIES[name]


def reproduce(name: str, out: str | Path | None = None, **options) -> dict:
    """Run (or resume) the study ``name`` and write its figures, tables and report; returns
    its summary. ``options``: quick, repeats, vary, scheduler, workers, threads, cache_dir,
    progress (see each study's ``run``)."""
    return get_study(name).run(out, **options)


def _load_all() -> None:
    from . import impacts, photoelastic, propagation, shapes  # noqa: F401  (each registers its studies)
