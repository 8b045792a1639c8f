"""Contact forces of a grain from its fringe pattern (per-grain inversion).

Given an image, a grain's centre and radius (px) and the rim positions of its contacts, fit each
contact's force magnitude f_k (N) and angle alpha_k (rad, counter-clockwise from the inward
normal; 0 = normal force) so that the modelled image matches the grain's pixels. The model is
the renderer's: Flamant tensor sum -> dsigma -> polariscope intensity -> Gaussian blur, so an
image made by :func:`~granimpact.photoelastic.render.render_snapshot` is inverted exactly up to
noise. Force and torque balance enter as penalty residuals (weight ``balance``, relative to the
mean force). The Jacobian is analytic: the stress is linear in the force components, so
d dsigma / d(f, alpha) follows from per-pixel unit-force tensors computed once per grain.

The fringe pattern is many-valued in the force scale; the start comes from the grain's G^2
(through a synthetic diametral calibration) at a few scales, and the best fit is kept.
Contact positions are angles beta_k (rad, counter-clockwise from +x, y up as in the world).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from .render import Optics
from .signals import calibrate_g2, grain_g2

TWO_OVER_PI = 2.0 / math.pi


@dataclass
class GrainProblem:
    """One grain to invert: centre (col, row) px, radius px, contact angles beta (rad), and
    optionally the true forces (f in N, alpha in rad) for comparison."""

    centre: tuple
    radius: float
    beta: np.ndarray
    true_f: np.ndarray | None = None
    true_alpha: np.ndarray | None = None
    label: str = ""

    def __post_init__(self):
        self.beta = np.atleast_1d(np.asarray(self.beta, float))
        if self.beta.size < 2:
            raise InputError(f"grain {self.label!r}: needs >= 2 contacts to invert, got {self.beta.size}")
        if not self.radius > 2:
            raise InputError(f"grain {self.label!r}: radius must be > 2 px, got {self.radius}")


@dataclass
class GrainFit:
    """Fitted f (N) and alpha (rad) per contact, the residual rms, wall time (s) and starts."""

    f: np.ndarray
    alpha: np.ndarray
    rms: float
    seconds: float
    problem: GrainProblem
    info: dict = field(default_factory=dict)

    def errors(self) -> dict:
        """Relative force errors and angle errors (deg) against the problem's true forces."""
        p = self.problem
        if p.true_f is None:
            return {}
        rel = np.abs(self.f - p.true_f) / np.maximum(p.true_f, 1e-300)
        dang = np.rad2deg(np.abs((self.alpha - p.true_alpha + np.pi) % (2 * np.pi) - np.pi))
        return {"force_rel_err": rel, "angle_err_deg": dang}


