"""Forward Poncelet model of impact: m z'' = m g - f(z) - h(z) z' |z'|.

Conventions: z is the depth, positive downward, z = 0 at first
contact; v = dz/dt > 0 while the intruder descends. f(z) is the static (depth-dependent) resistance
and h(z) the drag coefficient. Any consistent unit set works: SI (kg, m, s: f in N, h in kg/m, g in
m/s^2) or DEM units (m, d, tau_c). The default ``g = 9.81`` assumes SI.

Two layers:

* module-level pure functions for the common law f = f0 + k z, h = b (closed forms, vectorised over
  v0): :func:`K_linear`, :func:`v_linear`, :func:`z_stop_linear` (Lambert-W form, corrected),
  :func:`z_stop_lambert` (the raw Lambert-W expression), :func:`t_linear`,
  :func:`t_stop_linear`;
* :class:`PonceletLaw`, for the linear law (closed forms) or for general f(z), h(z) given as
  callables or tables (exact K-equation solution by quadrature).

Outside the bed (z < 0) a general law has f = h = 0 (free flight).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional, Union

import numpy as np
from scipy import integrate
from scipy.special import lambertw

from ..errors import InputError
from .poncelet_closed import (  # noqa: F401  (re-exported: the public names of this topic)
    ArrayLike, K_linear, Profile, relax_e1, relax_e2, t_linear, t_stop_linear, v_linear,
    z_stop_lambert, z_stop_linear, _check_params, _check_v0, _scalar_or_array, _time_integral
)


# ----------------------------------------------------------------------------------------------
# the law object
# ----------------------------------------------------------------------------------------------
@dataclass
class PredictedTrajectory:
    """A model trajectory sampled uniformly in time (also readable as a dict: ``tr["z"]``).

    t (T), z (L, depth, positive down), v = dz/dt (L/T), a = d^2z/dt^2 (L/T^2). ``z_stop`` and
    ``t_stop`` are the first stop (v = 0) of the model, inf if it never stops.
    """

    t: np.ndarray
    z: np.ndarray
    v: np.ndarray
    a: np.ndarray
    v0: float
    z_stop: float
    t_stop: float
    after_stop: str = "rest"

    def __getitem__(self, key):
        return getattr(self, key)

    def keys(self):
        return ["t", "z", "v", "a", "v0", "z_stop", "t_stop", "after_stop"]

    def to_frame(self):
        import pandas as pd

        return pd.DataFrame({"t": self.t, "z": self.z, "v": self.v, "a": self.a})


def _profile(spec, name, nonneg=False):
    """Turn a float, a callable or a (z, values) table into a vectorised function of z."""
    if callable(spec):
        def fn(z, _f=spec):
            z = np.asarray(z, dtype=float)
            try:
                out = np.asarray(_f(z), dtype=float)
                if out.shape != z.shape:
                    out = np.broadcast_to(out, z.shape).astype(float)
            except Exception:  # a scalar-only callable
                out = np.vectorize(lambda x: float(_f(x)), otypes=[float])(z)
            return out
        return fn, None
    if isinstance(spec, (tuple, list)) and len(spec) == 2:
        zt = np.asarray(spec[0], dtype=float)
        vt = np.asarray(spec[1], dtype=float)
        if zt.ndim != 1 or zt.shape != vt.shape or zt.size < 2:
            raise InputError(f"{name}: a table needs two 1-D arrays of equal length >= 2")
        if not (np.all(np.isfinite(zt)) and np.all(np.isfinite(vt))):
            raise InputError(f"{name}: table contains NaN or inf")
        if np.any(np.diff(zt) <= 0):
            raise InputError(f"{name}: table depths must be strictly increasing")
        if nonneg and np.any(vt < 0):
            raise InputError(f"{name}: values must be >= 0")
        return (lambda z, _z=zt, _v=vt: np.interp(np.asarray(z, float), _z, _v)), (zt[0], zt[-1])
    try:
        c = float(spec)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a number, a callable or a (z, values) table") from None
    if not np.isfinite(c) or (nonneg and c < 0):
        raise InputError(f"{name}: must be finite{' and >= 0' if nonneg else ''}, got {c}")
    return (lambda z, _c=c: np.full(np.shape(z), _c)), None


class PonceletLaw:
    """The Poncelet law m z'' = m g - f(z) - h(z) z'|z'| for one intruder of mass ``mass``.

    Parameters
    ----------
    mass : intruder mass (kg in SI, grain masses m in DEM units).
    f : static resistance f(z) (force units): a number, a vectorised or scalar callable of z, or a
        table ``(z_array, f_array)`` (linear interpolation, constant beyond the ends).
    h : drag coefficient h(z) >= 0 (mass/length), same forms as ``f``.
    g : gravity (9.81 m/s^2 by default; pass the DEM value for DEM units).
    z_max : largest depth explored for a general law; an intruder still moving there counts as
        never stopping (inf). Default 1000 length units.

    Use :meth:`linear` for f = f0 + k z, h = b: every method then uses the closed forms.
    """

    def __init__(self, mass, f: Profile = 0.0, h: Profile = 0.0, g: float = 9.81, *,
                 z_max: Optional[float] = None):
        if not (np.isfinite(mass) and mass > 0):
            raise InputError(f"mass: must be > 0, got {mass}")
        if not np.isfinite(g):
            raise InputError(f"g: must be finite, got {g}")
        self.mass = float(mass)
        self.g = float(g)
        self._f, _ = _profile(f, "f")
        self._h, _ = _profile(h, "h", nonneg=True)
        self.params: Optional[tuple] = None  # (f0, k, b) for the linear law
        self.z_max = float(z_max) if z_max is not None else 1000.0
        if not self.z_max > 0:
            raise InputError(f"z_max: must be > 0, got {z_max}")

    @classmethod
    def linear(cls, mass, f0: float = 0.0, k: float = 0.0, b: float = 0.0, g: float = 9.81):
        """The common law f = f0 + k z (k >= 0), h = b (b >= 0); closed forms are used."""
        _check_params(mass if np.isfinite(mass) else float("nan"), f0, k, b, g)
        law = cls(mass, f=lambda z: f0 + k * np.asarray(z, float), h=float(b), g=g)
        law.params = (float(f0), float(k), float(b))
        return law

    # -- profiles (zero above the surface) ------------------------------------------------------
    def f(self, z):
        """Static resistance f(z); 0 for z < 0 (above the bed)."""
        z = np.asarray(z, dtype=float)
        return _scalar_or_array(np.where(z >= 0, self._f(np.maximum(z, 0.0)), 0.0))

    def h(self, z):
        """Drag coefficient h(z); 0 for z < 0."""
        z = np.asarray(z, dtype=float)
        return _scalar_or_array(np.where(z >= 0, self._h(np.maximum(z, 0.0)), 0.0))

    @property
    def is_linear(self) -> bool:
        return self.params is not None

    def __repr__(self):
        if self.is_linear:
            f0, k, b = self.params
            return f"PonceletLaw.linear(mass={self.mass}, f0={f0}, k={k}, b={b}, g={self.g})"
        return f"PonceletLaw(mass={self.mass}, f=<profile>, h=<profile>, g={self.g})"

    # -- general law: S(z), Q(z) with K(z; K0) = K0 exp(-G) + Q ---------------------------------
    def _solve_GQ(self, z_end, K0_max=None):
        """Integrate G' = 2h/m, Q' = m g - f - (2h/m) Q from 0 (exact K-equation solution).

        K(z; K0) = K0 e^{-G(z)} + Q(z) with Q = int_0^z (m g - f) e^{-(G(z) - G(z'))} dz' is
        the exact K equation with the integrating factor moved inside (no overflow). Stops at the
        first zero of K(z; K0_max) when K0_max is given (every smaller K0 stops shallower, since
        K grows with K0).
        """
        m, g = self.mass, self.g

        def rhs(z, y):
            hz = float(self.h(z))
            return [2.0 * hz / m, m * g - float(self.f(z)) - 2.0 * hz / m * y[1]]

        events = None
        if K0_max is not None:
            def stop(z, y):
                return K0_max * math.exp(-y[0]) + y[1]
            stop.terminal = True
            stop.direction = -1
            events = [stop]
        sol = integrate.solve_ivp(rhs, (0.0, z_end), [0.0, 0.0], method="DOP853", rtol=1e-11,
                                  atol=1e-14, dense_output=True, events=events)
        if not sol.success:
            raise RuntimeError(f"K-equation integration failed: {sol.message}")
        return sol

    def _K_general(self, sol, z, K0):
        y = sol.sol(np.ravel(z))
        G = y[0].reshape(np.shape(z))
        Q = y[1].reshape(np.shape(z))
        return K0 * np.exp(-G) + Q

    def _z_stop_general(self, v0):
        v0 = _check_v0(v0)
        K0 = 0.5 * self.mass * v0**2
        out = np.full(K0.shape, np.inf)
        A0 = float(self.f(0.0)) - self.mass * self.g
        at_rest = (K0 == 0) & (A0 >= 0)
        out[at_rest] = 0.0
        todo = ~at_rest
        if not np.any(todo):
            return out, None
        sol = self._solve_GQ(self.z_max, K0_max=float(np.max(K0[todo])))
        # bracket the first sign change of K on a grid refined from the solver's own steps
        zg = np.unique(np.concatenate([np.linspace(lo_, hi_, 9)
                                       for lo_, hi_ in zip(sol.t[:-1], sol.t[1:])]))
        Kg = self._K_general(sol, zg[None, :], K0[todo][:, None])
        below = Kg <= 0
        has = below.any(axis=1)
        j = np.argmax(below, axis=1)
        lo = np.where(has, zg[np.maximum(j - 1, 0)], np.nan)
        hi = np.where(has, zg[j], np.nan)
        K0t = K0[todo]
        for _ in range(80):  # vectorised bisection down to machine precision
            mid = 0.5 * (lo + hi)
            Km = self._K_general(sol, np.where(has, mid, 0.0), K0t)
            lo = np.where(has & (Km > 0), mid, lo)
            hi = np.where(has & (Km <= 0), mid, hi)
        res = np.where(has, 0.5 * (lo + hi), np.inf)
        if sol.status == 1:  # the terminal event located the stop of the largest K0 itself
            res = np.where(~has & (K0t == K0t.max()), sol.t_events[0][0], res)
        res = np.where(has & (j == 0), 0.0, res)
        out[todo] = res
        return out, sol

    # -- public API ------------------------------------------------------------------------------
    def z_stop(self, v0):
        """Stopping depth (first v = 0) for impact speed(s) v0 >= 0; inf if it never stops."""
        if self.is_linear:
            return z_stop_linear(self.mass, *self.params, v0, g=self.g)
        return _scalar_or_array(self._z_stop_general(v0)[0])

    def t_stop(self, v0):
        """Stopping time for impact speed(s) v0; inf if it never stops."""
        if self.is_linear:
            return t_stop_linear(self.mass, *self.params, v0, g=self.g)
        zs, sol = self._z_stop_general(v0)
        return _scalar_or_array(self._t_general(zs, zs, _check_v0(v0), sol))

    def K(self, z, v0):
        """Kinetic energy at depth z (>= 0) on the way down; 0 beyond z_stop (at rest there)."""
        z = np.asarray(z, dtype=float)
        if np.any(z < 0) or not np.all(np.isfinite(z)):
            raise InputError("z: depths must be finite and >= 0")
        v0 = _check_v0(v0)
        zs = np.asarray(self.z_stop(v0), dtype=float)
        if self.is_linear:
            K = np.asarray(K_linear(self.mass, *self.params, v0, z, g=self.g))
        else:
            zmax = float(np.max(z)) if z.size else 0.0
            sol = self._solve_GQ(max(zmax, 1e-300))
            zb, K0 = np.broadcast_arrays(z, 0.5 * self.mass * v0**2)
            K = self._K_general(sol, zb, K0)
        K = np.where(np.broadcast_to(z, np.shape(K)) > zs, 0.0, np.maximum(K, 0.0))
        return _scalar_or_array(K)

    def v(self, z, v0):
        """Speed at depth z on the way down (0 beyond z_stop)."""
        return _scalar_or_array(np.sqrt(2.0 * np.asarray(self.K(z, v0)) / self.mass))

    def t(self, z, v0):
        """Time at which depth z is first reached (inf beyond z_stop)."""
        if self.is_linear:
            return t_linear(self.mass, *self.params, v0, z, g=self.g)
        z = np.asarray(z, dtype=float)
        if np.any(z < 0) or not np.all(np.isfinite(z)):
            raise InputError("z: depths must be finite and >= 0")
        v0 = _check_v0(v0)
        zs, sol = self._z_stop_general(v0)
        z, zs, v0 = np.broadcast_arrays(z, zs, v0)
        if sol is None or (np.all(np.isinf(zs)) and np.max(z) > sol.t[-1]):
            sol = self._solve_GQ(max(float(np.max(z)), 1e-300))
        t = self._t_general(z, zs, v0, sol)
        return _scalar_or_array(np.where(z > zs, np.inf, np.where(z == 0, 0.0, t)))

    def _t_general(self, z, zs, v0, sol):
        if sol is None:
            return np.zeros(np.broadcast(z, zs).shape)
        m = self.mass

        def speed(zq, v0b):
            K = self._K_general(sol, np.clip(zq, 0.0, sol.t[-1]), 0.5 * m * v0b**2)
            return np.sqrt(np.maximum(2.0 * K / m, 0.0))

        t = _time_integral(z, zs, v0, speed)
        return np.where(np.asarray(zs) == 0, 0.0, t)

    def acceleration(self, z, v):
        """a = g - f(z)/m - h(z) v|v|/m (rebound-safe drag)."""
        z = np.asarray(z, dtype=float)
        v = np.asarray(v, dtype=float)
        return self.g - (np.asarray(self.f(z)) + np.asarray(self.h(z)) * v * np.abs(v)) / self.mass

    def trajectory(self, v0: float, t_max: Optional[float] = None, n: int = 1001,
                   after_stop: str = "rest") -> PredictedTrajectory:
        """Integrate z(t) from z = 0 at speed v0 (DOP853, rtol 1e-10) with the drag -h v|v|.

        ``t_max`` defaults to t_stop (required when the law never stops). ``after_stop``:
        ``"rest"`` keeps the intruder at z_stop after its first stop (f acts as a resistance that
        cannot push it back: the Poncelet reading); ``"continue"`` goes on
        integrating the ODE as written, f then acting as a depth-dependent force (rebound when
        f(z_stop) > m g). Returns n samples uniform in [0, t_max].
        """
        v0 = float(v0)
        if not (np.isfinite(v0) and v0 >= 0):
            raise InputError(f"v0: must be finite and >= 0, got {v0}")
        if after_stop not in ("rest", "continue"):
            raise InputError(f"after_stop: must be 'rest' or 'continue', got {after_stop!r}")
        if int(n) < 2:
            raise InputError(f"n: need at least 2 samples, got {n}")
        zs = float(self.z_stop(v0))
        ts = float(self.t_stop(v0))
        if t_max is None:
            if not np.isfinite(ts):
                raise InputError("t_max: required, because this law never stops the intruder")
            t_max = ts
        t_max = float(t_max)
        if not (np.isfinite(t_max) and t_max >= 0):
            raise InputError(f"t_max: must be finite and >= 0, got {t_max}")
        t = np.linspace(0.0, t_max, int(n))

        def rhs(_t, y):
            return [y[1], float(self.acceleration(y[0], y[1]))]

        if zs == 0.0 and v0 == 0.0:
            z = np.zeros_like(t)
            v = np.zeros_like(t)
        else:
            events = None
            if after_stop == "rest":
                def stopped(_t, y):
                    return y[1]
                stopped.terminal = True
                stopped.direction = -1
                events = [stopped]
            t_end = t_max if t_max > 0 else 1e-300
            sol = integrate.solve_ivp(rhs, (0.0, t_end), [0.0, v0], method="DOP853", rtol=1e-10,
                                      atol=1e-12, dense_output=True, events=events)
            if not sol.success:
                raise RuntimeError(f"trajectory integration failed: {sol.message}")
            t_last = sol.t[-1]
            y = sol.sol(np.minimum(t, t_last))
            z, v = y[0], y[1]
            if after_stop == "rest" and t_last < t_max:  # at rest after the first stop
                z = np.where(t >= t_last, sol.y[0][-1], z)
                v = np.where(t >= t_last, 0.0, v)
        a = np.asarray(self.acceleration(z, v), dtype=float)
        if after_stop == "rest" and np.isfinite(ts):
            a = np.where(t >= ts, 0.0, a)
        return PredictedTrajectory(t=t, z=np.asarray(z), v=np.asarray(v), a=a, v0=v0, z_stop=zs,
                                   t_stop=ts, after_stop=after_stop)


__all__ = [
    "PonceletLaw",
    "PredictedTrajectory",
    "K_linear",
    "v_linear",
    "z_stop_linear",
    "z_stop_lambert",
    "t_linear",
    "t_stop_linear",
]
