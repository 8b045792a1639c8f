"""Forward Poncelet model of impact: m z'' = m g - f(z) - h(z) z' |z'|.

Conventions (docs/theory.md §1.1-1.2): z is the depth, positive downward, z = 0 at first
contact; v = dz/dt > 0 while the intruder descends. f(z) is the static (depth-dependent) resistance
and h(z) the drag coefficient. Any consistent unit set works: SI (kg, m, s: f in N, h in kg/m, g in
m/s^2) or DEM units (m, d, tau_c). The default ``g = 9.81`` assumes SI.

Two layers:

* module-level pure functions for the common law f = f0 + k z, h = b (closed forms, vectorised over
  v0): :func:`K_linear`, :func:`v_linear`, :func:`z_stop_linear` (Lambert-W form, the corrected
  docs/theory.md §1.2 item 5), :func:`z_stop_lambert` (the raw Lambert-W expression), :func:`t_linear`,
  :func:`t_stop_linear`;
* :class:`PonceletLaw`, for the linear law (closed forms) or for general f(z), h(z) given as
  callables or tables (exact K-equation solution by quadrature, docs/theory.md §1.2 item 3).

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

ArrayLike = Union[float, np.ndarray]
Profile = Union[float, Callable, tuple]

# Gauss-Legendre nodes on [0, 1] for the time quadratures (see _time_integral).
_GL_N = 96
_GL_X, _GL_W = np.polynomial.legendre.leggauss(_GL_N)
_GL_X = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W


# ----------------------------------------------------------------------------------------------
# validation helpers
# ----------------------------------------------------------------------------------------------
def _check_params(m, f0, k, b, g):
    for name, val in (("m", m), ("f0", f0), ("k", k), ("b", b), ("g", g)):
        if not np.isfinite(val):
            raise InputError(f"{name}: must be a finite number, got {val}")
    if not m > 0:
        raise InputError(f"m (intruder mass): must be > 0, got {m}")
    if k < 0:
        raise InputError(f"k (slope of f(z)): must be >= 0, got {k}")
    if b < 0:
        raise InputError(f"b (drag coefficient h): must be >= 0, got {b}")
    return float(m), float(f0), float(k), float(b), float(g)


def _check_v0(v0):
    v0 = np.asarray(v0, dtype=float)
    if not np.all(np.isfinite(v0)) or np.any(v0 < 0):
        raise InputError(f"v0 (impact speed): must be finite and >= 0, got {v0}")
    return v0


def _scalar_or_array(x):
    x = np.asarray(x, dtype=float)
    return float(x) if x.ndim == 0 else x


# ----------------------------------------------------------------------------------------------
# stable helper functions
# ----------------------------------------------------------------------------------------------
def _E1(x):
    """(1 - exp(-x)) / x, equal to 1 at x = 0 (stable)."""
    x = np.asarray(x, dtype=float)
    small = np.abs(x) < 1e-12
    xs = np.where(small, 1.0, x)
    return np.where(small, 1.0 - 0.5 * x, -np.expm1(-xs) / xs)


def _E2(x):
    """(x - 1 + exp(-x)) / x^2, equal to 1/2 at x = 0 (series below |x| = 1e-2, error < 1e-15)."""
    x = np.asarray(x, dtype=float)
    small = np.abs(x) < 1e-2
    xs = np.where(small, 1.0, x)
    series = 0.5 + x * (-1 / 6 + x * (1 / 24 + x * (-1 / 120 + x * (1 / 720 - x / 5040))))
    return np.where(small, series, (xs + np.expm1(-xs)) / xs**2)


# ----------------------------------------------------------------------------------------------
# closed forms for f = f0 + k z, h = b
# ----------------------------------------------------------------------------------------------
def K_linear(m, f0, k, b, v0, z, g=9.81):
    """Kinetic energy K(z) for f = f0 + k z, h = b, from K(0) = m v0^2 / 2 (docs/theory.md §1.2 item 4).

    ``K = (K0 - c1) exp(-c2 z) + c1 - c3 z``, written as
    ``K0 e^{-c2 z} + (m g - f0) z E1(c2 z) - k z^2 E2(c2 z)`` (c2 = 2b/m), which is stable for
    b -> 0 (no drag: K = K0 + (m g - f0) z - k z^2/2) and k -> 0. This is the formal solution of the
    K-equation; it is negative beyond z_stop (the intruder never gets there). Units: K in m*L^2/T^2
    (J in SI). Broadcasts over v0 and z.
    """
    m, f0, k, b, g = _check_params(m, f0, k, b, g)
    v0 = _check_v0(v0)
    z = np.asarray(z, dtype=float)
    K0 = 0.5 * m * v0**2
    c2z = (2.0 * b / m) * z
    K = K0 * np.exp(-c2z) + (m * g - f0) * z * _E1(c2z) - k * z**2 * _E2(c2z)
    return _scalar_or_array(K)


def v_linear(m, f0, k, b, v0, z, g=9.81):
    """Speed v(z) = sqrt(2 K(z)/m) on the way down (0 where K <= 0). Units L/T."""
    K = np.asarray(K_linear(m, f0, k, b, v0, z, g))
    return _scalar_or_array(np.sqrt(np.maximum(2.0 * K / m, 0.0)))


def z_stop_lambert(m, f0, k, b, v0, g=9.81):
    """Raw Lambert-W expression of the stopping depth, for k > 0 and b > 0 (docs/theory.md §1.2 item 5).

    ``z_stop = c1/c3 + W0( (c2/c3) (K0 - c1) exp(-c2 c1/c3) ) / c2``. The principal branch W0 is the
    right one for every K0 >= 0: for K0 > c1 the argument is positive and W0 is the only real
    branch; for K0 < c1 (argument in [-1/e, 0)) K(z) is concave with roots on both sides of its
    maximum and W0 >= -1 >= W_-1 gives the deeper (positive) one. For large arguments W0 is taken
    from its asymptotic equation w + ln w = ln x (no overflow). The expression loses digits to
    cancellation when |c1/c3| >> z_stop (small k); :func:`z_stop_linear` polishes it.
    """
    m, f0, k, b, g = _check_params(m, f0, k, b, g)
    if not (k > 0 and b > 0):
        raise InputError("z_stop_lambert: needs k > 0 and b > 0 (use z_stop_linear otherwise)")
    v0 = _check_v0(v0)
    shape = v0.shape
    K0 = 0.5 * m * np.atleast_1d(v0).astype(float) ** 2
    c2 = 2.0 * b / m
    c1 = ((m * g - f0) * c2 + k) / c2**2
    c3 = k / c2
    zstar = c1 / c3  # = (m g - f0)/k + 1/c2
    p = c2 * zstar
    d = K0 - c1
    w = np.zeros_like(K0)
    pos = d > 0
    if np.any(pos):
        lnx = math.log(c2 / c3) + np.log(d[pos]) - p
        wpos = np.empty_like(lnx)
        big = lnx > 600.0  # exp would overflow: solve w + ln w = ln x by Newton instead
        wpos[~big] = lambertw(np.exp(lnx[~big]), 0).real
        if np.any(big):
            L = lnx[big]
            ww = L - np.log(L)
            for _ in range(50):
                step = (ww + np.log(ww) - L) / (1.0 + 1.0 / ww)
                ww = ww - step
                if np.all(np.abs(step) <= 1e-15 * np.abs(ww)):
                    break
            wpos[big] = ww
        w[pos] = wpos
    neg = ~pos
    if np.any(neg):
        # here c1 > K0 >= 0, so p = c2^2 c1 / k > 0 and exp(-p) <= 1 cannot overflow
        x = (c2 / c3) * d[neg] * math.exp(-p)
        x = np.maximum(x, -1.0 / math.e)  # rounding can push x a hair below the branch point
        w[neg] = lambertw(x, 0).real
    z = (zstar + w / c2).reshape(shape)
    return _scalar_or_array(z)


def z_stop_linear(m, f0, k, b, v0, g=9.81):
    """Stopping depth for f = f0 + k z, h = b: the first root of K(z) = 0 (units L).

    * b = 0, k = 0: z = K0/(f0 - m g); never stops (inf) if f0 <= m g.
    * b = 0, k > 0: positive root of K0 + (m g - f0) z - k z^2/2 = 0.
    * b > 0, k = 0: z = (m/2b) ln[1 + (2b/m) K0/(f0 - m g)] (docs/theory.md §1.2 item 6); inf if f0 <= m g.
    * b > 0, k > 0: the Lambert-W form (:func:`z_stop_lambert`), polished by Newton steps on the
      closed-form K(z) (quadratic convergence; fixes the cancellation at small k).

    v0 = 0 with f0 >= m g gives 0 (the intruder rests on the surface). Vectorised over v0.
    """
    m, f0, k, b, g = _check_params(m, f0, k, b, g)
    v0 = _check_v0(v0)
    K0 = 0.5 * m * v0**2
    A = f0 - m * g  # net static resistance at the surface
    c2 = 2.0 * b / m
    with np.errstate(divide="ignore", invalid="ignore"):
        if b == 0 and k == 0:
            z = K0 / A if A > 0 else np.full_like(K0, np.inf)
        elif b == 0:
            disc = np.sqrt(A * A + 2.0 * k * K0)
            z = 2.0 * K0 / (disc + A) if A > 0 else (disc - A) / k
        elif k == 0:
            z = np.log1p(c2 * K0 / A) / c2 if A > 0 else np.inf * np.ones_like(K0)
        else:
            z = np.asarray(z_stop_lambert(m, f0, k, b, v0, g), dtype=float)
            z = _newton_polish(m, f0, k, b, v0, g, z)
    z = np.asarray(z, dtype=float)
    z = np.where((K0 == 0) & (A >= 0), 0.0, z)
    return _scalar_or_array(z)


def _newton_polish(m, f0, k, b, v0, g, z, iters=8):
    """Newton steps on K(z) = 0 with K'(z) = m g - f(z) - (2b/m) K (the K-equation itself)."""
    z = np.array(z, dtype=float, copy=True)
    for _ in range(iters):
        K = np.asarray(K_linear(m, f0, k, b, v0, z, g))
        dK = m * g - f0 - k * z - (2.0 * b / m) * K
        ok = np.isfinite(z) & (dK < 0)
        step = np.where(ok, K / np.where(ok, dK, 1.0), 0.0)
        z = np.where(ok, np.maximum(z - step, 0.0), z)
        if np.all(np.abs(step) <= 4e-16 * np.abs(z)):
            break
    return z


