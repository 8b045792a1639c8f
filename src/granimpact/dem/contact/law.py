"""One contact: the sub-laws composed into the numba function the pair kernels inline."""

from __future__ import annotations

import math

import numba as nb

from .damping import normal_dashpot
from .normal import power_spring
from .table import (ETA_T_RATIO, P_ALPHA, P_CLAMP, P_DAMP, P_K, P_KT, P_LEVER, P_MODE, P_MU,
                    P_ROTATE, P_SLIDE_DAMP)
from .tangential import coulomb_cap, rotate_spring


@nb.njit(inline="always", cache=True, fastmath={"contract"})
def contact_force(dx, dy, ri, rj, vx, vy, wi, wj, m_eff, sx, sy, dt, prm, row):
    """Force on body i from one contact, and the updated tangential spring.

    dx, dy: r_i - r_j (minimum image, d); ri, rj: radii (d); vx, vy: v_i - v_j (d/tau_c); wi,
    wj: angular velocities (1/tau_c, counter-clockwise); m_eff: reduced mass (m; a fixed body
    counts as infinite mass); (sx, sy): tangential spring (d); dt: time step (tau_c); prm, row:
    the flat parameter table (`table.ContactTable.rows`) and the pair's row in it. The
    parameters are read as scalars: a row view per pair would cost a reference count each.

    Returns (in_contact, fx, fy, fn, ft, sx, sy, elastic_energy, tq_shift): the force on i
    (m d/tau_c^2), its normal part fn along n = (r_i - r_j)/|r_i - r_j| and tangential part ft
    along t = (-n_y, n_x), the new spring, the stored energy (m d^2/tau_c^2) and the lever-arm
    shift: the torque on i is -ri ft + tq_shift, on j -rj ft + tq_shift (tq_shift = x ft / 2
    for the contact-point lever arm r - x/2, 0 for the radius).
    """
    r2 = dx * dx + dy * dy
    rsum = ri + rj
    if r2 >= rsum * rsum:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    r = math.sqrt(r2)
    inv_r = 1.0 / r
    nx = dx * inv_r
    ny = dy * inv_r
    x = rsum - r
    k = prm[row, P_K]
    alpha = prm[row, P_ALPHA]
    # contact-point relative velocity: v_ij + (ri wi + rj wj) (n_y, -n_x)
    rw = ri * wi + rj * wj
    cvx = vx + rw * ny
    cvy = vy - rw * nx
    vn = cvx * nx + cvy * ny
    vtx = cvx - vn * nx
    vty = cvy - vn * ny
    fel, energy, xa1 = power_spring(x, k, alpha)
    kt = prm[row, P_KT] * xa1
    eta = normal_dashpot(prm[row, P_MODE], prm[row, P_DAMP], m_eff, k, alpha, xa1)
    fn = fel - eta * vn
    if prm[row, P_CLAMP] != 0.0 and fn < 0.0:
        fn = 0.0  # no attractive dashpot, here and in the Coulomb cap
    eta_t = ETA_T_RATIO * eta
    if prm[row, P_ROTATE] != 0.0:
        sx, sy = rotate_spring(sx, sy, nx, ny, kt, prm[row, P_MU] * abs(fn))
    # project onto the tangent plane (after a rotation only round-off is left), then advance
    sn = sx * nx + sy * ny
    sx = sx - sn * nx + vtx * dt
    sy = sy - sn * ny + vty * dt
    ftx = -kt * sx - eta_t * vtx
    fty = -kt * sy - eta_t * vty
    ftx, fty, sx, sy = coulomb_cap(ftx, fty, sx, sy, vtx, vty, kt, eta_t,
                                   prm[row, P_MU] * abs(fn), prm[row, P_SLIDE_DAMP] != 0.0)
    if kt > 0.0:
        energy += 0.5 * kt * (sx * sx + sy * sy)
    else:
        sx = 0.0
        sy = 0.0
    ft = -ftx * ny + fty * nx
    tq_shift = 0.5 * x * ft if prm[row, P_LEVER] != 0.0 else 0.0
    return True, fn * nx + ftx, fn * ny + fty, fn, ft, sx, sy, energy, tq_shift
