"""Force and integration kernels (numba, parallel over bodies).

One time step of velocity Verlet is three passes:
1. `kick_drift`: v += a dt/2, x += v dt (and the rebuild test);
2. `pair_forces`: the force of every pair slot into `fpair` (fx, fy on i, fn, ft, and the
   lever-arm torque shift), springs updated in place;
3. `sum_kick`: each body sums its own slots and its reverse slots in a fixed order, then
   v += a dt/2. No atomics, so results do not depend on thread scheduling.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .contact import WALL, contact_force
from .neighbors import min_image


@nb.njit(parallel=True, cache=True, fastmath={"contract"})
def pair_forces(pos, vel, omega, radius, inv_mass, kind, start, pj, spring, fpair, epair,
                params, width, dt, want_energy):
    n = pos.shape[0]
    for i in nb.prange(n):
        xi = pos[i, 0]
        yi = pos[i, 1]
        vxi = vel[i, 0]
        vyi = vel[i, 1]
        wi = omega[i]
        ri = radius[i]
        imi = inv_mass[i]
        ki = kind[i]
        for p in range(start[i], start[i + 1]):
            j = pj[p]
            dx = min_image(xi - pos[j, 0], width)
            dy = yi - pos[j, 1]
            m_eff = 1.0 / (imi + inv_mass[j])
            hit, fx, fy, fn, ft, sx, sy, en, shift = contact_force(
                dx, dy, ri, radius[j], vxi - vel[j, 0], vyi - vel[j, 1],
                wi, omega[j], m_eff, spring[p, 0], spring[p, 1], dt, params[ki, kind[j]])
            fpair[p, 0] = fx
            fpair[p, 1] = fy
            fpair[p, 2] = fn
            fpair[p, 3] = ft
            fpair[p, 4] = shift
            spring[p, 0] = sx
            spring[p, 1] = sy
            if want_energy:
                epair[p] = en


@nb.njit(parallel=True, cache=True)
def sum_kick(vel, omega, radius, inv_mass, inv_inertia, kind, start, rstart, rev, fpair,
             force, torque, gravity, drag, half_dt):
    n = vel.shape[0]
    for i in nb.prange(n):
        fx = 0.0
        fy = 0.0
        tq = 0.0
        shift = 0.0
        for p in range(start[i], start[i + 1]):
            fx += fpair[p, 0]
            fy += fpair[p, 1]
            tq += fpair[p, 3]
            shift += fpair[p, 4]
        for q in range(rstart[i], rstart[i + 1]):
            p = rev[q]
            fx -= fpair[p, 0]
            fy -= fpair[p, 1]
            tq += fpair[p, 3]
            shift += fpair[p, 4]
        # torque -(r_i - x/2) ft summed as -r_i sum(ft) + sum(x ft / 2); the shift is 0 with
        # the radius lever arm
        tq = tq * -radius[i] + shift
        force[i, 0] = fx
        force[i, 1] = fy
        torque[i] = tq
        if kind[i] == WALL:
            continue
        im = inv_mass[i]
        vel[i, 0] += half_dt * (fx * im - drag * vel[i, 0])
        vel[i, 1] += half_dt * (fy * im - gravity - drag * vel[i, 1])
        omega[i] += half_dt * (tq * inv_inertia[i] - drag * omega[i])


@nb.njit(parallel=True, cache=True)
def kick_drift(pos, vel, omega, theta, inv_mass, inv_inertia, kind, force, torque, gravity,
               drag, dt, width, pos_at_build, is_big, thr2, thr2_big):
    """Half kick and drift; returns how many bodies moved further than their rebuild limit
    since the last neighbour build (sqrt(thr2), or sqrt(thr2_big) for large bodies)."""
    n = pos.shape[0]
    half_dt = 0.5 * dt
    moved = 0
    for i in nb.prange(n):
        if kind[i] == WALL:
            continue
        im = inv_mass[i]
        vx = vel[i, 0] + half_dt * (force[i, 0] * im - drag * vel[i, 0])
        vy = vel[i, 1] + half_dt * (force[i, 1] * im - gravity - drag * vel[i, 1])
        w = omega[i] + half_dt * (torque[i] * inv_inertia[i] - drag * omega[i])
        vel[i, 0] = vx
        vel[i, 1] = vy
        omega[i] = w
        x = pos[i, 0] + vx * dt
        if x >= width:
            x -= width
        elif x < 0.0:
            x += width
        pos[i, 0] = x
        pos[i, 1] += vy * dt
        theta[i] += w * dt
        ddx = min_image(x - pos_at_build[i, 0], width)
        ddy = pos[i, 1] - pos_at_build[i, 1]
        lim = thr2_big if is_big[i] else thr2
        if ddx * ddx + ddy * ddy > lim:
            moved += 1
    return moved


@nb.njit(cache=True)
def energies(pos, vel, omega, mass, inv_inertia, kind, gravity, epair):
    """(kinetic, gravitational potential, elastic) energy of the mobile bodies and contacts."""
    ek = 0.0
    ep = 0.0
    for i in range(pos.shape[0]):
        if kind[i] == WALL:
            continue
        ek += 0.5 * mass[i] * (vel[i, 0] ** 2 + vel[i, 1] ** 2)
        if inv_inertia[i] > 0:
            ek += 0.5 * omega[i] ** 2 / inv_inertia[i]
        ep += mass[i] * gravity * pos[i, 1]
    ee = 0.0
    for p in range(epair.shape[0]):
        ee += epair[p]
    return ek, ep, ee


@nb.njit(cache=True)
def max_overlap_ratio(pos, radius, start, pj, width):
    """Largest overlap divided by the smaller diameter of the pair, and a NaN flag."""
    worst = 0.0
    bad = False
    n = pos.shape[0]
    for i in range(n):
        if not (np.isfinite(pos[i, 0]) and np.isfinite(pos[i, 1])):
            bad = True
        for p in range(start[i], start[i + 1]):
            j = pj[p]
            dx = min_image(pos[i, 0] - pos[j, 0], width)
            dy = pos[i, 1] - pos[j, 1]
            x = radius[i] + radius[j] - np.sqrt(dx * dx + dy * dy)
            d = 2.0 * min(radius[i], radius[j])
            if x / d > worst:
                worst = x / d
    return worst, bad
