"""Spheropolygon intruders: mass properties, contact geometry and two-body collisions.

References are independent of the code under test: textbook closed forms, the shape module
(`models/collisional/shapes.py`, its own Green's-theorem quadrature), a shoelace quadrature of a densely
sampled rounded outline, brute-force distances to a densely sampled boundary, and the analytic
linear spring-dashpot collision.
"""

import math

import numba as nb
import numpy as np
import pytest

from granimpact.dem.contact_polygon import (
    contact_velocity,
    core_closest,
    pair_loads,
    polygon_contact,
    polygon_contact_world,
    polygon_within,
)
from granimpact.dem.spheropolygon import (
    GRAIN_AREAL_DENSITY,
    Spheropolygon,
    model_theta_to_phi,
    model_to_dem,
    rotation,
)
from granimpact.errors import InputError
from granimpact.models.collisional import shapes as ms


def shoelace(v):
    """Area, centroid and polar second moment about the centroid of a CCW polygon."""
    x, y = v[:, 0], v[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cr = x * y1 - x1 * y
    a = cr.sum() / 2
    c = np.array([((x + x1) * cr).sum(), ((y + y1) * cr).sum()]) / (6 * a)
    j = (cr * (x * x + x * x1 + x1 * x1 + y * y + y * y1 + y1 * y1)).sum() / 12
    return a, c, j - a * (c @ c)


def dense_outline(body, per_arc=4000):
    """The rounded outline as a polygon with ``per_arc`` points on each vertex arc, built here
    from the core vertices (not with Spheropolygon.outline)."""
    v, r, n = body.vertices, body.rounding, body.n
    pts = []
    for k in range(n):
        if n == 1:
            a0, da = 0.0, 2 * math.pi
        else:
            e0 = v[k] - v[k - 1]
            e1 = v[(k + 1) % n] - v[k]
            a0 = math.atan2(-e0[0], e0[1])  # outward normal of the edge before: (e_y, -e_x)
            a1 = math.atan2(-e1[0], e1[1])
            da = (a1 - a0) % (2 * math.pi)
        t = a0 + da * np.linspace(0, 1, per_arc)
        pts.append(v[k] + r * np.stack([np.cos(t), np.sin(t)], axis=1))
    return np.concatenate(pts)


# ------------------------------------------------------------------------------------------
# Mass properties
# ------------------------------------------------------------------------------------------
def test_rectangle_closed_form():
    w, h = 6.0, 2.5
    b = Spheropolygon.rectangle(w, h, 0.0, mass=3.0)
    assert b.area == pytest.approx(w * h, rel=1e-14)
    assert b.inertia == pytest.approx(3.0 * (w * w + h * h) / 12, rel=1e-13)
    assert np.allclose(b.origin, 0.0, atol=1e-14)
    # rounded corners: each corner loses r^2 (1 - pi/4)
    r = 0.7
    br = Spheropolygon.rectangle(w, h, r)
    assert br.area == pytest.approx(w * h - (4 - math.pi) * r * r, rel=1e-13)
    assert br.bounding_radius == pytest.approx(math.hypot(w / 2 - r, h / 2 - r) + r, rel=1e-13)


def test_triangle_closed_form():
    s, W = 1.5, 8.0
    H = s * W / 2
    b = Spheropolygon.triangle(s, W, tail=0.0, tip_radius=0.0, mass=2.0)
    sides = [W, math.hypot(W / 2, H), math.hypot(W / 2, H)]
    assert b.area == pytest.approx(W * H / 2, rel=1e-14)
    # COM one third of the height below the base (nose down, y up)
    assert b.origin == pytest.approx([0.0, -H / 3], abs=1e-13)
    assert b.inertia == pytest.approx(2.0 * sum(a * a for a in sides) / 36, rel=1e-13)
    # the nose points down: the lowest vertex is the tip, on the axis
    k = np.argmin(b.vertices[:, 1])
    assert b.vertices[k, 0] == pytest.approx(0.0, abs=1e-13)
    assert b.region(b.n + k) == "tip"


def test_disk_limits():
    R = 1.7
    d = Spheropolygon.regular(1, 0.0, R, mass=5.0)
    assert d.area == pytest.approx(math.pi * R * R, rel=1e-14)
    assert d.inertia == pytest.approx(5.0 * R * R / 2, rel=1e-14)
    assert d.bounding_radius == pytest.approx(R)


@pytest.mark.parametrize("n", [3, 5, 8, 64])
def test_regular_ngon_closed_form(n):
    R = 3.0
    b = Spheropolygon.regular(n, R, 0.0, mass=1.0)
    assert b.area == pytest.approx(n * R * R * math.sin(2 * math.pi / n) / 2, rel=1e-13)
    assert b.inertia == pytest.approx(R * R / 6 * (1 + 2 * math.cos(math.pi / n) ** 2), rel=1e-12)


def test_64gon_of_disk_area_matches_disk():
    """64-gon with a small rounding, sized to the area of a D = 10 disk: mass and inertia
    within 0.1 % of the disk's (the regular n-gon of equal area differs by ~1e-6)."""
    a, r, n = 5.0, 0.05, 64
    # solve q^2 A1 + q P1 r + pi r^2 = pi a^2 for the core circumradius q
    A1 = n * math.sin(2 * math.pi / n) / 2
    P1 = 2 * n * math.sin(math.pi / n)
    q = (-P1 * r + math.sqrt((P1 * r) ** 2 + 4 * A1 * math.pi * (a * a - r * r))) / (2 * A1)
    b = Spheropolygon.regular(n, q, r)
    disk_mass = GRAIN_AREAL_DENSITY * math.pi * a * a  # = 100 grain masses for D = 10 d
    assert disk_mass == pytest.approx(100.0)
    assert b.mass == pytest.approx(disk_mass, rel=1e-12)
    assert abs(b.inertia / (disk_mass * a * a / 2) - 1) < 1e-3


@pytest.mark.parametrize("seed", range(6))
def test_random_spheropolygon_against_dense_quadrature(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 9))
    if n >= 3:
        ang = np.sort(rng.uniform(0, 2 * math.pi, n))
        core = np.stack([np.cos(ang), np.sin(ang)], 1) * rng.uniform(1, 4, (1, 1))
        core = core * [1.0, rng.uniform(0.3, 1.0)] + rng.uniform(-2, 2, 2)
    else:
        core = rng.uniform(-2, 2, (n, 2))
    r = float(rng.uniform(0.2, 1.5))
    b = Spheropolygon.from_core(core, r, areal_density=1.0)
    a, c, j = shoelace(dense_outline(b) + b.origin)
    # the inscribed arcs (4000 points per arc) miss ~ r^2 alpha^3 / (12 m^2) of area: < 1e-7
    assert b.area == pytest.approx(a, rel=1e-6)
    assert b.origin == pytest.approx(c, abs=1e-6)
    assert b.inertia == pytest.approx(j, rel=1e-6)


