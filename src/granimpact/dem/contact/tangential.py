"""Tangential sub-law: Cundall-Strack spring with a dashpot and a Coulomb cap.

The spring xi (in d) is the time integral of the contact-point tangential velocity. Each step
it is first carried onto the current tangent plane, then advanced by v_t dt (`law`):

* ``rotate`` (LAMMPS, MercuryDPM): the carry keeps the spring's length, so a rolling pair
  keeps its stored force. In 2D the tangent plane is the line along t = (-n_y, n_x), and a
  carry that keeps the length keeps the spring's component along t: the spring is stored as
  that one number (`line_spring`), and the carry costs nothing. (LAMMPS works with the 3D
  vector: it removes the normal component and rescales, skipping that when the normal
  component is below 1e-10 of the Coulomb force; the two agree to that fraction.)
* ``project``: the normal component is dropped (the spring shrinks as the pair rotates), so
  the spring is kept as a vector (`plane_spring`).

Trial force F* = -k_t xi - eta_t v_t. If |F*| > F_c = mu |F_n| the force is scaled down to
F_c and the spring reset so that it is consistent with the capped force:

* ``with_damping`` (LAMMPS): xi = -(F_c t_hat + eta_t v_t) / k_t (the trial force computed
  from the new spring equals the capped force);
* ``elastic``: xi = -F_c t_hat / k_t.
"""

from __future__ import annotations

import math

import numba as nb

from .hints import unlikely


@nb.njit(inline="always", cache=True, fastmath={"contract"})
def sliding_force(vt, eta_t, fcap):
    """The tangential force (along t) of the law without a spring: the dashpot -eta_t v_t,
    capped at fcap."""
    ft = -eta_t * vt
    if unlikely(abs(ft) > fcap):
        ft = math.copysign(fcap, ft)
    return ft


@nb.njit(inline="always", cache=True, fastmath={"contract"})
def line_spring(s, vt, dt, kt, eta_t, fcap, reset_with_damping):
    """The ``rotate`` spring as its component s along t (d): advanced by vt dt, the trial
    force capped at fcap. Returns (ft, s), the tangential force along t and the new s."""
    s = s + vt * dt
    ft = -kt * s - eta_t * vt
    if unlikely(abs(ft) > fcap):
        ft = math.copysign(fcap, ft)
        if reset_with_damping:
            s = -(ft + eta_t * vt) / kt
        else:
            s = -ft / kt
    return ft, s


@nb.njit(inline="always", cache=True, fastmath={"contract"})
def plane_spring(sx, sy, nx, ny, vtx, vty, dt, kt, eta_t, fcap, reset_with_damping):
    """The ``project`` spring as a vector: its normal component dropped, advanced by v_t dt,
    the trial force capped at fcap. Returns (ftx, fty, sx, sy)."""
    sn = sx * nx + sy * ny
    sx = sx - sn * nx + vtx * dt
    sy = sy - sn * ny + vty * dt
    ftx = -kt * sx - eta_t * vtx
    fty = -kt * sy - eta_t * vty
    ft2 = ftx * ftx + fty * fty
    if unlikely(ft2 > fcap * fcap):
        scale = fcap / math.sqrt(ft2)
        ftx *= scale
        fty *= scale
        if reset_with_damping:
            sx = -(ftx + eta_t * vtx) / kt
            sy = -(fty + eta_t * vty) / kt
        else:
            sx = -ftx / kt
            sy = -fty / kt
    return ftx, fty, sx, sy
