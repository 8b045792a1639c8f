"""Force and integration kernels (numba, parallel over bodies).

One time step of velocity Verlet is three passes:
1. `kick_drift`: v += a dt/2, x += v dt (and the rebuild test);
2. `pair_forces`: the load of every pair slot on its first member into `loads` (one row
   per slot, in slot order), springs updated in place, and on the steps where they are
   read the slot's forces into `fpair` (fx, fy on i, fn, ft, and the lever-arm torque shift);
3. `sum_kick`: each body sums the loads of its own slots, then minus those of the slots
   where it is the second member, in a fixed order, then v += a dt/2. No atomics, so
   results do not depend on thread scheduling.

The contact law is compiled for the parameter table at hand: `contact.law_flags` says what
holds for all its rows (a linear spring, no tangential spring), and the kernels take it as
a compile-time constant (`contact.law_tag`), one compiled variant per combination.

`advance` runs many steps in one call; between two of its steps, 3 and the next step's 1
are one pass (`sum_kick_drift`). The per-body parts (`_sum_kick_body`, `_kick_drift_body`)
are shared, so the fused and the separate passes make the same operations in the same order.

A pair with a shaped body (spheropolygon, ``shape_of >= 0``) takes its overlap, normal and
lever arms from `contact_polygon` and then runs the same `contact_force` on them; its slot
carries each member's torque explicitly (the moment of the normal force about the body's
centre of mass is not zero there). Disk pairs keep the disk-only arithmetic.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .contact import LAW_NO_SPRING, P_LEVER, WALL, contact_force, law_of
from .contact_polygon import contact_velocity, pair_loads, polygon_contact
from .neighbors import _within, min_image

#: a grain centre inside the core (far past the health limit) is pushed out along n from here
MIN_CORE_DISTANCE = 1e-9  # d


@nb.njit(inline="always", cache=True)
def shaped_geometry(g, b, pos, radius, theta, shape_of, vstart, verts, normals, rounding, width,
                    c_shift):
    """`polygon_contact` of disk g with shaped body b (see `contact_polygon`)."""
    sid = shape_of[b]
    v = verts[vstart[sid]:vstart[sid + 1]]
    nv = normals[vstart[sid]:vstart[sid + 1]]
    th = theta[b]
    return polygon_contact(min_image(pos[g, 0] - pos[b, 0], width), pos[g, 1] - pos[b, 1],
                           radius[g], math.cos(th), math.sin(th), v, nv, rounding[sid], c_shift)


@nb.njit(inline="always", cache=True, fastmath={"contract"})
def shaped_pair(g, b, pos, vel, omega, radius, theta, m_eff, shape_of, vstart, verts, normals,
                rounding, sx, sy, dt, prm, row, width, law=0):
    """One contact of disk g with shaped body b through `contact_force`.

    The law gets the polygon's overlap and normal as a disk pair of radii (r_g, rounding) at
    centre distance dist (the grain's distance from the core), and the relative velocity of
    the two surface points with zero spins, so it runs unchanged; a rounded vertex is then
    exactly a disk of the rounding radius. Returns (hit, F on g, fn,
    ft, spring, energy, torque on g, torque on b, feature)."""
    c_shift = 0.5 if prm[row, P_LEVER] != 0.0 else 0.0
    x, dist, nx, ny, lx, ly, ax, ay, feat = shaped_geometry(
        g, b, pos, radius, theta, shape_of, vstart, verts, normals, rounding, width, c_shift)
    if x <= 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1
    # as in the disk law, the sliding velocity is that of the two surface points (the grain's
    # at -r_g n, the body's at q + r n), the torques act at the contact point (midway in the
    # overlap, or the surfaces with the radius lever arm)
    rg = radius[g]
    if c_shift == 0.0:
        ax = -rg * nx
        ay = -rg * ny
    sh = c_shift * x
    cvx, cvy, vn, vt = contact_velocity(vel[g, 0], vel[g, 1], omega[g], -rg * nx, -rg * ny,
                                        vel[b, 0], vel[b, 1], omega[b], lx + sh * nx,
                                        ly + sh * ny, nx, ny)
    d = max(dist, MIN_CORE_DISTANCE)
    sid = shape_of[b]
    hit, fx, fy, fn, ft, sx, sy, en, _ = contact_force(
        d * nx, d * ny, radius[g], rounding[sid], cvx, cvy, 0.0, 0.0, m_eff, sx, sy, dt, prm, row,
        law)
    if not hit:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1
    fgx, fgy, fbx, fby, tg, tb = pair_loads(nx, ny, fn, ft, lx, ly, ax, ay)
    return True, fgx, fgy, fn, ft, sx, sy, en, tg, tb, feat


#: a pair row code at or above this has a shaped member; its parameter row is code - SHAPED
SHAPED = 16


@nb.njit(parallel=True, cache=True)
def slot_tables(kind, shape_of, start, pj, rstart, rev, inv_mass):
    """What the force pass reads per pair slot, made once per contact list: the row of the
    flat parameter table (3 k_i + k_j, plus `SHAPED` when a member is a shaped body: one
    sequential read instead of two kinds and two shape ids of scattered bodies), the first
    member i, the slots with a shaped member (`pair_forces` does them in a loop of their
    own), the pair's reduced mass (a fixed body counts as infinite mass), which saves the
    force pass two scattered reads and a division per slot, and ``ridx``: for each reverse
    slot q of the list (`ContactList.rev`, body j's in rstart[j]:rstart[j + 1]), the row of
    ``loads`` that j takes minus.

    A disk slot p has one row, p: the load on i, whose negative (in fx, fy; the tangential
    force and the torque shift are the same for both members) is the load on j. A shaped
    slot, the k-th of ``sshaped``, also has row n_pairs + k: its members' torques differ."""
    n = start.shape[0] - 1
    npair = pj.shape[0]
    prow = np.empty(npair, np.int32)
    pi = np.empty(npair, np.int32)
    m_eff = np.empty(npair)
    for i in nb.prange(n):
        for p in range(start[i], start[i + 1]):
            j = pj[p]
            m_eff[p] = 1.0 / (inv_mass[i] + inv_mass[j])
            r = 3 * np.int32(kind[i]) + np.int32(kind[j])
            if shape_of[i] >= 0 or shape_of[j] >= 0:
                r += SHAPED
            prow[p] = r
            pi[p] = i
    ridx = np.empty(npair, np.int32)  # as `disk_order`: fewer than 2^31 slots
    for q in nb.prange(npair):
        ridx[q] = rev[q]
    sshaped = np.flatnonzero(prow >= SHAPED)
    for k in range(sshaped.shape[0]):  # a few slots: find each among j's reverse slots
        p = sshaped[k]
        j = pj[p]
        for q in range(rstart[j], rstart[j + 1]):
            if rev[q] == p:
                ridx[q] = npair + k
    return prow, pi, ridx, sshaped, m_eff


#: slots per block of `disk_order`: a block's bodies stay in cache between its two runs
ORDER_BLOCK = 1024


@nb.njit(parallel=True, cache=True)
def disk_order(pos, radius, pi, pj, prow, width):
    """The disk slots in the order `pair_forces` runs them: block by block of `ORDER_BLOCK`
    slots, first the pairs that touch now, then the others, each in slot order.

    The touching test is the law's first branch. In slot order its outcome is random (about
    a third of the listed pairs of a dense bed do not touch), and each mispredicted branch
    discards the work the processor had started on the following slots; grouped, it is
    predicted except at the two ends of a run. Between rebuilds, pairs that open or close
    are run in the wrong group, which costs time, not correctness: each slot writes its own
    loads, so the order changes no result."""
    n = pj.shape[0]
    nblock = (n + ORDER_BLOCK - 1) // ORDER_BLOCK
    count = np.zeros(nblock + 1, np.int64)
    touch = np.empty(n, np.bool_)
    for b in nb.prange(nblock):
        c = 0
        for p in range(b * ORDER_BLOCK, min(n, (b + 1) * ORDER_BLOCK)):
            touch[p] = _within(pos, radius, pi[p], pj[p], width, 0.0)
            c += prow[p] < SHAPED
        count[b + 1] = c
    for b in range(nblock):
        count[b + 1] += count[b]
    order = np.empty(count[nblock], np.int32)  # as `slot_tables`: fewer than 2^31 slots
    for b in nb.prange(nblock):
        k = count[b]
        for first in (True, False):
            for p in range(b * ORDER_BLOCK, min(n, (b + 1) * ORDER_BLOCK)):
                if prow[p] < SHAPED and touch[p] == first:
                    order[k] = p
                    k += 1
    return order


@nb.njit(parallel=True, cache=True, fastmath={"contract"})
def pair_forces(pos, vel, omega, radius, pi, pj, prow, spring, fpair, epair, rows,
                width, dt, want_energy, theta, shape_of, vstart, verts, normals, rounding,
                loads, tag, want_f, shaped_slots, m_eff, order):
    """The load of every pair slot p = (pi[p], pj[p]) on its first member into
    ``loads[p]`` (fx, fy, ft, torque shift: what `_body_sum` reads; a shaped slot's second
    member has a row of its own, `slot_tables`), springs updated in place, and
    with ``want_f`` (or a shaped member) the pair's forces into ``fpair[p]``
    (`ContactList.fpair`: what `Simulation.contacts` reads; not needed on the steps in
    between). ``m_eff``: each slot's reduced mass (`slot_tables`); ``tag``: the
    `contact.law_tag` of ``rows``' `contact.law_flags`.

    One flat loop over the disk slots, in ``order`` (`disk_order`: the touching pairs first,
    block by block): rows of a few slots each cost a mispredicted loop exit per body (a pass
    over the bodies doing their rows and then their sums in one go measured 1.1x slower).
    The slots with a shaped member (``shaped_slots``) have a loop of their own: a call in
    the disk loop made it keep its array bounds on the stack. Indices are
    made unsigned before use, which spares numba's negative-index wraparound on each array
    read."""
    for k in nb.prange(order.shape[0]):
        law = law_of(tag)  # inside the loop, where the outlined parallel body sees a constant
        p = np.uint64(order[k])
        row = np.uint32(prow[p])
        i = np.uint32(pi[p])
        j = np.uint32(pj[p])
        dx = min_image(pos[i, 0] - pos[j, 0], width)
        dy = pos[i, 1] - pos[j, 1]
        if law & LAW_NO_SPRING:
            sx0 = 0.0  # the law reads no spring (and sets it to 0, as the general law does)
            sy0 = 0.0
        else:
            sx0 = spring[p, 0]
            sy0 = spring[p, 1]
        hit, fx, fy, fn, ft, sx, sy, en, shift = contact_force(
            dx, dy, radius[i], radius[j], vel[i, 0] - vel[j, 0], vel[i, 1] - vel[j, 1],
            omega[i], omega[j], m_eff[p], sx0, sy0, dt, rows, row, law)
        if want_f:
            fpair[p, 0] = fx
            fpair[p, 1] = fy
            fpair[p, 2] = fn
            fpair[p, 3] = ft
            fpair[p, 4] = shift
        loads[p, 0] = fx
        loads[p, 1] = fy
        loads[p, 2] = ft
        loads[p, 3] = shift
        if not law & LAW_NO_SPRING:  # else the springs stay 0 (`Simulation.set_contact`)
            spring[p, 0] = sx
            spring[p, 1] = sy
        if want_energy:
            epair[p] = en
    if shaped_slots.shape[0] > 0:
        npair = pj.shape[0]
        for k in nb.prange(shaped_slots.shape[0]):
            law = law_of(tag)
            p = shaped_slots[k]
            # the call also keeps the loop from being vectorised: the vector form, all
            # gathers, measured 1.4x slower on the development machine
            _shaped_slot(pi[p], pj[p], p, prow[p] - SHAPED, pos, vel, omega, radius, theta,
                         m_eff[p], spring, fpair, epair, rows, width, dt, want_energy,
                         shape_of, vstart, verts, normals, rounding, npair + k, loads, law)


@nb.njit(cache=True, fastmath={"contract"})
def _shaped_slot(i, j, p, row, pos, vel, omega, radius, theta, m_eff, spring, fpair, epair,
                 rows, width, dt, want_energy, shape_of, vstart, verts, normals, rounding, q,
                 loads, law):
    """Pair slot p = (i, j) with a shaped member (``m_eff``: its reduced mass); pairs of two
    shaped bodies do not interact. The torque on each member is explicit, so its loads carry
    it as a torque shift with no tangential force: i's in row p of ``loads``, j's in row q
    (with i's force, which j takes minus)."""
    hit = False
    g_first = shape_of[i] < 0
    # two calls rather than a swap of i and j: the parallel loop's index may be unsigned, and
    # unifying it with a signed index would make a float
    if g_first:
        hit, fx, fy, fn, ft, sx, sy, en, tg, tb, feat = shaped_pair(
            i, j, pos, vel, omega, radius, theta, m_eff, shape_of, vstart, verts, normals,
            rounding, spring[p, 0], spring[p, 1], dt, rows, row, width, law)
    elif shape_of[j] < 0:
        hit, fx, fy, fn, ft, sx, sy, en, tg, tb, feat = shaped_pair(
            j, i, pos, vel, omega, radius, theta, m_eff, shape_of, vstart, verts, normals,
            rounding, spring[p, 0], spring[p, 1], dt, rows, row, width, law)
    else:
        fx = fy = fn = ft = sx = sy = en = tg = tb = 0.0
        feat = -1
    if not hit:
        for c in range(8):
            fpair[p, c] = 0.0
        for c in range(4):
            loads[q, c] = 0.0
            loads[p, c] = 0.0
        spring[p, 0] = 0.0
        spring[p, 1] = 0.0
        if want_energy:
            epair[p] = 0.0
        return
    sgn = 1.0 if g_first else -1.0  # fpair holds the force on the first member i
    fpair[p, 0] = sgn * fx
    fpair[p, 1] = sgn * fy
    fpair[p, 2] = fn  # along n from the shaped body to the grain, on the grain
    fpair[p, 3] = ft
    fpair[p, 4] = 0.0
    fpair[p, 5] = tg if g_first else tb
    fpair[p, 6] = tb if g_first else tg
    fpair[p, 7] = feat + 1.0
    loads[p, 0] = fpair[p, 0]
    loads[p, 1] = fpair[p, 1]
    loads[p, 2] = 0.0
    loads[p, 3] = fpair[p, 5]
    loads[q, 0] = fpair[p, 0]
    loads[q, 1] = fpair[p, 1]
    loads[q, 2] = 0.0
    loads[q, 3] = fpair[p, 6]
    spring[p, 0] = sx
    spring[p, 1] = sy
    if want_energy:
        epair[p] = en


@nb.njit(inline="always", cache=True)
def _body_sum(i, radius, start, rstart, loads, ridx):
    """Contact force (fx, fy) and torque on body i: the ``loads`` of its own slots, then
    those of the slots where it is the second member (rows ``ridx``, `slot_tables`) with
    their force taken minus, each in slot order: a fixed order (no atomics, the same bits
    for any thread count). The second loop's rows are those of bodies just before i in
    memory, whose own slots the pass has just read: they are still in cache, so one row
    per slot (not one per member) halves what the force pass writes."""
    fx = 0.0
    fy = 0.0
    tq = 0.0
    shift = 0.0
    for p in range(np.uint64(start[i]), np.uint64(start[i + 1])):
        fx += loads[p, 0]
        fy += loads[p, 1]
        tq += loads[p, 2]
        shift += loads[p, 3]
    for q in range(np.uint64(rstart[i]), np.uint64(rstart[i + 1])):
        r = np.uint64(ridx[q])
        fx -= loads[r, 0]  # x - y is x + (-y) to the bit
        fy -= loads[r, 1]
        tq += loads[r, 2]
        shift += loads[r, 3]
    # torque -(r_i - x/2) ft summed as -r_i sum(ft) + sum(x ft / 2); the shift is 0 with
    # the radius lever arm (a load of a shaped pair brings its whole torque as a shift)
    tq = tq * -radius[i] + shift
    return fx, fy, tq


@nb.njit(inline="always", cache=True)
def _sum_kick_body(i, vel, omega, radius, inv_mass, inv_inertia, kind, start, rstart, loads,
                   ridx, force, torque, gravity, drag, half_dt, fix_x, fix_rot):
    """Body i's force and torque into ``force`` / ``torque``, then its second half kick;
    False for a wall particle (fixed: no kick)."""
    fx, fy, tq = _body_sum(i, radius, start, rstart, loads, ridx)
    force[i, 0] = fx
    force[i, 1] = fy
    torque[i] = tq
    if kind[i] == WALL:
        return False
    im = inv_mass[i]
    if not fix_x[i]:
        vel[i, 0] += half_dt * (fx * im - drag * vel[i, 0])
    vel[i, 1] += half_dt * (fy * im - gravity - drag * vel[i, 1])
    if not fix_rot[i]:
        omega[i] += half_dt * (tq * inv_inertia[i] - drag * omega[i])
    return True


@nb.njit(inline="always", cache=True)
def _stash_body(b, pos, vel, omega, theta, stash):
    """Body b's position, velocity, omega and theta into ``stash`` (the recorded row)."""
    stash[0] = pos[b, 0]
    stash[1] = pos[b, 1]
    stash[2] = vel[b, 0]
    stash[3] = vel[b, 1]
    stash[4] = omega[b]
    stash[5] = theta[b]


@nb.njit(inline="always", cache=True)
def _kick_drift_body(i, pos, vel, omega, theta, inv_mass, inv_inertia, force, torque, gravity,
                     drag, dt, width, pos_at_build, is_big, thr2, thr2_big, shape_of, radius,
                     theta_at_build, fix_x, fix_rot):
    """Half kick and drift of mobile body i; 1 if it moved past its rebuild limit, else 0."""
    half_dt = 0.5 * dt
    im = inv_mass[i]
    vx = vel[i, 0] + half_dt * (force[i, 0] * im - drag * vel[i, 0])
    vy = vel[i, 1] + half_dt * (force[i, 1] * im - gravity - drag * vel[i, 1])
    w = omega[i] + half_dt * (torque[i] * inv_inertia[i] - drag * omega[i])
    if fix_x[i]:
        vx = vel[i, 0]
    if fix_rot[i]:
        w = omega[i]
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
    if shape_of[i] >= 0:
        reach = math.sqrt(ddx * ddx + ddy * ddy) + radius[i] * abs(theta[i] - theta_at_build[i])
        return 1 if reach * reach > lim else 0
    return 1 if ddx * ddx + ddy * ddy > lim else 0


@nb.njit(parallel=True, cache=True)
def sum_kick(vel, omega, radius, inv_mass, inv_inertia, kind, start, rstart, loads, ridx,
             force, torque, gravity, drag, half_dt, fix_x, fix_rot):
    n = vel.shape[0]
    for i in nb.prange(n):
        _sum_kick_body(i, vel, omega, radius, inv_mass, inv_inertia, kind, start, rstart, loads,
                       ridx, force, torque, gravity, drag, half_dt, fix_x, fix_rot)


@nb.njit(parallel=True, cache=True)
def kick_drift(pos, vel, omega, theta, inv_mass, inv_inertia, kind, force, torque, gravity,
               drag, dt, width, pos_at_build, is_big, thr2, thr2_big, shape_of, radius,
               theta_at_build, fix_x, fix_rot):
    """Half kick and drift; returns how many bodies moved further than their rebuild limit
    since the last neighbour build (sqrt(thr2), or sqrt(thr2_big) for large bodies; a shaped
    body's surface moves up to |dx| + R_bound |dtheta|). ``fix_x`` / ``fix_rot`` (per body,
    bool) hold vx / omega at their values (constraints of a shaped intruder)."""
    n = pos.shape[0]
    moved = 0
    for i in nb.prange(n):
        if kind[i] == WALL:
            continue
        moved += _kick_drift_body(i, pos, vel, omega, theta, inv_mass, inv_inertia, force,
                                  torque, gravity, drag, dt, width, pos_at_build, is_big, thr2,
                                  thr2_big, shape_of, radius, theta_at_build, fix_x, fix_rot)
    return moved


#: bodies per block of the energy sums: the blocks are summed in parallel, each
#: in order, then the block sums in order, so the bits do not depend on the thread count
ENERGY_BLOCK = 1024


@nb.njit(inline="always", cache=True)
def _energy_terms(i, pos, vel, omega, mass, inv_inertia, gravity, terms):
    """Body i's kinetic energy (translation, plus rotation) into terms[0, i] and its
    potential energy into terms[1, i]."""
    kin = 0.5 * mass[i] * (vel[i, 0] ** 2 + vel[i, 1] ** 2)
    if inv_inertia[i] > 0:
        kin += 0.5 * omega[i] ** 2 / inv_inertia[i]
    terms[0, i] = kin
    terms[1, i] = mass[i] * gravity * pos[i, 1]


@nb.njit(parallel=True, cache=True)
def energies(pos, vel, omega, mass, inv_inertia, kind, gravity, epair, start):
    """(kinetic, gravitational potential, elastic) energy of the mobile bodies and contacts."""
    terms = np.zeros((2, pos.shape[0]))
    for i in nb.prange(pos.shape[0]):
        if kind[i] != WALL:
            _energy_terms(i, pos, vel, omega, mass, inv_inertia, gravity, terms)
    return energy_sums(terms, epair, start)


@nb.njit(cache=True)
def max_overlap_ratio(pos, radius, start, pj, width, theta, shape_of, vstart, verts, normals,
                      rounding):
    """Largest overlap divided by the smaller diameter of the pair (a grain's diameter for a
    pair with a shaped body, whose overlap is measured from its surface), and a NaN flag."""
    worst = 0.0
    bad = False
    n = pos.shape[0]
    for i in range(n):
        if not (np.isfinite(pos[i, 0]) and np.isfinite(pos[i, 1])):
            bad = True
        for p in range(start[i], start[i + 1]):
            j = pj[p]
            if shape_of[i] >= 0 or shape_of[j] >= 0:
                if shape_of[i] >= 0 and shape_of[j] >= 0:
                    continue
                g, b = (j, i) if shape_of[i] >= 0 else (i, j)
                x = shaped_geometry(g, b, pos, radius, theta, shape_of, vstart, verts, normals,
                                    rounding, width, 0.5)[0]
                d = 2.0 * radius[g]
                if x / d > worst:
                    worst = x / d
                continue
            dx = min_image(pos[i, 0] - pos[j, 0], width)
            dy = pos[i, 1] - pos[j, 1]
            x = radius[i] + radius[j] - np.sqrt(dx * dx + dy * dy)
            d = 2.0 * min(radius[i], radius[j])
            if x / d > worst:
                worst = x / d
    return worst, bad


@nb.njit(cache=True)
def shaped_pairs_geometry(pi, pj, pos, radius, theta, width, shape_of, vstart, verts, normals,
                          rounding):
    """Per pair (pi[k], pj[k]) with one shaped member: overlap (d), unit normal from the
    shaped body to the disk, contact point midway in the overlap (world, d) and feature id."""
    out = np.zeros((pi.shape[0], 6))
    for k in range(pi.shape[0]):
        i = pi[k]
        j = pj[k]
        if shape_of[i] >= 0 and shape_of[j] >= 0:
            out[k, 0] = -1.0
            out[k, 5] = -1.0
            continue
        g, b = (j, i) if shape_of[i] >= 0 else (i, j)
        x, dist, nx, ny, lx, ly, ax, ay, feat = shaped_geometry(
            g, b, pos, radius, theta, shape_of, vstart, verts, normals, rounding, width, 0.5)
        out[k, 0] = x
        out[k, 1] = nx
        out[k, 2] = ny
        out[k, 3] = pos[b, 0] + lx
        out[k, 4] = pos[b, 1] + ly
        out[k, 5] = feat
    return out


#: columns of `touching_contacts`' float output
(TC_FN, TC_FT, TC_NX, TC_NY, TC_CX, TC_CY, TC_OVERLAP, TC_FX, TC_FY) = range(9)


@nb.njit(cache=True)
def touching_contacts(start, pj, pos, radius, width, shape_of, fpair, kslot, geo, vstart,
                      region_of):
    """The touching pairs of the contact list in slot order (`Simulation.contacts`): their
    members i, j, feature and region ids (int64, -1 for disk pairs) and the `TC_*` columns:
    forces from ``fpair``, the unit normal from j to i, the contact point (x wrapped into
    the box) and the overlap. The slots ``kslot`` (increasing) have a shaped
    member, with their `shaped_pairs_geometry` rows ``geo``; a shaped pair touches when it
    has a force. One pass in place of the numpy version's gathers and masks over all
    slots, with the same operations on each number (the same bits)."""
    n = start.shape[0] - 1
    npair = pj.shape[0]
    ids = np.empty((npair, 4), np.int64)
    val = np.empty((npair, 9))
    m = 0
    q = 0
    for a in range(n):
        for p in range(start[a], start[a + 1]):
            b = pj[p]
            feat = -1
            region = -1
            if q < kslot.shape[0] and kslot[q] == p:
                x = geo[q, 0]
                sgn = -1.0 if shape_of[a] >= 0 else 1.0  # geo's normal points to the grain
                nx = sgn * geo[q, 1]
                ny = sgn * geo[q, 2]
                cx = geo[q, 3]
                cy = geo[q, 4]
                feat = np.int64(geo[q, 5])
                on = x > 0 and fpair[p, 7] != 0.0
                if feat >= 0:  # a feature of the shaped member's polygon
                    sid = shape_of[a] if shape_of[a] >= 0 else shape_of[b]
                    region = region_of[2 * vstart[sid] + feat]
                q += 1
            else:
                dx = min_image(pos[a, 0] - pos[b, 0], width)
                dy = pos[a, 1] - pos[b, 1]
                r = math.hypot(dx, dy)
                x = radius[a] + radius[b] - r
                nx = dx / r
                ny = dy / r
                lever = radius[a] - 0.5 * x
                cx = pos[a, 0] - lever * nx
                cy = pos[a, 1] - lever * ny
                on = x > 0
            if not on:
                continue
            ids[m, 0] = a
            ids[m, 1] = b
            ids[m, 2] = feat
            ids[m, 3] = region
            val[m, TC_FN] = fpair[p, 2]
            val[m, TC_FT] = fpair[p, 3]
            val[m, TC_NX] = nx
            val[m, TC_NY] = ny
            val[m, TC_CX] = cx % width
            val[m, TC_CY] = cy
            val[m, TC_OVERLAP] = x
            val[m, TC_FX] = fpair[p, 0]
            val[m, TC_FY] = fpair[p, 1]
            m += 1
    return ids[:m], val[:m]


@nb.njit(cache=True)
def contact_loads(i, j, fx, fy, nx, ny, overlap, radius):
    """Per body: the sum of its contacts' force magnitudes and the Love-Weber stress
    [sxx, syy, sxy] (compression positive, force/length) over the disk area, the contacts
    (i, j; the force fx, fy on i, the normal from j to i) added in order, first to each i
    and then to each j (`Simulation.body_loads`)."""
    nb_ = radius.shape[0]
    load = np.zeros(nb_)
    sig = np.zeros((nb_, 3))
    for side in range(2):
        sign = -1.0 if side == 0 else 1.0
        for m in range(i.shape[0]):
            body = i[m] if side == 0 else j[m]
            load[body] += math.hypot(fx[m], fy[m])
            t = sign * (radius[body] - 0.5 * overlap[m])
            b0 = t * nx[m]  # centre -> contact
            b1 = t * ny[m]
            f0 = -sign * fx[m]  # force on this body: +f on i, -f on j
            f1 = -sign * fy[m]
            sig[body, 0] += -b0 * f0
            sig[body, 1] += -b1 * f1
            sig[body, 2] += -0.5 * (b0 * f1 + b1 * f0)
    for body in range(nb_):
        area = np.pi * (radius[body] * radius[body])
        for c in range(3):
            sig[body, c] /= area
    return load, sig


@nb.njit(cache=True)
def region_forces(b, start, rstart, rev, fpair, feature_region, n_regions):
    """Contact force on shaped body b summed by the region of each contact's feature."""
    out = np.zeros((n_regions, 2))
    for p in range(start[b], start[b + 1]):
        if fpair[p, 7] != 0.0:
            r = feature_region[int(fpair[p, 7]) - 1]
            out[r, 0] += fpair[p, 0]
            out[r, 1] += fpair[p, 1]
    for q in range(rstart[b], rstart[b + 1]):
        p = rev[q]
        if fpair[p, 7] != 0.0:
            r = feature_region[int(fpair[p, 7]) - 1]
            out[r, 0] -= fpair[p, 0]
            out[r, 1] -= fpair[p, 1]
    return out


@nb.njit(parallel=True, cache=True)
def sum_kick_drift(vel, omega, pos, theta, radius, mass, inv_mass, inv_inertia, kind, start,
                   rstart, loads, ridx, force, torque, gravity, drag, dt, width, fix_x,
                   fix_rot, pos_at_build, is_big, thr2, thr2_big, shape_of, theta_at_build,
                   terms, want_terms, rec, stash):
    """`sum_kick` of one step and `kick_drift` of the next in one pass over the bodies (one
    parallel region and one sweep of the arrays instead of two), the same operations in the
    same order. With ``want_terms``, each body's kinetic (translation, rotation) and
    potential energy between the two halves go to ``terms`` (for `energy_sums`); body
    ``rec`` (>= 0) leaves its position, velocity, omega and theta there in ``stash``."""
    n = vel.shape[0]
    half_dt = 0.5 * dt
    moved = 0
    # unsigned, as the loop's index (a signed one would make each test a float comparison);
    # n when no body is recorded: no index matches
    rec_u = np.uint64(rec) if rec >= 0 else np.uint64(n)
    for i in nb.prange(n):
        u = np.uint64(i)  # an unsigned index: no negative-index wraparound (`pair_forces`)
        if not _sum_kick_body(u, vel, omega, radius, inv_mass, inv_inertia, kind, start,
                              rstart, loads, ridx, force, torque, gravity, drag, half_dt,
                              fix_x, fix_rot):
            continue
        if want_terms:
            _energy_terms(u, pos, vel, omega, mass, inv_inertia, gravity, terms)
        if u == rec_u:
            _stash_body(u, pos, vel, omega, theta, stash)
        # the next step's half kick and drift
        moved += _kick_drift_body(u, pos, vel, omega, theta, inv_mass, inv_inertia, force,
                                  torque, gravity, drag, dt, width, pos_at_build, is_big, thr2,
                                  thr2_big, shape_of, radius, theta_at_build, fix_x, fix_rot)
    return moved


@nb.njit(inline="always", cache=True)
def _sum4(a, lo, hi):
    """a[lo:hi] summed in four interleaved lanes, then (l0 + l1) + (l2 + l3): four
    independent chains of additions instead of one."""
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    p = lo
    while p + 4 <= hi:
        s0 += a[p]
        s1 += a[p + 1]
        s2 += a[p + 2]
        s3 += a[p + 3]
        p += 4
    if p < hi:
        s0 += a[p]
    if p + 1 < hi:
        s1 += a[p + 1]
    if p + 2 < hi:
        s2 += a[p + 2]
    return (s0 + s1) + (s2 + s3)


@nb.njit(parallel=True, cache=True)
def energy_sums(terms, epair, start):
    """The energies from the per-body terms (`_energy_terms`; a wall particle's are 0:
    the callers allocate ``terms`` zeroed and skip the walls) and the pair energies, summed
    in blocks of `ENERGY_BLOCK` bodies (see there), a pair's with its first member (row
    ``start``). Within a block the sums run in four interleaved lanes (bodies and slots by
    their position mod 4): one chain of additions would wait on each addition's latency, and
    the energies took a tenth of a step. A pair slot that does not touch adds an exact 0,
    but it moves the slots after it to other lanes: another list of the same contacts (a
    different skin, more grains searched apart) can change the last bit of the elastic
    energy, never the trajectory."""
    n = terms.shape[1]
    nblock = (n + ENERGY_BLOCK - 1) // ENERGY_BLOCK
    part = np.zeros((nblock, 3))
    for b in nb.prange(nblock):
        lo = b * ENERGY_BLOCK
        hi = min((b + 1) * ENERGY_BLOCK, n)
        part[b, 0] = _sum4(terms[0], lo, hi)
        part[b, 1] = _sum4(terms[1], lo, hi)
        part[b, 2] = _sum4(epair, start[lo], start[hi])  # the block's bodies' own slots
    ek = 0.0
    ep = 0.0
    ee = 0.0
    for b in range(nblock):
        ek += part[b, 0]
        ep += part[b, 1]
        ee += part[b, 2]
    return ek, ep, ee


#: columns of the per-step row of the recorded body written by `advance`
(ROW_STEP, ROW_T, ROW_X, ROW_Y, ROW_VX, ROW_VY, ROW_OMEGA, ROW_THETA, ROW_FX, ROW_FY,
 ROW_TORQUE, ROW_EKIN, ROW_EPOT, ROW_EEL) = range(14)
ROW_COLUMNS = 14  # then fx, fy of each surface region of a shaped body


@nb.njit(cache=True)
def advance(nmax, pending, rebuild_every, steps0, t_start, dt, gravity, drag, width,
            pos, vel, omega, theta, radius, mass, inv_mass, inv_inertia, kind, force, torque,
            fix_x, fix_rot, is_big, thr2, thr2_big, shape_of, vstart, verts, normals, rounding,
            start, pi, pj, prow, spring, fpair, epair, rstart, rev, ridx, loads,
            pos_at_build, theta_at_build, rows, tag, rec, rec_every, feature_region, n_regions,
            out, energy_last, shaped_slots, m_eff, order):
    """Up to ``nmax`` velocity-Verlet steps in one call (no return to Python per step).

    Returns (steps completed, rebuild): with rebuild True, one more step has drifted and
    needs a new contact list before its forces; call again with ``pending`` True. With ``rec``
    >= 0, row k of ``out`` gets body rec's state and forces after step steps0 + k + 1
    (`ROW_*` columns), and on its recorded steps (multiples of ``rec_every``) the energies
    and region forces; the elastic energies ``epair`` are computed on those steps and, with
    ``energy_last``, on the last one; the pair forces ``fpair`` on the last one. The passes
    are the ones a step of `Simulation` makes one by one, in the same order, so the result
    is the same to the bit."""
    half_dt = 0.5 * dt
    n = pos.shape[0]
    terms = np.zeros((2, n))
    stash = np.zeros(6)
    done = 0
    drifted = -1  # moved-body count of a step already drifted by `sum_kick_drift`
    while done < nmax:
        if pending:
            pending = False
        else:
            if drifted >= 0:
                moved = drifted
            else:
                moved = kick_drift(pos, vel, omega, theta, inv_mass, inv_inertia, kind, force,
                                   torque, gravity, drag, dt, width, pos_at_build, is_big, thr2,
                                   thr2_big, shape_of, radius, theta_at_build, fix_x, fix_rot)
            drifted = -1
            if moved > 0 or (rebuild_every > 0 and (steps0 + done + 1) % rebuild_every == 0):
                return done, True
        done += 1
        step = steps0 + done
        recorded = rec >= 0 and rec_every > 0 and step % rec_every == 0
        want_e = recorded or (energy_last and done == nmax)
        pair_forces(pos, vel, omega, radius, pi, pj, prow, spring, fpair, epair,
                    rows, width, dt, want_e, theta, shape_of, vstart, verts, normals, rounding,
                    loads, tag, done == nmax, shaped_slots, m_eff, order)
        if done < nmax:  # a next step in this call: its kick and drift in the same pass
            drifted = sum_kick_drift(vel, omega, pos, theta, radius, mass, inv_mass,
                                     inv_inertia, kind, start, rstart, loads, ridx, force,
                                     torque, gravity, drag, dt, width, fix_x, fix_rot, pos_at_build,
                                     is_big, thr2, thr2_big, shape_of, theta_at_build, terms,
                                     recorded, rec, stash)
        else:
            sum_kick(vel, omega, radius, inv_mass, inv_inertia, kind, start, rstart, loads,
                     ridx, force, torque, gravity, drag, half_dt, fix_x, fix_rot)
            if rec >= 0:
                _stash_body(rec, pos, vel, omega, theta, stash)
        if rec >= 0:
            k = done - 1
            out[k, ROW_STEP] = step
            out[k, ROW_T] = t_start + step * dt
            out[k, ROW_X] = stash[0]
            out[k, ROW_Y] = stash[1]
            out[k, ROW_VX] = stash[2]
            out[k, ROW_VY] = stash[3]
            out[k, ROW_OMEGA] = stash[4]
            out[k, ROW_THETA] = stash[5]
            out[k, ROW_FX] = force[rec, 0]
            out[k, ROW_FY] = force[rec, 1]
            out[k, ROW_TORQUE] = torque[rec]
            if recorded:
                if drifted >= 0:
                    ek, ep, ee = energy_sums(terms, epair, start)
                else:
                    ek, ep, ee = energies(pos, vel, omega, mass, inv_inertia, kind, gravity,
                                          epair, start)
                out[k, ROW_EKIN] = ek
                out[k, ROW_EPOT] = ep
                out[k, ROW_EEL] = ee
                if n_regions > 0:
                    reg = region_forces(rec, start, rstart, rev, fpair, feature_region,
                                        n_regions)
                    for r in range(n_regions):
                        out[k, ROW_COLUMNS + 2 * r] = reg[r, 0]
                        out[k, ROW_COLUMNS + 2 * r + 1] = reg[r, 1]
    return done, False