def test_convex_polygon_matches_shape_module():
    verts_m = np.array([[-0.02, 0.0], [0.015, -0.005], [0.03, 0.01], [0.0, 0.03]])
    sh = ms.ConvexPolygon(verts_m)
    Ls = 0.004
    b = Spheropolygon.from_shape(sh, Ls)
    assert b.area == pytest.approx(sh.area / Ls**2, rel=1e-12)
    assert b.origin == pytest.approx(np.array(model_to_dem(*sh.com, Ls)), abs=1e-12)
    assert b.inertia / b.mass == pytest.approx(sh.inertia / sh.mass / Ls**2, rel=1e-12)


def test_triangle_matches_shape_module():
    Ls = 0.004
    sharp = ms.Triangle(1.0, 0.0965, area=0.0107, tip_radius=0.0)
    b = Spheropolygon.from_shape(sharp, Ls)
    assert b.area == pytest.approx(sharp.area / Ls**2, rel=1e-12)
    assert b.origin[1] == pytest.approx(-sharp.com[1] / Ls, rel=1e-12)
    assert b.inertia / b.mass == pytest.approx(sharp.inertia / sharp.mass / Ls**2, rel=1e-12)
    # rounded: the tip is rounded exactly as in the model; the spheropolygon also rounds the
    # four other corners, each losing r^2 (cot(beta/2) - (pi - beta)/2) of area
    rt = ms.Triangle(1.0, 0.0965, area=0.0107)
    br = Spheropolygon.from_shape(rt, Ls)
    r = rt.tip_radius / Ls
    beta_base = math.pi / 2 + math.atan(rt.slope)  # side meets the vertical tail wall
    cut = lambda beta: r * r * (1 / math.tan(beta / 2) - (math.pi - beta) / 2)  # noqa: E731
    expect = rt.area / Ls**2 - 2 * cut(beta_base) - 2 * cut(math.pi / 2)
    assert br.area == pytest.approx(expect, rel=1e-12)
    assert br.rounding == pytest.approx(r)


