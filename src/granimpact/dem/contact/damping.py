"""Damping sub-laws of the normal force and their calibration from a restitution e.

Two forms of the normal dashpot eta_n (force -eta_n v_n):

* mass-velocity (the paper's, alpha = 1 only): eta_n = gamma_n m_eff with a constant rate
  gamma_n. A rate gives the requested e only for the pair mass it was calibrated for:
  ``gamma_paper`` (-2 ln e / tau_c, the light-damping approximation) or ``gamma_exact`` (exact
  for two mean grains).
* scale-free: eta_n = c sqrt(m_eff k) x^((alpha-1)/2). In the scaled variables of a binary
  collision the equation x'' + c x^((alpha-1)/2) x' + x^alpha = 0 has no mass, stiffness or
  speed left in it, so every pair kind and size rebounds with the same e. For alpha = 1,
  c = 2 L / sqrt(pi^2 + L^2) with L = -ln e; otherwise c is found by root finding.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numba as nb

MODE_MASS_VELOCITY, MODE_SCALE_FREE = 0.0, 1.0


def gamma_paper(e: float) -> float:
    """The paper's damping rate -2 ln(e) / tau_c (tau_c = 1), in 1/tau_c."""
    return -2.0 * math.log(e)


def gamma_exact(e: float, k: float, m_eff: float = 0.5) -> float:
    """Damping rate (1/tau_c) that gives restitution ``e`` exactly for a linear contact of
    stiffness k and reduced mass m_eff (default: two mean grains)."""
    L = -math.log(e)
    w0 = math.sqrt(k / m_eff)
    return 2.0 * L * w0 / math.sqrt(math.pi**2 + L**2)


@lru_cache(maxsize=64)
def scale_free_coefficient(alpha: float, e: float) -> float:
    """c (dimensionless) such that x'' + c x^((alpha-1)/2) x' + x^alpha = 0 rebounds with e."""
    if e >= 1.0:
        return 0.0
    if alpha == 1.0:
        L = -math.log(e)
        return 2.0 * L / math.sqrt(math.pi**2 + L**2)
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    def restitution(c):
        def rhs(t, y):
            x, v = y
            xp = max(x, 0.0)
            return [v, -(xp**alpha) - c * xp ** ((alpha - 1) / 2) * v]

        def ends(t, y):
            return y[0]

        ends.terminal, ends.direction = True, -1
        sol = solve_ivp(rhs, (0, 100.0), [0.0, 1.0], events=ends, rtol=1e-11, atol=1e-13,
                        first_step=1e-6)
        if sol.t_events[0].size == 0:
            return 0.0
        return -sol.y_events[0][0][1]

    return brentq(lambda c: restitution(c) - e, 0.0, 50.0, xtol=1e-12)


@nb.njit(inline="always", cache=True, fastmath={"contract"})
def normal_dashpot(mode, damp, m_eff, k, alpha, xa1):
    """eta_n (m/tau_c) of one contact; xa1 = x^(alpha-1) from the spring."""
    if mode == MODE_MASS_VELOCITY:
        return damp * m_eff
    if alpha == 1.0:
        return damp * math.sqrt(m_eff * k)
    return damp * math.sqrt(m_eff * k) * math.sqrt(xa1)
