"""Stress of a loaded disk (Flamant sum) and the synthetic image, against analytic results."""

import math

import numpy as np
import pytest

from granimpact.photoelastic.render import Optics
from granimpact.photoelastic.stress import delta_sigma, diametral_centre, principal_difference, stress_at

D = 10e-3      # disk diameter, m
R = D / 2


def test_diametral_centre_delta_sigma():
    # +-f across the vertical diameter: the centre has sxx - syy = 8 f / (pi D) (textbook;
    # 254.648 N/m for 1 N on 10 mm). Only rounding separates the sum from the formula: 1e-6.
    for f in (0.01, 1.0, 7.3):
        ds = delta_sigma([0.0], [0.0], [0.0, 0.0], [R, -R], [0.0, 0.0], [-f, f])[0]
        assert ds == pytest.approx(8 * f / (math.pi * D), rel=1e-6)
    assert diametral_centre(1.0, D) == pytest.approx(254.648, abs=1e-3)


def test_diametral_centre_image():
    # the ideal dark-field image (base 0, full light) at the centre: sin^2(8 f / (D f_sigma))
    optics = Optics(f_sigma=100.0, base=0.0, light=1.0)
    for f in (0.05, 0.3, 1.0):
        ds = delta_sigma([0.0], [0.0], [0.0, 0.0], [R, -R], [0.0, 0.0], [-f, f])
        expected = math.sin(8 * f / (D * optics.f_sigma)) ** 2
        assert optics.intensity(ds)[0] == pytest.approx(expected, rel=1e-6, abs=1e-12)
    bright = Optics(f_sigma=100.0, base=0.0, field="bright")
    ds = delta_sigma([0.0], [0.0], [0.0, 0.0], [R, -R], [0.0, 0.0], [-0.3, 0.3])
    assert bright.intensity(ds)[0] == pytest.approx(math.cos(8 * 0.3 / (D * 100.0)) ** 2, rel=1e-6)


def _polar_flamant(px, py, cx, cy, fx, fy):
    """Independent form: a point force F at P gives a purely radial stress about P,
    s_rr = -2 |F| cos(phi) / (pi rho), phi the angle between F and the ray from P; rotated
    to x, y with the ray angle psi."""
    out = np.zeros((px.size, 3))
    for x0, y0, gx, gy in zip(cx, cy, fx, fy):
        dx, dy = px - x0, py - y0
        rho = np.hypot(dx, dy)
        psi = np.arctan2(dy, dx)
        phi = psi - math.atan2(gy, gx)
        srr = -2 * math.hypot(gx, gy) * np.cos(phi) / (math.pi * rho)
        out[:, 0] += srr * np.cos(psi) ** 2
        out[:, 1] += srr * np.sin(psi) ** 2
        out[:, 2] += srr * np.sin(psi) * np.cos(psi)
    return out


def _buggy(px, py, cx, cy, fx, fy, radius):
    """The known wrong variant: an extra f sin(alpha)/(pi R) taken off the radial stress of a
    non-normal force (alpha = angle between the force and the inward normal)."""
    out = np.zeros((px.size, 3))
    for x0, y0, gx, gy in zip(cx, cy, fx, fy):
        dx, dy = px - x0, py - y0
        rho = np.hypot(dx, dy)
        ux, uy = dx / rho, dy / rho
        n = np.array([-x0, -y0]) / math.hypot(x0, y0)
        f = math.hypot(gx, gy)
        alpha = math.atan2(n[0] * gy - n[1] * gx, n[0] * gx + n[1] * gy)
        srr = -2 / math.pi * (gx * ux + gy * uy) / rho - f * math.sin(alpha) / (math.pi * radius)
        out[:, 0] += srr * ux * ux
        out[:, 1] += srr * uy * uy
        out[:, 2] += srr * ux * uy
    return out


