"""Stress in a disk loaded at points of its rim: the sum of Flamant point-load solutions.

A force F_k (N) applied at the rim point P_k and pointing into the disk produces, at a point r of
the disk, the radial stress field (2-D stress: stress times thickness, N/m)

    sigma_k(r) = -(2/pi) (F_k . u_k) / rho_k  u_k (x) u_k,   rho_k = |r - P_k|,  u_k = (r - P_k)/rho_k.

The field of the disk is the tensor sum over its contacts. For loads in force and torque balance
this sum differs from the exact elastic solution only by a uniform isotropic stress, which does not
change the principal-stress difference

    dsigma = sqrt((sxx - syy)^2 + 4 sxy^2)

that a polariscope sees. A tangential force component is part of F_k and enters the same tensor
sum; no separate "tangential" correction is added (adding one gives wrong fringes).

All functions take SI (m, N) or any consistent units; dsigma then has units force/length.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

TWO_OVER_PI = 2.0 / math.pi
_RHO_MIN = 1e-12  # a pixel exactly on a load point: the field is singular there


@nb.njit(cache=True, inline="always")
def _flamant_add(px, py, cx, cy, fx, fy, s):
    """Add the Flamant stress of force (fx, fy) at (cx, cy) to s = [sxx, syy, sxy] at (px, py)."""
    dx = px - cx
    dy = py - cy
    rho = math.sqrt(dx * dx + dy * dy)
    if rho < _RHO_MIN:
        rho = _RHO_MIN
    ux = dx / rho
    uy = dy / rho
    a = -TWO_OVER_PI * (fx * ux + fy * uy) / rho
    s[0] += a * ux * ux
    s[1] += a * uy * uy
    s[2] += a * ux * uy


@nb.njit(cache=True)
def stress_at(px, py, cx, cy, fx, fy):
    """[sxx, syy, sxy] (N/m) at points (px, py) from loads at (cx, cy) with forces (fx, fy)."""
    n = px.size
    out = np.zeros((n, 3))
    s = np.zeros(3)
    for p in range(n):
        s[:] = 0.0
        for k in range(cx.size):
            _flamant_add(px[p], py[p], cx[k], cy[k], fx[k], fy[k], s)
        out[p, 0] = s[0]
        out[p, 1] = s[1]
        out[p, 2] = s[2]
    return out


def principal_difference(s: np.ndarray) -> np.ndarray:
    """dsigma = sqrt((sxx - syy)^2 + 4 sxy^2) of stresses s[..., 3] (same units as s)."""
    s = np.asarray(s, float)
    return np.sqrt((s[..., 0] - s[..., 1]) ** 2 + 4.0 * s[..., 2] ** 2)


def delta_sigma(px, py, load_x, load_y, force_x, force_y) -> np.ndarray:
    """Principal-stress difference (N/m) at points (px, py) (m) of a disk loaded by forces
    (force_x, force_y) (N, pointing into the disk) at rim points (load_x, load_y) (m)."""
    px, py = (np.ascontiguousarray(np.ravel(a), dtype=np.float64) for a in (px, py))
    args = [np.ascontiguousarray(np.atleast_1d(a), dtype=np.float64)
            for a in (load_x, load_y, force_x, force_y)]
    return principal_difference(stress_at(px, py, *args))


@nb.njit(cache=True, parallel=True)
def delta_sigma_image(owner, x0, y0, pixel, gx, gy, grain, start, cx, cy, fx, fy):
    """dsigma per pixel of an image whose pixel (row, col) is owned by disk copy c = owner[row, col].

    Pixel centres are at x = x0 + (col + 0.5) pixel, y = y0 - (row + 0.5) pixel (rows run down);
    owner < 0: no grain. Copy c (a grain or one of its periodic images) is centred at
    (gx[c], gy[c]) and is grain g = grain[c], whose loads are start[g]:start[g+1] in
    (cx, cy, fx, fy), load points relative to the grain centre.
    Rows are computed in parallel; every pixel is written once, so the result is deterministic.
    """
    nr, nc = owner.shape
    out = np.zeros((nr, nc))
    for r in nb.prange(nr):
        s = np.zeros(3)
        y = y0 - (r + 0.5) * pixel
        for c in range(nc):
            q = owner[r, c]
            if q < 0:
                continue
            g = grain[q]
            x = x0 + (c + 0.5) * pixel - gx[q]
            s[:] = 0.0
            for k in range(start[g], start[g + 1]):
                _flamant_add(x, y - gy[q], cx[k], cy[k], fx[k], fy[k], s)
            out[r, c] = math.sqrt((s[0] - s[1]) ** 2 + 4.0 * s[2] * s[2])
    return out


def diametral_centre(force: float, diameter: float) -> float:
    """Centre dsigma = 8 f / (pi D) of a disk squeezed by +-f across a diameter (N/m for N, m)."""
    return 8.0 * force / (math.pi * diameter)
