"""Collisional drag model: shape functionals, drag, torque, rotational stability.

Functionals of the lower boundary C(x, theta) of a shape (m, z down, COM frame)::

    I[C]      = int dx 1/(1 + C'^2)                       (m)     vertical drag  h = B0 I
    J[C]      = int dx (C C' + x)/(1 + C'^2)              (m^2)   torque  tau = B0 J v^2
    dJ/dtheta = int dx 2 C' (C C' + x)/(1 + C'^2)  at theta = 0  (m^2/rad)

(the last follows because only the factor cos^2(phi) of the J integrand changes under a rotation.)

Drag: ``h0 = B0 I + h_tip(s)``, ``h_tip = h_inf (1 - exp(-2 s))`` for sharp (triangular) noses,
B0 = 7.6 kg/m^2 and h_inf = 0.2 kg/m by default.

Stability (a reconstruction): ``Gamma^2 = (B0 J_theta + h_tip l_tip)/I_m`` (1/m^2),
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

from ...errors import InputError
from .shapes import Circle, Ogive, Shape, Triangle, eval_lower, lower_parts, triangle_nose_area
from .functionals import APPROXIMATIONS, B0_DEFAULT, H_INF_DEFAULT, I_functional, J_functional, dJ_dtheta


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
    """Linear rotational stability; lengths in m, inertia in kg m^2."""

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

    @property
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
        from ..._util.plotting import new_axes

        if ax is None:
            ax = new_axes()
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
# Link to the Poncelet toolkit
# --------------------------------------------------------------------------------------------
def poncelet_law(shape: Shape, f0: float = 0.0, k: float = 0.0, mass=None, g: float = 9.81,
                 B0=None, tip: bool = True, model=None):
    """Poncelet law m zdd = m g - (f0 + k z) - h0 zd^2 with h0 from this model (SI units).

    f0 in N, k in N/m, mass in kg (default: the shape's), g in m/s^2.
    """
    from ..poncelet import PonceletLaw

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