def test_curved_shapes_against_shape_module():
    Ls = 0.004
    half_disk = ms.Profile(lambda x: 0.02 * np.sqrt(np.clip(1 - (x / 0.02) ** 2, 0, None)), 0.04,
                           tail=0.01)
    for sh, n in [(ms.Circle(0.04), 64), (ms.Ogive(2.0, 0.04, 0.02), 128), (half_disk, 64)]:
        b = Spheropolygon.from_shape(sh, Ls, n_vertices=n, rounding=0.05)
        assert b.area == pytest.approx(sh.area / Ls**2, rel=1e-12)  # fit = "area"
        # polygonisation with n vertices: COM and radius of gyration off by O(1/n^2)
        assert np.hypot(*b.origin) < 1e-3 * math.sqrt(b.area)
        assert b.inertia / b.mass == pytest.approx(sh.inertia / sh.mass / Ls**2, rel=1e-3)
    ins = Spheropolygon.from_shape(ms.Circle(0.04), Ls, n_vertices=32, fit="inscribed")
    assert ins.bounding_radius <= 5.0 + 1e-12
    assert ins.region_names == ("surface",)
    og = Spheropolygon.from_shape(ms.Ogive(1.0, 0.04, 0.02), Ls, n_vertices=32)
    low = np.argmin(og.vertices[:, 1])
    assert og.region(og.n + low) == "nose" and og.region_names == ("nose", "tail")


def test_bad_input():
    wavy = ms.Profile(lambda x: 0.01 * np.cos(x / 0.004), 0.04, tail=0.03)
    with pytest.raises(InputError, match="not convex"):
        Spheropolygon.from_shape(wavy, 0.004)
    with pytest.raises(InputError, match="length_scale"):
        Spheropolygon.from_shape(ms.Circle(0.04), 0.0)
    with pytest.raises(InputError, match="convex"):
        Spheropolygon.polygon([(0, 0), (2, 0), (1, 0.2), (1, 2)])
    with pytest.raises(InputError, match="rounding"):
        Spheropolygon.rectangle(1.0, 1.0, 0.6)
    with pytest.raises(InputError, match="slope"):
        Spheropolygon.triangle(-1, 2.0, 1.0)
    with pytest.raises(InputError, match="rounding"):
        Spheropolygon.regular(2, 1.0, 0.0)


# ------------------------------------------------------------------------------------------
# Frame conversion
# ------------------------------------------------------------------------------------------
def test_model_rotation_maps_to_ccw_phi():
    Ls = 0.004
    sh = ms.Triangle(2.0, 0.04, tail=0.01, tip_radius=0.0)
    b = Spheropolygon.from_shape(sh, Ls)
    # the nose (largest model z) is the lowest DEM point
    x_m, z_m = np.array([p.p0 for p in sh.pieces]).T
    tip = np.argmax(z_m)
    assert b.lowest_point() == pytest.approx(-z_m[tip] / Ls, rel=1e-12)
    theta = 0.3
    xr, zr = ms.rotate(x_m, z_m, theta)
    dem = np.stack(model_to_dem(xr, zr, Ls), 1)
    phi = model_theta_to_phi(theta)
    rot = b.vertices @ rotation(phi).T
    assert any(np.allclose(np.roll(rot, k, axis=0), dem, atol=1e-12) for k in range(b.n))
    # a positive tilt swings the tip toward +x in both frames
    assert dem[np.argmin(dem[:, 1]), 0] > 0 and xr[tip] > 0