def t_stop_linear(m, f0, k, b, v0, g=9.81):
    """Stopping time for f = f0 + k z, h = b (units T). Vectorised over v0.

    Closed forms where they exist:

    * b = 0, k = 0: t = m v0/(f0 - m g) (constant deceleration);
    * b = 0, k > 0: harmonic motion about z_eq = (m g - f0)/k with w = sqrt(k/m):
      t = [pi/2 + atan2(z_eq w, v0)] / w;
    * b > 0, k = 0: t = m / sqrt(b (f0 - m g)) * arctan(v0 sqrt(b/(f0 - m g))) (docs/theory.md §1.2 item 6);
    * b > 0, k > 0: no closed form; Gauss-Legendre quadrature of t = int dz / v(z) with the
      square-root end point singularity removed (see :func:`t_linear`).

    inf where the intruder never stops.
    """
    m, f0, k, b, g = _check_params(m, f0, k, b, g)
    v0 = _check_v0(v0)
    A = f0 - m * g
    zs = np.asarray(z_stop_linear(m, f0, k, b, v0, g), dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        if b == 0 and k == 0:
            t = np.where(A > 0, m * v0 / (A if A > 0 else 1.0), np.inf)
        elif b == 0:
            w = math.sqrt(k / m)
            t = (0.5 * math.pi + np.arctan2(-A / k * w, v0)) / w
        elif k == 0:
            if A > 0:
                t = m / math.sqrt(b * A) * np.arctan(v0 * math.sqrt(b / A))
            else:
                t = np.full_like(v0, np.inf)
        else:
            t = _time_integral(zs, zs, v0, _linear_speed(m, f0, k, b, g))
    t = np.where(zs == 0, 0.0, np.where(np.isinf(zs), np.inf, t))
    return _scalar_or_array(t)


def t_linear(m, f0, k, b, v0, z, g=9.81):
    """Time t(z) at which depth z is first reached, f = f0 + k z, h = b (units T).

    inf for z beyond z_stop. Closed forms for b = 0 and for k = 0; otherwise quadrature.
    With A = f0 - m g and v = v(z):

    * b = 0, k = 0: t = 2 z / (v0 + v);
    * b = 0, k > 0: t = [phi + asin((z - z_eq) w / R)] / w, R = sqrt(v0^2 + (z_eq w)^2),
      phi = atan2(z_eq w, v0);
    * b > 0, k = 0, A > 0: t = m/sqrt(bA) [atan(v0 s) - atan(v s)], s = sqrt(b/A);
    * b > 0, k = 0, A < 0 (terminal speed vt = sqrt(-A/b)): t = z/vt + m/(b vt) ln((vt+v)/(vt+v0));
    * b > 0, k = 0, A = 0: t = 2 expm1(b z/m) / (c2 v0), c2 = 2b/m.

    Broadcasts over v0 and z.
    """
    m, f0, k, b, g = _check_params(m, f0, k, b, g)
    v0 = _check_v0(v0)
    z = np.asarray(z, dtype=float)
    if np.any(z < 0) or not np.all(np.isfinite(z)):
        raise InputError("z: depths must be finite and >= 0")
    v0b, z = np.broadcast_arrays(v0, z)
    A = f0 - m * g
    zs = np.asarray(z_stop_linear(m, f0, k, b, v0b, g), dtype=float)
    v = np.asarray(v_linear(m, f0, k, b, v0b, np.minimum(z, np.where(np.isfinite(zs), zs, z)), g))
    with np.errstate(divide="ignore", invalid="ignore"):
        if b == 0 and k == 0:
            t = 2.0 * z / (v0b + v)
        elif b == 0:
            w = math.sqrt(k / m)
            zeq = -A / k
            R = np.hypot(v0b, zeq * w)
            phi = np.arctan2(zeq * w, v0b)
            t = (phi + np.arcsin(np.clip((z - zeq) * w / R, -1.0, 1.0))) / w
        elif k == 0 and A > 0:
            s = math.sqrt(b / A)
            # atan(x) - atan(y) = atan((x - y)/(1 + x y)) for x, y >= 0 (no cancellation)
            t = m / math.sqrt(b * A) * np.arctan((v0b - v) * s / (1.0 + v0b * v * s * s))
        elif k == 0 and A < 0:
            vt = math.sqrt(-A / b)
            t = z / vt + m / (b * vt) * np.log((vt + v) / (vt + v0b))
        elif k == 0:
            c2 = 2.0 * b / m
            t = 2.0 * np.expm1(0.5 * c2 * z) / (c2 * v0b)
        else:
            t = _time_integral(z, zs, v0b, _linear_speed(m, f0, k, b, g))
    t = np.where(z > zs, np.inf, np.where(z == 0, 0.0, t))
    return _scalar_or_array(t)


def _linear_speed(m, f0, k, b, g):
    """speed(zq, v0) = sqrt(2 K(zq)/m) of the linear law, for :func:`_time_integral`."""

    def speed(zq, v0b):
        K = np.asarray(K_linear(m, f0, k, b, v0b, zq, g))
        return np.sqrt(np.maximum(2.0 * K / m, 0.0))

    return speed


def _time_integral(z, zs, v0, speed):
    """t(z) = int_0^z dz'/v(z') for z <= z_stop, with the square-root singularities removed.

    For z <= z_stop/2 (or z_stop = inf): z' = z s^2 on s in [0, 1] (regular even when v0 = 0).
    Otherwise t = t_stop - int_z^{z_stop}, with z' = z_stop - (z_stop - z) s^2 (v ~ s near the stop),
    and t_stop = int_0^{z_stop/2} + int_{z_stop/2}^{z_stop}. Each piece is a smooth integrand in s,
    integrated with 96-point Gauss-Legendre. ``speed(zq, v0b)`` returns v at depths zq (shape
    z.shape + (N,)) for impact speeds v0b (shape z.shape + (1,)).
    """
    z, zs, v0 = np.broadcast_arrays(np.asarray(z, float), np.asarray(zs, float),
                                    np.asarray(v0, float))
    s = _GL_X
    wq = _GL_W
    v0b = v0[..., None]

    def forward(zz):
        zq = zz[..., None] * s**2
        with np.errstate(divide="ignore", invalid="ignore"):
            integrand = 2.0 * zz[..., None] * s / speed(zq, v0b)
        return np.sum(integrand * wq, axis=-1)

    def backward(zz, zend):
        dz = (zend - zz)[..., None]
        zq = zend[..., None] - dz * s**2
        with np.errstate(divide="ignore", invalid="ignore"):
            integrand = 2.0 * dz * s / speed(zq, v0b)
        return np.sum(np.where(dz > 0, integrand, 0.0) * wq, axis=-1)

    finite = np.isfinite(zs)
    half = np.where(finite, 0.5 * zs, np.inf)
    t_fwd = forward(np.where(z <= half, z, 0.0))
    zs_f = np.where(finite, zs, 0.0)
    t_stop = forward(0.5 * zs_f) + backward(0.5 * zs_f, zs_f)
    t_bwd = t_stop - backward(np.where(finite, np.minimum(z, zs_f), 0.0), zs_f)
    return np.where(z <= half, t_fwd, t_bwd)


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
        docs/theory.md §1.2 item 3 with the integrating factor moved inside (no overflow). Stops at the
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
        cannot push it back: the Poncelet reading, docs/theory.md §4 item 10); ``"continue"`` goes on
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
