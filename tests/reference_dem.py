"""An independent, deliberately simple O(N^2) numpy implementation of the granimpact DEM model.

Written from the specification (docs/docs/theory.md section 1.7 and the docstring of
``granimpact.dem.contact``), not from the engine's kernels: it imports nothing from
``granimpact.dem`` except the body-kind numbers, and recomputes every contact parameter from its
formula. It exists only to check the engine (tests/test_reference.py), so it favours clarity over
speed: every step evaluates all pairs.

Model (DEM units: lengths in d, masses in m, times in tau_c):

* normal force on i, n = (r_i - r_j)/|r_i - r_j| (x minimum image), overlap x = r_i + r_j - |r_ij|:
  F_n = k x - eta_n v_n, v_n = v_c . n, eta_n = gamma_n m_eff (linear law, alpha = 1 only);
  gamma_n = -2 ln e / tau_c ("paper") or 2 L w0 / sqrt(pi^2 + L^2), L = -ln e, w0 = sqrt(k/(1/2))
  ("exact", calibrated on two mean grains);
* contact-point relative velocity v_c = v_i - v_j + (r_i w_i + r_j w_j) (n_y, -n_x);
  v_t = v_c - v_n n;
* Cundall-Strack spring xi: projected onto the current tangent plane, then xi += v_t dt;
  trial force F* = -k_t xi - eta_t v_t, eta_t = eta_n / 2, k_t = kt_ratio k;
  Coulomb cap |F_t| <= mu |F_n|; when sliding the spring is reset to -F_t / k_t (0 if k_t = 0);
  the spring is 0 whenever the pair does not overlap;
* torque on i: -r_i (F_t . t), on j: -r_j (F_t . t), t = (-n_y, n_x); disk inertia m d^2 / 8;
* wall particles (kind 1) are fixed: m_eff of a grain-wall pair is the grain's mass; wall-wall
  pairs do not interact;
* velocity Verlet: v += a dt/2 (previous force), x += v dt (x wrapped into [0, L)), forces
  from the new positions and the half-step velocities, v += a dt/2; gravity -g y.
"""

from __future__ import annotations

import math

import numpy as np

GRAIN, WALL, INTRUDER = 0, 1, 2


def gamma_paper(e: float) -> float:
    """gamma_n = -2 ln(e) / tau_c with tau_c = 1 (docs/theory.md section 1.7)."""
    return -2.0 * math.log(e)


def gamma_exact(e: float, k: float) -> float:
    """gamma_n giving restitution e for x'' + gamma x' + w0^2 x = 0 with w0^2 = k / (1/2)."""
    L = -math.log(e)
    w0 = math.sqrt(k / 0.5)
    return 2.0 * L * w0 / math.sqrt(math.pi**2 + L**2)


def pair_table(contact) -> dict:
    """(gamma_n, k_t, mu) for each unordered pair of body kinds, from a ContactConfig's inputs."""
    if contact.alpha != 1.0:
        raise NotImplementedError("the reference implements the linear law (alpha = 1) only")
    k = contact.stiffness
    intr = contact.intruder if contact.intruder is not None else contact.grain
    by_kind = {(GRAIN, GRAIN): contact.grain, (GRAIN, WALL): contact.wall,
               (GRAIN, INTRUDER): intr, (INTRUDER, INTRUDER): intr, (INTRUDER, WALL): contact.wall}
    table = {}
    for (a, b), pp in by_kind.items():
        g = gamma_paper(pp.e) if contact.damping == "paper" else gamma_exact(pp.e, k)
        table[(a, b)] = table[(b, a)] = (g, pp.kt_ratio * k, pp.mu)
    return table