# ------------------------------------------------------------------------------------------
# Contact geometry
# ------------------------------------------------------------------------------------------
def brute_distance(core, pts, per_edge=2000):
    """Signed distance to the core polygon boundary by dense sampling, and the nearest
    sample; negative inside (winding test by edge half-planes of a convex polygon)."""
    n = len(core)
    if n == 1:
        samples = core
    else:
        t = np.linspace(0, 1, per_edge, endpoint=False)[:, None]
        samples = np.concatenate([core[k] + t * (core[(k + 1) % n] - core[k]) for k in range(n)])
    d2 = ((pts[:, None, :] - samples[None]) ** 2).sum(-1)
    k = d2.argmin(1)
    d = np.sqrt(d2[np.arange(len(pts)), k])
    if n >= 3:
        e = np.roll(core, -1, 0) - core
        cross = e[None, :, 0] * (pts[:, None, 1] - core[None, :, 1]) - \
            e[None, :, 1] * (pts[:, None, 0] - core[None, :, 0])
        d = np.where(np.all(cross > 0, axis=1), -d, d)
    return d, samples[k]


@pytest.mark.parametrize("seed", range(4))
def test_closest_point_against_brute_force(seed):
    rng = np.random.default_rng(100 + seed)
    bodies = [Spheropolygon.triangle(float(rng.uniform(0.3, 3)), 6.0, 2.0, 0.4),
              Spheropolygon.regular(int(rng.integers(3, 9)), 3.0, 0.3, angle=rng.uniform(0, 6)),
              Spheropolygon.regular(2, 2.0, 0.5), Spheropolygon.regular(1, 0.0, 1.0),
              Spheropolygon.from_core(np.stack([np.cos(a := np.sort(rng.uniform(0, 6.28, 7))),
                                                0.5 * np.sin(a)], 1) * 4, 0.2)]
    for b in bodies:
        pts = rng.uniform(-7, 7, (200, 2))
        d_ref, q_ref = brute_distance(b.vertices, pts)
        got = np.array([core_closest(p[0], p[1], b.vertices, b.normals)[:5] for p in pts])
        # samples at most 9.5 d / 2000 apart: the sampled distance is off by at most half a
        # spacing (2.4e-3), and so is the nearest sample from the true closest point
        h = 2.5e-3
        assert np.all(np.abs(got[:, 0] - d_ref) < h), b.name
        out = d_ref > 0.05
        assert np.all(np.hypot(*(got[out, 1:3] - q_ref[out]).T) < 0.05), b.name
        nrm = (pts[out] - got[out, 1:3]) / got[out, 0][:, None]
        assert np.allclose(got[out, 3:5], nrm, atol=1e-12)


def test_collinear_vertices_are_merged():
    """A vertex in the middle of an edge is dropped, so the one-edge closest-point search
    cannot stop at it: points above the merged edge get their true distance."""
    b = Spheropolygon.polygon([(0, 0), (1, 0), (3, 0), (3, 2), (0, 2)], 0.0)
    assert b.n == 4
    for px in np.linspace(0.05, 2.95, 30):
        d = core_closest(px - b.origin[0], -0.7 - b.origin[1], b.vertices, b.normals)[0]
        assert d == pytest.approx(0.7, abs=1e-13)


def test_contact_point_on_surface_and_rotation():
    b = Spheropolygon.triangle(1.0, 6.0, 2.0, 0.5)
    rng = np.random.default_rng(7)
    phi = 0.8
    R = rotation(phi)
    for _ in range(50):
        p = rng.uniform(-6, 6, 2)
        x, dist, nx, ny, lx, ly, ax, ay, f = polygon_contact(
            p[0], p[1], 0.5, math.cos(phi), math.sin(phi), b.vertices, b.normals, b.rounding, 0.0)
        # same answer as the body-frame query rotated back
        d0, qx, qy, nbx, nby, f0 = core_closest(*(R.T @ p), b.vertices, b.normals)
        assert (dist, f) == (pytest.approx(d0, abs=1e-12), f0)
        assert np.allclose([nx, ny], R @ [nbx, nby], atol=1e-12)
        assert x == pytest.approx(0.5 + b.rounding - dist)
        # c_shift = 0: the contact point is on the rounded surface, r from the core
        cb = R.T @ np.array([lx, ly])
        assert core_closest(cb[0], cb[1], b.vertices, b.normals)[0] == pytest.approx(b.rounding)
        assert np.allclose([lx - ax, ly - ay], p, atol=1e-12)


