"""Contact law: normal power-law spring with damping, Cundall-Strack tangential spring.

The physics of one contact lives in `contact_force`, a small numba function that the CPU
kernels inline and that a GPU backend can reuse. `ContactTable` turns a `ContactConfig` into
per-pair-kind parameter arrays (kinds: 0 grain, 1 wall particle, 2 intruder).

Normal force on i (n points from j to i, x = overlap > 0, v_n = (v_i - v_j).n):

    F_n = k x^alpha - eta_n v_n

* ``alpha == 1`` ("mass-velocity" damping, the paper's law): eta_n = gamma_n * m_eff, with
  gamma_n = -2 ln(e) / tau_c (``damping='paper'``) or the exact value that makes two mean grains
  rebound with e (``damping='exact'``): gamma_n = 2 L w0 / sqrt(pi^2 + L^2), L = -ln e,
  w0 = sqrt(k / m_eff_mean).
* ``alpha != 1`` (scale-free damping): eta_n = c * sqrt(m_eff k) * x^((alpha-1)/2). With this
  form the equation of a binary collision has no velocity or mass scale, so the restitution is
  the same for every pair and impact speed; c is calibrated once from e by root finding.

Tangential force (both models): spring xi integrated from the contact-point relative velocity
(translation and rotation of both bodies), projected onto the current tangent plane each step;
trial force -k_t xi - eta_t v_t with eta_t = eta_n / 2 and k_t = kt_ratio * k x^(alpha-1);
Coulomb cap mu |F_n|, with the spring shortened to |F_t| / k_t when sliding.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numba as nb
import numpy as np

from ..config import ContactConfig

GRAIN, WALL, INTRUDER = 0, 1, 2
KIND_NAMES = ("grain", "wall", "intruder")

# Column layout of the parameter table params[ki, kj, :].
P_K, P_ALPHA, P_DAMP, P_MODE, P_KT, P_MU, P_ACTIVE = range(7)
N_PARAMS = 7
MODE_MASS_VELOCITY, MODE_SCALE_FREE = 0.0, 1.0
ETA_T_RATIO = 0.5  # gamma_t = gamma_n / 2 (paper)


def gamma_paper(e: float) -> float:
    """Paper's damping rate gamma_n = -2 ln(e) / tau_c (tau_c = 1), light-damping approximation."""
    return -2.0 * math.log(e)


def gamma_exact(e: float, k: float, m_eff: float = 0.5) -> float:
    """Damping rate that gives restitution ``e`` exactly for a linear contact (k, m_eff)."""
    L = -math.log(e)
    w0 = math.sqrt(k / m_eff)
    return 2.0 * L * w0 / math.sqrt(math.pi**2 + L**2)


@lru_cache(maxsize=64)
def scale_free_coefficient(alpha: float, e: float) -> float:
    """c such that x'' + c x^((alpha-1)/2) x' + x^alpha = 0 rebounds with restitution e."""
    if e >= 1.0:
        return 0.0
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


class ContactTable:
    """Parameter arrays of the contact law, one row per pair of body kinds."""

    def __init__(self, cfg: ContactConfig):
        self.config = cfg
        p = np.zeros((3, 3, N_PARAMS))
        pairs = {(GRAIN, GRAIN): cfg.grain, (GRAIN, WALL): cfg.wall, (GRAIN, INTRUDER): cfg.pair("intruder"),
                 (INTRUDER, WALL): cfg.wall, (INTRUDER, INTRUDER): cfg.pair("intruder")}
        for (a, b), pp in pairs.items():
            row = np.zeros(N_PARAMS)
            row[P_K] = cfg.stiffness
            row[P_ALPHA] = cfg.alpha
            row[P_KT] = pp.kt_ratio * cfg.stiffness
            row[P_MU] = pp.mu
            row[P_ACTIVE] = 1.0
            if cfg.alpha == 1.0:
                row[P_MODE] = MODE_MASS_VELOCITY
                row[P_DAMP] = (gamma_paper(pp.e) if cfg.damping == "paper"
                               else gamma_exact(pp.e, cfg.stiffness))
            else:
                row[P_MODE] = MODE_SCALE_FREE
                row[P_DAMP] = scale_free_coefficient(cfg.alpha, pp.e)
            p[a, b] = p[b, a] = row
        # wall-wall pairs stay inactive (P_ACTIVE = 0)
        self.params = p

    def describe(self) -> dict:
        out = {}
        for a, b in [(0, 0), (0, 1), (0, 2)]:
            r = self.params[a, b]
            out[f"{KIND_NAMES[a]}-{KIND_NAMES[b]}"] = {
                "k": r[P_K], "alpha": r[P_ALPHA], "damping": r[P_DAMP],
                "damping_form": "gamma*m_eff" if r[P_MODE] == 0 else "c*sqrt(m_eff*k)*x^((alpha-1)/2)",
                "k_t": r[P_KT], "mu": r[P_MU]}
        return out


