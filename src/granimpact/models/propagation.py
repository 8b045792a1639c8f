"""Force propagation theory: collision time, front speed, M', material -> DEM conversion.

All formulas follow the seed paper's section "Impacts at higher speed".

Grain force law (plate compression of one disk), with total approach ``delta``::

    f = E* w d (delta/d)**alpha            (generic form f = K delta**alpha, K = E* w d**(1-alpha))

Collision time, front speed and the Mach-like number::

    t_c = d v0**((1-alpha)/(1+alpha)) v_b**(-2/(alpha+1)) C(alpha)
    v_f ~ d / t_c                  (measured: v_f ~= 5.3 d/t_c for M' < 0.4)
    M'  = v0 t_c / d = C(alpha) (v0/v_b)**(2/(alpha+1))

``C(alpha)`` depends on how the binary collision is idealised (the paper does not say). The
conventions  are selectable everywhere by ``convention``:

``'a'`` (default, the main derivation)
    two identical disks of mass m_g = rho pi d^2 w/4, relative speed v0, reduced mass m_g/2,
    f = K delta**alpha on the total approach::

        C_a = 2 sqrt(pi) [(alpha+1) pi/16]**(1/(alpha+1))
              Gamma((alpha+2)/(alpha+1)) / Gamma((alpha+3)/(2(alpha+1)))

    C_a(1) = pi**1.5/(2 sqrt 2) = 1.969, C_a(1.4) = 2.176, C_a(1.5) = 2.214.
``'b'``  effective mass m_g (a grain struck by a heavy intruder): C_a * 2**(1/(alpha+1)).
``'c'``  each grain obeys the plate law with its own delta (in series, K_eff = K/2**alpha):
         C_a * 2**(alpha/(alpha+1)).
``'d'``  both (b) and (c): C_a * 2.

DEM units (``granimpact.units``): length d, mass m (a grain of diameter d), time
``tau_c = pi sqrt(d/(2 g k_n))`` for a chosen ``k_n``. The DEM contact is f = k x**alpha with x the
overlap (the total approach) in d and k in m d**(1-alpha)/tau_c**2. With
m = rho pi d^2 w/4 the plate law becomes::

    k = E* w tau_c**2 / m = (4/pi) (v_b tau_c / d)**2,   i.e.   v_b = sqrt(pi k / 4) d/tau_c.

With this identification convention ``'a'`` is *exactly* the DEM binary collision of two mean
grains (reduced mass 1/2), so ``t_c(alpha, v0, v_b_dem(k), 1) == collision_time(k, alpha, 0.5, v0)``;
for alpha = 1 and k = pi^2/2 this is tau_c = 1 and M' = v0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import gamma

from .._util.validation import check_positive
from ..errors import InputError
from ..units import UnitSystem

CONVENTIONS = ("a", "b", "c", "d")

#: Measured front-speed prefactor v_f ~= 5.3 d/t_c for M' < 0.4 (paper, Fig. M-prime-scaling).
#: It belongs to the paper's (unknown) C(alpha) convention; keep it configurable.
FRONT_PREFACTOR = 5.3


def _check_alpha(alpha) -> float:
    alpha = float(alpha)
    if not (math.isfinite(alpha) and 0.0 < alpha <= 10.0):
        raise InputError(f"alpha: force-law exponent must be in (0, 10], got {alpha}")
    return alpha


def _check_convention(convention: str) -> str:
    if convention not in CONVENTIONS:
        raise InputError(
            f"convention: must be one of {list(CONVENTIONS)}, got {convention!r}"
        )
    return convention


def collision_integral(alpha: float) -> float:
    """I(alpha) = integral_0^1 (1 - u**(alpha+1))**(-1/2) du = sqrt(pi) G(1+1/(a+1))/G(1/2+1/(a+1))."""
    alpha = _check_alpha(alpha)
    p = 1.0 / (alpha + 1.0)
    return math.sqrt(math.pi) * gamma(1.0 + p) / gamma(0.5 + p)


def C(alpha: float, convention: str = "a") -> float:
    """The collision-time constant C(alpha) of ``t_c = d v0^((1-a)/(1+a)) v_b^(-2/(a+1)) C(a)``.

    ``convention`` is one of 'a' (default), 'b', 'c', 'd' (see the module docstring).
    """
    alpha = _check_alpha(alpha)
    convention = _check_convention(convention)
    p = 1.0 / (alpha + 1.0)
    c_a = (
        2.0
        * math.sqrt(math.pi)
        * ((alpha + 1.0) * math.pi / 16.0) ** p
        * gamma((alpha + 2.0) * p)
        / gamma((alpha + 3.0) * p / 2.0)
    )
    factor = {"a": 1.0, "b": 2.0**p, "c": 2.0 ** (alpha * p), "d": 2.0}[convention]
    return float(c_a * factor)


def v_b(E_star, density):
    """Bulk sound speed ``v_b = sqrt(E*/rho)`` (SI: Pa, kg/m^3 -> m/s)."""
    E_star = check_positive("E_star", E_star)
    density = check_positive("density", density)
    return np.sqrt(E_star / density)


def t_c(alpha: float, v0, v_b, d, convention: str = "a"):
    """Collision time ``t_c = d v0^((1-a)/(1+a)) v_b^(-2/(a+1)) C(a)`` (any consistent units)."""
    alpha = _check_alpha(alpha)
    v0 = check_positive("v0", v0)
    v_b = check_positive("v_b", v_b)
    d = check_positive("d", d)
    return d * v0 ** ((1.0 - alpha) / (1.0 + alpha)) * v_b ** (-2.0 / (alpha + 1.0)) * C(alpha, convention)


def front_speed_exponent(alpha: float) -> float:
    """Exponent of ``v_f/v_b ~ (v0/v_b)^((a-1)/(a+1))``: 1/6 at alpha = 1.4, 0 for linear springs."""
    alpha = _check_alpha(alpha)
    return (alpha - 1.0) / (alpha + 1.0)


def front_speed_scaling(
    alpha: float, v0, v_b, d=1.0, convention: str = "a", prefactor: float = FRONT_PREFACTOR
):
    """Predicted front speed ``v_f = prefactor * d / t_c`` (paper: prefactor 5.3 for M' < 0.4).

    ``d/t_c = v0^((a-1)/(a+1)) v_b^(2/(a+1)) / C(a)``. Use ``prefactor=1`` for the bare scale d/t_c.
    """
    if not (math.isfinite(prefactor) and prefactor > 0):
        raise InputError(f"prefactor: must be finite and > 0, got {prefactor}")
    return prefactor * d / t_c(alpha, v0, v_b, d, convention)


def m_prime(v0, t_c, d=1.0):
    """Mach-like number ``M' = v0 t_c / d``."""
    v0 = check_positive("v0", v0)
    t_c = check_positive("t_c", t_c)
    d = check_positive("d", d)
    return v0 * t_c / d


def m_prime_material(alpha: float, v0, v_b, convention: str = "a"):
    """``M' = C(alpha) (v0/v_b)^(2/(alpha+1))`` (equal to m_prime(v0, t_c(...), d))."""
    alpha = _check_alpha(alpha)
    v0 = check_positive("v0", v0)
    v_b = check_positive("v_b", v_b)
    return C(alpha, convention) * (v0 / v_b) ** (2.0 / (alpha + 1.0))


# --------------------------------------------------------------------------------------------
# Binary collision of a power-law contact (any consistent units, e.g. DEM units)
# --------------------------------------------------------------------------------------------


def max_overlap(k, alpha, reduced_mass, v_rel):
    """Largest approach of an undamped collision: ``mu v^2/2 = k x_m^(a+1)/(a+1)``."""
    alpha = _check_alpha(alpha)
    k = check_positive("k", k)
    mu = check_positive("reduced_mass", reduced_mass)
    v = check_positive("v_rel", v_rel)
    return ((alpha + 1.0) * mu * v**2 / (2.0 * k)) ** (1.0 / (alpha + 1.0))


def collision_time(k, alpha, reduced_mass, v_rel):
    """Duration of an undamped binary collision with ``f = k x^alpha``.

    ``t = 2 (x_m / v) I(alpha)``, with x_m from :func:`max_overlap` and I from
    :func:`collision_integral`. For alpha = 1 this is ``pi sqrt(mu/k)``: in DEM units two mean
    grains (mu = 1/2) with k = pi^2/2 collide for exactly tau_c = 1.
    """
    x_m = max_overlap(k, alpha, reduced_mass, v_rel)
    t = 2.0 * x_m / np.asarray(v_rel, dtype=float) * collision_integral(alpha)
    return float(t) if np.ndim(t) == 0 else t


def v_b_dem(stiffness, alpha: float | None = None):
    """DEM bulk sound speed (d/tau_c) of the plate law with DEM stiffness k: ``sqrt(pi k / 4)``.

    ``alpha`` is accepted for symmetry and does not enter (k carries the units m d^(1-a)/tau_c^2).
    """
    k = check_positive("stiffness", stiffness)
    return np.sqrt(math.pi * k / 4.0)


def stiffness_from_v_b(v_b_dem_value):
    """Inverse of :func:`v_b_dem`: ``k = 4 v_b^2 / pi`` in m d^(1-alpha)/tau_c^2."""
    vb = check_positive("v_b", v_b_dem_value)
    return 4.0 * vb**2 / math.pi


def m_prime_dem(stiffness, alpha: float, v0, convention: str = "a"):
    """M' of a DEM run with contact stiffness k, exponent alpha and impact speed v0 (d/tau_c)."""
    return m_prime_material(alpha, v0, v_b_dem(stiffness), convention)


def stiffness_for_m_prime(m_prime_target, v0, alpha: float, convention: str = "a"):
    """DEM stiffness k (m d^(1-a)/tau_c^2) that gives ``M' = m_prime_target`` at impact speed v0.

    Inverts ``M' = C(a) (v0/v_b)^(2/(a+1))`` with ``v_b = sqrt(pi k/4)``::

        v_b = v0 (C(a)/M')^((a+1)/2),   k = 4 v_b^2 / pi.

    With convention 'a' this is the k for which ``v0 * collision_time(k, a, 0.5, v0) = M'``.
    For alpha = 1, M' = v0 needs k = pi^2/2 (the default DEM stiffness).
    """
    alpha = _check_alpha(alpha)
    mp = check_positive("m_prime", m_prime_target)
    v0 = check_positive("v0", v0)
    vb = v0 * (C(alpha, convention) / mp) ** ((alpha + 1.0) / 2.0)
    return stiffness_from_v_b(vb)


# --------------------------------------------------------------------------------------------
# Material (SI) <-> DEM contact parameters
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DemContact:
    """DEM contact parameters of a material: ``f = stiffness * x^alpha`` in DEM units.

    Attributes
    ----------
    stiffness : float
        k in m d^(1-alpha)/tau_c^2 (the ``contact.stiffness`` config value).
    alpha : float
        Force-law exponent (``contact.alpha``).
    k_n : float
        The dimensionless k_n that fixes the time unit tau_c = pi sqrt(d/(2 g k_n)) (``contact.k_n``)
        and gravity g = pi^2/(2 k_n) in DEM units.
    units : UnitSystem
        The SI scale: d, grain mass m = rho pi d^2 w/4, tau_c.
    v_b : float
        Bulk sound speed sqrt(E*/rho) in d/tau_c (= sqrt(pi k/4)).
    """

    stiffness: float
    alpha: float
    k_n: float
    units: UnitSystem
    v_b: float

    @property
    def gravity(self) -> float:
        return math.pi**2 / (2.0 * self.k_n)

    def t_c(self, v0: float, convention: str = "a") -> float:
        """Collision time in tau_c at DEM impact speed v0 (d/tau_c)."""
        return float(t_c(self.alpha, v0, self.v_b, 1.0, convention))

    def m_prime(self, v0: float, convention: str = "a") -> float:
        return float(m_prime_material(self.alpha, v0, self.v_b, convention))

    def as_dict(self) -> dict:
        return {
            "stiffness": self.stiffness,
            "alpha": self.alpha,
            "k_n": self.k_n,
            "gravity": self.gravity,
            "v_b": self.v_b,
            **self.units.as_dict(),
        }


def grain_mass(density: float, diameter: float, thickness: float) -> float:
    """Mass of a disk of diameter d and thickness w: ``rho pi d^2 w / 4`` (kg)."""
    density = check_positive("density", density)
    diameter = check_positive("diameter", diameter)
    thickness = check_positive("thickness", thickness)
    return density * math.pi * diameter**2 / 4.0 * thickness


def material_to_dem(
    E_star: float,
    density: float,
    diameter: float,
    thickness: float,
    alpha: float,
    k_n: float = 4000.0,
    g: float = 9.81,
) -> DemContact:
    """DEM contact parameters for a photoelastic-disk material (all inputs SI).

    Parameters
    ----------
    E_star : float
        Effective modulus E* of the plate law f = E* w d (delta/d)^alpha, in Pa.
    density : float
        Grain mass density rho in kg/m^3.
    diameter, thickness : float
        Disk diameter d and thickness w in m; d is the DEM length unit.
    alpha : float
        Force-law exponent (about 1.4 for the paper's disks).
    k_n, g : float
        Fix the DEM time unit tau_c = pi sqrt(d/(2 g k_n)) (as in ``granimpact.units``); for
        alpha != 1 k_n is only a choice of time unit and of the DEM gravity pi^2/(2 k_n).

    Returns
    -------
    DemContact with ``stiffness = E* w tau_c^2 / m = (4/pi)(v_b tau_c/d)^2``.
    """
    E_star = float(check_positive("E_star", E_star))
    alpha = _check_alpha(alpha)
    m = grain_mass(density, diameter, thickness)
    k_n = float(check_positive("k_n", k_n))
    g = float(check_positive("g", g))
    units = UnitSystem(d=float(diameter), k_n=k_n, g=g, grain_mass=m)
    k = E_star * float(thickness) * units.tau_c**2 / m
    vb = float(v_b(E_star, density)) / units.velocity
    return DemContact(stiffness=float(k), alpha=alpha, k_n=k_n, units=units, v_b=vb)


def dem_to_material(
    stiffness: float,
    density: float,
    diameter: float,
    thickness: float,
    alpha: float,
    k_n: float = 4000.0,
    g: float = 9.81,
) -> float:
    """Inverse of :func:`material_to_dem`: the E* (Pa) whose plate law gives DEM stiffness k."""
    k = float(check_positive("stiffness", stiffness))
    _check_alpha(alpha)
    m = grain_mass(density, diameter, thickness)
    units = UnitSystem(d=float(diameter), k_n=float(k_n), g=float(g), grain_mass=m)
    return k * m / (float(thickness) * units.tau_c**2)


# --------------------------------------------------------------------------------------------
# Which C(alpha) convention the experiments' M' used
# --------------------------------------------------------------------------------------------

#: The experiments' photoelastic materials (seed paper, "Experimental Techniques"): E* [Pa]
#: from plate compression, the two disk diameters [m], and the M' quoted for impacts at
#: v0 ~= 5 m/s. The density is not given; ~1.1-1.3 g/cm^3 is typical of polyurethane and
#: PSM-1, so `PAPER_DENSITY` = 1200 kg/m^3 is an assumption.
PAPER_MATERIALS = {
    "hard": {"E_star": 360e6, "diameters": (4.3e-3, 6.0e-3), "m_prime": 0.1},   # PSM-1
    "medium": {"E_star": 23e6, "diameters": (6.0e-3, 9.0e-3), "m_prime": 0.3},  # Shore 80A
    "soft": {"E_star": 3e6, "diameters": (6.0e-3, 9.0e-3), "m_prime": 0.6},     # Shore 60A
}
PAPER_V0 = 5.0          #: m/s
PAPER_ALPHA = 1.4
PAPER_DENSITY = 1200.0  #: kg/m^3 (assumed; not given in the paper)


@dataclass
class ConventionInference:
    """Result of `infer_convention` (SI inputs; C and M' dimensionless).

    ``c_fit``: per material, the C(alpha) that makes M' = C (v0/v_b)^(2/(alpha+1)) equal the
    quoted M'; ``c_best``: their geometric mean (the least-squares C in log M');
    ``convention``: the named convention nearest to it in log C; ``m_prime``: the M' each
    convention predicts per material; ``density_exact``: the grain density at which the chosen
    convention reproduces the quoted M' best (M' ~ rho^(1/(alpha+1)), so C_fit ~
    rho^(-1/(alpha+1))); ``log_error``: |ln(c_best / C_convention)| per convention.
    """

    alpha: float
    v0: float
    density: float
    v_b: dict
    c_fit: dict
    c_best: float
    convention: str
    log_error: dict
    m_prime: dict
    density_exact: float

    @property
    def summary(self) -> dict:
        return {"alpha": self.alpha, "v0": self.v0, "density": self.density,
                "v_b": self.v_b, "c_fit": self.c_fit, "c_best": self.c_best,
                "convention": self.convention, "log_error": self.log_error,
                "m_prime": self.m_prime, "density_exact": self.density_exact}


def infer_convention(materials: dict | None = None, v0: float = PAPER_V0,
                     density: float = PAPER_DENSITY,
                     alpha: float = PAPER_ALPHA) -> ConventionInference:
    """Which C(alpha) convention makes quoted M' values consistent with the material data.

    ``materials``: name -> {"E_star": Pa, "m_prime": quoted M'} (default `PAPER_MATERIALS`);
    ``v0`` the impact speed [m/s] (the relative speed of the grain collision), ``density``
    [kg/m^3] the grain density. M' = v0 t_c/d = C (v0/v_b)^(2/(alpha+1)) does not depend on
    the grain size, so the diameters do not enter. Each material gives the C it needs; the
    geometric mean is compared with `C` of every convention.
    """
    materials = PAPER_MATERIALS if materials is None else materials
    alpha = _check_alpha(alpha)
    v0 = check_positive("v0", v0)
    density = check_positive("density", density)
    if not materials:
        raise InputError("materials: need at least one material with E_star and m_prime")
    p = 2.0 / (alpha + 1.0)
    vb = {m: float(v_b(d["E_star"], density)) for m, d in materials.items()}
    c_fit = {m: float(check_positive("m_prime", d["m_prime"])) / (v0 / vb[m]) ** p
             for m, d in materials.items()}
    c_best = float(np.exp(np.mean(np.log(list(c_fit.values())))))
    log_err = {cv: abs(math.log(c_best / C(alpha, cv))) for cv in CONVENTIONS}
    best = min(log_err, key=log_err.get)
    mp = {cv: {m: float(C(alpha, cv) * (v0 / vb[m]) ** p) for m in materials}
          for cv in CONVENTIONS}
    # C_fit ~ rho^(-1/(alpha+1)): the density that brings c_best onto C(best)
    rho_exact = density * (c_best / C(alpha, best)) ** (alpha + 1.0)
    return ConventionInference(alpha, v0, density, vb, c_fit, c_best, best, log_err, mp,
                               float(rho_exact))
