"""Input checks shared by every layer: each raises InputError naming the field and the allowed
range."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ..errors import InputError


def as_1d(name: str, x, min_len: int = 1) -> np.ndarray:
    """``x`` as a finite 1-D float array of at least ``min_len`` values."""
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name}: must be a 1-D array of numbers") from None
    if arr.ndim != 1:
        raise InputError(f"{name}: must be 1-D, got shape {arr.shape}")
    if arr.size < min_len:
        raise InputError(f"{name}: needs at least {min_len} values, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: contains NaN or infinite values")
    return arr


def check_range(name: str, value, lo: float | None = None, hi: float | None = None,
                lo_open: bool = False, hi_open: bool = False) -> float:
    """``value`` as a finite float inside [lo, hi] (open ends with ``lo_open``/``hi_open``)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: must be a number, got {value!r}") from None
    ok = math.isfinite(v)
    if lo is not None:
        ok = ok and (v > lo if lo_open else v >= lo)
    if hi is not None:
        ok = ok and (v < hi if hi_open else v <= hi)
    if not ok:
        lb, rb = ("(" if lo_open else "["), (")" if hi_open else "]")
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        raise InputError(f"{name}: must be in {lb}{lo_s}, {hi_s}{rb}, got {value!r}")
    return v


def check_choice(name: str, value, choices):
    """``value`` if it is one of ``choices``."""
    if value not in choices:
        raise InputError(f"{name}: must be one of {list(choices)}, got {value!r}")
    return value


def check_positive(name: str, value, allow_zero: bool = False):
    """``value`` (a number or an array) finite and > 0 (>= 0 with ``allow_zero``); returns a
    float for a scalar, else a float array."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name}: must be a number, got {value!r}") from None
    ok = np.all(arr >= 0) if allow_zero else np.all(arr > 0)
    if not (np.all(np.isfinite(arr)) and ok):
        raise InputError(f"{name}: must be finite and {'>= 0' if allow_zero else '> 0'}, "
                         f"got {value}")
    return arr if arr.ndim else float(arr)


def writable_dir(path, flag: str) -> Path:
    """``path`` as a folder that exists (made if missing) and can be written, else an
    InputError naming ``flag``; checked before any work starts."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".write-probe-{os.getpid()}"
        probe.touch()
        probe.unlink()
    except OSError as exc:
        raise InputError(f"{flag} {path}: not a writable folder ({exc.strerror or exc})") from None
    return path