def test_within_matches_distance():
    b = Spheropolygon.triangle(3.0, 4.0, 1.0, 0.3)  # slender: 6 d nose on a 4 d base
    rng = np.random.default_rng(3)
    c, s = math.cos(0.4), math.sin(0.4)
    cut = 0.5 + b.rounding + 0.3
    for p in rng.uniform(-9, 9, (2000, 2)):
        bx, by = c * p[0] + s * p[1], -s * p[0] + c * p[1]
        d = core_closest(bx, by, b.vertices, b.normals)[0]
        inside = polygon_within(p[0], p[1], c, s, b.vertices, b.normals, b.core_radius, cut)
        assert inside == (d < cut)


def _offset_path(b, D, m=4000):
    """Points at distance D from the core going once around it: along each edge, then around
    each vertex on a circle of radius D (built here from the geometry)."""
    v, n = b.vertices, b.n
    pts = []
    for k in range(n):
        k1 = (k + 1) % n
        e = v[k1] - v[k]
        nk = np.array([e[1], -e[0]]) / np.hypot(*e)
        t = ((np.arange(m) + 0.5) / m)[:, None]  # half-step offset: no sample on a seam
        pts.append(v[k] + t * e + D * nk)
        e2 = v[(k1 + 1) % n] - v[k1]
        a0, a1 = math.atan2(nk[1], nk[0]), math.atan2(-e2[0], e2[1])
        a = a0 + ((a1 - a0) % (2 * math.pi)) * (np.arange(m) + 0.5) / m
        pts.append(v[k1] + D * np.stack([np.cos(a), np.sin(a)], 1))
    return np.concatenate(pts)


def test_continuity_edge_vertex_edge():
    """Sliding round the body at a fixed gap: the distance stays D, the normal turns smoothly
    (its change per step bounded by the step / D, the curvature of the path), and the feature
    runs edge k -> vertex k+1 -> edge k+1."""
    b = Spheropolygon.triangle(1.0, 6.0, 2.0, 0.4)
    D = 0.5 + b.rounding - 0.05  # 0.05 d overlap
    path = _offset_path(b, D)
    res = np.array([core_closest(p[0], p[1], b.vertices, b.normals) for p in path])
    assert np.allclose(res[:, 0], D, atol=1e-12)
    step = np.hypot(*np.diff(path, axis=0).T)
    dn = np.hypot(*np.diff(res[:, 3:5], axis=0).T)
    # q is a 1-Lipschitz projection, so |dn| = |dp - dq| / D <= 2 |dp| / D; a jump is O(1)
    assert np.all(dn <= 2 * step / D)
    feats = res[:, 5].astype(int)
    changes = feats[np.flatnonzero(np.diff(feats)) + 1]
    n = b.n
    expect = [n + 1, 1, n + 2, 2, n + 3, 3, n + 4, 4, n + 0]  # starting on edge 0
    assert list(changes) == expect
    # a straight line past a vertex: distance 1-Lipschitz, normal Lipschitz 1/dist
    line = np.stack([np.linspace(-8, 8, 20001), np.full(20001, b.vertices[:, 1].min() - 0.3)], 1)
    r2 = np.array([core_closest(p[0], p[1], b.vertices, b.normals) for p in line])
    dl = np.hypot(*np.diff(line, axis=0).T)
    assert np.all(np.abs(np.diff(r2[:, 0])) <= dl * (1 + 1e-9))
    dmin = np.minimum(r2[1:, 0], r2[:-1, 0])
    assert np.all(np.hypot(*np.diff(r2[:, 3:5], axis=0).T) <= 2 * dl / dmin)


def test_minimum_image():
    b = Spheropolygon.rectangle(4.0, 2.0, 0.2)
    width = 50.0
    X, Y, phi = 49.5, 10.0, 0.3
    args = (b.vertices, b.normals, b.rounding)
    near = polygon_contact_world(0.5, 8.9, 0.5, X, Y, phi, *args, width, 0.5)
    same = polygon_contact_world(50.5, 8.9, 0.5, X, Y, phi, *args, 1e9, 0.5)
    assert np.allclose(near, same, atol=1e-12)
    assert near[0] > 0  # the grain across the seam touches the body
    far = polygon_contact_world(0.5, 8.9, 0.5, X, Y, phi, *args, 1e9, 0.5)  # no periodicity
    assert far[0] < -40