@nb.njit(inline="always", cache=True, fastmath={"contract"})
def contact_force(dx, dy, ri, rj, vx, vy, wi, wj, m_eff, sx, sy, dt, prm):
    """Force on body i from one contact, and the updated tangential spring.

    dx, dy: r_i - r_j (minimum image); ri, rj: radii; vx, vy: v_i - v_j; wi, wj: angular
    velocities; m_eff: reduced mass; (sx, sy): tangential spring; prm: parameter row.
    Returns (in_contact, fx, fy, fn, ft, sx, sy, elastic_energy), with ft the tangential
    component along t = (-n_y, n_x). The torque on i is -ri * ft, on j -rj * ft.
    """
    r2 = dx * dx + dy * dy
    rsum = ri + rj
    if r2 >= rsum * rsum:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    r = math.sqrt(r2)
    inv_r = 1.0 / r
    nx = dx * inv_r
    ny = dy * inv_r
    x = rsum - r
    k = prm[P_K]
    alpha = prm[P_ALPHA]
    # contact-point relative velocity: v_ij + (ri wi + rj wj) (n_y, -n_x)
    rw = ri * wi + rj * wj
    cvx = vx + rw * ny
    cvy = vy - rw * nx
    vn = cvx * nx + cvy * ny
    vtx = cvx - vn * nx
    vty = cvy - vn * ny
    if alpha == 1.0:
        fel = k * x
        energy = 0.5 * k * x * x
        kt = prm[P_KT]
    else:
        xa = x**alpha
        fel = k * xa
        energy = k * xa * x / (alpha + 1.0)
        kt = prm[P_KT] * xa / x
    if prm[P_MODE] == MODE_MASS_VELOCITY:
        eta = prm[P_DAMP] * m_eff
    else:
        eta = prm[P_DAMP] * math.sqrt(m_eff * k) * x ** (0.5 * (alpha - 1.0))
    fn = fel - eta * vn
    eta_t = ETA_T_RATIO * eta
    # spring: project onto the current tangent plane, then integrate
    sn = sx * nx + sy * ny
    sx = sx - sn * nx + vtx * dt
    sy = sy - sn * ny + vty * dt
    ftx = -kt * sx - eta_t * vtx
    fty = -kt * sy - eta_t * vty
    ft2 = ftx * ftx + fty * fty
    fmax = prm[P_MU] * abs(fn)
    if ft2 > fmax * fmax:
        ftm = math.sqrt(ft2)
        scale = fmax / ftm
        ftx *= scale
        fty *= scale
        if kt > 0.0:
            # spring shortened to the length that corresponds to |F_t|
            sx = -ftx / kt
            sy = -fty / kt
        else:
            sx = 0.0
            sy = 0.0
    if kt > 0.0:
        energy += 0.5 * kt * (sx * sx + sy * sy)
    else:
        sx = 0.0
        sy = 0.0
    ft = -ftx * ny + fty * nx
    return True, fn * nx + ftx, fn * ny + fty, fn, ft, sx, sy, energy
