"""One contact: the sub-laws composed into the numba function the pair kernels inline."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numba.extending import overload
from numba.np.numpy_support import as_dtype

from .damping import MODE_MASS_VELOCITY, normal_dashpot
from .normal import power_spring
from .table import (ETA_T_RATIO, P_ACTIVE, P_ALPHA, P_CLAMP, P_DAMP, P_K, P_KT, P_LEVER, P_MODE,
                    P_MU, P_ROTATE, P_SLIDE_DAMP)
from .tangential import line_spring, plane_spring, sliding_force


#: bits of ``law``: what holds for every row of the table, so the compiled law leaves the
#: other branches out (`law_flags`); 0 is the general law, which reads everything per row
LAW_LINEAR_MV = 1  # alpha = 1 and the mass-velocity dashpot
LAW_NO_SPRING = 2  # k_t = 0 (kinetic friction only)
LAW_CONTACT_LEVER = 4  # the tangential force acts at the contact point (lever r - x/2)
LAW_NO_CLAMP = 8  # the normal force is not clamped at 0
LAW_BITS = 4


#: the law bits travel to the kernels as the dtypes of a tuple of empty arrays (`law_tag`):
#: numba compiles a kernel per argument type, so each law gets its own compiled variant,
#: which a call from Python reaches without a dispatch on a value
_BIT_DTYPES = (np.int8, np.uint8)  # a clear bit, a set bit


def law_tag(law: int) -> tuple:
    """The tuple of empty arrays whose dtypes carry ``law`` into a kernel (`law_of`)."""
    return tuple(np.zeros(0, _BIT_DTYPES[(law >> b) & 1]) for b in range(LAW_BITS))


def law_of(tag) -> int:
    """The law bits of a `law_tag`; inside a kernel a compile-time constant."""
    return sum(_BIT_DTYPES.index(t.dtype.type) << b for b, t in enumerate(tag))


@overload(law_of, inline="always")
def _law_of(tag):
    law = sum(_BIT_DTYPES.index(as_dtype(t.dtype).type) << b for b, t in enumerate(tag))
    return lambda tag: law


def law_flags(rows) -> int:
    """The ``law`` bits that every active row of a parameter table (`ContactTable.rows`)
    satisfies."""
    act = rows[:, P_ACTIVE] != 0.0
    if not act.any():
        return 0
    r = rows[act]
    flags = 0
    if np.all(r[:, P_ALPHA] == 1.0) and np.all(r[:, P_MODE] == MODE_MASS_VELOCITY):
        flags |= LAW_LINEAR_MV
    if np.all(r[:, P_KT] == 0.0):
        flags |= LAW_NO_SPRING
    if np.all(r[:, P_LEVER] != 0.0):
        flags |= LAW_CONTACT_LEVER
    if np.all(r[:, P_CLAMP] == 0.0):
        flags |= LAW_NO_CLAMP
    return flags


@nb.njit(inline="always", cache=True, fastmath={"contract"})
def contact_force(dx, dy, ri, rj, vx, vy, wi, wj, m_eff, sx, sy, dt, prm, row, law=0):
    """Force on body i from one contact, and the updated tangential spring.

    dx, dy: r_i - r_j (minimum image, d); ri, rj: radii (d); vx, vy: v_i - v_j (d/tau_c); wi,
    wj: angular velocities (1/tau_c, counter-clockwise); m_eff: reduced mass (m; a fixed body
    counts as infinite mass); (sx, sy): tangential spring (d) as the slots store it: with the
    ``rotate`` carry its component along t in sx (sy = 0), with ``project`` the vector (see
    `tangential`); dt: time step (tau_c); prm, row:
    the flat parameter table (`table.ContactTable.rows`) and the pair's row in it. The
    parameters are read as scalars: a row view per pair would cost a reference count each.
    law: `LAW_*` bits true of every row (`law_flags`); the kernels pass it as a compile-time
    constant, so a law with no tangential spring, say, is compiled without its arithmetic.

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
    # contact-point relative velocity: v_ij + (ri wi + rj wj) (n_y, -n_x)
    rw = ri * wi + rj * wj
    cvx = vx + rw * ny
    cvy = vy - rw * nx
    vn = cvx * nx + cvy * ny
    vt = cvy * nx - cvx * ny  # along t = (-n_y, n_x)
    if law & LAW_LINEAR_MV:
        fel = k * x
        energy = 0.5 * k * x * x
        xa1 = 1.0
        eta = prm[row, P_DAMP] * m_eff
    else:
        alpha = prm[row, P_ALPHA]
        fel, energy, xa1 = power_spring(x, k, alpha)
        eta = normal_dashpot(prm[row, P_MODE], prm[row, P_DAMP], m_eff, k, alpha, xa1)
    fn = fel - eta * vn
    if not law & LAW_NO_CLAMP and prm[row, P_CLAMP] != 0.0 and fn < 0.0:
        fn = 0.0  # no attractive dashpot, here and in the Coulomb cap
    eta_t = ETA_T_RATIO * eta
    fcap = prm[row, P_MU] * abs(fn)
    kt = 0.0 if law & LAW_NO_SPRING else prm[row, P_KT] * xa1
    if kt == 0.0:
        ft = sliding_force(vt, eta_t, fcap)  # the trial force is the dashpot alone
        sx = 0.0
        sy = 0.0
    elif prm[row, P_ROTATE] != 0.0:
        ft, sx = line_spring(sx, vt, dt, kt, eta_t, fcap, prm[row, P_SLIDE_DAMP] != 0.0)
        sy = 0.0
        energy += 0.5 * kt * sx * sx
    else:
        ftx, fty, sx, sy = plane_spring(sx, sy, nx, ny, cvx - vn * nx, cvy - vn * ny, dt, kt,
                                        eta_t, fcap, prm[row, P_SLIDE_DAMP] != 0.0)
        energy += 0.5 * kt * (sx * sx + sy * sy)
        ft = -ftx * ny + fty * nx
    if law & LAW_CONTACT_LEVER or prm[row, P_LEVER] != 0.0:
        tq_shift = 0.5 * x * ft
    else:
        tq_shift = 0.0
    return True, fn * nx - ft * ny, fn * ny + ft * nx, fn, ft, sx, sy, energy, tq_shift
