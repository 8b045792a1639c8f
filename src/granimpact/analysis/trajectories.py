"""Sets of impact trajectories: loading, smoothing, and fits of the Poncelet law.

The Poncelet law (docs/theory.md §1.2) is m a = m g - f(z) - h(z) v^2 on the way down, with z the
depth (positive down, z = 0 at first contact) and v = dz/dt > 0. This module measures f(z) and h(z)
from a set of trajectories of the same intruder (same mass) at different impact speeds:

* :func:`fit_acceleration` - in each depth bin, a against v^2 across trajectories (slope -h/m,
  intercept g - f/m), the paper's figure "a versus v^2";
* :func:`fit_energy` - at each depth, K(z) = S(z) K0 + Q(z) across trajectories; then
  h = -(m/2) d ln S/dz and f = m g - dQ/dz - (2h/m) Q (velocities only);
* :func:`fit_global` - one least-squares fit of (f0, k, b) of f = f0 + k z, h = b to the v(z) of all
  trajectories at once (closed-form K(z), one nuisance speed per trajectory);
* :func:`fit_stop_depth` - z_stop = a ln(b' K0 + 1) + c, with h_eff = m/(2a), f0_eff = m g + 1/(a b').

Only the descending part of each trajectory is used: from the impact (first sample with smoothed
z >= 0) up to the first zero of the smoothed v, minus ``trim`` at both ends (filter edge effects
at the impact kink and at the stop). DEM overshoot and rebound (z falling after z_max) is never used.

Units: "SI" (s, m, kg, N) or "DEM" (tau_c, d, grain mass m); every table and plot states them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np

from ..errors import InputError

MIN_DESCENT_POINTS = 10  #: samples needed on the (trimmed) descending part of a trajectory

UNIT_LABELS = {
    "SI": dict(t="s", z="m", v="m/s", a="m/s^2", v2="m^2/s^2", K="J", f="N", h="kg/m", k="N/m",
               m="kg", g="m/s^2", freq="Hz", bprime="1/J", S="1", Q="J"),
    "DEM": dict(t="tau_c", z="d", v="d/tau_c", a="d/tau_c^2", v2="d^2/tau_c^2",
                K="m d^2/tau_c^2", f="m d/tau_c^2", h="m/d", k="m/tau_c^2", m="m",
                g="d/tau_c^2", freq="1/tau_c", bprime="tau_c^2/(m d^2)", S="1",
                Q="m d^2/tau_c^2"),
}


def _units(units: str) -> str:
    u = str(units).upper()
    if u not in UNIT_LABELS:
        raise InputError(f"units: must be 'SI' or 'DEM', got {units!r}")
    return u


# ==============================================================================================
# data containers and loaders
# ==============================================================================================
@dataclass
class Trajectory:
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

    @property
    def labels(self):
        return UNIT_LABELS[self.units]


def from_arrays(t, z, v=None, a=None, *, mass, g, units="SI", label="") -> Trajectory:
    """A :class:`Trajectory` from arrays (t, z and optionally v, a), checked."""
    return Trajectory(t=t, z=z, v=v, a=a, mass=mass, g=g, units=units, label=label)


_DEFAULT_COLUMNS = {"t": ("t", "time"), "z": ("z", "depth"), "v": ("v", "vz"), "a": ("a", "az")}


def load_csv(path, *, mass, g, units="SI", columns: Optional[dict] = None, t_scale=1.0,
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
    for role in ("t", "z", "v", "a"):
        if role in given:
            if given[role] not in df.columns:
                raise InputError(f"{path}: column {given[role]!r} (for {role}) not found; "
                                 f"columns are {list(df.columns)}")
            cols[role] = given[role]
        else:
            for cand in _DEFAULT_COLUMNS[role]:
                if cand in df.columns:
                    cols[role] = cand
                    break
    for role in ("t", "z"):
        if role not in cols:
            raise InputError(f"{path}: no column for {role}; give --columns {role}=NAME "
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


def load_runfile(path, use_measured=True) -> Trajectory:
    """Load a DEM run file (NAME.h5) through ``granimpact.dem.runfile.load_run`` (DEM units)."""
    try:
        from ..dem.runfile import load_run
    except ImportError as exc:
        raise InputError(f"{path}: DEM run files need granimpact.dem.runfile ({exc})") from None
    try:
        run = load_run(path)
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"{path}: cannot read run file ({exc})") from None
    s = run.series
    for col in ("t", "z"):
        if col not in s.columns:
            raise InputError(f"{path}: run series has no column {col!r}")
    v = s["vz"].to_numpy(float) if (use_measured and "vz" in s.columns) else None
    a = s["az"].to_numpy(float) if (use_measured and "az" in s.columns) else None
    return Trajectory(t=s["t"].to_numpy(float), z=s["z"].to_numpy(float), v=v, a=a,
                      mass=float(run.intruder_mass), g=float(run.g), units="DEM",
                      label=Path(path).stem)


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
    for p in map(Path, paths):
        if p.is_dir():  # checkpoints of unfinished or blown-up runs are not run files
            h5 = sorted(f for f in p.rglob("*.h5") if not f.name.endswith(".checkpoint.h5"))
            found = h5 if h5 else sorted(p.rglob("*.csv"))
            files.extend(found)
            labels.update({f: str(f.relative_to(p).with_suffix("")) for f in found})
        elif p.exists():
            files.append(p)
        else:
            raise InputError(f"{p}: no such file or folder")
    if not files:
        raise InputError(f"paths: no .h5 run files or .csv files found in {list(map(str, paths))}")
    h5_stems = {f.with_suffix("") for f in files if f.suffix.lower() == ".h5"}
    trajs = []
    for f in files:
        suf = f.suffix.lower()
        if suf == ".h5":
            trajs.append(load_runfile(f, use_measured=use_measured))
        elif suf == ".csv":
            if f.with_suffix("") in h5_stems:
                continue
            trajs.append(load_csv(f, mass=mass, g=g, units=units or "SI", columns=columns,
                                  t_scale=t_scale, z_scale=z_scale, z_offset=z_offset,
                                  use_measured=use_measured))
        else:
            raise InputError(f"{f}: unsupported file type {f.suffix!r} (use .h5 run files or .csv)")
        trajs[-1].label = labels.get(f, trajs[-1].label)
    return TrajectorySet(trajs)


@dataclass
class TrajectorySet:
    """Trajectories of one intruder: same mass, same g, same unit system (checked)."""

    trajectories: list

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


# ==============================================================================================
# smoothing and the descending part
# ==============================================================================================
@dataclass
class Smoothing:
    """How derivatives are taken (documented in docs/poncelet.md).

    method : "savgol" - Savitzky-Golay polynomial of order ``polyorder`` over ``window`` (time
             units; default 1/12 of the impact duration) giving z, v, a directly;
             "lowpass" - zero-phase Butterworth (order ``order``, forward-backward) with ``cutoff``
             (1/time units; default 133 Hz in SI as in the paper), then central differences;
             "none" - central differences of the raw data.
    use_measured : smooth and use measured v / a columns when present instead of differentiating z.
    trim : time dropped after the impact and before the stop (default 0: the in-bed part is
           smoothed on its own, see :func:`descent`).
    """

    method: str = "savgol"
    window: Optional[float] = None
    polyorder: int = 3
    cutoff: Optional[float] = None
    order: int = 4
    use_measured: bool = True
    trim: Optional[float] = None

    def __post_init__(self):
        if self.method not in ("savgol", "lowpass", "none"):
            raise InputError(f"smoothing: method must be savgol, lowpass or none, got {self.method!r}")
        if self.window is not None and not self.window > 0:
            raise InputError(f"window: must be > 0 (time units), got {self.window}")
        if self.cutoff is not None and not self.cutoff > 0:
            raise InputError(f"cutoff: must be > 0 (1/time units), got {self.cutoff}")
        if not 2 <= int(self.polyorder) <= 6:
            raise InputError(f"polyorder: must be in [2, 6], got {self.polyorder}")
        if not 1 <= int(self.order) <= 10:
            raise InputError(f"order: must be in [1, 10], got {self.order}")
        if self.trim is not None and self.trim < 0:
            raise InputError(f"trim: must be >= 0 (time units), got {self.trim}")


@dataclass
class Descent:
    """The smoothed descending part of one trajectory, time measured from the impact.

    t, z, v, a : samples between impact + trim and stop - trim; v0 / K0 : impact speed and energy;
    z_stop, t_stop : depth and time of the first zero of v (NaN if the record ends first);
    z_range : depths covered by (t, z); starts_above : the record starts before the impact.
    """

    label: str
    t: np.ndarray
    z: np.ndarray
    v: np.ndarray
    a: np.ndarray
    v0: float
    K0: float
    z_stop: float
    t_stop: float
    stopped: bool
    starts_above: bool
    v0_source: str
    details: dict = field(default_factory=dict)


@dataclass
class PreparedSet:
    """The descents of a trajectory set, with the smoothing used."""

    descents: list
    mass: float
    g: float
    units: str
    smoothing: dict

    @property
    def labels(self):
        return UNIT_LABELS[self.units]

    def __len__(self):
        return len(self.descents)


def _uniform(tr: Trajectory):
    """Return (t, z, v, a, dt, resampled) on a uniform time grid (linear resampling if needed)."""
    t = tr.t
    dt_all = np.diff(t)
    dt = float(np.median(dt_all))
    if np.max(np.abs(dt_all - dt)) <= 1e-3 * dt:
        return t, tr.z, tr.v, tr.a, dt, False
    tu = t[0] + dt * np.arange(int(math.floor((t[-1] - t[0]) / dt)) + 1)
    res = [np.interp(tu, t, x) if x is not None else None for x in (tr.z, tr.v, tr.a)]
    return tu, res[0], res[1], res[2], dt, True


def _auto_window(t, z):
    """1/8 of the time from the (raw) impact to the (raw) deepest point."""
    after = np.nonzero(z >= 0)[0]
    i0 = int(after[0]) if after.size else 0
    i1 = i0 + int(np.argmax(z[i0:]))
    return max((t[i1] - t[i0]) / 8.0, 0.0)


def _filter_params(tr: Trajectory, t, z, dt, sm: Smoothing) -> dict:
    """Resolve the automatic window / cutoff of ``sm`` for one trajectory."""
    if sm.method == "savgol":
        window = sm.window if sm.window is not None else _auto_window(t, z)
        wl = max(int(round(window / dt)) | 1, (int(sm.polyorder) + 2) | 1)
        return {"method": "savgol", "window_samples": wl, "window": wl * dt, "width": wl * dt,
                "polyorder": int(sm.polyorder)}
    if sm.method == "lowpass":
        cutoff = sm.cutoff
        if cutoff is None:
            cutoff = 133.0 if tr.units == "SI" else 1.25 / max(_auto_window(t, z), 4 * dt)
        if not cutoff < 0.5 / dt:
            raise InputError(f"cutoff: must be below the Nyquist frequency {0.5 / dt:g} "
                             f"{UNIT_LABELS[tr.units]['freq']}, got {cutoff:g}")
        return {"method": "lowpass", "cutoff": float(cutoff), "order": int(sm.order),
                "width": 1.0 / cutoff}
    return {"method": "none", "width": 0.0}


def _poly_pad(x, n_fit, n_pad):
    """Extend x at both ends by n_pad samples of a quadratic fitted to the n_fit end samples."""
    n_fit = min(max(n_fit, 3), x.size)
    u = np.arange(n_fit, dtype=float)
    head = np.polyval(np.polyfit(u, x[:n_fit], 2), np.arange(-n_pad, 0, dtype=float))
    tail = np.polyval(np.polyfit(u, x[-n_fit:], 2), n_fit - 1 + np.arange(1, n_pad + 1.0))
    return np.concatenate([head, x, tail])


def _filter(z, v, a, dt, prm: dict, label: str):
    """Smoothed (z, v, a) of uniformly sampled arrays (v, a: measured or None)."""
    from scipy import signal

    n = z.size
    if prm["method"] == "savgol":
        wl, po = prm["window_samples"], prm["polyorder"]
        if wl > n:
            raise InputError(f"trajectory {label!r}: too few points ({n}) for the Savitzky-Golay "
                             f"window of {wl} samples; use a shorter --window")

        def f(x, d=0):
            return signal.savgol_filter(x, wl, po, deriv=d, delta=dt, mode="interp")

        return f(z), (f(v) if v is not None else f(z, 1)), \
            (f(a) if a is not None else (f(v, 1) if v is not None else f(z, 2)))
    if prm["method"] == "lowpass":
        sos = signal.butter(prm["order"], prm["cutoff"], fs=1.0 / dt, output="sos")
        per = max(int(round(1.0 / (prm["cutoff"] * dt))), 3)  # samples per cutoff period
        n_pad = 3 * per

        def f(x):  # quadratic padding instead of odd reflection: keeps derivatives at the ends
            y = signal.sosfiltfilt(sos, _poly_pad(x, per, n_pad), padtype=None)
            return y[n_pad:-n_pad]

        zs = f(z)
        vs = f(v) if v is not None else np.gradient(zs, dt)
        as_ = f(a) if a is not None else np.gradient(vs, dt)
        return zs, vs, as_
    vs = v if v is not None else np.gradient(z, dt)
    return z, vs, (a if a is not None else np.gradient(vs, dt))


def smooth(tr: Trajectory, smoothing: Optional[Smoothing] = None):
    """Smoothed (t, z, v, a, info) of a whole record on a uniform grid (see :class:`Smoothing`)."""
    sm = smoothing or Smoothing()
    t, z, v_meas, a_meas, dt, resampled = _uniform(tr)
    prm = _filter_params(tr, t, z, dt, sm)
    v_in = v_meas if sm.use_measured else None
    a_in = a_meas if sm.use_measured else None
    zs, vs, as_ = _filter(z, v_in, a_in, dt, prm, tr.label)
    info = dict(prm, dt=dt, resampled=resampled, used_measured_v=v_in is not None,
                used_measured_a=a_in is not None)
    return t, zs, vs, as_, info


def _free_fall_speed(t, z, t0, g):
    """Speed at t0 from a free-fall fit z = z0 + v0 (t - t0) + g (t - t0)^2 / 2 of raw samples."""
    tau = t - t0
    A = np.vstack([np.ones_like(tau), tau]).T
    coef, *_ = np.linalg.lstsq(A, z - 0.5 * g * tau**2, rcond=None)
    return float(coef[1])


def descent(tr: Trajectory, smoothing: Optional[Smoothing] = None) -> Descent:
    """Smooth a trajectory and cut its descending part (impact .. first zero of v).

    Two passes: the whole record is smoothed to locate the impact (smoothed z crosses 0, linear
    interpolation) and the first zero of v after it (z_stop, t_stop); then the in-bed samples
    alone are smoothed again (Savitzky-Golay "interp" edges; low-pass with quadratic end padding),
    so that the kinks of v at the impact and at the stop do not leak into the fitted samples.
    The impact speed comes from a free-fall fit (z = z0 + v0 t + g t^2/2) of all raw samples before
    the impact when there are >= 5 of them, else from the measured v at the impact (DEM vz), else
    from the smoothed v.
    """
    sm = smoothing or Smoothing()
    name = f"trajectory {tr.label!r}"
    t, z_raw, v_raw, a_raw, dt, resampled = _uniform(tr)
    prm = _filter_params(tr, t, z_raw, dt, sm)
    v_in = v_raw if sm.use_measured else None
    a_in = a_raw if sm.use_measured else None
    zs, vs, _ = _filter(z_raw, v_in, a_in, dt, prm, tr.label)
    inside = np.nonzero(zs >= 0)[0]
    if inside.size == 0:
        raise InputError(f"{name}: never reaches the surface (z >= 0); is z positive downward?")
    i0 = int(inside[0])
    starts_above = i0 > 0
    if starts_above:
        frac = -zs[i0 - 1] / (zs[i0] - zs[i0 - 1])
        t0 = t[i0 - 1] + frac * (t[i0] - t[i0 - 1])
    else:
        t0 = t[0]
    stop_idx = np.nonzero(vs[i0 + 1:] <= 0)[0]
    stopped = stop_idx.size > 0
    if stopped:
        i1 = i0 + 1 + int(stop_idx[0])  # first sample with v <= 0
        frac = vs[i1 - 1] / (vs[i1 - 1] - vs[i1])
        t_end = t[i1 - 1] + frac * (t[i1] - t[i1 - 1])
        z_stop = float(zs[i1 - 1] + frac * (zs[i1] - zs[i1 - 1]))
    else:
        i1 = t.size
        t_end = t[-1]
        z_stop = float("nan")
    n_pre = int(np.sum(tr.t < t0))
    if starts_above and n_pre >= 5:
        v0 = _free_fall_speed(tr.t[:n_pre], tr.z[:n_pre], t0, tr.g)
        v0_source = "free-fall fit before impact"
    elif v_in is not None:  # e.g. DEM vz: the measured speed at the impact, unsmoothed
        v0 = float(np.interp(t0, t, v_raw))
        v0_source = "measured v at impact"
    else:
        v0 = float(np.interp(t0, t, vs))
        v0_source = "smoothed v at impact" if starts_above else "smoothed v at the first sample"
    if i1 - i0 < MIN_DESCENT_POINTS:
        raise InputError(f"{name}: too few points on the descending part ({i1 - i0}; need >= "
                         f"{MIN_DESCENT_POINTS}); use a finer sampling or drop this trajectory")
    for _ in range(4):  # re-smooth the in-bed part; move its end to the first zero of v
        seg = slice(i0, i1)
        z2, v2, a2 = _filter(z_raw[seg], None if v_in is None else v_in[seg],
                             None if a_in is None else a_in[seg], dt, prm, tr.label)
        nonpos = np.nonzero(v2[1:] <= 0)[0]
        if not stopped or nonpos.size == 0 or i0 + 1 + nonpos[0] >= i1 - 1 \
                or nonpos[0] + 2 < MIN_DESCENT_POINTS:
            break
        j = 1 + int(nonpos[0])
        i1 = i0 + j + 1
        frac = v2[j - 1] / (v2[j - 1] - v2[j])
        t_end = t[i0 + j - 1] + frac * dt
        z_stop = float(z2[j - 1] + frac * (z2[j] - z2[j - 1]))
    t2 = t[seg]
    trim = sm.trim if sm.trim is not None else 0.0
    keep = (v2 > 0) & (t2 >= t0 + trim) & (t2 <= t_end - (trim if stopped else 0.0))
    first_nonpos = np.nonzero(v2 <= 0)[0]
    if first_nonpos.size:  # never use anything after the first zero of v
        keep[first_nonpos[0]:] = False
    n = int(keep.sum())
    if n < MIN_DESCENT_POINTS:
        raise InputError(f"{name}: too few points on the descending part ({n} after trimming "
                         f"{trim:g} at each end; need >= {MIN_DESCENT_POINTS}); use a finer "
                         "sampling, a shorter --window/--trim, or drop this trajectory")
    info = dict(prm, dt=dt, resampled=resampled, used_measured_v=v_in is not None,
                used_measured_a=a_in is not None, trim=trim)
    return Descent(label=tr.label, t=t2[keep] - t0, z=np.maximum.accumulate(z2[keep]),
                   v=v2[keep], a=a2[keep], v0=v0, K0=0.5 * tr.mass * v0**2, z_stop=z_stop,
                   t_stop=float(t_end - t0) if stopped else float("nan"), stopped=stopped,
                   starts_above=starts_above, v0_source=v0_source, details=info)


def prepare(data, smoothing: Optional[Smoothing] = None) -> PreparedSet:
    """Smooth every trajectory of ``data`` (a TrajectorySet, a list of Trajectory, or a
    PreparedSet, returned unchanged) and cut the descending parts."""
    if isinstance(data, PreparedSet):
        return data
    if isinstance(data, Trajectory):
        data = [data]
    ts = data if isinstance(data, TrajectorySet) else TrajectorySet(list(data))
    sm = smoothing or Smoothing()
    descs = [descent(tr, sm) for tr in ts]
    details = descs[0].details
    sm_desc = {"method": sm.method, "use_measured": sm.use_measured,
               "trim": details.get("trim"), "filter_width": details.get("width")}
    if sm.method == "savgol":
        sm_desc.update(window=details.get("window"), polyorder=details.get("polyorder"))
    elif sm.method == "lowpass":
        sm_desc.update(cutoff=details.get("cutoff"), order=details.get("order"))
    return PreparedSet(descents=descs, mass=ts.mass, g=ts.g, units=ts.units, smoothing=sm_desc)


def _common_range(ps: PreparedSet, min_traj: int, what: str):
    """The depth interval covered by at least ``min_traj`` descents.

    Raises InputError when the ranges do not overlap: no depth (or several disjoint intervals)
    covered by ``min_traj`` trajectories, or a trajectory entirely outside the common interval.
    """
    if len(ps) < min_traj:
        raise InputError(f"{what}: needs at least {min_traj} trajectories, got {len(ps)}")
    lo = np.array([d.z[0] for d in ps.descents])
    hi = np.array([d.z[-1] for d in ps.descents])
    ranges = ", ".join(f"{d.label}: {d.z[0]:.4g}-{d.z[-1]:.4g}" for d in ps.descents)
    unit = ps.labels["z"]
    # coverage count between consecutive range ends
    edges = np.unique(np.concatenate([lo, hi]))
    mids = 0.5 * (edges[1:] + edges[:-1])
    count = np.sum((lo[:, None] <= mids[None, :]) & (hi[:, None] >= mids[None, :]), axis=0)
    good = count >= min_traj
    if not good.any():
        raise InputError(f"depth: the depth ranges of the trajectories do not overlap (no depth is "
                         f"covered by {min_traj} of them; ranges {ranges} {unit})")
    runs = np.flatnonzero(np.diff(np.r_[0, good.astype(int), 0]))
    if runs.size > 2:
        raise InputError(f"depth: the depth ranges of the trajectories do not overlap (the depths "
                         f"covered by {min_traj} trajectories form disjoint intervals; ranges "
                         f"{ranges} {unit}); fit the groups separately")
    z_lo, z_hi = float(edges[runs[0]]), float(edges[runs[1]])
    outside = [d.label for d in ps.descents if d.z[-1] <= z_lo or d.z[0] >= z_hi]
    if outside:
        raise InputError(f"depth: trajectories {outside} do not overlap the common depth range "
                         f"{z_lo:.4g}-{z_hi:.4g} {unit} (ranges {ranges})")
    return z_lo, z_hi


# ==============================================================================================
# small statistics helpers
# ==============================================================================================
def _wls_lines(x, y, w):
    """Weighted lines y = c0 + c1 x, per column, for each row of weights.

    x, y : (T, J) with NaN for missing; w : (B, T) trajectory weights (bootstrap counts).
    Returns c0, c1 (B, J); NaN where fewer than two distinct x values carry weight.
    """
    M = np.isfinite(x) & np.isfinite(y)
    x0 = np.where(M, x, 0.0)
    y0 = np.where(M, y, 0.0)
    Mf = M.astype(float)
    Sw = w @ Mf
    Sx = w @ x0
    Sy = w @ y0
    Sxx = w @ (x0 * x0)
    Sxy = w @ (x0 * y0)
    with np.errstate(divide="ignore", invalid="ignore"):
        den = Sw * Sxx - Sx * Sx
        c1 = (Sw * Sxy - Sx * Sy) / den
        c0 = (Sy - c1 * Sx) / Sw
        bad = ~(den > 1e-12 * np.maximum(Sw * Sxx, 1e-300))
    c0[bad] = np.nan
    c1[bad] = np.nan
    return c0, c1


def _ols_errors(x, y, c0, c1):
    """Standard errors of OLS intercept and slope per column (x, y: (T, J); c0, c1: (J,))."""
    M = np.isfinite(x) & np.isfinite(y)
    n = M.sum(axis=0)
    x0 = np.where(M, x, np.nan)
    r = np.where(M, y - c0 - c1 * x0, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        s2 = np.sum(r * r, axis=0) / (n - 2)
        xbar = np.nanmean(x0, axis=0)
        sxx = np.nansum((x0 - xbar) ** 2, axis=0)
        se1 = np.sqrt(s2 / sxx)
        se0 = np.sqrt(s2 * (1.0 / n + xbar**2 / sxx))
    se0[n < 3] = np.nan
    se1[n < 3] = np.nan
    return se0, se1, n


def _line_fit_rows(z, Y, mask):
    """OLS of each row of Y (B, J) against z (J,) over ``mask`` (ignoring NaN): (c0, c1)."""
    Z = np.broadcast_to(z, Y.shape)
    W = (mask[None, :] & np.isfinite(Y)).astype(float)
    Y0 = np.where(W > 0, Y, 0.0)
    Sw = W.sum(1)
    Sz = (W * Z).sum(1)
    Sy = (W * Y0).sum(1)
    Szz = (W * Z * Z).sum(1)
    Szy = (W * Z * Y0).sum(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        c1 = (Sw * Szy - Sz * Sy) / (Sw * Szz - Sz * Sz)
        c0 = (Sy - c1 * Sz) / Sw
    return c0, c1


def _bootstrap_weights(n_traj, n_boot, seed):
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n_traj, size=(n_boot, n_traj))
    w = np.zeros((n_boot, n_traj))
    np.add.at(w, (np.arange(n_boot)[:, None], idx), 1.0)
    return w


def _nanstd(x, axis=0):
    """Standard deviation ignoring NaN (NaN where fewer than 2 finite values)."""
    import warnings

    x = np.asarray(x, dtype=float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        s = np.nanstd(x, axis=axis, ddof=1)
    n = np.sum(np.isfinite(x), axis=axis)
    return np.where(n > 1, s, np.nan)


def _range_mask(z, fit_range):
    lo, hi = (fit_range or (None, None))
    m = np.ones(z.shape, bool)
    if lo is not None:
        m &= z >= lo
    if hi is not None:
        m &= z <= hi
    if m.sum() < 2:
        raise InputError(f"fit_range: {fit_range} keeps fewer than 2 depths of {z.min():.4g}-"
                         f"{z.max():.4g}")
    return m


def _new_figure(ax, nrows=1, ncols=1, figsize=(6.0, 4.5)):
    from matplotlib.figure import Figure

    if ax is None:
        fig = Figure(figsize=figsize, layout="constrained")
        axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
        return fig, list(axes)
    axes = list(np.ravel(ax)) if isinstance(ax, (list, tuple, np.ndarray)) else [ax]
    if len(axes) < nrows * ncols:
        raise InputError(f"ax: this plot needs {nrows * ncols} axes, got {len(axes)}")
    return axes[0].figure, axes


# ==============================================================================================
# acceleration method
# ==============================================================================================
@dataclass
class AccelerationFit:
    """f(z), h(z) from a against v^2 in depth bins (one point per trajectory and bin)."""

    z: np.ndarray
    z_edges: np.ndarray
    f: np.ndarray
    f_err: np.ndarray
    h: np.ndarray
    h_err: np.ndarray
    n: np.ndarray
    points: object  # DataFrame: label, bin, z, v2, a
    f0: float
    f0_err: float
    k: float
    k_err: float
    b: float
    b_err: float
    fit_range: tuple
    mass: float
    g: float
    units: str
    smoothing: dict
    method: str = "acceleration"

    @property
    def labels(self):
        return UNIT_LABELS[self.units]

    def summary(self) -> dict:
        return {"f0": self.f0, "f0_err": self.f0_err, "k": self.k, "k_err": self.k_err,
                "b": self.b, "b_err": self.b_err, "n_bins": int(np.sum(np.isfinite(self.f))),
                "fit_range": list(self.fit_range), "units": self.units}

    def to_frame(self):
        import pandas as pd

        L = self.labels
        return pd.DataFrame({f"z [{L['z']}]": self.z, f"f [{L['f']}]": self.f,
                             f"f_err [{L['f']}]": self.f_err, f"h [{L['h']}]": self.h,
                             f"h_err [{L['h']}]": self.h_err, "n_trajectories": self.n})

    def plot(self, kind: str = "a_vs_v2", depths=None, ax=None):
        """``kind="a_vs_v2"``: a against v^2 at up to four ``depths`` (nearest bins), with the
        fitted lines; ``kind="fh"``: f(z) and h(z) with error bars and the f0 + k z, b fits."""
        L = self.labels
        if kind == "fh":
            return _plot_fh(self, ax, f"acceleration method ({self.units} units)")
        if kind != "a_vs_v2":
            raise InputError(f"kind: must be 'a_vs_v2' or 'fh', got {kind!r}")
        fig, (axis,) = _new_figure(ax)
        good = np.nonzero(np.isfinite(self.f))[0]
        if depths is None:
            chosen = good[np.linspace(0, good.size - 1, min(4, good.size)).round().astype(int)]
        else:
            chosen = [int(good[np.argmin(np.abs(self.z[good] - d))]) for d in np.atleast_1d(depths)]
        pts = self.points
        for j in dict.fromkeys(chosen):
            sel = pts[pts["bin"] == j]
            line = axis.plot(sel["v2"], sel["a"], "o", ms=4,
                             label=f"z = {self.z[j]:.3g} {L['z']}")[0]
            xx = np.linspace(0.0, float(sel["v2"].max()) * 1.05, 50)
            alpha = self.g - self.f[j] / self.mass
            axis.plot(xx, alpha - self.h[j] / self.mass * xx, "-", color=line.get_color())
        axis.set_xlabel(f"v^2 [{L['v2']}]")
        axis.set_ylabel(f"a [{L['a']}]")
        axis.set_title(f"a versus v^2 at fixed depth ({self.units} units)")
        axis.legend(fontsize="small")
        return fig


def fit_acceleration(data, *, bins: Union[int, Sequence[float]] = 12, fit_range=None,
                     smoothing: Optional[Smoothing] = None, n_boot: int = 200,
                     seed: int = 0, min_traj: int = 3) -> AccelerationFit:
    """Acceleration method: a = g - f(z)/m - (h(z)/m) v^2 fitted across trajectories per bin.

    bins : number of equal depth bins over the range covered by >= ``min_traj`` trajectories, or
    the bin edges. Each trajectory contributes its mean a and mean v^2 in a bin. Per-bin errors
    are the OLS standard errors. (f0, k, b): weighted line f0 + k z through f(z) and weighted mean of
    h(z) over ``fit_range`` (z_min, z_max), with bootstrap errors (``n_boot`` resamples of the
    trajectories).
    """
    ps = prepare(data, smoothing)
    m, g = ps.mass, ps.g
    z_lo, z_hi = _common_range(ps, min_traj, "acceleration fit")
    if np.ndim(bins) == 0:
        nb = int(bins)
        if nb < 2:
            raise InputError(f"bins: need at least 2 bins, got {bins}")
        edges = np.linspace(z_lo, z_hi, nb + 1)
    else:
        edges = np.asarray(bins, dtype=float)
        if edges.ndim != 1 or edges.size < 3 or np.any(np.diff(edges) <= 0):
            raise InputError("bins: edges must be an increasing sequence of at least 3 depths")
    J, T = edges.size - 1, len(ps)
    X = np.full((T, J), np.nan)  # mean v^2
    Y = np.full((T, J), np.nan)  # mean a
    rows = []
    for i, d in enumerate(ps.descents):
        jb = np.searchsorted(edges, d.z, side="right") - 1
        for j in np.unique(jb[(jb >= 0) & (jb < J)]):
            sel = jb == j
            if sel.sum() < 2:
                continue
            X[i, j] = np.mean(d.v[sel] ** 2)
            Y[i, j] = np.mean(d.a[sel])
            rows.append((d.label, int(j), float(np.mean(d.z[sel])), X[i, j], Y[i, j]))
    c0, c1 = _wls_lines(X, Y, np.ones((1, T)))
    c0, c1 = c0[0], c1[0]
    se0, se1, n = _ols_errors(X, Y, c0, c1)
    enough = n >= min_traj
    c0[~enough] = np.nan
    c1[~enough] = np.nan
    f = m * (g - c0)
    h = -m * c1
    f_err = m * se0
    h_err = m * se1
    zc = 0.5 * (edges[1:] + edges[:-1])
    if np.sum(np.isfinite(f)) < 2:
        raise InputError("acceleration fit: fewer than 2 depth bins with >= "
                         f"{min_traj} trajectories; use fewer bins")
    mask = _range_mask(zc, fit_range) & np.isfinite(f)

    def summary_of(fz, hz):
        wf = 1.0 / np.where(np.isfinite(f_err) & (f_err > 0), f_err, np.inf) ** 2
        wh = 1.0 / np.where(np.isfinite(h_err) & (h_err > 0), h_err, np.inf) ** 2
        out = []
        for F, H in zip(np.atleast_2d(fz), np.atleast_2d(hz)):
            ok = mask & np.isfinite(F) & np.isfinite(H) & (wf > 0)
            if ok.sum() < 2:
                out.append((np.nan, np.nan, np.nan))
                continue
            A = np.vstack([np.ones(ok.sum()), zc[ok]]).T * np.sqrt(wf[ok])[:, None]
            coef, *_ = np.linalg.lstsq(A, F[ok] * np.sqrt(wf[ok]), rcond=None)
            out.append((coef[0], coef[1], np.sum(wh[ok] * H[ok]) / np.sum(wh[ok])))
        return np.array(out)

    f0, k, b = summary_of(f, h)[0]
    wb = _bootstrap_weights(T, n_boot, seed)
    bc0, bc1 = _wls_lines(X, Y, wb)
    boot = summary_of(m * (g - bc0), -m * bc1)
    f0_err, k_err, b_err = _nanstd(boot, axis=0)
    import pandas as pd

    points = pd.DataFrame(rows, columns=["label", "bin", "z", "v2", "a"])
    lo = float(zc[mask].min())
    hi = float(zc[mask].max())
    return AccelerationFit(z=zc, z_edges=edges, f=f, f_err=f_err, h=h, h_err=h_err, n=n,
                           points=points, f0=float(f0), f0_err=float(f0_err), k=float(k),
                           k_err=float(k_err), b=float(b), b_err=float(b_err), fit_range=(lo, hi),
                           mass=m, g=g, units=ps.units, smoothing=ps.smoothing)


def _plot_fh(res, ax, title):
    L = res.labels
    fig, (af, ah) = _new_figure(ax, 1, 2, figsize=(10.0, 4.0))
    ok = np.isfinite(res.f)
    af.errorbar(res.z[ok], res.f[ok], yerr=res.f_err[ok], fmt="o", ms=3, capsize=2, label="f(z)")
    lo, hi = res.fit_range
    zz = np.linspace(lo, hi, 20)
    af.plot(zz, res.f0 + res.k * zz, "-", label=f"f0 + k z: f0 = {res.f0:.3g}, k = {res.k:.3g}")
    af.axhline(res.mass * res.g, color="0.5", ls=":", label="m g")
    af.set_xlabel(f"z [{L['z']}]")
    af.set_ylabel(f"f [{L['f']}]")
    af.legend(fontsize="small")
    ok = np.isfinite(res.h)
    ah.errorbar(res.z[ok], res.h[ok], yerr=res.h_err[ok], fmt="o", ms=3, capsize=2, label="h(z)")
    ah.plot([lo, hi], [res.b, res.b], "-", label=f"b = {res.b:.3g} {L['h']}")
    ah.set_xlabel(f"z [{L['z']}]")
    ah.set_ylabel(f"h [{L['h']}]")
    ah.legend(fontsize="small")
    fig.suptitle(title)
    return fig


# ==============================================================================================
# kinetic-energy method
# ==============================================================================================
@dataclass
class EnergyFit:
    """f(z), h(z) from K(z) = S(z) K_ref + Q(z) across trajectories (velocities only)."""

    z: np.ndarray
    S: np.ndarray
    S_err: np.ndarray
    Q: np.ndarray
    Q_err: np.ndarray
    f: np.ndarray
    f_err: np.ndarray
    h: np.ndarray
    h_err: np.ndarray
    n: np.ndarray
    reference: str
    f0: float
    f0_err: float
    k: float
    k_err: float
    b: float
    b_err: float
    fit_range: tuple
    deriv_window: float
    mass: float
    g: float
    units: str
    smoothing: dict
    method: str = "energy"

    @property
    def labels(self):
        return UNIT_LABELS[self.units]

    def summary(self) -> dict:
        return {"f0": self.f0, "f0_err": self.f0_err, "k": self.k, "k_err": self.k_err,
                "b": self.b, "b_err": self.b_err, "reference": self.reference,
                "deriv_window": self.deriv_window, "fit_range": list(self.fit_range),
                "units": self.units}

    def to_frame(self):
        import pandas as pd

        L = self.labels
        return pd.DataFrame({f"z [{L['z']}]": self.z, "S [1]": self.S, "S_err [1]": self.S_err,
                             f"Q [{L['Q']}]": self.Q, f"Q_err [{L['Q']}]": self.Q_err,
                             f"f [{L['f']}]": self.f, f"f_err [{L['f']}]": self.f_err,
                             f"h [{L['h']}]": self.h, f"h_err [{L['h']}]": self.h_err,
                             "n_trajectories": self.n})

    def plot(self, kind: str = "fh", ax=None):
        """``kind="fh"``: f(z), h(z) with bootstrap error bars; ``kind="SQ"``: S(z) and Q(z)."""
        if kind == "fh":
            return _plot_fh(self, ax, f"kinetic-energy method ({self.units} units)")
        if kind != "SQ":
            raise InputError(f"kind: must be 'fh' or 'SQ', got {kind!r}")
        L = self.labels
        fig, (a1, a2) = _new_figure(ax, 1, 2, figsize=(10.0, 4.0))
        a1.fill_between(self.z, self.S - self.S_err, self.S + self.S_err, alpha=0.3)
        a1.plot(self.z, self.S, "-")
        a1.set_xlabel(f"z [{L['z']}]")
        a1.set_ylabel("S = dK/dK_ref [1]")
        a2.fill_between(self.z, self.Q - self.Q_err, self.Q + self.Q_err, alpha=0.3)
        a2.plot(self.z, self.Q, "-")
        a2.set_xlabel(f"z [{L['z']}]")
        a2.set_ylabel(f"Q [{L['Q']}]")
        fig.suptitle(f"K(z) = S(z) K_ref + Q(z), K_ref = {self.reference}")
        return fig


def fit_energy(data, *, n_depths: int = 120, deriv_window: Optional[float] = None,
               reference: str = "auto", fit_range=None, smoothing: Optional[Smoothing] = None,
               n_boot: int = 200, seed: int = 0, min_traj: int = 3) -> EnergyFit:
    """Kinetic-energy method (docs/theory.md §1.2 item 8), velocities only.

    K_i(z) = m v_i(z)^2 / 2 is linear in K_ref,i across trajectories: K = S(z) K_ref + Q(z). With
    K_ref = K0 (``reference="impact"``) this is the exact K-equation solution; K at any common depth
    z_r works as well (``reference="depth"``: the shallowest depth all trajectories cover; h and f
    do not depend on that choice). ``"auto"``: impact if every record starts above the surface.

    Profiles: on ``n_depths`` depths, each window of width ``deriv_window`` (default 1/8 of the
    range) is fitted with K_i(z) = (S0 + S1 dz + S2 dz^2) K_ref,i + (Q0 + Q1 dz + Q2 dz^2) over
    the trajectories that cover the whole window; then h = -(m/2) S1/S0 and
    f = m g - Q1 - (2h/m) Q0. Errors: bootstrap over trajectories (``n_boot`` resamples).

    (f0, k, b) over ``fit_range``: b from the slope of ln S(z) (ln S = const - (2b/m) z), then
    f0, k by linear least squares of Q(z) on the closed form started at the top z_a of the range,
    Q = Q(z_a) e^{-c2 D} + (m g - f(z_a)) D E1(c2 D) - k D^2 E2(c2 D), D = z - z_a, c2 = 2b/m
    (docs/theory.md §1.2 item 4; Q(z_a) free, so a transient above z_a or an offset of K_ref does not
    bias the fit). No derivative of the data is used. Errors: the same bootstrap.
    """
    from ..models.poncelet import _E1, _E2

    ps = prepare(data, smoothing)
    m, g = ps.mass, ps.g
    z_lo, z_hi = _common_range(ps, min_traj, "energy fit")
    if reference == "auto":
        reference = "impact" if all(d.starts_above for d in ps.descents) else "depth"
    if reference not in ("impact", "depth"):
        raise InputError(f"reference: must be 'auto', 'impact' or 'depth', got {reference!r}")
    if reference == "depth":
        z_lo = max(d.z[0] for d in ps.descents)
        if not min(d.z[-1] for d in ps.descents) > z_lo:
            raise InputError("depth: with reference='depth' every trajectory must cover the "
                             f"common start depth {z_lo:.4g} {ps.labels['z']}")
    if int(n_depths) < 8:
        raise InputError(f"n_depths: need at least 8, got {n_depths}")
    zg = np.linspace(z_lo, z_hi, int(n_depths))
    dz = zg[1] - zg[0]
    T, G = len(ps), zg.size
    Kz = np.full((T, G), np.nan)
    for i, d in enumerate(ps.descents):
        zu, iu = np.unique(d.z, return_index=True)
        inside = (zg >= zu[0]) & (zg <= zu[-1])
        Kz[i, inside] = 0.5 * m * np.interp(zg[inside], zu, d.v[iu]) ** 2
    if reference == "impact":
        Kref = np.array([d.K0 for d in ps.descents])
        z_r = 0.0
        ref_desc = "K0 (impact)"
    else:
        Kref = Kz[:, 0].copy()
        z_r = float(z_lo)
        ref_desc = f"K at z = {z_lo:.4g} {ps.labels['z']}"
    covered = np.isfinite(Kz)
    n = covered.sum(axis=0)
    win = deriv_window if deriv_window is not None else (z_hi - z_lo) / 8.0
    if not win > 0:
        raise InputError(f"deriv_window: must be > 0 (depth units), got {deriv_window}")
    hw = max(int(round(0.5 * win / dz)), 2)
    if 2 * hw + 1 > G:
        raise InputError(f"deriv_window: {win:g} is longer than the depth range {z_hi - z_lo:.4g}")
    wb = np.vstack([np.ones((1, T)), _bootstrap_weights(T, n_boot, seed)])  # row 0: the data
    B = wb.shape[0]
    S0 = np.full((B, G), np.nan)
    S1 = np.full((B, G), np.nan)
    Q0 = np.full((B, G), np.nan)
    Q1 = np.full((B, G), np.nan)
    scale = np.nanmax(Kref) if np.nanmax(Kref) > 0 else 1.0
    for c in range(G):
        lo, hi = max(0, c - hw), min(G, c + hw + 1)
        use = np.all(covered[:, lo:hi], axis=1) & np.isfinite(Kref)
        if use.sum() < min_traj:
            continue
        u = (zg[lo:hi] - zg[c]) / dz  # window coordinate in grid steps
        x = Kref[use] / scale
        # design per trajectory i and depth j: [x, x u, x u^2, 1, u, u^2]
        X = np.stack([np.outer(x, u**0), np.outer(x, u), np.outer(x, u * u),
                      np.outer(np.ones_like(x), u**0), np.outer(np.ones_like(x), u),
                      np.outer(np.ones_like(x), u * u)], axis=-1)  # (Tu, W, 6)
        y = Kz[use, lo:hi] / scale
        P = np.einsum("iwp,iwq->ipq", X, X)
        r = np.einsum("iwp,iw->ip", X, y)
        w = wb[:, use]
        N = np.einsum("bi,ipq->bpq", w, P)
        R = np.einsum("bi,ip->bp", w, r)
        ok = np.linalg.cond(N) < 1e12
        sol = np.full((B, 6), np.nan)
        if np.any(ok):
            sol[ok] = np.linalg.solve(N[ok], R[ok][..., None])[..., 0]
        S0[:, c], S1[:, c] = sol[:, 0], sol[:, 1] / dz
        Q0[:, c], Q1[:, c] = sol[:, 3] * scale, sol[:, 4] * scale / dz
    with np.errstate(divide="ignore", invalid="ignore"):
        h_all = -0.5 * m * S1 / S0
        f_all = m * g - Q1 - 2.0 * h_all / m * Q0
    if np.sum(np.isfinite(f_all[0])) < 2:
        raise InputError("energy fit: too few depths where >= 3 trajectories cover a whole "
                         "derivative window; use a shorter deriv_window or more trajectories")
    mask = _range_mask(zg, fit_range) & np.isfinite(S0[0]) & (S0[0] > 0)
    if mask.sum() < 4:
        raise InputError("energy fit: fewer than 4 valid depths in the fit range")

    z_a = float(zg[mask].min())  # the closed form is started at the top of the fit range

    def law_params(S, Q):
        """b from ln S, then (f0, k) from Q, for each bootstrap row."""
        out = np.full((S.shape[0], 3), np.nan)
        D = zg - z_a
        for bi in range(S.shape[0]):
            ok = mask & np.isfinite(S[bi]) & (S[bi] > 0) & np.isfinite(Q[bi])
            if ok.sum() < 4:
                continue
            slope = np.polyfit(D[ok], np.log(S[bi, ok]), 1)[0]
            bb = max(-0.5 * m * slope, 0.0)
            c2D = (2.0 * bb / m) * D[ok]
            # Q(z) = Q(z_a) e^{-c2 D} + (m g - f(z_a)) D E1(c2 D) - k D^2 E2(c2 D)
            A = np.vstack([np.exp(-c2D), D[ok] * _E1(c2D), -(D[ok] ** 2) * _E2(c2D)]).T
            coef, *_ = np.linalg.lstsq(A, Q[bi, ok], rcond=None)
            f_a, kk = m * g - coef[1], coef[2]  # f_a = f(z_a) = f0 + k z_a
            out[bi] = (f_a - kk * z_a, kk, bb)
        return out

    pars = law_params(S0, Q0)
    f0, k, b = (float(v) for v in pars[0])
    f0_err, k_err, b_err = (float(v) for v in _nanstd(pars[1:], axis=0))
    lo_z = float(zg[mask].min())
    hi_z = float(zg[mask].max())
    return EnergyFit(z=zg, S=S0[0], S_err=_nanstd(S0[1:]), Q=Q0[0], Q_err=_nanstd(Q0[1:]),
                     f=f_all[0], f_err=_nanstd(f_all[1:]), h=h_all[0], h_err=_nanstd(h_all[1:]),
                     n=n, reference=ref_desc, f0=f0, f0_err=f0_err, k=k, k_err=k_err, b=b,
                     b_err=b_err, fit_range=(lo_z, hi_z), deriv_window=(2 * hw) * dz, mass=m,
                     g=g, units=ps.units, smoothing=ps.smoothing)


# ==============================================================================================
# global fit of (f0, k, b)
# ==============================================================================================
@dataclass
class GlobalFit:
    """(f0, k, b) of f = f0 + k z, h = b fitted to v(z) of all trajectories at once."""

    f0: float
    f0_err: float
    k: float
    k_err: float
    b: float
    b_err: float
    cov: np.ndarray
    v_ref: np.ndarray
    labels_traj: list
    z_ref: float
    rms: float
    n_points: int
    tau_int: float
    initial: tuple
    data: list  # (z, v) per trajectory
    mass: float
    g: float
    units: str
    smoothing: dict
    at_bound: list = field(default_factory=list)
    v_ref_mode: str = "fit"
    method: str = "global"

    @property
    def labels(self):
        return UNIT_LABELS[self.units]

    def summary(self) -> dict:
        return {"f0": self.f0, "f0_err": self.f0_err, "k": self.k, "k_err": self.k_err,
                "b": self.b, "b_err": self.b_err, "z_ref": self.z_ref, "rms_v": self.rms,
                "n_points": self.n_points, "tau_int_samples": self.tau_int,
                "v_ref": self.v_ref_mode, "at_bound": list(self.at_bound), "units": self.units}

    def to_frame(self):
        import pandas as pd

        L = self.labels
        return pd.DataFrame({"parameter": ["f0", "k", "b"], "unit": [L["f"], L["k"], L["h"]],
                             "value": [self.f0, self.k, self.b],
                             "std_err": [self.f0_err, self.k_err, self.b_err]})

    def law(self):
        """The fitted :class:`~granimpact.models.poncelet.PonceletLaw` (linear)."""
        from ..models.poncelet import PonceletLaw

        return PonceletLaw.linear(self.mass, self.f0, self.k, self.b, g=self.g)

    def plot(self, ax=None):
        """Smoothed v(z) of each trajectory (dots) and the fitted model (lines)."""
        from ..models.poncelet import v_linear

        L = self.labels
        fig, (axis,) = _new_figure(ax)
        for (z, v), vr, lab in zip(self.data, self.v_ref, self.labels_traj):
            p = axis.plot(z, v, ".", ms=1.5, alpha=0.5)[0]
            zz = np.linspace(self.z_ref, z.max(), 100)
            vm = v_linear(self.mass, self.f0 + self.k * self.z_ref, self.k, self.b, vr,
                          zz - self.z_ref, g=self.g)
            axis.plot(zz, vm, "-", color=p.get_color(), lw=1)
        axis.set_xlabel(f"z [{L['z']}]")
        axis.set_ylabel(f"v [{L['v']}]")
        axis.set_title(f"global fit: f0 = {self.f0:.3g} {L['f']}, k = {self.k:.3g} {L['k']}, "
                       f"b = {self.b:.3g} {L['h']}", fontsize="medium")
        return fig


def _tau_int(r):
    """Integrated autocorrelation time (samples) of a residual series, 1 + 2 sum of rho up to
    the first negative lag (at least 1)."""
    r = np.asarray(r) - np.mean(r)
    n = r.size
    if n < 4 or not np.any(r):
        return 1.0
    fr = np.fft.rfft(r, 2 * n)
    ac = np.fft.irfft(fr * np.conj(fr))[:n]
    ac = ac / ac[0]
    neg = np.nonzero(ac[1:] <= 0)[0]
    last = int(neg[0]) + 1 if neg.size else n
    return max(1.0, 1.0 + 2.0 * float(np.sum(ac[1:last])))


def energy_regression(data, *, z_range=None, smoothing: Optional[Smoothing] = None):
    """Linear least squares for (f0, k, b) from the integrated K-equation (fast, velocity only):

    K(z) - K(z1) - m g (z - z1) = -f0 (z - z1) - k (z^2 - z1^2)/2 - (2b/m) int_{z1}^z K dz'
    over every sample of every trajectory (z1 its first sample). Used as the initial guess of
    :func:`fit_global`. Returns (f0, k, b).
    """
    from scipy.integrate import cumulative_trapezoid

    ps = prepare(data, smoothing)
    m, g = ps.mass, ps.g
    rows, rhs = [], []
    for d in ps.descents:
        sel = _zsel(d.z, z_range)
        if sel.sum() < 3:
            continue
        z, v = d.z[sel], d.v[sel]
        K = 0.5 * m * v**2
        IK = cumulative_trapezoid(K, z, initial=0.0)
        rows.append(np.vstack([-(z - z[0]), -(z**2 - z[0] ** 2) / 2, -(2.0 / m) * IK]).T)
        rhs.append(K - K[0] - m * g * (z - z[0]))
    if not rows:
        raise InputError("global fit: no trajectory has 3 samples in the depth range")
    A = np.vstack(rows)
    y = np.concatenate(rhs)
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    return tuple(float(c) for c in coef)


def _zsel(z, z_range):
    lo, hi = (z_range or (None, None))
    sel = np.ones(z.shape, bool)
    if lo is not None:
        sel &= z >= lo
    if hi is not None:
        sel &= z <= hi
    return sel


def fit_global(data, *, z_range=None, smoothing: Optional[Smoothing] = None,
               v_ref: str = "fit", max_points: int = 300) -> GlobalFit:
    """Least-squares fit of (f0, k, b) to the smoothed v(z) of all trajectories at once.

    Model: v_i(z) = sqrt(2 K(z)/m) with the closed-form K of f = f0 + k z, h = b, started at
    z_ref = z_range[0] (default 0, the impact) from a speed v_ref,i per trajectory.
    ``v_ref="fit"`` (default) makes them free nuisance parameters: needed below the surface, and
    the impact-speed errors then neither bias the fit nor shrink its error bars (with fixed
    measured speeds the errors came out 2-4x too small on synthetic drops). ``"impact"`` uses the
    measured impact speeds (z_ref = 0 only), useful when the law fits the data poorly near the
    surface and free speeds drift. k >= 0, b >= 0 are enforced.
    Each trajectory is thinned to at most ``max_points`` evenly spaced samples (neighbouring
    smoothed samples carry the same information). Errors: Gauss-Newton covariance
    s^2 (J^T J)^-1, inflated by the integrated autocorrelation time of the residuals; NaN for
    a parameter pinned at its bound 0 (listed in ``at_bound``).
    """
    from scipy.optimize import least_squares

    from ..models.poncelet import K_linear

    ps = prepare(data, smoothing)
    m, g = ps.mass, ps.g
    z_ref = float(z_range[0]) if (z_range and z_range[0] is not None) else 0.0
    if v_ref not in ("impact", "fit"):
        raise InputError(f"v_ref: must be 'fit' or 'impact', got {v_ref!r}")
    if v_ref == "impact" and z_ref != 0.0:
        raise InputError("v_ref: 'impact' needs the fit range to start at z = 0")
    data_zv, labs, v_imp = [], [], []
    for d in ps.descents:
        sel = np.flatnonzero(_zsel(d.z, z_range) & (d.z >= z_ref))
        if sel.size >= MIN_DESCENT_POINTS:
            # smoothed samples are correlated over the filter width: keep <= max_points each
            sel = sel[:: max(1, int(math.ceil(sel.size / max_points)))]
            data_zv.append((d.z[sel], d.v[sel]))
            labs.append(d.label)
            v_imp.append(d.v0)
    if not data_zv:
        raise InputError(f"global fit: no trajectory has {MIN_DESCENT_POINTS} samples in the depth "
                         f"range {z_range}")
    f0_i, k_i, b_i = energy_regression(ps, z_range=z_range)
    x0_law = [f0_i, max(k_i, 0.0), max(b_i, 0.0)]
    if v_ref == "fit":
        v_start = []
        for z, v in data_zv:  # speed at z_ref from the first samples (linear extrapolation)
            nfit = min(10, z.size)
            c = np.polyfit(z[:nfit] - z_ref, v[:nfit], 1)
            v_start.append(max(float(c[1]), 1e-6))
        x0 = np.array(x0_law + v_start)
    else:
        x0 = np.array(x0_law)
    sizes = [z.size for z, _ in data_zv]
    zs_all = np.concatenate([z for z, _ in data_zv]) - z_ref
    v_all = np.concatenate([v for _, v in data_zv])
    owner = np.repeat(np.arange(len(data_zv)), sizes)
    v_fixed = np.asarray(v_imp)

    def speeds(x):
        return np.abs(x[3:]) if v_ref == "fit" else v_fixed

    def resid(x):
        f0, k, b = x[:3]
        K = K_linear(m, f0 + k * z_ref, max(k, 0.0), max(b, 0.0), speeds(x)[owner], zs_all, g=g)
        return np.sqrt(np.maximum(2.0 * np.asarray(K) / m, 0.0)) - v_all

    # Levenberg-Marquardt (MINPACK); k, b and the speeds enter the model through max(., 0) and
    # |.|, so the optimum respects k >= 0, b >= 0 without bounds
    sol = least_squares(resid, x0, x_scale="jac", method="lm")
    at_bound = [name for name, val in zip(("k", "b"), sol.x[1:3]) if val <= 0.0]
    sol.x[1:3] = np.maximum(sol.x[1:3], 0.0)
    sol.x[3:] = np.abs(sol.x[3:])
    r = resid(sol.x)
    v_ref_values = speeds(sol.x)
    dof = max(r.size - x0.size, 1)
    s2 = float(np.sum(r * r) / dof)
    splits = np.split(r, np.cumsum(sizes)[:-1])
    tau = float(np.average([_tau_int(ri) for ri in splits], weights=sizes))
    J = sol.jac if sol.jac is not None else np.zeros((r.size, x0.size))
    try:
        cov = np.linalg.pinv(J.T @ J) * s2 * tau
    except np.linalg.LinAlgError:
        cov = np.full((x0.size, x0.size), np.nan)
    err = np.sqrt(np.abs(np.diag(cov)))
    for name in at_bound:  # the data want k < 0 or b < 0: no meaningful error at the bound
        err[1 if name == "k" else 2] = np.nan
    f0, k, b = (float(v) for v in sol.x[:3])
    return GlobalFit(at_bound=at_bound, v_ref_mode=v_ref, f0=f0, f0_err=float(err[0]), k=k, k_err=float(err[1]), b=b,
                     b_err=float(err[2]), cov=cov[:3, :3], v_ref=v_ref_values, labels_traj=labs,
                     z_ref=z_ref, rms=float(np.sqrt(np.mean(r * r))), n_points=int(r.size),
                     tau_int=tau, initial=tuple(x0_law), data=data_zv, mass=m, g=g,
                     units=ps.units, smoothing=ps.smoothing)


# ==============================================================================================
# stopping depth against impact energy
# ==============================================================================================
@dataclass
class StopDepthFit:
    """z_stop = a ln(b' K0 + 1) + c over trajectories, and what it says about (f0, h).

    For f = f0 (k = 0), h = b the law gives exactly a = m/(2b), a b' = 1/(f0 - m g), c = 0
    (docs/theory.md §1.2 items 6-7), hence h_eff = m/(2a) and f0_eff = m g + 1/(a b'). With k > 0 the
    logarithm absorbs part of k and these are effective values only.
    """

    K0: np.ndarray
    z_stop: np.ndarray
    labels_traj: list
    a: float
    a_err: float
    b_prime: float
    b_prime_err: float
    c: float
    c_err: float
    cov: np.ndarray
    h_eff: float
    h_eff_err: float
    f0_eff: float
    f0_eff_err: float
    mass: float
    g: float
    units: str
    method: str = "stop_depth"

    @property
    def labels(self):
        return UNIT_LABELS[self.units]

    def summary(self) -> dict:
        return {"a": self.a, "a_err": self.a_err, "b_prime": self.b_prime,
                "b_prime_err": self.b_prime_err, "c": self.c, "c_err": self.c_err,
                "a_times_b_prime": self.a * self.b_prime, "h_eff": self.h_eff,
                "h_eff_err": self.h_eff_err, "f0_eff": self.f0_eff, "f0_eff_err": self.f0_eff_err,
                "n_trajectories": int(self.K0.size), "units": self.units}

    def predict(self, K0):
        return self.a * np.log1p(self.b_prime * np.asarray(K0, float)) + self.c

    def to_frame(self):
        import pandas as pd

        L = self.labels
        return pd.DataFrame({"label": self.labels_traj, f"K0 [{L['K']}]": self.K0,
                             f"z_stop [{L['z']}]": self.z_stop,
                             f"z_stop_fit [{L['z']}]": self.predict(self.K0)})

    def plot(self, ax=None):
        """z_stop against K0 with the fitted a ln(b' K0 + 1) + c."""
        L = self.labels
        fig, (axis,) = _new_figure(ax)
        axis.plot(self.K0, self.z_stop, "o", label="trajectories")
        kk = np.linspace(0.0, self.K0.max() * 1.05, 200)
        axis.plot(kk, self.predict(kk), "-",
                  label=f"a ln(b'K0+1)+c: a = {self.a:.3g} {L['z']}, b' = {self.b_prime:.3g} "
                        f"{L['bprime']}, c = {self.c:.2g} {L['z']}")
        axis.set_xlabel(f"K0 [{L['K']}]")
        axis.set_ylabel(f"z_stop [{L['z']}]")
        axis.set_title(f"stopping depth: h_eff = {self.h_eff:.3g} {L['h']}, f0_eff = "
                       f"{self.f0_eff:.3g} {L['f']}", fontsize="medium")
        axis.legend(fontsize="small")
        return fig


def fit_stop_depth(data, *, smoothing: Optional[Smoothing] = None) -> StopDepthFit:
    """Fit z_stop = a ln(b' K0 + 1) + c to the stopped trajectories (>= 4 needed).

    b' is scanned on a logarithmic grid (a, c linear least squares for each), then refined with
    ``scipy.optimize.curve_fit``; errors from its covariance, propagated to h_eff and f0_eff.
    """
    from scipy.optimize import curve_fit

    ps = prepare(data, smoothing)
    m, g = ps.mass, ps.g
    use = [d for d in ps.descents if d.stopped and d.starts_above]
    if len(use) < 4:
        raise InputError(f"stop-depth fit: needs >= 4 trajectories that start above the surface "
                         f"and stop within the record, got {len(use)}")
    K0 = np.array([d.K0 for d in use])
    zst = np.array([d.z_stop for d in use])
    if np.ptp(K0) <= 0:
        raise InputError("stop-depth fit: all impact energies are equal")

    def model(K, a, bp, c):
        return a * np.log1p(bp * K) + c

    best = None
    for bp in np.logspace(-4, 4, 161) / np.max(K0):
        A = np.vstack([np.log1p(bp * K0), np.ones_like(K0)]).T
        coef, *_ = np.linalg.lstsq(A, zst, rcond=None)
        rss = float(np.sum((A @ coef - zst) ** 2))
        if best is None or rss < best[0]:
            best = (rss, coef[0], bp, coef[1])
    _, a0, bp0, c0 = best
    try:
        popt, pcov = curve_fit(model, K0, zst, p0=[a0, bp0, c0], maxfev=20000)
    except (RuntimeError, ValueError):
        popt, pcov = np.array([a0, bp0, c0]), np.full((3, 3), np.nan)
    a, bp, c = (float(x) for x in popt)
    if not np.all(np.isfinite(pcov)):
        pcov = np.full((3, 3), np.nan)
    err = np.sqrt(np.abs(np.diag(pcov)))
    h_eff = m / (2.0 * a)
    f0_eff = m * g + 1.0 / (a * bp)
    # delta method: dh/da = -m/(2a^2); df/da = -1/(a^2 b'), df/db' = -1/(a b'^2)
    gh = np.array([-m / (2 * a * a), 0.0, 0.0])
    gf = np.array([-1.0 / (a * a * bp), -1.0 / (a * bp * bp), 0.0])
    h_err = float(np.sqrt(gh @ pcov @ gh))
    f_err = float(np.sqrt(gf @ pcov @ gf))
    return StopDepthFit(K0=K0, z_stop=zst, labels_traj=[d.label for d in use], a=a,
                        a_err=float(err[0]), b_prime=bp, b_prime_err=float(err[1]), c=c,
                        c_err=float(err[2]), cov=pcov, h_eff=h_eff, h_eff_err=h_err,
                        f0_eff=f0_eff, f0_eff_err=f_err, mass=m, g=g, units=ps.units)


# ==============================================================================================
# everything at once
# ==============================================================================================
@dataclass
class PonceletFit:
    """All fit methods on one prepared set; methods that cannot run are listed in ``skipped``."""

    prepared: PreparedSet
    acceleration: Optional[AccelerationFit]
    energy: Optional[EnergyFit]
    global_: Optional[GlobalFit]
    stop_depth: Optional[StopDepthFit]
    skipped: dict

    @property
    def units(self):
        return self.prepared.units

    def trajectories_frame(self):
        import pandas as pd

        L = UNIT_LABELS[self.units]
        ds = self.prepared.descents
        return pd.DataFrame({"label": [d.label for d in ds],
                             f"v0 [{L['v']}]": [d.v0 for d in ds],
                             f"K0 [{L['K']}]": [d.K0 for d in ds],
                             f"z_stop [{L['z']}]": [d.z_stop for d in ds],
                             f"t_stop [{L['t']}]": [d.t_stop for d in ds],
                             "v0_source": [d.v0_source for d in ds],
                             "samples_used": [d.z.size for d in ds]})

    def to_frame(self):
        """One row per method with (f0, k, b) and their standard errors, units in the headers."""
        import pandas as pd

        L = UNIT_LABELS[self.units]
        rows = []
        for name, res in (("acceleration", self.acceleration), ("energy", self.energy),
                          ("global", self.global_)):
            if res is not None:
                rows.append({"method": name, f"f0 [{L['f']}]": res.f0,
                             f"f0_err [{L['f']}]": res.f0_err, f"k [{L['k']}]": res.k,
                             f"k_err [{L['k']}]": res.k_err, f"b [{L['h']}]": res.b,
                             f"b_err [{L['h']}]": res.b_err})
        if self.stop_depth is not None:
            sd = self.stop_depth
            rows.append({"method": "stop_depth (k = 0 reading)", f"f0 [{L['f']}]": sd.f0_eff,
                         f"f0_err [{L['f']}]": sd.f0_eff_err, f"k [{L['k']}]": 0.0,
                         f"k_err [{L['k']}]": np.nan, f"b [{L['h']}]": sd.h_eff,
                         f"b_err [{L['h']}]": sd.h_eff_err})
        return pd.DataFrame(rows)

    def summary(self) -> dict:
        ps = self.prepared
        methods = {}
        for name, res in (("acceleration", self.acceleration), ("energy", self.energy),
                          ("global", self.global_), ("stop_depth", self.stop_depth)):
            if res is not None:
                methods[name] = res.summary()
        return {"units": ps.units, "unit_labels": UNIT_LABELS[ps.units],
                "n_trajectories": len(ps), "mass": ps.mass, "g": ps.g,
                "smoothing": ps.smoothing, "methods": methods, "skipped": dict(self.skipped)}

    def save(self, out_dir, dpi: int = 110) -> list:
        """Write the tables (CSV) and plots (PNG) into ``out_dir`` atomically; returns the paths."""
        from ..fileio import atomic_path

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        written = []

        def table(df, name):
            p = out / name
            with atomic_path(p) as tmp:
                df.to_csv(tmp, index=False)
            written.append(p)

        def figure(fig, name):
            p = out / name
            with atomic_path(p, suffix=".png") as tmp:
                fig.savefig(tmp, dpi=dpi, format="png")
            written.append(p)

        table(self.to_frame(), "poncelet_fit.csv")
        table(self.trajectories_frame(), "trajectories.csv")
        if self.acceleration is not None:
            table(self.acceleration.to_frame(), "acceleration_bins.csv")
            figure(self.acceleration.plot("a_vs_v2"), "a_vs_v2.png")
            figure(self.acceleration.plot("fh"), "f_h_acceleration.png")
        if self.energy is not None:
            table(self.energy.to_frame(), "energy_profile.csv")
            figure(self.energy.plot("fh"), "f_h_energy.png")
        if self.global_ is not None:
            table(self.global_.to_frame(), "global_fit.csv")
            figure(self.global_.plot(), "global_fit.png")
        if self.stop_depth is not None:
            table(self.stop_depth.to_frame(), "stop_depth.csv")
            figure(self.stop_depth.plot(), "z_stop_vs_K0.png")
        return written


def fit_all(data, *, smoothing: Optional[Smoothing] = None, bins=12, fit_range=None,
            n_boot: int = 200, seed: int = 0, v_ref: str = "fit") -> PonceletFit:
    """Run every fit method; a method that needs more trajectories is skipped (reason kept).

    Bad trajectories (NaN, time not increasing, too few points), mixed masses and
    non-overlapping depth ranges raise :class:`~granimpact.errors.InputError`.
    """
    ps = prepare(data, smoothing)
    skipped = {}
    if len(ps) >= 3:
        _common_range(ps, 3, "fit")  # non-overlapping depth ranges are an input error
    results = {}
    calls = {
        "acceleration": lambda: fit_acceleration(ps, bins=bins, fit_range=fit_range,
                                                 n_boot=n_boot, seed=seed),
        "energy": lambda: fit_energy(ps, fit_range=fit_range, n_boot=n_boot, seed=seed),
        "global": lambda: fit_global(ps, z_range=fit_range, v_ref=v_ref),
        "stop_depth": lambda: fit_stop_depth(ps),
    }
    for name, call in calls.items():
        try:
            results[name] = call()
        except InputError as exc:
            results[name] = None
            skipped[name] = str(exc)
    if all(v is None for v in results.values()):
        raise InputError("fit: no method could run: " + "; ".join(f"{k}: {v}" for k, v in skipped.items()))
    return PonceletFit(prepared=ps, acceleration=results["acceleration"], energy=results["energy"],
                       global_=results["global"], stop_depth=results["stop_depth"], skipped=skipped)


__all__ = [
    "Trajectory", "TrajectorySet", "Smoothing", "Descent", "PreparedSet", "from_arrays",
    "load_csv", "load_runfile", "load_trajectories", "smooth", "descent", "prepare",
    "fit_acceleration", "fit_energy", "fit_global", "fit_stop_depth", "fit_all",
    "energy_regression", "AccelerationFit", "EnergyFit", "GlobalFit", "StopDepthFit",
    "PonceletFit", "UNIT_LABELS",
]
