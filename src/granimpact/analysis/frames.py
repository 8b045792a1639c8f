"""Frames (one per snapshot: time, grain positions, a per-grain scalar, the intruder) and their geometry: polar coordinates about the intruder, smoothing kernels."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from ..kinds import GRAIN
from ..errors import InputError
from .._util.fitting import linear_fit
from .._util.validation import check_choice, check_range
from ._base import Computed, axes, load_run_arg


KERNELS = ("gaussian", "lucy")
NORMALIZATIONS = ("mean", "area", "sum")
ORIGINS = ("intruder", "fixed")
DISTANCES = ("surface", "center")
QUANTITIES = ("force", "pressure", "shear")
FRONT_METHODS = ("threshold", "peak")
BASELINES = ("first", "min", "none")


# ---------------------------------------------------------------------------------------------
# frames
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Frame:
    """One instant: grain positions (N, 2) in d, one scalar per grain, the intruder.

    ``width`` is the periodic box width in x (None: not periodic). Times in tau_c.
    """

    t: float
    pos: np.ndarray
    value: np.ndarray
    intruder_pos: np.ndarray
    intruder_radius: float = 0.0
    width: float | None = None

    def __post_init__(self):
        pos = np.asarray(self.pos, float)
        val = np.asarray(self.value, float)
        ip = np.asarray(self.intruder_pos, float).reshape(-1)
        if pos.ndim != 2 or pos.shape[1] != 2:
            raise InputError(f"pos: must have shape (N, 2), got {pos.shape}")
        if val.shape != (pos.shape[0],):
            raise InputError(f"value: must have shape ({pos.shape[0]},), got {val.shape}")
        if ip.shape != (2,):
            raise InputError(f"intruder_pos: must have 2 components, got {ip.shape}")
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(ip)) and math.isfinite(self.t)):
            raise InputError("frame: positions and time must be finite")
        if not (self.intruder_radius >= 0):
            raise InputError(f"intruder_radius: must be >= 0, got {self.intruder_radius}")
        if self.width is not None and not (self.width > 0):
            raise InputError(f"width: periodic width must be > 0 or None, got {self.width}")
        object.__setattr__(self, "pos", pos)
        object.__setattr__(self, "value", val)
        object.__setattr__(self, "intruder_pos", ip)
        object.__setattr__(self, "t", float(self.t))
        object.__setattr__(self, "intruder_radius", float(self.intruder_radius))


def frames_from_arrays(t, pos, value, intruder_pos, intruder_radius=0.0, width=None) -> list[Frame]:
    """Frames from stacked arrays: t (F,), pos (F, N, 2) or a list of (N_k, 2), value likewise,
    intruder_pos (F, 2); intruder_radius and width scalars."""
    t = np.atleast_1d(np.asarray(t, float))
    ip = np.asarray(intruder_pos, float).reshape(len(t), 2)
    if len(pos) != len(t) or len(value) != len(t):
        raise InputError(f"pos/value: need one entry per time ({len(t)}), got {len(pos)}/{len(value)}")
    w = None if width is None or (np.ndim(width) == 0 and not np.isfinite(float(width))) else float(width)
    return [Frame(t[k], pos[k], value[k], ip[k], float(intruder_radius), w) for k in range(len(t))]


def grain_scalar(snapshot, quantity: str = "force") -> np.ndarray:
    """Per-body scalar of a snapshot: 'force' (sum of contact-force magnitudes, m d/tau_c^2),
    'pressure' |sxx + syy|/2 or 'shear' sqrt((sxx - syy)^2 + 4 sxy^2) (the photoelastic
    principal-stress difference) from the Love-Weber stress (force/length)."""
    check_choice("quantity", quantity, QUANTITIES)
    if quantity == "force":
        return np.asarray(snapshot.load, float)
    s = np.asarray(snapshot.stress, float)
    if quantity == "pressure":
        return np.abs(s[:, 0] + s[:, 1]) / 2.0
    return np.sqrt((s[:, 0] - s[:, 1]) ** 2 + 4.0 * s[:, 2] ** 2)


def frames_from_run(run, quantity: str = "force", indices=None, t_min: float | None = None,
                    t_max: float | None = None) -> list[Frame]:
    """Frames (grains only, kind 0) from a DEM run file or loaded run."""
    check_choice("quantity", quantity, QUANTITIES)
    run = load_run_arg(run)
    times = np.asarray(run.snapshot_times, float)
    idx = range(len(times)) if indices is None else indices
    frames = []
    for k in idx:
        tk = times[k]
        if (t_min is not None and tk < t_min) or (t_max is not None and tk > t_max):
            continue
        s = run.snapshot(k)
        kind = np.asarray(s.kind)
        grains = kind == GRAIN
        ii = int(s.intruder_index)
        frames.append(
            Frame(
                t=float(s.t),
                pos=np.asarray(s.pos, float)[grains],
                value=grain_scalar(s, quantity)[grains],
                intruder_pos=np.asarray(s.pos, float)[ii],
                intruder_radius=float(np.asarray(s.radius, float)[ii]),
                width=float(s.width) if getattr(s, "width", None) else None,
            )
        )
    if not frames:
        raise InputError("run: no snapshots in the requested time range")
    return frames


def read_frames(path: str | Path, quantity: str = "force", t_min=None, t_max=None) -> list[Frame]:
    """Frames from a ``.npz`` (arrays t (F,), pos (F,N,2), value (F,N), intruder_pos (F,2),
    optional intruder_radius and width scalars) or from a DEM run file."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"run: file not found: {path}")
    if p.suffix.lower() == ".npz":
        with np.load(p) as z:
            missing = [k for k in ("t", "pos", "value", "intruder_pos") if k not in z]
            if missing:
                raise InputError(f"run: NPZ {path} lacks arrays {missing}")
            frames = frames_from_arrays(
                z["t"], z["pos"], z["value"], z["intruder_pos"],
                float(z["intruder_radius"]) if "intruder_radius" in z else 0.0,
                float(z["width"]) if "width" in z else None,
            )
        frames = [f for f in frames if (t_min is None or f.t >= t_min) and (t_max is None or f.t <= t_max)]
        if not frames:
            raise InputError("run: no frames in the requested time range")
        return frames
    return frames_from_run(p, quantity, t_min=t_min, t_max=t_max)


