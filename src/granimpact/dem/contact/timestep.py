"""Time-step bounds of velocity Verlet for the configured contacts.

Each contact mode is a damped oscillator: the normal mode of a pair (reduced mass m_eff) and
its tangential-rotational mode (a stuck contact: two disks of inertia m d^2/8 give the contact
point an effective mass m_eff / 3 on the tangential spring). For alpha != 1 the stiffness is
taken at the largest overlap of a collision at the reference speed. Two bounds come out:

* stability: the largest dt for which the integrator's amplification matrix of the stiffest
  mode (the engine's scheme: half kick, drift, force with the half-step velocity in the
  dashpot, half kick) has spectral radius <= 1;
* accuracy: the largest dt for which a binary collision integrated with that scheme rebounds
  with a restitution within 1 % of its dt -> 0 value, for each pair kind (for e < 0.05,
  within 5e-4).

A pair whose damping mode cannot give it its requested e at any dt (its dt -> 0 restitution
is below half the requested one, e.g. the paper's damping on the walls: overdamped, held by
the attractive dashpot) is left out of the accuracy bound: a smaller dt would not help it.
The accuracy warning is given once per process for each pair kind, parameters and dt.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from ...config import ContactConfig
from ...errors import InputError
from .damping import MODE_MASS_VELOCITY
from .table import (ETA_T_RATIO, GRAIN, INTRUDER, P_ALPHA, P_DAMP, P_K, P_KT,
                    P_MODE, WALL, ContactTable, pair_table)

ACCURACY = 0.01  # relative restitution error of the accuracy bound
E_FLOOR = 0.05  # below this e the error is judged in absolute terms (ACCURACY * E_FLOOR)
UNREACHABLE = 0.5  # dt -> 0 restitution below this fraction of the requested e: out of reach
_WARNED: set = set()  # (pair, its parameter row, dt) already warned about in this process


@dataclass(frozen=True)
class TimestepBounds:
    """``stability`` and ``accuracy`` (tau_c), the mode or pair that sets each, and the
    per-pair details (``modes[name]``: m_eff, stable_normal, stable_tangential, accurate,
    restitution (dt -> 0), requested_e, reachable)."""

    stability: float
    stability_mode: str
    accuracy: float
    accuracy_pair: str
    modes: dict = field(default_factory=dict)

    @property
    def unreachable(self) -> list[str]:
        """Pairs whose damping mode misses their requested e at any dt (not in ``accuracy``)."""
        return [n for n, m in self.modes.items() if not m["reachable"]]


def _scheme_matrix(w2: float, c: float, dt: float) -> np.ndarray:
    """One step of the engine's velocity Verlet on x'' = -w2 x - c v, state (x, v, a)."""
    h = 0.5 * dt
    # vh = v + h a; x1 = x + dt vh; a1 = -w2 x1 - c vh; v1 = vh + h a1
    vh = np.array([0.0, 1.0, h])
    x1 = np.array([1.0, 0.0, 0.0]) + dt * vh
    a1 = -w2 * x1 - c * vh
    v1 = vh + h * a1
    return np.array([x1, v1, a1])


def stable_dt(w2: float, c: float) -> float:
    """Largest dt (bisection, 1e-6 relative) with spectral radius <= 1 for one mode."""
    if w2 <= 0.0:
        return math.inf
    lo, hi = 0.0, 4.0 / math.sqrt(w2)
    if not math.isfinite(hi) or hi > 1e100:  # a vanishing stiffness (kt_ratio = 5e-324)
        return math.inf
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        with np.errstate(all="ignore"):
            m = _scheme_matrix(w2, c, mid)
        # a step whose matrix overflows (huge damping c dt) is not stable
        rho = max(abs(np.linalg.eigvals(m))) if np.all(np.isfinite(m)) else math.inf
        if rho <= 1.0 + 1e-12:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-6 * hi:
            break
    return lo


def _collision_e(k, alpha, mode, damp, m_eff, v, dt, t_c):
    """Restitution of a head-on collision (overlap x, speed v) integrated with the scheme;
    0 if the pair has not separated after 20 contact times (held by the attractive dashpot)."""
    sq = math.sqrt(m_eff * k)
    x, vel, acc = 0.0, v, 0.0
    h = 0.5 * dt
    for _ in range(int(20.0 * t_c / dt) + 10):
        vh = vel + h * acc
        x += dt * vh
        if x > 0.0:
            xa1 = 1.0 if alpha == 1.0 else x ** (alpha - 1.0)
            eta = damp * m_eff if mode == MODE_MASS_VELOCITY else damp * sq * math.sqrt(xa1)
            acc = -(k * xa1 * x + eta * vh) / m_eff
        else:
            acc = 0.0
            if vh < 0.0:
                return -vh / v
        vel = vh + h * acc
    return 0.0


def _x_max(k, alpha, m_eff, v):
    return ((alpha + 1.0) * m_eff * v * v / (2.0 * k)) ** (1.0 / (alpha + 1.0))


def _accurate_dt(k, alpha, mode, damp, m_eff, v, dt_stab):
    """Largest dt on a geometric grid (ratio 0.95) below which every grid point gives e
    within ACCURACY of the converged value (an absolute ACCURACY * E_FLOOR for e < E_FLOOR:
    a pair that barely rebounds has no meaningful relative error)."""
    w = math.sqrt(k * _x_max(k, alpha, m_eff, v) ** (alpha - 1.0) / m_eff)
    t_c = math.pi / w
    e_ref = _collision_e(k, alpha, mode, damp, m_eff, v, t_c / 2000.0, t_c)
    tol = ACCURACY * max(e_ref, E_FLOOR)
    dt = min(dt_stab, t_c)
    best, run = math.inf, 0
    while dt > t_c / 500.0:
        if abs(_collision_e(k, alpha, mode, damp, m_eff, v, dt, t_c) - e_ref) <= tol:
            if run == 0:
                best = dt
            run += 1
            if run == 8:
                return best, e_ref
        else:
            run = 0
        dt *= 0.95
    return (best if run else dt), e_ref