def test_pair_loads_balance_momentum():
    rng = np.random.default_rng(11)
    for _ in range(20):
        xg, XI = rng.uniform(-5, 5, 2), rng.uniform(-5, 5, 2)
        nx, ny = np.array([math.cos(a := rng.uniform(0, 6.3)), math.sin(a)])
        c = rng.uniform(-5, 5, 2)
        lx, ly = c - XI
        ax, ay = c - xg
        fgx, fgy, fix, fiy, tg, ti = pair_loads(nx, ny, 1.3, -0.4, lx, ly, ax, ay)
        assert (fgx + fix, fgy + fiy) == (pytest.approx(0, abs=1e-14), pytest.approx(0, abs=1e-14))
        assert fgx * nx + fgy * ny == pytest.approx(1.3)
        assert -fgx * ny + fgy * nx == pytest.approx(-0.4)
        cross = lambda p, f: p[0] * f[1] - p[1] * f[0]  # noqa: E731
        total = cross(xg, (fgx, fgy)) + tg + cross(XI, (fix, fiy)) + ti
        assert total == pytest.approx(0.0, abs=1e-12)


def test_contact_velocity_by_finite_differences():
    """Velocity of material points at c on both bodies, by central differences of rigid motion."""
    vg, wg, vi, wi = np.array([0.3, -0.2]), 0.7, np.array([-0.1, 0.4]), -0.25
    xg, XI, c = np.array([1.0, 2.0]), np.array([-1.0, 0.5]), np.array([0.2, 1.1])
    n = np.array([0.6, 0.8])

    def mat(x0, v, w, p, t):
        return x0 + v * t + rotation(w * t) @ (p - x0)

    h = 1e-5
    dg = (mat(xg, vg, wg, c, h) - mat(xg, vg, wg, c, -h)) / (2 * h)
    di = (mat(XI, vi, wi, c, h) - mat(XI, vi, wi, c, -h)) / (2 * h)
    vx, vy, vn, vt = contact_velocity(*vg, wg, *(c - xg), *vi, wi, *(c - XI), *n)
    assert np.allclose([vx, vy], dg - di, atol=1e-8)
    assert vn == pytest.approx((dg - di) @ n, abs=1e-8)
    assert vt == pytest.approx((dg - di) @ [-n[1], n[0]], abs=1e-8)


# ------------------------------------------------------------------------------------------
# Prototype collisions: a grain against a free or fixed intruder, linear law, velocity Verlet
# ------------------------------------------------------------------------------------------
K = math.pi**2 / 2


def gamma_exact(e, m_eff):
    L = -math.log(e)
    w0 = math.sqrt(K / m_eff)
    return 2 * L * w0 / math.sqrt(math.pi**2 + L**2)


@nb.njit(cache=True)
def _collide(xg, vg, rg, mg, XI, VI, phi, wI, MI, JI, verts, normals, rounding, gamma, dt, nmax):
    """Grain (disk, no rotation needed: mu = 0) against an intruder; mass MI <= 0 pins it.
    Velocity Verlet with the force of the half-step velocity, as the engine does. Returns the
    contact start and end times (overlap crossings, linear interpolation), normal relative
    velocity before and after, and the final states."""
    inv_mi = 1.0 / MI if MI > 0 else 0.0
    inv_ji = 1.0 / JI if MI > 0 else 0.0
    m_eff = mg if MI <= 0 else mg * MI / (mg + MI)
    t = 0.0
    f = np.zeros(2)
    tau = 0.0
    t_in = -1.0
    t_out = -1.0
    x_prev = -1.0
    vn_in = 0.0
    vn_out = 0.0
    for _ in range(nmax):
        vg += 0.5 * dt * f / mg
        VI -= 0.5 * dt * f * inv_mi
        wI += 0.5 * dt * tau * inv_ji
        xg += dt * vg
        XI += dt * VI
        phi += dt * wI
        t += dt
        x, dist, nx, ny, lx, ly, ax, ay, feat = polygon_contact(
            xg[0] - XI[0], xg[1] - XI[1], rg, math.cos(phi), math.sin(phi), verts, normals,
            rounding, 0.5)
        vx, vy, vn, vt = contact_velocity(vg[0], vg[1], 0.0, ax, ay, VI[0], VI[1], wI, lx, ly,
                                          nx, ny)
        if x > 0:
            if t_in < 0:
                t_in = t - dt * x / (x - x_prev)
                vn_in = vn
            fn = K * x - gamma * m_eff * vn
            fgx, fgy, fix, fiy, tg, ti = pair_loads(nx, ny, fn, 0.0, lx, ly, ax, ay)
        else:
            if t_in > 0 and t_out < 0:
                t_out = t - dt * x / (x - x_prev)
                vn_out = vn
            fgx = fgy = ti = 0.0
        f[0] = fgx
        f[1] = fgy
        tau = ti
        vg += 0.5 * dt * f / mg
        VI -= 0.5 * dt * f * inv_mi
        wI += 0.5 * dt * tau * inv_ji
        x_prev = x
        if t_out > 0 and t > t_out + 1.0:
            break
    return t_in, t_out, vn_in, vn_out, xg, vg, XI, VI, phi, wI