class _Model:
    """Per-grain geometry: pixel window, mask and unit-force stress tensors at each pixel."""

    def __init__(self, image, prob: GrainProblem, pixel: float, optics: Optics, edge: float):
        rows, cols = image.shape
        c, r = prob.centre
        R = prob.radius
        pad = int(math.ceil(3 * optics.blur)) + 2
        self.r0, self.r1 = max(int(r - R) - pad, 0), min(int(r + R) + pad + 2, rows)
        self.c0, self.c1 = max(int(c - R) - pad, 0), min(int(c + R) + pad + 2, cols)
        RR, CC = np.mgrid[self.r0:self.r1, self.c0:self.c1]
        x = (CC + 0.5 - c) * pixel                           # m, relative to the centre, y up
        y = (r - RR - 0.5) * pixel
        rho_c = np.hypot(x, y) / pixel
        self.grain = rho_c < R                               # pixels drawn as the grain
        self.mask = rho_c < R - edge                          # pixels compared
        self.data = np.asarray(image, float)[self.r0:self.r1, self.c0:self.c1][self.mask]
        self.optics, self.pixel = optics, pixel
        n_in = -np.column_stack([np.cos(prob.beta), np.sin(prob.beta)])   # inward normals
        self.n = n_in
        self.t = np.column_stack([-n_in[:, 1], n_in[:, 0]])
        P = -n_in * R * pixel                                 # load points (m)
        gx, gy = x[self.grain], y[self.grain]
        dx = gx[None] - P[:, 0:1]
        dy = gy[None] - P[:, 1:2]
        rho = np.maximum(np.hypot(dx, dy), 1e-12)
        ux, uy = dx / rho, dy / rho
        base = -TWO_OVER_PI / rho
        comp = np.stack([ux * ux, uy * uy, ux * uy], axis=-1)            # (k, p, 3)
        self.Gx = (base * ux)[..., None] * comp                           # per unit Fx
        self.Gy = (base * uy)[..., None] * comp

    def _blur(self, img):
        from scipy.ndimage import gaussian_filter

        return gaussian_filter(img, self.optics.blur, mode="nearest") if self.optics.blur > 0 else img

    def _full(self, values, fill):
        img = np.full(self.grain.shape, fill)
        img[self.grain] = values
        return img

    def forces(self, f, a):
        ca, sa = np.cos(a), np.sin(a)
        F = f[:, None] * (ca[:, None] * self.n + sa[:, None] * self.t)
        dFf = ca[:, None] * self.n + sa[:, None] * self.t
        dFa = f[:, None] * (-sa[:, None] * self.n + ca[:, None] * self.t)
        return F, dFf, dFa

    def evaluate(self, f, a, jac: bool = True):
        o = self.optics
        F, dFf, dFa = self.forces(f, a)
        S = np.einsum("k,kpc->pc", F[:, 0], self.Gx) + np.einsum("k,kpc->pc", F[:, 1], self.Gy)
        A, B = S[:, 0] - S[:, 1], S[:, 2]
        D = np.sqrt(A * A + 4 * B * B)
        I = o.intensity(D)
        model = self._blur(self._full(I, o.gap_level * o.light))[self.mask]
        if not jac:
            return model, None
        ph = np.pi * D / o.f_sigma
        dI = o.light * (1 - o.base) * np.sin(2 * ph) * np.pi / o.f_sigma
        if o.field == "bright":
            dI = -dI
        Dsafe = np.maximum(D, 1e-300)
        cols = []
        for dF in (dFf, dFa):
            for k in range(len(f)):
                dS = dF[k, 0] * self.Gx[k] + dF[k, 1] * self.Gy[k]
                dD = (A * (dS[:, 0] - dS[:, 1]) + 4 * B * dS[:, 2]) / Dsafe
                cols.append(self._blur(self._full(dI * dD, 0.0))[self.mask])
        return model, np.column_stack(cols)


