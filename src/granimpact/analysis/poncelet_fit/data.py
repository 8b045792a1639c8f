"""Trajectories of one intruder: containers, unit labels and loaders (CSV, run files, arrays)."""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np

from ...errors import InputError
from ...units import unit_labels


MIN_DESCENT_POINTS = 10  #: samples needed on the (trimmed) descending part of a trajectory

#: symbols of the fit tables and plots -> physical quantity (labels from `granimpact.units`)
_SYMBOLS = {"t": "time", "z": "length", "v": "velocity", "a": "acceleration",
            "v2": "velocity_squared", "K": "energy", "f": "force", "h": "drag", "k": "stiffness",
            "m": "mass", "g": "acceleration", "freq": "frequency", "bprime": "inverse_energy",
            "S": "dimensionless", "Q": "energy"}
UNIT_LABELS = {system: unit_labels(system, _SYMBOLS) for system in ("SI", "DEM")}


class Labelled:
    """Mixin of the result classes: ``labels``, the unit labels of their ``units``."""

    @property
    def labels(self) -> dict:
        return UNIT_LABELS[self.units]

    @property
    def law_params(self) -> dict:
        """f0, k, b of the fitted law f = f0 + k z, h = b, with their standard errors."""
        return {"f0": self.f0, "f0_err": self.f0_err, "k": self.k, "k_err": self.k_err,
                "b": self.b, "b_err": self.b_err}


def _units(units: str) -> str:
    u = str(units).upper()
    if u not in UNIT_LABELS:
        raise InputError(f"units: must be 'SI' or 'DEM', got {units!r}")
    return u


# ==============================================================================================
# data containers and loaders
# ==============================================================================================
@dataclass
class Trajectory(Labelled):
    """One measured or simulated trajectory (raw, unsmoothed).

    t : time (s or tau_c), strictly increasing; z : depth (m or d), positive down, 0 at the surface;
    v, a : optional measured velocity dz/dt and acceleration (used, smoothed, instead of numerical
    derivatives when given); mass : intruder mass (kg or grain masses); g : gravity.
    """

    t: np.ndarray
    z: np.ndarray
    mass: float
    g: float
    v: Optional[np.ndarray] = None
    a: Optional[np.ndarray] = None
    units: str = "SI"
    label: str = ""

    def __post_init__(self):
        self.units = _units(self.units)
        name = f"trajectory {self.label!r}" if self.label else "trajectory"
        if not (np.isfinite(self.mass) and self.mass > 0):
            raise InputError(f"{name}: mass must be > 0 (intruder mass), got {self.mass}")
        if not (np.isfinite(self.g) and self.g >= 0):
            raise InputError(f"{name}: g must be finite and >= 0, got {self.g}")
        self.mass = float(self.mass)
        self.g = float(self.g)
        arrays = {"t": self.t, "z": self.z, "v": self.v, "a": self.a}
        n = None
        for key, arr in arrays.items():
            if arr is None:
                continue
            arr = np.asarray(arr, dtype=float)
            if arr.ndim != 1:
                raise InputError(f"{name}: {key} must be a 1-D array, got shape {arr.shape}")
            if n is None:
                n = arr.size
            elif arr.size != n:
                raise InputError(f"{name}: {key} has {arr.size} samples but t has {n}")
            bad = ~np.isfinite(arr)
            if bad.any():
                raise InputError(f"{name}: {key} contains NaN/inf ({int(bad.sum())} samples, first at "
                                 f"index {int(np.argmax(bad))}); remove or interpolate them")
            setattr(self, key, arr)
        if n < MIN_DESCENT_POINTS:
            raise InputError(f"{name}: too few points ({n}); need at least {MIN_DESCENT_POINTS}")
        dt = np.diff(self.t)
        if np.any(dt <= 0):
            i = int(np.argmax(dt <= 0))
            raise InputError(f"{name}: time must be strictly increasing (t[{i + 1}] = "
                             f"{self.t[i + 1]} <= t[{i}] = {self.t[i]})")


def from_arrays(t, z, v=None, a=None, *, mass, g, units="SI", label="") -> Trajectory:
    """A :class:`Trajectory` from arrays (t, z and optionally v, a), checked."""
    return Trajectory(t=t, z=z, v=v, a=a, mass=mass, g=g, units=units, label=label)


class ForeignFile(InputError):
    """A file that holds no trajectory (no time or depth column, not a run file): skipped with
    a warning when a folder search found it, an error when it was named."""


_DEFAULT_COLUMNS = {"t": ("t", "time"), "z": ("z", "depth"), "v": ("v", "vz"), "a": ("a", "az")}


