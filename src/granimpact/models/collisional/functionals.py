"""Functionals of a shape's lower boundary C(x, theta) (m, z down, centre-of-mass frame).

    I[C]      = int dx 1/(1 + C'^2)                       (m)     vertical drag  h = B0 I
    J[C]      = int dx (C C' + x)/(1 + C'^2)              (m^2)   torque  tau = B0 J v^2
    dJ/dtheta = int dx 2 C' (C C' + x)/(1 + C'^2)  at theta = 0  (m^2/rad)

Each is evaluated in closed form where one exists, else by edges, lines or quadrature.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import integrate, optimize

from ...errors import InputError
from .shapes import Circle, Ogive, Shape, Triangle, eval_lower, lower_parts, triangle_nose_area


#: Default collisional coefficient (kg/m^2), the paper's zero-intercept fit of h0 against I.
B0_DEFAULT = 7.6
#: Default asymptotic tip drag (kg/m) of the paper's by-eye fit h_tip = 0.2 (1 - exp(-2 s)).
H_INF_DEFAULT = 0.2

METHODS = ("auto", "closed", "edges", "line", "quad")
APPROXIMATIONS = {
    "constant-speed": "(a) constant speed: lambda = +-Gamma, unstable iff Gamma^2 > 0",
    "drag-deceleration": "(b) drag deceleration: lambda = h/2m +- sqrt(h^2/4m^2 + Gamma^2)",
}


# --------------------------------------------------------------------------------------------
# Functionals
# --------------------------------------------------------------------------------------------
def _integrand(kind, x, z, tx, tz):
    """Integrand per unit boundary parameter u, for a tangent (tx, tz) with tx > 0."""
    s2 = tx * tx + tz * tz
    if kind == "I":
        return tx**3 / s2
    if kind == "J":
        return tx * tx * (x * tx + z * tz) / s2
    return 2.0 * tx * tz * (x * tx + z * tz) / s2  # dJ/dtheta


def _closed(kind, shape, theta):
    if isinstance(shape, Circle):  # rotation-invariant about its centre
        return 2.0 * shape.diameter / 3.0 if kind == "I" else 0.0
    if theta != 0.0:
        return None
    if isinstance(shape, Ogive) and kind == "I":
        return ogive_I(shape.aspect, shape.b)
    if isinstance(shape, Triangle):
        s, W = shape.slope, shape.W
        if kind == "I":
            return W / (1.0 + s * s)
        if kind == "dJ":
            return s * W * (2.0 * s * shape.apex_depth / (1.0 + s * s) - W / 2.0)
        return 0.0  # J(0) = 0: left-right symmetric
    return None


def _edges(kind, pieces, theta):
    """Exact per-edge sums for a polygon: only down-facing edges count."""
    total = 0.0
    for p in pieces:
        q = p.transformed(theta)
        d = q.p1 - q.p0
        L = math.hypot(d[0], d[1])
        Nx, Nz = -d[1] / L, d[0] / L  # outward normal
        if Nz <= 0:
            continue
        nx, nz = -Nx, -Nz  # inward normal
        Mx, Mz = 0.5 * (q.p0 + q.p1)
        if kind == "I":
            total += L * abs(nz) ** 3
        elif kind == "J":
            total += L * nz**2 * (Mz * nx - Mx * nz)
        else:  # d(nz^2)/dtheta = -2 nx nz; the arm Mz nx - Mx nz is rotation-invariant
            total += L * (-2.0 * nx * nz) * (Mz * nx - Mx * nz)
    return total


def _line(kind, pieces, theta):
    """Adaptive quadrature along the boundary parameter of every down-facing stretch."""
    total = 0.0
    for part in lower_parts(pieces, theta):
        q = part.piece

        def f(u, q=q):
            x, z = q.point(u)
            tx, tz = q.deriv(u)
            return float(_integrand(kind, x, z, tx, tz))

        if not q.curved:  # integrand constant (I) or linear (J, dJ) in u: midpoint is exact
            total += f(0.5)
        else:
            total += _quad(f, part.ua, part.ub)
    return total


def _xquad(kind, pieces, theta):
    """Adaptive quadrature in x of the continuous C(x, theta) formula, kinks as breakpoints."""
    parts = lower_parts(pieces, theta)

    def f(x):
        z, tx, tz = eval_lower(parts, x)
        return float(_integrand(kind, x, z[0], tx[0], tz[0]) / tx[0]) if tx[0] > 0 else 0.0

    total = 0.0
    for p in parts:
        total += _quad(f, p.xa, p.xb)
    return total


def _quad(f, a, b):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", integrate.IntegrationWarning)
        return integrate.quad(f, a, b, epsabs=1e-15, epsrel=1e-12, limit=400)[0]


def _functional(kind, shape: Shape, theta: float, method: str) -> float:
    if method not in METHODS:
        raise InputError(f"method: must be one of {list(METHODS)}, got {method!r}")
    theta = float(theta)
    if not math.isfinite(theta):
        raise InputError(f"theta: must be finite (rad), got {theta}")
    shape._require_convex(theta)
    pieces = shape.collision_pieces
    polygon = all(not p.curved for p in pieces)
    if method in ("auto", "closed"):
        value = _closed(kind, shape, theta)
        if value is not None:
            return value
        if method == "closed":
            raise InputError(f"method: no closed form for {kind} of a {shape.name} at theta={theta}")
        method = "edges" if polygon else "line"
    if method == "edges":
        if not polygon:
            raise InputError(f"method: 'edges' needs a polygon, {shape.name} has curved edges")
        return _edges(kind, pieces, theta)
    if method == "line":
        return _line(kind, pieces, theta)
    return _xquad(kind, pieces, theta)


def I_functional(shape: Shape, theta: float = 0.0, method: str = "auto") -> float:
    """I[C(x, theta)] (m): the drag shape factor, h = B0 I. ``method`` in METHODS."""
    return _functional("I", shape, theta, method)


def J_functional(shape: Shape, theta: float = 0.0, method: str = "auto") -> float:
    """J[C(x, theta)] (m^2): the torque shape factor, tau = B0 J v^2 (positive about ŷ)."""
    return _functional("J", shape, theta, method)


def dJ_dtheta(shape: Shape, theta: float = 0.0, method: str = "auto") -> float:
    """dJ/dtheta (m^2/rad) at theta; J_theta  1.4 at theta = 0."""
    return _functional("dJ", shape, theta, method)


def ogive_I(aspect: float, b: float) -> float:
    """Closed-form I (m) of a half-ellipse nose, semi-axes a = aspect*b (along motion) and b."""
    k = float(aspect)
    e = k * k - 1.0
    if abs(e) < 1e-4:  # series in e = k^2 - 1 avoids the 0/0 of both branches (error ~ e^3)
        return b * (4.0 / 3.0 - 4.0 * e / 15.0 + 4.0 * e * e / 35.0)
    if k > 1:
        q = math.sqrt(k * k - 1.0)
        return b * (2.0 * (1.0 + q * q) / q**3 * math.atan(q) - 2.0 / q**2)
    p = math.sqrt(1.0 - k * k)
    return b * (2.0 / p**2 + (1.0 - 1.0 / p**2) / p * math.log((1.0 + p) / (1.0 - p)))


def profile_functionals(C, x0: float, x1: float, dC=None) -> dict:
    """I, J(0) and dJ/dtheta(0) of a bare profile z = C(x) on [x0, x1] by adaptive quadrature.

    C is measured from the COM (m, downward); dC is C'(x) (central differences if omitted).
    """
    h = 1e-6 * (x1 - x0)
    d = dC or (lambda x: (C(x + h) - C(x - h)) / (2 * h))
    out = {}
    for kind in ("I", "J", "dJ"):
        out[kind] = _quad(lambda x: float(_integrand(kind, x, C(x), 1.0, d(x))), x0, x1)
    return out


