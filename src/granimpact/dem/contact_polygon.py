"""Contact geometry of a grain (disk) with a spheropolygon intruder: small numba functions.

Every function is ``@njit(inline="always")`` and takes scalars plus the body-frame arrays of
one intruder (`Spheropolygon.vertices`, `.normals`), so a CPU pair kernel inlines them and a
GPU backend can reuse them unchanged. DEM units throughout (d, m, tau_c); angles in rad,
counter-clockwise, y up. Feature ids: ``f < n`` is edge f (v_f -> v_{f+1}), ``f >= n`` is the
rounded vertex ``f - n`` (n core vertices); `Spheropolygon.feature_region[f]` gives its region.

Conventions (match the disk-disk law): the unit normal n points from the intruder to the grain
(from the closest core point to the grain centre), the overlap is x = r_g + r - dist with dist
the signed distance of the grain centre from the core polygon, the tangent is t = (-n_y, n_x)
and ``ft`` is the tangential force component on the grain along t. The contact point is
``c = q + (r - c_shift x) n`` with q the closest core point: c_shift = 0 puts it on the
intruder's surface, 0.5 in the middle of the overlap (the LAMMPS-style choice for disks).
Both bodies must use the same c, which makes linear and angular momentum balance exactly.

How a pair kernel uses these (the integration plan):

1. Neighbour build: for each grain and polygon intruder, ``polygon_within(dx, dy, ...)`` with
   ``cut = r_g + r + skin`` (bounding-circle test first, then the edge half-planes, then the
   exact distance) decides whether the pair gets a slot. The pair slot is keyed by partner id as
   today, so its tangential spring survives rebuilds.
2. Force pass, for a slot (grain g, intruder I): dx = min_image(x_g - X_I), dy = y_g - Y_I;
   ``polygon_contact(dx, dy, r_g, cos(phi_I), sin(phi_I), verts, normals, r, c_shift)`` gives
   (x, dist, n, lever l = c - X_I, grain arm a = c - x_g, feature). If x <= 0 the slot is idle
   (spring reset as for disks). Otherwise ``contact_velocity`` gives the relative contact-point
   velocity v_g + w_g z x a - (v_I + w_I z x l), its normal part v_n and tangential vector, and
   the disk-disk law (normal spring-dashpot, Cundall-Strack spring projected on the current
   tangent, Coulomb cap) runs unchanged on (x, n, v_n, v_t) with the pair's m_eff.
3. One tangential spring per slot: while the grain slides from an edge over a rounded vertex to
   the next edge the slot is the same and n turns continuously around the vertex (the closest
   core point stays on the vertex while n sweeps the sector), so the projected spring carries
   over with no jump. Only a grain centre that crosses *into* the core (overlap > r_g + r, far
   beyond the 0.5 d health limit) can see n switch between edges.
4. ``pair_loads(n, fn, ft, l, a)`` returns the force on the grain, the opposite force on the
   intruder, the grain's torque a x F and the intruder's torque about its COM l x (-F), which
   includes the moment of the normal force (non-zero unless n passes through the COM).
   ``feature`` indexes the region table for the force-by-region record.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .periodic import min_image


@nb.njit(inline="always", cache=True)
def _max_edge_height(bx, by, verts, normals):
    """Largest signed distance of (bx, by) from the edge lines, and that edge."""
    hmax = -1e300
    kmax = 0
    for k in range(verts.shape[0]):
        h = (bx - verts[k, 0]) * normals[k, 0] + (by - verts[k, 1]) * normals[k, 1]
        if h > hmax:
            hmax = h
            kmax = k
    return hmax, kmax


@nb.njit(inline="always", cache=True)
def _clamp_on_edge(bx, by, verts, normals, k):
    """Closest point of edge k (as a segment) to (bx, by): distance, point, normal, feature."""
    n = verts.shape[0]
    k1 = k + 1 if k + 1 < n else 0
    x0 = verts[k, 0]
    y0 = verts[k, 1]
    ex = verts[k1, 0] - x0
    ey = verts[k1, 1] - y0
    t = ((bx - x0) * ex + (by - y0) * ey) / (ex * ex + ey * ey)
    if t <= 0.0:
        px = x0
        py = y0
        f = n + k
    elif t >= 1.0:
        px = verts[k1, 0]
        py = verts[k1, 1]
        f = n + k1
    else:
        px = x0 + t * ex
        py = y0 + t * ey
        f = k
    dx = bx - px
    dy = by - py
    d = math.sqrt(dx * dx + dy * dy)
    if d > 0.0:
        return d, px, py, dx / d, dy / d, f
    return 0.0, px, py, normals[k, 0], normals[k, 1], f


@nb.njit(inline="always", cache=True)
def core_closest(bx, by, verts, normals):
    """Closest point of a convex core polygon to the body-frame point (bx, by).

    Returns (dist, qx, qy, nx, ny, feature): signed distance (negative inside the core),
    closest core point q, outward unit normal (from q toward the point; inside the core, or on
    its boundary, the normal of the nearest edge) and the feature id, all in the body frame.

    One pass over the edges: outside a convex polygon the closest point lies on the edge of
    largest edge-line distance h_k, or on one of its two end vertices (the vertex's normal cone
    is bounded by the normals of its two edges, and every other edge has a smaller h), so the
    clamped projection on that single edge is exact. Needs a core without collinear vertices
    (the constructors remove them).
    """
    n = verts.shape[0]
    if n == 1:  # a disk: the core is one point
        dx = bx - verts[0, 0]
        dy = by - verts[0, 1]
        d = math.sqrt(dx * dx + dy * dy)
        if d > 0.0:
            return d, verts[0, 0], verts[0, 1], dx / d, dy / d, 1
        return 0.0, verts[0, 0], verts[0, 1], 1.0, 0.0, 1
    hmax, kmax = _max_edge_height(bx, by, verts, normals)
    if hmax <= 0.0 and n >= 3:  # inside (or on) the core: the nearest edge line
        return (hmax, bx - hmax * normals[kmax, 0], by - hmax * normals[kmax, 1],
                normals[kmax, 0], normals[kmax, 1], kmax)
    return _clamp_on_edge(bx, by, verts, normals, kmax)


@nb.njit(inline="always", cache=True)
def polygon_contact(dx, dy, rg, cphi, sphi, verts, normals, rounding, c_shift):
    """Contact of a grain (radius rg) whose centre is at (dx, dy) from the intruder's COM
    (world frame, minimum image already taken) with the intruder at orientation
    (cos phi, sin phi).

    Returns (overlap, dist, nx, ny, lx, ly, ax, ay, feature): overlap x = rg + rounding - dist
    (> 0 in contact), signed distance to the core, world unit normal (intruder -> grain), lever
    arm l = c - X_I, grain arm a = c - x_g, and the feature id. See the module docstring.
    """
    bx = cphi * dx + sphi * dy
    by = -sphi * dx + cphi * dy
    dist, qx, qy, nbx, nby, feat = core_closest(bx, by, verts, normals)
    nx = cphi * nbx - sphi * nby
    ny = sphi * nbx + cphi * nby
    overlap = rg + rounding - dist
    reach = rounding - c_shift * overlap
    lx = cphi * qx - sphi * qy + reach * nx
    ly = sphi * qx + cphi * qy + reach * ny
    return overlap, dist, nx, ny, lx, ly, lx - dx, ly - dy, feat


@nb.njit(inline="always", cache=True)
def polygon_contact_world(gx, gy, rg, X, Y, phi, verts, normals, rounding, width, c_shift):
    """`polygon_contact` from world positions: grain centre (gx, gy), intruder COM (X, Y) and
    orientation phi; x is periodic with period ``width`` (minimum image)."""
    return polygon_contact(min_image(gx - X, width), gy - Y, rg, math.cos(phi), math.sin(phi),
                           verts, normals, rounding, c_shift)


@nb.njit(inline="always", cache=True)
def polygon_within(dx, dy, cphi, sphi, verts, normals, core_radius, cut):
    """Whether a point at (dx, dy) from the COM (world, minimum image) is closer than ``cut``
    to the core polygon (for a neighbour build: cut = r_g + rounding + skin).

    Bounding circle first (rejects most grains of a bed at one multiply-add each), then the
    edge half-planes (no square root), then the exact distance near the corners."""
    rc = core_radius + cut
    if dx * dx + dy * dy >= rc * rc:
        return False
    bx = cphi * dx + sphi * dy
    by = -sphi * dx + cphi * dy
    hmax, kmax = _max_edge_height(bx, by, verts, normals)
    if hmax >= cut:
        return False
    if hmax <= 0.0 and verts.shape[0] >= 3:
        return True
    if verts.shape[0] == 1:
        return core_closest(bx, by, verts, normals)[0] < cut
    return _clamp_on_edge(bx, by, verts, normals, kmax)[0] < cut


@nb.njit(inline="always", cache=True)
def contact_velocity(vgx, vgy, wg, ax, ay, vix, viy, wi, lx, ly, nx, ny):
    """Relative velocity of the grain's contact point against the intruder's:
    v_g + w_g z x a - (v_I + w_I z x l), with z x r = (-r_y, r_x).

    Returns (vx, vy, vn, vt): the vector, its component along n and along t = (-n_y, n_x)."""
    vx = vgx - wg * ay - (vix - wi * ly)
    vy = vgy + wg * ax - (viy + wi * lx)
    return vx, vy, vx * nx + vy * ny, -vx * ny + vy * nx


@nb.njit(inline="always", cache=True)
def pair_loads(nx, ny, fn, ft, lx, ly, ax, ay):
    """Force/torque bookkeeping of one grain-intruder contact from the normal force fn (along
    n, on the grain) and tangential force ft (along t = (-n_y, n_x), on the grain).

    Returns (fgx, fgy, fix, fiy, tau_g, tau_i): force on the grain, force on the intruder
    (opposite), torque on the grain about its centre a x F_g, and torque on the intruder about
    its COM l x F_I (normal and tangential parts both)."""
    fgx = fn * nx - ft * ny
    fgy = fn * ny + ft * nx
    return fgx, fgy, -fgx, -fgy, ax * fgy - ay * fgx, -(lx * fgy - ly * fgx)


@nb.njit(cache=True)
def core_distances(dx, dy, phi, verts, normals):
    """Signed distances (d) of the points (dx[k], dy[k]) (world offsets from the COM) from the
    core polygon of a body at orientation phi: the vector form of `core_closest` (set-up and
    analysis, not the force pass)."""
    c = math.cos(phi)
    s = math.sin(phi)
    out = np.empty(dx.shape[0])
    for k in range(dx.shape[0]):
        out[k] = core_closest(c * dx[k] + s * dy[k], -s * dx[k] + c * dy[k], verts, normals)[0]
    return out