def load_csv(path: str | Path, *, mass, g, units="SI", columns: Optional[dict] = None, t_scale=1.0,
             z_scale=1.0, z_offset=0.0, use_measured=True, label=None) -> Trajectory:
    """Load one trajectory from a CSV file with a header row.

    ``columns`` maps the roles t, z, v, a to column names (defaults: t|time, z|depth, v|vz, a|az;
    v and a are optional). Values are converted as t = t_scale * t_col,
    z = z_scale * z_col - z_offset (z_scale = 1e-3 for mm, -1 for heights measured upward),
    v scaled by z_scale/t_scale and a by z_scale/t_scale^2. mass and g are not in the file.
    """
    import pandas as pd

    path = Path(path)
    if mass is None or g is None:
        raise InputError(f"{path}: mass and g are required for CSV input (intruder mass in kg, or "
                         "grain masses m for DEM units; g in m/s^2 or d/tau_c^2)")
    try:
        df = pd.read_csv(path, comment=None)
    except Exception as exc:  # unreadable / empty file
        raise InputError(f"{path}: cannot read CSV ({exc})") from None
    cols = {}
    given = dict(columns or {})
    # a header "z [m]" (as `poncelet predict --trajectory` writes) names column z in unit m
    bare = {}
    for c in df.columns:
        m = re.fullmatch(r"\s*(.*?)\s*\[(.*)\]\s*", str(c))
        bare[m.group(1) if m else str(c)] = (c, m.group(2).strip() if m else None)
    for role in ("t", "z", "v", "a"):
        if role in given:
            if given[role] in df.columns:
                cols[role] = given[role]
            elif given[role] in bare:
                cols[role] = bare[given[role]][0]
            else:
                raise InputError(f"{path}: column {given[role]!r} (for {role}) not found; "
                                 f"columns are {list(df.columns)}")
        else:
            for cand in _DEFAULT_COLUMNS[role]:
                if cand in df.columns:
                    cols[role] = cand
                    break
                if cand in bare:
                    cols[role] = bare[cand][0]
                    break
    for role, name in cols.items():
        unit = next((u for b, (c, u) in bare.items() if c == name and u is not None), None)
        if unit is not None and (units or "SI") in UNIT_LABELS and \
                unit != UNIT_LABELS[units or "SI"][role] and (t_scale, z_scale) == (1.0, 1.0):
            raise InputError(f"--units: {path} column {name!r} is in {unit}, not in the "
                             f"{units or 'SI'} unit {UNIT_LABELS[units or 'SI'][role]}; "
                             "give the matching --units (or --t-scale/--z-scale)")

    for role in ("t", "z"):
        if role not in cols:
            raise ForeignFile(f"{path}: no column for {role}; give --columns {role}=NAME "
                             f"(columns are {list(df.columns)})")
    if not use_measured:
        cols.pop("v", None)
        cols.pop("a", None)
    data = {}
    for role, name in cols.items():
        try:
            data[role] = pd.to_numeric(df[name], errors="raise").to_numpy(dtype=float)
        except Exception:
            raise InputError(f"{path}: column {name!r} is not numeric") from None
    t = t_scale * data["t"]
    z = z_scale * data["z"] - z_offset
    v = data["v"] * z_scale / t_scale if "v" in data else None
    a = data["a"] * z_scale / t_scale**2 if "a" in data else None
    return Trajectory(t=t, z=z, v=v, a=a, mass=mass, g=g, units=units,
                      label=label or path.stem)


def load_runfile(path: str | Path, use_measured=True) -> Trajectory:
    """Load a DEM run file (NAME.h5) through ``granimpact.io.runfile.load_run`` (DEM units)."""
    try:
        from ...io.runfile import load_run
    except ImportError as exc:
        raise InputError(f"{path}: DEM run files need granimpact.io.runfile ({exc})") from None
    try:
        run = load_run(path)
    except InputError as exc:  # not a run file, or unreadable: no trajectory in it
        raise ForeignFile(str(exc)) from None
    except Exception as exc:
        raise ForeignFile(f"{path}: cannot read run file ({exc})") from None
    s = run.series
    for col in ("t", "z"):
        if col not in s.columns:
            raise InputError(f"{path}: run series has no column {col!r}")
    v = s["vz"].to_numpy(float) if (use_measured and "vz" in s.columns) else None
    a = s["az"].to_numpy(float) if (use_measured and "az" in s.columns) else None
    return Trajectory(t=s["t"].to_numpy(float), z=s["z"].to_numpy(float), v=v, a=a,
                      mass=float(run.intruder_mass), g=float(run.g), units="DEM",
                      label=Path(path).stem)


def _is_run_file(path: Path) -> bool:
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return f.attrs.get("format") == "granimpact-run"
    except OSError:  # unreadable (e.g. half-written): the loader decides, and says why
        return True


