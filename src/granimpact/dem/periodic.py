"""The periodic box's minimum-image convention in x (numba, inlined by the kernels)."""

from __future__ import annotations

import numba as nb


@nb.njit(inline="always", cache=True)
def min_image(dx, width):
    """dx (d) folded into [-width/2, width/2] for a box periodic in x of ``width`` (d)."""
    half = 0.5 * width
    if dx > half:
        dx -= width
    elif dx < -half:
        dx += width
    return dx