def _balanced_inclined():
    """Three contacts with tangential components, in force and torque balance."""
    beta = np.deg2rad([80.0, 200.0, 320.0])
    f = np.array([1.0, 0.8, 0.9])
    alpha = np.deg2rad([25.0, -10.0, 0.0])
    n = -np.column_stack([np.cos(beta), np.sin(beta)])
    t = np.column_stack([-n[:, 1], n[:, 0]])
    F = f[:, None] * (np.cos(alpha)[:, None] * n + np.sin(alpha)[:, None] * t)
    # force and torque balance: the smallest change of the six force components that balances
    P = R * np.column_stack([np.cos(beta), np.sin(beta)])
    M = np.zeros((3, 6))
    M[0, 0::2] = 1
    M[1, 1::2] = 1
    M[2, 0::2], M[2, 1::2] = -P[:, 1], P[:, 0]
    x = F.ravel()
    F = (x - M.T @ np.linalg.solve(M @ M.T, M @ x)).reshape(3, 2)
    assert np.allclose(F.sum(0), 0, atol=1e-12)
    assert abs(sum(P[k, 0] * F[k, 1] - P[k, 1] * F[k, 0] for k in range(3))) < 1e-12
    assert np.all(np.abs(np.einsum("ij,ij->i", F, t)) > 0.05)  # really non-normal
    return P, F


def test_non_normal_force_matches_tensor_flamant_and_rim_is_traction_free():
    P, F = _balanced_inclined()
    rng = np.random.default_rng(0)
    rr = R * np.sqrt(rng.uniform(0, 0.95, 400))
    th = rng.uniform(0, 2 * np.pi, 400)
    px, py = rr * np.cos(th), rr * np.sin(th)
    s = stress_at(px, py, P[:, 0], P[:, 1], F[:, 0], F[:, 1])
    ref = _polar_flamant(px, py, P[:, 0], P[:, 1], F[:, 0], F[:, 1])
    np.testing.assert_allclose(s, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
    optics = Optics(f_sigma=50.0)
    np.testing.assert_allclose(optics.intensity(principal_difference(s)),
                               optics.intensity(principal_difference(ref)), atol=1e-9)
    # elasticity: a balanced load set leaves the free rim with no shear traction and a uniform
    # normal traction (cancelled by an isotropic stress, invisible in dsigma). Checked on the rim
    # away from the load points.
    phi = np.linspace(0, 2 * np.pi, 721)[:-1]
    far = np.min(np.abs(((phi[:, None] - np.arctan2(P[:, 1], P[:, 0])[None]) + np.pi) % (2 * np.pi) - np.pi), axis=1) > 0.1
    nx, ny = np.cos(phi[far]), np.sin(phi[far])
    def tractions(sig):
        tx = sig[:, 0] * nx + sig[:, 2] * ny
        ty = sig[:, 2] * nx + sig[:, 1] * ny
        return tx * nx + ty * ny, -tx * ny + ty * nx
    sig = stress_at(R * nx, R * ny, P[:, 0], P[:, 1], F[:, 0], F[:, 1])
    tn, ts = tractions(sig)
    scale = np.abs(F).max() / R
    assert np.max(np.abs(ts)) < 1e-9 * scale
    assert np.ptp(tn) < 1e-9 * scale
    # the wrong variant fails the same check by far (so the check guards against it)
    bug = _buggy(R * nx, R * ny, P[:, 0], P[:, 1], F[:, 0], F[:, 1], R)
    tn_b, ts_b = tractions(bug)
    assert np.max(np.abs(ts_b)) > 1e-3 * scale or np.ptp(tn_b) > 1e-2 * scale
    inside_bug = principal_difference(_buggy(px, py, P[:, 0], P[:, 1], F[:, 0], F[:, 1], R))
    assert np.max(np.abs(inside_bug - principal_difference(s))) > 0.05 * np.median(principal_difference(s))


def test_superposition_of_two_loads():
    rng = np.random.default_rng(3)
    px, py = rng.uniform(-0.6 * R, 0.6 * R, (2, 200))
    P = np.array([[R * 0.6, R * 0.8], [-R, 0.0]])
    F = np.array([[-0.3, -0.7], [0.9, 0.2]])
    both = stress_at(px, py, P[:, 0], P[:, 1], F[:, 0], F[:, 1])
    one = stress_at(px, py, P[:1, 0], P[:1, 1], F[:1, 0], F[:1, 1])
    two = stress_at(px, py, P[1:, 0], P[1:, 1], F[1:, 0], F[1:, 1])
    np.testing.assert_allclose(both, one + two, rtol=1e-12, atol=1e-12 * np.abs(both).max())
    # and dsigma is not additive (the tensor, not the fringe order, superposes)
    assert np.max(np.abs(principal_difference(both) - principal_difference(one) - principal_difference(two))) > 1.0
