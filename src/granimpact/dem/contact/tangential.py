"""Tangential sub-law: Cundall-Strack spring with a dashpot and a Coulomb cap.

The spring xi (in d) is the time integral of the contact-point tangential velocity. Each step
it is first carried onto the current tangent plane, then advanced by v_t dt (`law`):

* ``rotate`` (LAMMPS, MercuryDPM): the normal component is removed and the result rescaled to
  the old length, so a rolling pair keeps its stored force. As in LAMMPS, the carry is skipped
  when the normal component is negligible (k_t |xi.n| <= 1e-10 times the Coulomb force).
* ``project``: the normal component is dropped (the spring shrinks as the pair rotates).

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

ROTATE_EPS = 1e-10  # relative size of a normal spring component that is not worth a carry


@nb.njit(inline="always", cache=True, fastmath={"contract"})
def rotate_spring(sx, sy, nx, ny, kt, fcap):
    """The spring with its normal component removed and rescaled to its old length; left as
    it is when k_t |xi.n| <= 1e-10 fcap (fcap: the Coulomb force)."""
    sn = sx * nx + sy * ny
    if abs(sn) * kt > ROTATE_EPS * fcap:
        len0 = math.sqrt(sx * sx + sy * sy)
        px = sx - sn * nx
        py = sy - sn * ny
        plen = math.sqrt(px * px + py * py)
        s = len0 / plen if plen > 0.0 else 0.0
        return px * s, py * s
    return sx, sy


@nb.njit(inline="always", cache=True, fastmath={"contract"})
def coulomb_cap(ftx, fty, sx, sy, vtx, vty, kt, eta_t, fmax, reset_with_damping):
    """Cap the trial force at fmax; returns (ftx, fty, sx, sy) with the spring reset."""
    ft2 = ftx * ftx + fty * fty
    if unlikely(ft2 > fmax * fmax):
        ftm = math.sqrt(ft2)
        scale = fmax / ftm
        ftx *= scale
        fty *= scale
        if kt > 0.0:
            if reset_with_damping:
                sx = -(ftx + eta_t * vtx) / kt
                sy = -(fty + eta_t * vty) / kt
            else:
                sx = -ftx / kt
                sy = -fty / kt
        else:
            sx = 0.0
            sy = 0.0
    return ftx, fty, sx, sy
