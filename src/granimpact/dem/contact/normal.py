"""Normal sub-law: the power-law spring F = k x^alpha (x = overlap, in d)."""

from __future__ import annotations

import numba as nb


@nb.njit(inline="always", cache=True, fastmath={"contract"})
def power_spring(x, k, alpha):
    """Elastic force k x^alpha, stored energy k x^(alpha+1)/(alpha+1) and the stiffness factor
    x^(alpha-1) that scales the tangential spring (1 for alpha = 1).

    x^(alpha-1) is computed directly, never as x^alpha / x, so a contact at exactly zero
    overlap (possible after rounding: r == r_i + r_j) gives 0, not 0/0.
    """
    if alpha == 1.0:
        return k * x, 0.5 * k * x * x, 1.0
    if x > 0.0:
        xa1 = x ** (alpha - 1.0)
    else:
        xa1 = 0.0
    xa = xa1 * x
    return k * xa, k * xa * x / (alpha + 1.0), xa1