def load_trajectories(paths, *, mass=None, g=None, units=None, columns=None, t_scale=1.0,
                      z_scale=1.0, z_offset=0.0, use_measured=True) -> "TrajectorySet":
    """Load run files (.h5), CSV files, or folders of them (a sweep folder) into a set.

    A folder is searched recursively: its ``*.h5`` run files are used (``*.checkpoint.h5`` left by
    unfinished runs are skipped), and a ``NAME.csv`` beside a ``NAME.h5`` is skipped (same data);
    CSV files are used only when the folder has no run file.
    CSV files need ``mass`` and ``g``; run files carry their own (DEM units).
    """
    if isinstance(paths, (str, Path)):
        paths = [paths]
    files: list[Path] = []
    labels: dict = {}
    in_folder: set = set()  # found by searching a folder: skipped with a warning if unusable
    foreign: dict = {}
    for p in map(Path, paths):
        if p.is_dir():  # checkpoints of unfinished or blown-up runs are not run files
            h5 = []
            for f in sorted(f for f in p.rglob("*.h5") if not f.name.endswith(".checkpoint.h5")):
                if _is_run_file(f):
                    h5.append(f)
                else:  # a bed file, an export, anything else: not a trajectory
                    foreign[str(f)] = "not a granimpact run file"
            found = h5 if h5 else sorted(p.rglob("*.csv"))
            files.extend(found)
            in_folder.update(found)
            labels.update({f: str(f.relative_to(p).with_suffix("")) for f in found})
        elif p.exists():
            files.append(p)
        else:
            raise InputError(f"{p}: no such file or folder")
    if not files:
        extra = f" ({len(foreign)} foreign .h5 files skipped)" if foreign else ""
        raise InputError(f"paths: no .h5 run files or .csv files found in "
                         f"{list(map(str, paths))}{extra}")
    h5_stems = {f.with_suffix("") for f in files if f.suffix.lower() == ".h5"}
    trajs = []
    skipped: dict = dict(foreign)
    for f, why in foreign.items():
        warnings.warn(f"skipped {f}: {why}", stacklevel=2)
    for f in files:
        suf = f.suffix.lower()
        try:
            if suf == ".h5":
                trajs.append(load_runfile(f, use_measured=use_measured))
            elif suf == ".csv":
                if f.with_suffix("") in h5_stems:
                    continue
                trajs.append(load_csv(f, mass=mass, g=g, units=units or "SI", columns=columns,
                                      t_scale=t_scale, z_scale=z_scale, z_offset=z_offset,
                                      use_measured=use_measured))
            else:
                raise ForeignFile(f"{f}: unsupported file type {f.suffix!r} (use .h5 run files or .csv)")
        except ForeignFile as exc:  # not a trajectory at all; a broken trajectory is an error
            if f not in in_folder:
                raise
            skipped[str(f)] = str(exc)
            warnings.warn(f"skipped {f}: {exc}", stacklevel=2)
            continue
        trajs[-1].label = labels.get(f, trajs[-1].label)
    if not trajs and skipped:
        raise InputError(f"paths: none of the files found could be used ({len(skipped)} skipped: "
                         + "; ".join(skipped.values()) + ")")
    return TrajectorySet(trajs, skipped=skipped)


@dataclass
class TrajectorySet:
    """Trajectories of one intruder: same mass, same g, same unit system (checked)."""

    trajectories: list
    skipped: dict = field(default_factory=dict)  #: files of a folder that were left out: why

    def __post_init__(self):
        self.trajectories = list(self.trajectories)
        if not self.trajectories:
            raise InputError("trajectories: the set is empty")
        seen = set()
        for i, tr in enumerate(self.trajectories):
            if not isinstance(tr, Trajectory):
                raise InputError(f"trajectories[{i}]: expected a Trajectory, got {type(tr).__name__}")
            if not tr.label:
                tr.label = f"traj{i}"
            if tr.label in seen:  # labels name rows of the tables: keep them unique
                tr.label = f"{tr.label}#{i}"
            seen.add(tr.label)
        ref = self.trajectories[0]
        for tr in self.trajectories[1:]:
            if not math.isclose(tr.mass, ref.mass, rel_tol=1e-9):
                raise InputError(f"mass: mixed intruder masses in one set ({ref.label}: {ref.mass}, "
                                 f"{tr.label}: {tr.mass}); fit each intruder separately")
            if not math.isclose(tr.g, ref.g, rel_tol=1e-9):
                raise InputError(f"g: mixed gravity values in one set ({ref.g} vs {tr.g})")
            if tr.units != ref.units:
                raise InputError(f"units: mixed unit systems in one set ({ref.units} vs {tr.units})")

    def __len__(self):
        return len(self.trajectories)

    def __iter__(self):
        return iter(self.trajectories)

    def __getitem__(self, i):
        return self.trajectories[i]

    @property
    def mass(self):
        return self.trajectories[0].mass

    @property
    def g(self):
        return self.trajectories[0].g

    @property
    def units(self):
        return self.trajectories[0].units