def invert_grain(image, prob: GrainProblem, pixel: float, optics: Optics, balance: float = 1.0,
                 edge: float = 1.0, max_alpha: float = math.radians(60), starts=(1.0, 0.6, 1.6),
                 f_total_guess: float | None = None) -> GrainFit:
    """Fit the contact forces of one grain (see the module doc). ``edge``: px left out inside
    the rim (anti-aliasing, overlaps); ``f_total_guess``: sum of |F| (N) to start from (default
    from the grain's G^2)."""
    from scipy.optimize import least_squares

    t_start = time.perf_counter()
    m = _Model(image, prob, pixel, optics, edge)
    z = prob.beta.size
    if f_total_guess is None:
        cal = calibrate_g2(prob.radius, pixel, optics, n=6)
        g2 = grain_g2(image, [prob.centre], [prob.radius])[0]
        f_total_guess = max(2.0 * float(cal.force(g2)), 1e-3 * cal.forces.max())
    scale = f_total_guess / z
    w = balance * math.sqrt(m.data.size) / z       # balance residuals weigh like the pixels

    def split(x):
        return x[:z] * scale, x[z:]

    def resid(x):
        f, a = split(x)
        model, _ = m.evaluate(f, a, jac=False)
        F, _, _ = m.forces(f, a)
        bal = np.array([F[:, 0].sum(), F[:, 1].sum(), (f * np.sin(a)).sum()]) / (scale * z)
        return np.concatenate([model - m.data, w * bal])

    def jac(x):
        f, a = split(x)
        _, J = m.evaluate(f, a, jac=True)
        J = J.copy()
        J[:, :z] *= scale
        _, dFf, dFa = m.forces(f, a)
        Jb = np.zeros((3, 2 * z))
        Jb[0, :z], Jb[1, :z] = dFf[:, 0] * scale, dFf[:, 1] * scale
        Jb[0, z:], Jb[1, z:] = dFa[:, 0], dFa[:, 1]
        Jb[2, :z] = np.sin(a) * scale
        Jb[2, z:] = f * np.cos(a)
        return np.vstack([J, w * Jb / (scale * z)])

    lo = np.concatenate([np.zeros(z), -max_alpha * np.ones(z)])
    hi = np.concatenate([np.full(z, np.inf), max_alpha * np.ones(z)])
    best = None
    for s in starts:
        x0 = np.concatenate([np.full(z, s), np.zeros(z)])
        sol = least_squares(resid, x0, jac=jac, bounds=(lo, hi), method="trf", x_scale="jac")
        if best is None or sol.cost < best.cost:
            best = sol
    f, a = split(best.x)
    r = best.fun[: m.data.size]
    return GrainFit(f=f, alpha=a, rms=float(np.sqrt(np.mean(r * r))),
                    seconds=time.perf_counter() - t_start, problem=prob,
                    info={"starts": len(starts), "nfev": int(best.nfev), "pixels": int(m.data.size),
                          "f_total_guess": float(f_total_guess)})


def invert_frame(image, problems, pixel: float, optics: Optics, workers: int = 1,
                 scheduler: str = "threads", **kwargs) -> list[GrainFit]:
    """Invert every grain of one frame; ``workers`` > 1 runs the grains in parallel on Dask
    (``scheduler`` "threads" or "processes")."""
    if workers <= 1:
        return [invert_grain(image, p, pixel, optics, **kwargs) for p in problems]
    import dask

    tasks = [dask.delayed(invert_grain)(image, p, pixel, optics, **kwargs) for p in problems]
    return list(dask.compute(*tasks, scheduler=scheduler, num_workers=workers))


def invert_frames(images, problems_per_frame, pixel: float, optics: Optics, client=None,
                  scheduler: str = "processes", **kwargs) -> list[list[GrainFit]]:
    """Many frames on Dask: one task per frame (``client``: a distributed Client; None: the
    local ``scheduler``, "processes" or "threads")."""
    import dask

    tasks = [dask.delayed(invert_frame)(img, probs, pixel, optics, **kwargs)
             for img, probs in zip(images, problems_per_frame)]
    if client is not None:
        return list(client.gather(client.compute(tasks)))
    return list(dask.compute(*tasks, scheduler=scheduler))


def problems_from_snapshot(snapshot, view, units, bodies, label_prefix: str = "grain") -> list[GrainProblem]:
    """Inversion problems (with the true forces) for ``bodies`` of a snapshot rendered in
    ``view``: contact angles, forces in N and angles from the run's contact list."""
    from .render import grain_loads

    start, px, py, fx, fy = grain_loads(snapshot, units)
    out = []
    for b in bodies:
        s = slice(start[b], start[b + 1])
        P = np.column_stack([px[s], py[s]])
        F = np.column_stack([fx[s], fy[s]])
        beta = np.arctan2(P[:, 1], P[:, 0])
        n_in = -P / np.hypot(P[:, 0], P[:, 1])[:, None]
        alpha = np.arctan2(n_in[:, 0] * F[:, 1] - n_in[:, 1] * F[:, 0], (n_in * F).sum(1))
        col, row = view.to_pixel(snapshot.pos[b, 0] * units.d, snapshot.pos[b, 1] * units.d)
        out.append(GrainProblem((float(col), float(row)), snapshot.radius[b] * units.d / view.pixel,
                                beta, np.hypot(F[:, 0], F[:, 1]), alpha, f"{label_prefix} {b}"))
    return out