def analytic(e, m_eff):
    """Linear spring-dashpot with the exact damping: duration sqrt(pi^2 + L^2)/w0, rebound e."""
    L = -math.log(e)
    return math.sqrt(math.pi**2 + L**2) / math.sqrt(K / m_eff), e


@pytest.mark.parametrize("e", [0.9, 0.5, 0.1])
def test_grain_hits_flat_edge_head_on(e):
    """Grain (m = 1, r = 0.5) falls on the middle of the bottom edge of a free rectangle
    (M = 50): the line of action passes through the COM, so no spin, and the pair is the
    analytic disk-wall collision with m_eff = m M / (m + M). dt = t_c / 4000: the half-step
    damping is first order in dt, ~1e-4 relative here, well inside the 0.5 % asked."""
    b = Spheropolygon.rectangle(8.0, 3.0, 0.3, mass=50.0)
    mg, m_eff = 1.0, 50.0 / 51.0
    tc, e_ref = analytic(e, m_eff)
    dt = tc / 4000
    yb = b.lowest_point()
    res = _collide(np.array([0.0, yb - 0.6]), np.array([0.0, 0.7]), 0.5, mg,
                   np.zeros(2), np.zeros(2), 0.0, 0.0, b.mass, b.inertia, b.vertices, b.normals,
                   b.rounding, gamma_exact(e, m_eff), dt, 200000)
    t_in, t_out, vn_in, vn_out = res[:4]
    assert t_out - t_in == pytest.approx(tc, rel=5e-3)
    assert -vn_out / vn_in == pytest.approx(e_ref, rel=5e-3)
    assert abs(res[9]) < 1e-12  # no spin: the force passes through the COM
    # momentum: the grain's loss is the body's gain
    assert mg * res[5] + b.mass * res[7] == pytest.approx([0.0, mg * 0.7], abs=1e-12)


def test_grain_hits_rounded_vertex_like_a_disk():
    """Head on along a vertex bisector of an equilateral triangle (free, through the COM) the
    rounded vertex behaves as a disk of the rounding radius: analytic duration and e. Off the
    axis against a pinned body, the grain leaves exactly as from a pinned disk of radius r at
    the vertex, computed here with the disk-disk distance directly."""
    r = 1.0
    b = Spheropolygon.regular(3, 3.0, r, angle=-math.pi / 2, mass=40.0)  # vertex 0 points down
    e, mg = 0.5, 1.0
    m_eff = 40.0 / 41.0
    tc, _ = analytic(e, m_eff)
    v0 = b.vertices[0]
    start = v0 + np.array([0.0, -(r + 0.5 + 0.1)])
    res = _collide(start.copy(), np.array([0.0, 0.5]), 0.5, mg, np.zeros(2), np.zeros(2), 0.0,
                   0.0, b.mass, b.inertia, b.vertices, b.normals, b.rounding,
                   gamma_exact(e, m_eff), tc / 4000, 200000)
    assert res[1] - res[0] == pytest.approx(tc, rel=5e-3)
    assert -res[3] / res[2] == pytest.approx(e, rel=5e-3)
    # oblique, pinned: impact parameter 0.45 (r + r_g) keeps the contact on the vertex arc
    tcp, _ = analytic(e, mg)
    dt = tcp / 2000
    bpar = 0.45 * (r + 0.5)
    start = v0 + np.array([bpar, -(r + 0.5 + 0.05)])
    vin = np.array([0.0, 0.4])
    got = _collide(start.copy(), vin.copy(), 0.5, mg, np.zeros(2), np.zeros(2), 0.0, 0.0, -1.0,
                   1.0, b.vertices, b.normals, b.rounding, gamma_exact(e, mg), dt, 200000)
    # reference: the same scheme against a pinned disk at v0, written out here
    xg, vg, f = start.copy(), vin.copy(), np.zeros(2)
    g = gamma_exact(e, mg)
    for _ in range(int(round(2 * (got[1] + 1.0) / dt))):
        vg += 0.5 * dt * f
        xg += dt * vg
        d = xg - v0
        dist = math.hypot(*d)
        nrm = d / dist
        x = 0.5 + r - dist
        f = (K * x - g * (vg @ nrm)) * nrm if x > 0 else np.zeros(2)
        vg += 0.5 * dt * f
        if x <= 0 and vg @ nrm > 0 and dist > r + 0.5 + 0.01:
            break
    assert got[5] == pytest.approx(vg, abs=1e-10)


