"""Logging set-up of the command line (`-v`/`-q`) and the notice shown while numba compiles.

Library code logs to ``logging.getLogger("granimpact....")`` and never configures handlers;
the CLI calls `configure` once: INFO to stderr by default, DEBUG with ``-v``, warnings and
errors only with ``-q``.
"""

from __future__ import annotations

import contextlib
import logging
import sys
import threading

LOGGER = "granimpact"


def configure(verbosity: int = 0, quiet: bool = False) -> int:
    """Send granimpact's log records to stderr at INFO (``verbosity`` 0), DEBUG (>= 1) or
    WARNING (``quiet``); returns the level."""
    level = logging.WARNING if quiet else (logging.DEBUG if verbosity > 0 else logging.INFO)
    log = logging.getLogger(LOGGER)
    for h in list(log.handlers):
        if getattr(h, "_granimpact", False):
            log.removeHandler(h)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(message)s" if verbosity == 0 else
                                           "%(levelname)s %(name)s: %(message)s"))
    handler._granimpact = True
    log.addHandler(handler)
    log.setLevel(level)
    return level


_done: set = set()
_told = threading.Event()


def _tell() -> None:
    if not _told.is_set():
        _told.set()
        logging.getLogger(LOGGER + ".dem").info(
            "compiling the numba kernels (first run on this machine; one to two minutes, cached "
            "for the next runs)...")


def compiled(stage: str) -> bool:
    """Whether the kernels of ``stage`` have run once in this process."""
    return stage in _done


@contextlib.contextmanager
def compile_notice(stage: str, delay: float = 1.0):
    """Around the first call of a group of numba kernels (``stage``) in this process: if it
    has not returned after ``delay`` seconds (numba is compiling: a cold cache), log one line
    saying so (once per process)."""
    if stage in _done:
        yield
        return
    timer = threading.Timer(delay, _tell)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
        _done.add(stage)
