"""Collisional drag model: shape functionals, drag, torque, rotational stability (docs/theory.md §1.3-1.4).

Functionals of the lower boundary C(x, theta) of a shape (m, z down, COM frame)::

    I[C]      = int dx 1/(1 + C'^2)                       (m)     vertical drag  h = B0 I
    J[C]      = int dx (C C' + x)/(1 + C'^2)              (m^2)   torque  tau = B0 J v^2
    dJ/dtheta = int dx 2 C' (C C' + x)/(1 + C'^2)  at theta = 0  (m^2/rad)

(the last follows because only the factor cos^2(phi) of the J integrand changes under a rotation.)

Drag: ``h0 = B0 I + h_tip(s)``, ``h_tip = h_inf (1 - exp(-2 s))`` for sharp (triangular) noses,
B0 = 7.6 kg/m^2 and h_inf = 0.2 kg/m by default.

Stability (docs/theory.md §1.4, a reconstruction): ``Gamma^2 = (B0 J_theta + h_tip l_tip)/I_m`` (1/m^2),
with l_tip the tip depth below the COM and I_m the moment of inertia about the COM. Two eigenvalue
approximations of ``theta'' + (zdd/v^2) theta' - Gamma^2 theta = 0`` (' = d/dz):

* ``"constant-speed"`` (default, (a)): ``lambda = +-Gamma``; unstable iff Gamma^2 > 0.
* ``"drag-deceleration"`` ((b), zdd = -(h/m) v^2): ``lambda = h/2m +- sqrt(h^2/4m^2 + Gamma^2)``.

``lambda_plus`` is the real part of the most positive root (1/m): theta(z) ~ exp(lambda_plus z).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import integrate, optimize

from ..errors import InputError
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
    """Exact per-edge sums for a polygon (docs/theory.md §1.3): only down-facing edges count."""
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
    """dJ/dtheta (m^2/rad) at theta; J_theta of docs/theory.md §1.4 at theta = 0."""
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


# --------------------------------------------------------------------------------------------
# Drag, torque, stability
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TipDrag:
    """Tip drag of a sharp nose, h_tip(s) = h_inf (1 - exp(-rate s)) in kg/m (paper's by-eye fit)."""

    h_inf: float = H_INF_DEFAULT
    rate: float = 2.0

    def __post_init__(self):
        if not (math.isfinite(self.h_inf) and self.h_inf >= 0):
            raise InputError(f"h_inf: tip drag must be >= 0 kg/m, got {self.h_inf}")
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise InputError(f"rate: must be > 0, got {self.rate}")

    def __call__(self, s):
        return self.h_inf * (1.0 - np.exp(-self.rate * np.asarray(s, float)))


@dataclass(frozen=True)
class Drag:
    """Drag of a shape: I (m), h0_sides = B0 I, h0_tip, h0 = h0_sides + h0_tip (kg/m)."""

    I: float
    h0_sides: float
    h0_tip: float
    h0: float


@dataclass(frozen=True)
class Stability:
    """Linear rotational stability (docs/theory.md §1.4); lengths in m, inertia in kg m^2."""

    approximation: str
    J_theta: float
    inertia: float
    l_tip: float
    h_tip: float
    gamma2: float
    lambda_plus: float
    lambda_minus: float

    @property
    def unstable(self) -> bool:
        """Gamma^2 > 0 (the paper's criterion)."""
        return self.gamma2 > 0


@dataclass(frozen=True)
class CollisionalModel:
    """B0 (kg/m^2), tip drag (callable s -> kg/m, or None for no tip), eigenvalue approximation."""

    B0: float = B0_DEFAULT
    tip: object = field(default_factory=TipDrag)
    approximation: str = "constant-speed"
    method: str = "auto"

    def __post_init__(self):
        if not (math.isfinite(self.B0) and self.B0 > 0):
            raise InputError(f"B0: must be > 0 kg/m^2, got {self.B0}")
        if self.approximation not in APPROXIMATIONS:
            raise InputError(f"approximation: must be one of {list(APPROXIMATIONS)}, "
                             f"got {self.approximation!r}")

    def without_tip(self) -> "CollisionalModel":
        return replace(self, tip=None)

    def tip_drag(self, shape: Shape) -> float:
        """h_tip (kg/m): nonzero only for a sharp nose (a triangle with s > 0)."""
        if self.tip is None or shape.tip_slope is None:
            return 0.0
        return float(self.tip(shape.tip_slope))

    def drag(self, shape: Shape) -> Drag:
        I = I_functional(shape, 0.0, self.method)
        sides, tip = self.B0 * I, self.tip_drag(shape)
        return Drag(I, sides, tip, sides + tip)

    def torque(self, shape: Shape, theta, v: float = 1.0):
        """tau(theta) = B0 J v^2 + h_tip v^2 l_tip sin(theta) (N m) at speed v (m/s)."""
        th = np.atleast_1d(np.asarray(theta, float))
        l_tip = 0.0 if shape.tip is None else float(shape.tip[1])
        tau = np.array([self.B0 * J_functional(shape, t, self.method) for t in th])
        tau = (tau + self.tip_drag(shape) * l_tip * np.sin(th)) * v * v
        return float(tau[0]) if np.ndim(theta) == 0 else tau

    def stability(self, shape: Shape) -> Stability:
        Jt = dJ_dtheta(shape, 0.0, self.method)
        h_tip = self.tip_drag(shape)
        l_tip = 0.0 if shape.tip is None else float(shape.tip[1])
        g2 = (self.B0 * Jt + h_tip * l_tip) / shape.inertia
        if self.approximation == "constant-speed":
            lp = math.sqrt(g2) if g2 > 0 else 0.0
            lm = -lp
        else:
            c = self.drag(shape).h0 / (2.0 * shape.mass)
            disc = c * c + g2
            r = math.sqrt(disc) if disc > 0 else 0.0  # complex pair: real part c
            lp, lm = c + r, c - r
        return Stability(self.approximation, Jt, shape.inertia, l_tip, h_tip, g2, lp, lm)

    def evaluate(self, shape: Shape) -> "ShapeReport":
        return ShapeReport(shape, self, self.drag(shape), self.stability(shape))


@dataclass(frozen=True)
class ShapeReport:
    """Drag and stability of one shape under one model."""

    shape: Shape
    model: CollisionalModel
    drag: Drag
    stability: Stability

    def summary(self) -> dict:
        st, d, m = self.stability, self.drag, self.model
        return {
            "shape": self.shape.name, "I": d.I, "h0": d.h0, "h0_sides": d.h0_sides,
            "h0_tip": d.h0_tip, "mass": self.shape.mass, "area": self.shape.area,
            "inertia": self.shape.inertia, "J_theta": st.J_theta, "l_tip": st.l_tip,
            "gamma2": st.gamma2, "lambda_plus": st.lambda_plus, "lambda_minus": st.lambda_minus,
            "unstable": st.unstable, "approximation": st.approximation,
            "approximation_formula": APPROXIMATIONS[st.approximation], "B0": m.B0,
            "tip_model": "none" if m.tip is None else repr(m.tip),
        }

    def plot(self, ax=None):
        """Draw the shape, annotated with h0 and Gamma^2; returns the Figure."""
        fig = self.shape.plot(ax=ax)
        a = fig.axes[0] if ax is None else ax
        a.set_title(f"{self.shape.name}: h0={self.drag.h0:.3g} kg/m, "
                    f"Gamma^2={self.stability.gamma2:.3g} 1/m^2", fontsize=8)
        return fig


# --------------------------------------------------------------------------------------------
# Triangle family: critical slope
# --------------------------------------------------------------------------------------------
def triangle_family(width, area, mass=None, tip_radius=1.5e-3):
    """s -> Triangle(s) at fixed width W (m), total area A (m^2) and mass (kg)."""
    return lambda s: Triangle(s, width, area=area, tip_radius=tip_radius, mass=mass)


def max_triangle_slope(width, area, tip_radius=1.5e-3) -> float:
    """Largest slope s whose nose fits in the total area A (tail length 0)."""
    def excess(s):
        return triangle_nose_area(s, width, tip_radius) - area
    hi = 4.0 * area / width**2 + 1.0
    while excess(hi) < 0:
        hi *= 2
    return optimize.brentq(excess, 0.0, hi, xtol=1e-12)


@dataclass(frozen=True)
class CriticalSlope:
    """s_c where Gamma^2(s) of the triangle family changes sign (nan if it never does)."""

    s_c: float
    slopes: np.ndarray
    gamma2: np.ndarray
    sign_changes: int
    model: CollisionalModel

    def plot(self, ax=None):
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots()
        ax.plot(self.slopes, self.gamma2, "-")
        ax.axhline(0.0, color="k", lw=0.5)
        if math.isfinite(self.s_c):
            ax.axvline(self.s_c, ls="--", color="r", label=f"s_c = {self.s_c:.3f}")
            ax.legend()
        ax.set_xlabel("slope s")
        ax.set_ylabel("Gamma^2 (1/m^2)")
        return ax.figure


def critical_slope(width, area, mass=None, tip_radius=1.5e-3, model=None, s_max=None,
                   n: int = 60) -> CriticalSlope:
    """Critical slope s_c of the triangle family (fixed width m, area m^2, mass kg)."""
    model = model or CollisionalModel()
    fam = triangle_family(width, area, mass, tip_radius)
    fam(0.0)  # validates the inputs
    top = max_triangle_slope(width, area, tip_radius) * (1 - 1e-9)
    if s_max is not None:
        top = min(top, float(s_max))

    def g2(s):
        return model.stability(fam(s)).gamma2

    s = np.linspace(top / n, top, n)
    vals = np.array([g2(x) for x in s])
    sign = np.sign(vals)
    changes = np.nonzero(sign[:-1] * sign[1:] < 0)[0]
    s_c = math.nan
    if changes.size:
        i = changes[0]
        s_c = optimize.brentq(g2, s[i], s[i + 1], xtol=1e-10)
    return CriticalSlope(s_c, s, vals, int(changes.size), model)


# --------------------------------------------------------------------------------------------
# B0 fit
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class B0Fit:
    """Zero-intercept least-squares fit h0 = B0 I: B0 and its standard error (kg/m^2)."""

    B0: float
    stderr: float
    I: np.ndarray
    h0: np.ndarray

    @property
    def residuals(self) -> np.ndarray:
        return self.h0 - self.B0 * self.I

    def plot(self, ax=None):
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots()
        ax.plot(self.I, self.h0, "o")
        x = np.linspace(0.0, 1.05 * self.I.max(), 2)
        ax.plot(x, self.B0 * x, "-", label=f"B0 = {self.B0:.3g} ± {self.stderr:.2g} kg/m²")
        ax.set_xlabel("I[C] (m)")
        ax.set_ylabel("h0 (kg/m)")
        ax.legend()
        return ax.figure


def fit_B0(data, h0=None, sigma=None, model=None) -> B0Fit:
    """Fit h0 = B0 I through the origin.

    ``data``: either (shape, h0) pairs, or I values (m) with ``h0`` (kg/m) given separately.
    Shapes have their model tip drag (``model.tip``) subtracted from h0 first. With ``sigma``
    (kg/m, per point) the fit is weighted and stderr is the propagated one; otherwise stderr is
    from the residual scatter (needs >= 2 points).
    """
    model = model or CollisionalModel()
    items = list(data)
    if h0 is None:
        try:
            items, h0 = zip(*items)
        except (TypeError, ValueError):
            raise InputError("data: give (shape, h0) pairs, or I values with h0") from None
    I, h = [], np.asarray(h0, float)
    if len(items) != len(h):
        raise InputError(f"h0: {len(h)} values for {len(items)} shapes")
    h = h.copy()
    for j, it in enumerate(items):
        if isinstance(it, Shape):
            I.append(I_functional(it))
            h[j] -= model.tip_drag(it)
        else:
            I.append(float(it))
    I = np.asarray(I, float)
    if len(I) < (1 if sigma is not None else 2) or not np.any(I > 0):
        raise InputError("data: need at least 2 (shape, h0) points with I > 0 to fit B0")
    w = np.ones_like(I) if sigma is None else 1.0 / np.asarray(sigma, float) ** 2
    sxx = float(np.sum(w * I * I))
    B0 = float(np.sum(w * I * h)) / sxx
    if sigma is None:
        stderr = math.sqrt(float(np.sum((h - B0 * I) ** 2)) / (len(I) - 1) / sxx)
    else:
        stderr = 1.0 / math.sqrt(sxx)
    return B0Fit(B0, stderr, I, h)


# --------------------------------------------------------------------------------------------
# Link to the Poncelet toolkit
# --------------------------------------------------------------------------------------------
def poncelet_law(shape: Shape, f0: float = 0.0, k: float = 0.0, mass=None, g: float = 9.81,
                 B0=None, tip: bool = True, model=None):
    """Poncelet law m zdd = m g - (f0 + k z) - h0 zd^2 with h0 from this model (SI units).

    f0 in N, k in N/m, mass in kg (default: the shape's), g in m/s^2.
    """
    from .poncelet import PonceletLaw

    model = model or CollisionalModel()
    if B0 is not None:
        model = replace(model, B0=float(B0))
    if not tip:
        model = model.without_tip()
    h0 = model.drag(shape).h0
    m = shape.mass if mass is None else mass
    return PonceletLaw.linear(m, f0=f0, k=k, b=h0, g=g)


@dataclass(frozen=True)
class ImpactPrediction:
    """Poncelet prediction for a shape: h0 (kg/m), z_stop (m), t_stop (s), the law itself."""

    h0: float
    z_stop: float
    t_stop: float
    law: object
    trajectory: object


def predict_impact(shape: Shape, v0: float, f0: float = 0.0, k: float = 0.0, mass=None,
                   g: float = 9.81, model=None, tip: bool = True, t_max=None,
                   n: int = 1001) -> ImpactPrediction:
    """From a nose to a trajectory and stopping depth in one call.

    v0 in m/s, f0 in N, k in N/m, mass in kg, t_max in s (default: the stopping time).
    """
    model = model or CollisionalModel()
    if not tip:
        model = model.without_tip()
    law = poncelet_law(shape, f0=f0, k=k, mass=mass, g=g, model=model)
    return ImpactPrediction(model.drag(shape).h0, law.z_stop(v0), law.t_stop(v0), law,
                            law.trajectory(v0, t_max=t_max, n=n))
