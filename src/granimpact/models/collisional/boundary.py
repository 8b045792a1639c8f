"""Boundary pieces of a shape (segments, ellipse arcs, curves) and the lower part of a rotated boundary, C(x, theta), in m."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import integrate, optimize

from ..._util.validation import check_positive
from ...errors import InputError


#: Areal density of the paper's bronze sheet: 8.91 g/cm^3 x 0.23 cm, in kg/m^2.
BRONZE_AREAL_DENSITY = 8910.0 * 0.0023
#: Tip radius of the paper's triangular noses (m).
PAPER_TIP_RADIUS = 1.5e-3

_GL_X, _GL_W = np.polynomial.legendre.leggauss(64)


def rotate(x, z, theta: float):
    """Rotate points (or tangent vectors) by ``theta`` (rad) about ŷ."""
    c, s = math.cos(theta), math.sin(theta)
    return x * c + z * s, -x * s + z * c


# --------------------------------------------------------------------------------------------
# Boundary pieces
# --------------------------------------------------------------------------------------------
class Segment:
    """Straight edge from ``p0`` to ``p1`` (m)."""

    curved = False

    def __init__(self, p0, p1):
        self.p0 = np.asarray(p0, float)
        self.p1 = np.asarray(p1, float)

    def point(self, u):
        u = np.asarray(u, float)
        return self.p0[0] + u * (self.p1[0] - self.p0[0]), self.p0[1] + u * (self.p1[1] - self.p0[1])

    def deriv(self, u):
        u = np.asarray(u, float)
        d = self.p1 - self.p0
        return np.full_like(u, d[0]), np.full_like(u, d[1])

    def transformed(self, theta=0.0, dx=0.0, dz=0.0):
        """The piece shifted by (dx, dz), then rotated by theta."""
        return Segment(rotate(self.p0[0] + dx, self.p0[1] + dz, theta),
                       rotate(self.p1[0] + dx, self.p1[1] + dz, theta))

    def moments(self):
        return _gl_moments(self, 3)  # polynomial integrands of degree <= 4: 3 nodes are exact


class EllipseArc:
    """Arc ``x = cx - ax cos t, z = cz + az sin t`` for t from t0 to t1 (t0 < t1), rotated by phi.

    With t increasing the arc runs left to right across its bottom (t = pi/2).
    """

    curved = True

    def __init__(self, center, ax, az, t0, t1, phi=0.0):
        self.c = np.asarray(center, float)
        self.ax, self.az, self.t0, self.t1, self.phi = float(ax), float(az), float(t0), float(t1), phi

    def _t(self, u):
        return self.t0 + np.asarray(u, float) * (self.t1 - self.t0)

    def point(self, u):
        t = self._t(u)
        x, z = rotate(-self.ax * np.cos(t), self.az * np.sin(t), self.phi)
        return self.c[0] + x, self.c[1] + z

    def deriv(self, u):
        t, dt = self._t(u), self.t1 - self.t0
        return rotate(self.ax * np.sin(t) * dt, self.az * np.cos(t) * dt, self.phi)

    def transformed(self, theta=0.0, dx=0.0, dz=0.0):
        c = rotate(self.c[0] + dx, self.c[1] + dz, theta)
        return EllipseArc(c, self.ax, self.az, self.t0, self.t1, self.phi + theta)

    def moments(self):
        return _gl_moments(self, 64)  # trigonometric polynomials: 64 nodes reach round-off


class Curve:
    """User curve ``z = f(x)`` for x from x0 to x1 (x0 < x1), shifted by (dx, dz), rotated by phi."""

    curved = True

    def __init__(self, f, x0, x1, df=None, dx=0.0, dz=0.0, phi=0.0):
        self.f, self.df = f, df
        self.x0, self.x1, self.dx, self.dz, self.phi = float(x0), float(x1), dx, dz, phi
        self._h = 1e-6 * (self.x1 - self.x0)

    def _slope(self, x):
        if self.df is not None:
            return np.asarray(self.df(x), float) + 0.0 * x
        h = self._h  # central difference, relative error ~1e-10 for smooth f
        return (np.asarray(self.f(x + h), float) - np.asarray(self.f(x - h), float)) / (2 * h)

    def point(self, u):
        x = self.x0 + np.asarray(u, float) * (self.x1 - self.x0)
        z = np.asarray(self.f(x), float) + 0.0 * x
        xr, zr = rotate(x + self.dx, z + self.dz, self.phi)
        return xr, zr

    def deriv(self, u):
        x = self.x0 + np.asarray(u, float) * (self.x1 - self.x0)
        L = self.x1 - self.x0
        return rotate(np.full_like(x, L), self._slope(x) * L, self.phi)

    def transformed(self, theta=0.0, dx=0.0, dz=0.0):
        if self.phi != 0.0:  # shift in the rotated frame: express it in the curve's frame
            dx, dz = rotate(dx, dz, -self.phi)
        return Curve(self.f, self.x0, self.x1, self.df, self.dx + dx, self.dz + dz, self.phi + theta)

    def moments(self):
        out = np.zeros(5)
        with warnings.catch_warnings():  # a user curve may limit the reachable precision
            warnings.simplefilter("ignore", integrate.IntegrationWarning)
            for k in range(5):
                out[k] = integrate.quad(lambda u: _moment_integrand(self, u)[k], 0.0, 1.0,
                                        epsabs=0.0, epsrel=1e-11, limit=200)[0]
        return out


def _moment_integrand(piece, u):
    """Green's-theorem integrands for [A, Sx, Sz, Ixx, Izz] in the boundary orientation used here."""
    x, z = piece.point(u)
    xu, zu = piece.deriv(u)
    return np.array([z * xu, -0.5 * x**2 * zu, 0.5 * z**2 * xu, -x**3 / 3 * zu, z**3 / 3 * xu])