def test_sliding_over_a_vertex_keeps_the_tangential_spring():
    """A grain slid at constant speed u and fixed overlap along edge 0, round vertex 1 and
    along edge 1 of a pinned triangle: the contact-point velocity is purely tangential, and a
    Cundall-Strack spring (turned onto the new tangent keeping its length, then integrated)
    grows as -k_t u s with no jump at either seam, s the path length."""
    b = Spheropolygon.triangle(1.0, 6.0, 2.0, 0.4)
    v, nrm = b.vertices, b.normals
    D = 0.5 + b.rounding - 0.05
    e0, e1 = v[1] - v[0], v[2] - v[1]
    l0, l1 = np.hypot(*e0), np.hypot(*e1)
    a0, a1 = math.atan2(nrm[0, 1], nrm[0, 0]), math.atan2(nrm[1, 1], nrm[1, 0])
    sweep = (a1 - a0) % (2 * math.pi)
    s_edge0, s_arc, s_edge1 = 0.7 * l0, D * sweep, 0.7 * l1
    u, ds, kt = 0.3, 1e-3, 2.0
    dt = ds / u

    def at(s):
        """Grain centre and velocity at path length s."""
        if s < s_edge0:
            return v[0] + (0.3 * l0 + s) * e0 / l0 + D * nrm[0], u * e0 / l0
        s -= s_edge0
        if s < s_arc:
            a = a0 + s / D
            return (v[1] + D * np.array([math.cos(a), math.sin(a)]),
                    u * np.array([-math.sin(a), math.cos(a)]))
        s -= s_arc
        return v[1] + s * e1 / l1 + D * nrm[1], u * e1 / l1

    total = s_edge0 + s_arc + s_edge1
    xi = np.zeros(2)
    fts, feats = [], []
    for k in range(int(total / ds)):
        s = k * ds
        p, vel = at(s)
        x, dist, nx, ny, lx, ly, ax, ay, f = polygon_contact(p[0], p[1], 0.5, 1.0, 0.0, v, nrm,
                                                             b.rounding, 0.5)
        assert x == pytest.approx(0.05, abs=1e-12)
        _, _, vn, vt = contact_velocity(vel[0], vel[1], 0.0, ax, ay, 0.0, 0.0, 0.0, lx, ly, nx, ny)
        assert abs(vn) < 1e-12 and vt == pytest.approx(u, abs=1e-12)
        # spring: turn onto the current tangent keeping its length, then integrate v_t
        length = math.hypot(*xi)
        xi -= (xi @ [nx, ny]) * np.array([nx, ny])
        if length > 0:
            xi *= length / math.hypot(*xi)
        xi += vt * np.array([-ny, nx]) * dt
        fts.append(-kt * (xi @ [-ny, nx]))
        feats.append(f)
    fts = np.array(fts)
    s = (np.arange(len(fts)) + 1) * ds
    assert fts == pytest.approx(-kt * s, rel=1e-9)
    assert np.max(np.abs(np.diff(fts))) <= kt * ds * (1 + 1e-9)
    assert sorted(set(feats)) == [0, 1, b.n + 1]  # edge 0, vertex 1, edge 1