# ---------------------------------------------------------------------------------------------
# geometry and kernels
# ---------------------------------------------------------------------------------------------


def relative_polar(pos, origin, radius=0.0, width=None, distance="surface"):
    """(r, theta) of points relative to ``origin``: theta from straight down (-y), in (-pi, pi];
    r from the intruder surface (``distance='surface'``) or centre; minimum image in x."""
    pos = np.asarray(pos, float)
    dx = pos[:, 0] - origin[0]
    dy = pos[:, 1] - origin[1]
    if width is not None:
        dx = dx - width * np.round(dx / width)
    rho = np.hypot(dx, dy)
    theta = np.arctan2(dx, -dy)
    r = rho - radius if distance == "surface" else rho
    return r, theta


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def kernel(s, name: str = "gaussian", width: float = 1.0):
    """Coarse-graining kernel W(s) in distance (1/d), normalised to 1 (see module docstring)."""
    check_choice("kernel", name, KERNELS)
    s = np.asarray(s, float)
    if name == "gaussian":
        return np.exp(-0.5 * (s / width) ** 2) / (math.sqrt(2 * math.pi) * width)
    q = np.abs(s) / width
    return np.where(q < 1, 5.0 / (4.0 * width) * (1 + 3 * q) * (1 - q) ** 3, 0.0)


def kernel_equivalent_width(name: str = "gaussian", width: float = 1.0) -> float:
    """``ell = (int W)^2 / int W^2``: the correlation length of kernel-smoothed white noise."""
    if name == "gaussian":
        return 2.0 * math.sqrt(math.pi) * width
    # Lucy: int W^2 = (25/8)(1/c) int_0^1 (1+3q)^2 (1-q)^6 dq = (25/8)(2/7)/c, so ell = 28c/25
    return 28.0 / 25.0 * width


def _kernel_reach(name, width):
    return 5.0 * width if name == "gaussian" else width