def pair_masses(state) -> dict:
    """Reduced masses (m) of the lightest pair of each kind present in a `State`: the two
    lightest grains, lightest grain and a wall particle (infinite mass), lightest grain and the
    lightest intruder, intruder and wall."""
    m = state.mass
    grains = m[state.kind == GRAIN]
    intr = m[state.kind == INTRUDER]
    has_wall = bool(np.any(state.kind == WALL))
    out = {}
    if grains.size:
        g = np.sort(grains)
        out["grain-grain"] = (GRAIN, GRAIN, g[0] * g[1] / (g[0] + g[1]) if g.size > 1 else g[0] / 2)
        if has_wall:
            out["grain-wall"] = (GRAIN, WALL, float(g[0]))
        if intr.size:
            mi = float(intr.min())
            out["grain-intruder"] = (GRAIN, INTRUDER, g[0] * mi / (g[0] + mi))
    if intr.size and has_wall:
        out["intruder-wall"] = (INTRUDER, WALL, float(intr.min()))
    return out


def timestep_bounds(contact: ContactConfig, masses: dict, speed: float = 1.0) -> TimestepBounds:
    """Bounds for ``masses`` {name: (kind_i, kind_j, m_eff)} (see `pair_masses`) and a
    collision speed ``speed`` (d/tau_c; matters for alpha != 1 only)."""
    key = tuple(sorted((n, a, b, float(me)) for n, (a, b, me) in masses.items()))
    return _bounds(contact.model_dump_json(), key, float(speed))


@lru_cache(maxsize=256)
def _bounds(contact_json: str, key: tuple, speed: float) -> TimestepBounds:
    cfg = ContactConfig.model_validate_json(contact_json)
    params = ContactTable(cfg).params
    requested = {(a, b): pp.e for (a, b), pp in pair_table(cfg).items()}
    modes = {}
    stab, stab_mode = math.inf, "none"
    acc, acc_pair = math.inf, "none"
    for name, a, b, m_eff in key:
        row = params[a, b]
        k, alpha, mode, damp = row[P_K], row[P_ALPHA], row[P_MODE], row[P_DAMP]
        x = _x_max(k, alpha, m_eff, speed)
        xa1 = x ** (alpha - 1.0)
        eta = damp * m_eff if mode == MODE_MASS_VELOCITY else damp * math.sqrt(m_eff * k * xa1)
        k_loc = alpha * k * xa1  # dF/dx at the largest overlap
        dt_n = stable_dt(k_loc / m_eff, eta / m_eff)
        m_t = m_eff / 3.0
        kt = row[P_KT] * xa1
        dt_t = stable_dt(kt / m_t, ETA_T_RATIO * eta / m_t) if kt > 0 else math.inf
        dt_acc, e_ref = _accurate_dt(k, alpha, mode, damp, m_eff, speed, min(dt_n, dt_t))
        e_req = requested.get((a, b), requested.get((b, a), 0.0))
        reachable = bool(e_ref >= UNREACHABLE * e_req)
        modes[name] = {"m_eff": m_eff, "stable_normal": dt_n, "stable_tangential": dt_t,
                       "accurate": dt_acc, "restitution": float(e_ref), "requested_e": e_req,
                       "reachable": reachable}
        for dt_s, label in ((dt_n, f"{name} normal"), (dt_t, f"{name} tangential-rotational")):
            if dt_s < stab:
                stab, stab_mode = dt_s, label
        if reachable and dt_acc < acc:
            acc, acc_pair = dt_acc, name
    return TimestepBounds(stab, stab_mode, acc, acc_pair, modes)


def check_timestep(dt: float, state, contact: ContactConfig) -> None:
    """InputError for a dt (tau_c) above the stability bound of the pairs of ``state``; a
    RuntimeWarning above the accuracy bound of a pair kind that can reach its e, naming the
    pairs and the dt that meets 1 % (once per process for each pair, parameters and dt). The
    collision speed for alpha != 1 is the fastest body's (at least 0.5 d/tau_c)."""
    speed = max(float(np.sqrt(np.max(np.sum(state.vel**2, axis=1)))) if state.n else 0.0, 0.5)
    b = timestep_bounds(contact, pair_masses(state), speed)
    if dt > b.stability:
        raise InputError(
            f"run.dt = {dt} tau_c is above the stability bound {b.stability:.4g} tau_c of the "
            f"stiffest contact mode ({b.stability_mode}); lower run.dt")
    if dt <= b.accuracy:
        return
    params = ContactTable(contact).params
    new = []
    for name, (a, bb, _) in sorted(pair_masses(state).items()):
        m = b.modes[name]
        key = (name, params[a, bb].tobytes(), round(m["accurate"], 6), dt)
        if m["reachable"] and dt > m["accurate"] and key not in _WARNED:
            _WARNED.add(key)
            new.append((name, m["accurate"]))
    if new:
        pairs = ", ".join(f"{n} (dt <= {d:.3g})" for n, d in new)
        worst = min(d for _, d in new)
        warnings.warn(
            f"run.dt = {dt} tau_c is above the accuracy bound of the {pairs} contacts: their "
            f"restitution is off by more than 1 %; run.dt <= {worst:.3g} tau_c meets 1 % "
            "(shown once per process)", RuntimeWarning, stacklevel=3)


__all__ = ["check_timestep", "TimestepBounds", "timestep_bounds", "pair_masses", "stable_dt"]