class ReferenceDEM:
    """Brute-force velocity-Verlet DEM of disks, periodic in x.

    ``setup_integrates_spring``: whether the force evaluation at construction (the "previous
    force" of the first half kick) also advances the springs by v_t dt. The specification says
    xi(t0) = 0 at t0, so the default is False.
    """

    def __init__(self, pos, vel, omega, radius, mass, kind, width, contact, dt, gravity,
                 setup_integrates_spring: bool = False):
        self.pos = np.array(pos, dtype=float)
        self.vel = np.array(vel, dtype=float)
        self.omega = np.array(omega, dtype=float)
        self.radius = np.array(radius, dtype=float)
        self.mass = np.array(mass, dtype=float)
        self.kind = np.array(kind, dtype=int)
        self.width = float(width)
        self.dt = float(dt)
        self.g = float(gravity)
        self.k = float(contact.stiffness)
        n = len(self.radius)
        self.mobile = self.kind != WALL
        self.inv_m = np.where(self.mobile, 1.0 / self.mass, 0.0)
        inertia = self.mass * (2.0 * self.radius) ** 2 / 8.0
        self.inv_i = np.where(self.mobile, 1.0 / inertia, 0.0)
        # every unordered pair once, wall-wall pairs excluded
        i, j = np.triu_indices(n, 1)
        keep = ~((self.kind[i] == WALL) & (self.kind[j] == WALL))
        self.pi, self.pj = i[keep], j[keep]
        table = pair_table(contact)
        prm = np.array([table[(a, b)] for a, b in zip(self.kind[self.pi], self.kind[self.pj])])
        self.gamma, self.kt, self.mu = prm[:, 0], prm[:, 1], prm[:, 2]
        self.m_eff = 1.0 / (self.inv_m[self.pi] + self.inv_m[self.pj])
        self.spring = np.zeros((len(self.pi), 2))
        self.force = np.zeros((n, 2))
        self.torque = np.zeros(n)
        self.steps = 0
        self._forces(integrate=setup_integrates_spring)

    def _forces(self, integrate: bool = True) -> None:
        i, j = self.pi, self.pj
        ri, rj = self.radius[i], self.radius[j]
        d = self.pos[i] - self.pos[j]
        d[:, 0] -= self.width * np.round(d[:, 0] / self.width)  # minimum image
        r = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2)
        touch = r < ri + rj
        self.spring[~touch] = 0.0  # separated pairs forget their history
        c = np.flatnonzero(touch)
        i, j, ri, rj, d, r = i[c], j[c], ri[c], rj[c], d[c], r[c]
        nvec = d / r[:, None]
        nx, ny = nvec[:, 0], nvec[:, 1]
        x = ri + rj - r
        rw = ri * self.omega[i] + rj * self.omega[j]
        cv = self.vel[i] - self.vel[j] + rw[:, None] * np.column_stack([ny, -nx])
        vn = np.sum(cv * nvec, axis=1)
        vt = cv - vn[:, None] * nvec
        eta = self.gamma[c] * self.m_eff[c]
        fn = self.k * x - eta * vn
        xi = self.spring[c]
        xi = xi - np.sum(xi * nvec, axis=1)[:, None] * nvec  # project onto the tangent plane
        if integrate:
            xi = xi + vt * self.dt
        kt = self.kt[c]
        ft = -kt[:, None] * xi - (0.5 * eta)[:, None] * vt
        cap = self.mu[c] * np.abs(fn)
        mag = np.sqrt(np.sum(ft**2, axis=1))
        slide = mag > cap
        scale = np.where(slide, cap / np.where(mag > 0, mag, 1.0), 1.0)
        ft = ft * scale[:, None]
        safe_kt = np.where(kt > 0, kt, 1.0)
        xi = np.where((slide & (kt > 0))[:, None], -ft / safe_kt[:, None], xi)
        xi = np.where((kt > 0)[:, None], xi, 0.0)
        self.spring[c] = xi
        f = fn[:, None] * nvec + ft
        ftt = -ft[:, 0] * ny + ft[:, 1] * nx  # F_t . t, t = (-n_y, n_x)
        n = len(self.radius)
        self.force = np.zeros((n, 2))
        for a in range(2):
            self.force[:, a] = (np.bincount(i, f[:, a], minlength=n)
                                - np.bincount(j, f[:, a], minlength=n))
        self.torque = (np.bincount(i, -ri * ftt, minlength=n)
                       + np.bincount(j, -rj * ftt, minlength=n))
        self.n_contacts = len(c)
        self.n_sliding = int(np.count_nonzero(slide & (cap > 0)))

    def _kick(self, half: float) -> None:
        m = self.mobile
        self.vel[m, 0] += half * self.force[m, 0] * self.inv_m[m]
        self.vel[m, 1] += half * (self.force[m, 1] * self.inv_m[m] - self.g)
        self.omega[m] += half * self.torque[m] * self.inv_i[m]

    def step(self, nsteps: int = 1) -> None:
        half = 0.5 * self.dt
        m = self.mobile
        for _ in range(int(nsteps)):
            self._kick(half)
            self.pos[m] += self.vel[m] * self.dt
            x = self.pos[:, 0]
            self.pos[:, 0] = np.where(x >= self.width, x - self.width,
                                      np.where(x < 0.0, x + self.width, x))
            self._forces()
            self._kick(half)
            self.steps += 1

    def kinetic_energy(self) -> float:
        m = self.mobile
        return float(0.5 * np.sum(self.mass[m] * np.sum(self.vel[m] ** 2, axis=1))
                     + 0.5 * np.sum(self.omega[m] ** 2 / self.inv_i[m]))


# -- test systems -----------------------------------------------------------------------
def lattice_system(n=200, width=16.0, seed=1, vscale=0.05, gap=0.01, y0=1.15):
    """n polydisperse grains (d in [0.8, 1.2]) on a hexagonal lattice of spacing 1.2 + gap above
    a row of fixed wall particles (d = 1 at y = 0), with random velocities and spins.

    With the default y0 no two bodies overlap at t = 0, so every contact forms during the run;
    y0 = 1.0 makes the lowest row overlap the wall (contacts present at t = 0)."""
    rng = np.random.default_rng(seed)
    nx = int(width / (1.2 + gap))
    sp = width / nx
    diam = 0.8 + 0.4 * rng.random(n)
    rows, cols = np.divmod(np.arange(n), nx)
    gpos = np.column_stack([((cols + 0.5 * (rows % 2) + 0.25) * sp) % width,
                            y0 + rows * sp * np.sqrt(3) / 2])
    nw = int(width)
    wpos = np.column_stack([(np.arange(nw) + 0.5) * width / nw, np.zeros(nw)])
    pos = np.vstack([gpos, wpos])
    radius = np.concatenate([0.5 * diam, np.full(nw, 0.5)])
    vel = np.vstack([vscale * rng.standard_normal((n, 2)), np.zeros((nw, 2))])
    omega = np.concatenate([0.1 * vscale * rng.standard_normal(n), np.zeros(nw)])
    mass = (2 * radius) ** 2
    kind = np.concatenate([np.zeros(n, int), np.ones(nw, int)])
    return dict(pos=pos, vel=vel, omega=omega, radius=radius, mass=mass, kind=kind, width=width)