def _gl_moments(piece, n):
    if n == 64:
        xg, wg = _GL_X, _GL_W
    else:
        xg, wg = np.polynomial.legendre.leggauss(n)
    u = 0.5 * (xg + 1.0)
    return 0.5 * (_moment_integrand(piece, u) @ wg)


# --------------------------------------------------------------------------------------------
# Lower parts of a rotated boundary
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LowerPart:
    """A stretch ``u in [ua, ub]`` of a rotated piece that faces down; x runs from xa to xb."""

    piece: object
    ua: float
    ub: float
    xa: float
    xb: float


def lower_parts(pieces, theta: float = 0.0) -> list[LowerPart]:
    """The downward-facing stretches (N_z > 0) of ``pieces`` rotated by theta, sorted by x."""
    parts = []
    for p in pieces:
        q = p.transformed(theta)
        if not q.curved:
            d = q.p1 - q.p0
            if d[0] > 1e-14 * np.hypot(*d):
                parts.append(LowerPart(q, 0.0, 1.0, q.p0[0], q.p1[0]))
            continue
        for ua, ub in _positive_runs(lambda u, q=q: q.deriv(u)[0], 129):
            xa, xb = float(q.point(ua)[0]), float(q.point(ub)[0])
            if xb > xa:
                parts.append(LowerPart(q, ua, ub, xa, xb))
    parts.sort(key=lambda p: p.xa)
    return parts


def _positive_runs(g, n):
    """Maximal u-intervals of [0, 1] on which g(u) > 0 (sampled on n points, edges refined)."""
    u = np.linspace(0.0, 1.0, n)
    v = np.asarray(g(u), float)
    tol = 1e-12 * max(np.max(np.abs(v)), 1e-300)
    pos = v > tol
    runs, i = [], 0
    while i < n:
        if not pos[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and pos[j + 1]:
            j += 1
        ua = u[i] if i == 0 else _edge(g, u[i], u[i - 1], v[i - 1])
        ub = u[j] if j == n - 1 else _edge(g, u[j], u[j + 1], v[j + 1])
        runs.append((float(ua), float(ub)))
        i = j + 1
    return runs


def _edge(g, u_in, u_out, v_out):
    """Where g turns from positive (at u_in) to non-positive (at u_out)."""
    if v_out < 0:
        a, b = sorted((u_in, u_out))
        return optimize.brentq(lambda t: float(g(np.array(t))), a, b, xtol=1e-15, rtol=1e-15)
    return u_out  # g is (numerically) zero at the sample itself


def eval_lower(parts, x):
    """Lower boundary at x for the sorted lower parts: depth z and tangent (tx, tz) per point.

    Points outside the parts get NaN.
    """
    x = np.atleast_1d(np.asarray(x, float))
    z, tx, tz = (np.full(x.shape, np.nan) for _ in range(3))
    for p in parts:
        m = (x >= p.xa) & (x <= p.xb) & np.isnan(z)
        if not m.any():
            continue
        q = p.piece
        if not q.curved:
            d = q.p1 - q.p0
            u = (x[m] - q.p0[0]) / d[0]
        else:  # x increases monotonically on a lower part: bisection to round-off
            lo, hi = np.full(m.sum(), p.ua), np.full(m.sum(), p.ub)
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                below = q.point(mid)[0] < x[m]
                lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
            u = 0.5 * (lo + hi)
        z[m] = q.point(u)[1]
        tx[m], tz[m] = q.deriv(u)
    return z, tx, tz


