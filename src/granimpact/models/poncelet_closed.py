"""Closed forms of the Poncelet law for f = f0 + k z, h = b: K(z), v(z), z_stop, t(z), t_stop, with their input checks and stable helpers (any consistent units)."""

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
def relax_e1(x):
    """(1 - exp(-x)) / x, equal to 1 at x = 0 (stable)."""
    x = np.asarray(x, dtype=float)
    small = np.abs(x) < 1e-12
    xs = np.where(small, 1.0, x)
    return np.where(small, 1.0 - 0.5 * x, -np.expm1(-xs) / xs)


def relax_e2(x):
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
    """Kinetic energy K(z) for f = f0 + k z, h = b, from K(0) = m v0^2 / 2.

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
    K = K0 * np.exp(-c2z) + (m * g - f0) * z * relax_e1(c2z) - k * z**2 * relax_e2(c2z)
    return _scalar_or_array(K)


def v_linear(m, f0, k, b, v0, z, g=9.81):
    """Speed v(z) = sqrt(2 K(z)/m) on the way down (0 where K <= 0). Units L/T."""
    K = np.asarray(K_linear(m, f0, k, b, v0, z, g))
    return _scalar_or_array(np.sqrt(np.maximum(2.0 * K / m, 0.0)))


def z_stop_lambert(m, f0, k, b, v0, g=9.81):
    """Raw Lambert-W expression of the stopping depth, for k > 0 and b > 0.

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
    * b > 0, k = 0: z = (m/2b) ln[1 + (2b/m) K0/(f0 - m g)]; inf if f0 <= m g.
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
    * b > 0, k = 0: t = m / sqrt(b (f0 - m g)) * arctan(v0 sqrt(b/(f0 - m g)));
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


