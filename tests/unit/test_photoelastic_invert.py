"""Per-grain force inversion of synthetic single-grain images, and G^2 against |F|."""

import math

import numpy as np
import pytest

from granimpact.photoelastic.invert import GrainProblem, invert_frame, invert_frames, invert_grain
from granimpact.photoelastic.render import Optics, finish
from granimpact.photoelastic.signals import calibrate_g2, diametral_image, grain_g2
from granimpact.photoelastic.stress import delta_sigma

RADIUS_PX = 30
PIXEL = 1e-4          # m: a 6 mm grain on 60 px
OPTICS = Optics(f_sigma=200.0, noise=0.02)   # 2 % noise (of full scale)


def balanced_contacts(rng, z, scale):
    """Random contact angles, forces (N) and angles alpha (|alpha| < 40 deg, compressive),
    projected onto force and torque balance (a grain at rest)."""
    while True:
        beta = np.sort(rng.uniform(0, 2 * np.pi, z))
        f = rng.uniform(0.5, 1.5, z) * scale
        a = rng.uniform(-0.5, 0.5, z)
        n = -np.column_stack([np.cos(beta), np.sin(beta)])
        t = np.column_stack([-n[:, 1], n[:, 0]])
        F = f[:, None] * (np.cos(a)[:, None] * n + np.sin(a)[:, None] * t)
        P = -n
        M = np.zeros((3, 2 * z))
        M[0, 0::2], M[1, 1::2] = 1, 1
        M[2, 0::2], M[2, 1::2] = -P[:, 1], P[:, 0]
        x = F.ravel()
        F = (x - M.T @ np.linalg.solve(M @ M.T, M @ x)).reshape(z, 2)
        fn, ft = (F * n).sum(1), (F * t).sum(1)
        if np.all(fn > 0.3 * scale) and np.all(np.abs(np.arctan2(ft, fn)) < np.radians(40)):
            return beta, np.hypot(fn, ft), np.arctan2(ft, fn), F


def grain_image(beta, F, optics, seed):
    n = 2 * RADIUS_PX + 8
    c = n / 2
    rows, cols = np.mgrid[0:n, 0:n]
    x, y = (cols + 0.5 - c) * PIXEL, (c - rows - 0.5) * PIXEL
    inside = np.hypot(x, y) < RADIUS_PX * PIXEL
    P = RADIUS_PX * PIXEL * np.column_stack([np.cos(beta), np.sin(beta)])
    clean = np.full((n, n), optics.gap_level * optics.light)
    clean[inside] = optics.intensity(delta_sigma(x[inside], y[inside], P[:, 0], P[:, 1], F[:, 0], F[:, 1]))
    return finish(clean, optics, seed), (c, c)


@pytest.mark.parametrize("z", [2, 3, 4, 5])
def test_inversion_recovers_forces_and_angles(z):
    rng = np.random.default_rng(100 + z)
    for trial in range(2):
        beta, f, alpha, F = balanced_contacts(rng, z, 0.15)   # 1-3 fringe orders at the contacts
        img, c = grain_image(beta, F, OPTICS, seed=10 * z + trial)
        fit = invert_grain(img, GrainProblem(c, RADIUS_PX, beta, f, alpha), PIXEL, OPTICS)
        err = fit.errors()
        # tolerances of the task: 5 % per force, 2 degrees per angle, with 2 % pixel noise
        assert np.all(err["force_rel_err"] < 0.05), (z, trial, err)
        assert np.all(err["angle_err_deg"] < 2.0), (z, trial, err)


def test_frame_inversion_in_parallel_matches_serial():
    rng = np.random.default_rng(7)
    beta, f, alpha, F = balanced_contacts(rng, 3, 0.12)
    img, c = grain_image(beta, F, OPTICS, seed=1)
    probs = [GrainProblem(c, RADIUS_PX, beta, f, alpha, "a"), GrainProblem(c, RADIUS_PX, beta, f, alpha, "b")]
    serial = invert_frame(img, probs, PIXEL, OPTICS)
    par = invert_frame(img, probs, PIXEL, OPTICS, workers=2)
    many = invert_frames([img, img], [probs[:1], probs[1:]], PIXEL, OPTICS, scheduler="threads")
    for s, p, m in zip(serial, par, [many[0][0], many[1][0]]):
        np.testing.assert_allclose(s.f, p.f, rtol=1e-10)
        np.testing.assert_allclose(s.f, m.f, rtol=1e-10)


def test_g2_linear_in_force_at_small_force():
    # synthetic diametral loads up to one fringe order at the centre: G^2 ~ |F| (R^2 >= 0.99)
    optics = Optics(f_sigma=100.0)
    cal = calibrate_g2(RADIUS_PX, PIXEL, optics, n=12)
    assert cal.r2 >= 0.99
    assert cal.slope > 0
    # an independent image at an intermediate force and another loading direction reads back
    f = 0.55 * cal.forces.max()
    img, c = diametral_image(f, RADIUS_PX, PIXEL, optics, angle=math.radians(35))
    assert cal.force(grain_g2(img, [c], [RADIUS_PX])[0]) == pytest.approx(f, rel=0.1)
