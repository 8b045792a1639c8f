"""Smoothing of z(t) and the descending part of each trajectory (impact to first stop)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np

from ...errors import InputError
from .data import Labelled, MIN_DESCENT_POINTS, Trajectory, TrajectorySet, UNIT_LABELS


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
class PreparedSet(Labelled):
    """The descents of a trajectory set, with the smoothing used."""

    descents: list
    mass: float
    g: float
    units: str
    smoothing: dict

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


#: The automatic filter width is 1/8 of the deceleration time: from the impact to the deepest
#: (raw) point, unless the intruder creeps. A DEM intruder that creeps on at f ~ m g takes
#: longer for its last (1 - AUTO_DEPTH_FRACTION) of depth than for the rest, and reaches its
#: deepest point only at the end of the record; a window that long flattens the deceleration
#: it should resolve, so there the time to AUTO_DEPTH_FRACTION of the depth is used. A
#: trajectory that stops (experiments, the Poncelet law itself) keeps the full time: near the
#: stop a shorter window on noisy data biases f0.
AUTO_DEPTH_FRACTION = 0.9


def _auto_window(t, z):
    """1/8 of the time from the (raw) impact to the (raw) deepest point, or to the first depth
    of 0.9 z_max when the last tenth of the depth takes longer than the rest (creep)."""
    after = np.nonzero(z >= 0)[0]
    i0 = int(after[0]) if after.size else 0
    i_max = i0 + int(np.argmax(z[i0:]))
    zmax = float(z[i_max])
    i_frac = i0 + int(np.argmax(z[i0:] >= AUTO_DEPTH_FRACTION * zmax))
    creeps = (t[i_max] - t[i_frac]) > (t[i_frac] - t[i0])
    i1 = i_frac if creeps else i_max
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

