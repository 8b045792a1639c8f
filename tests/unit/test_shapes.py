"""Shape geometry against independent formulas (shoelace, column integrals, textbook disks)."""

import math
import warnings

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from scipy import integrate
from scipy.spatial import ConvexHull

from granimpact.errors import InputError
from granimpact.models.collisional.shapes import (
    BRONZE_AREAL_DENSITY,
    Circle,
    ConvexPolygon,
    Ogive,
    Profile,
    Triangle,
)

W, A, M = 0.0965, 0.0107, 0.219  # the paper's triangles


def shoelace(v):
    """Area, centroid and polar second moment about the centroid (per unit areal density)."""
    x, z = v[:, 0], v[:, 1]
    x1, z1 = np.roll(x, -1), np.roll(z, -1)
    cr = x * z1 - x1 * z
    a = cr.sum() / 2
    cx = ((x + x1) * cr).sum() / (6 * a)
    cz = ((z + z1) * cr).sum() / (6 * a)
    jxx = ((x * x + x * x1 + x1 * x1) * cr).sum() / 12
    jzz = ((z * z + z * z1 + z1 * z1) * cr).sum() / 12
    polar = (jxx + jzz) - a * (cx * cx + cz * cz)
    return abs(a), np.array([cx, cz]), abs(polar)


def column_integrals(C, x0, x1, top, points=None):
    """Area, centroid, polar moment about the centroid of {x0<x<x1, top<z<C(x)} by quadrature."""

    def q(f):
        with warnings.catch_warnings():  # sqrt edges of ellipses: quad warns near 1e-12
            warnings.simplefilter("ignore", integrate.IntegrationWarning)
            return integrate.quad(f, x0, x1, epsabs=0, epsrel=1e-12, limit=200, points=points)[0]

    a = q(lambda x: C(x) - top)
    cx = q(lambda x: x * (C(x) - top)) / a
    cz = q(lambda x: (C(x) ** 2 - top**2) / 2) / a
    o = q(lambda x: x * x * (C(x) - top) + (C(x) ** 3 - top**3) / 3)
    return a, np.array([cx, cz]), o - a * (cx * cx + cz * cz)


def test_circle_against_disk_formulas():
    D, m = 0.127, 0.3
    c = Circle(D, mass=m)
    # exact formulas; 1e-12: round-off of the 64-node Gauss-Legendre boundary integral
    assert c.area == pytest.approx(math.pi * D * D / 4, rel=1e-12)
    assert c.inertia == pytest.approx(m * D * D / 8, rel=1e-12)
    assert np.allclose(c.com, 0.0, atol=1e-15)
    assert Circle(D).mass == pytest.approx(BRONZE_AREAL_DENSITY * math.pi * D * D / 4, rel=1e-12)


@pytest.mark.parametrize("s", [0.0, 0.5, 1.0, 3.0])
def test_sharp_triangle_against_shoelace(s):
    t = Triangle(s, W, area=A, mass=M, tip_radius=0.0)
    L, H = (A - s * W * W / 4) / W, s * W / 2
    v = np.array([(-W / 2, 0), (0, H), (W / 2, 0), (W / 2, -L), (-W / 2, -L)], float)
    if s == 0:
        v = np.delete(v, 1, axis=0)
    a, com, polar = shoelace(v)
    # polygon formulas are exact: agreement to round-off (1e-12 relative)
    assert t.tail == pytest.approx(L, rel=1e-12)
    assert t.area == pytest.approx(a, rel=1e-12)
    assert np.allclose(t.com, com, rtol=0, atol=1e-14)
    assert t.inertia == pytest.approx(M / a * polar, rel=1e-12)
    assert t.mass == M


def test_random_convex_polygon_against_shoelace():
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(40, 2)) * [0.05, 0.03] + [0.2, -0.1]
    hull = pts[ConvexHull(pts).vertices]
    p = ConvexPolygon(hull, areal_density=20.0)
    a, com, polar = shoelace(hull)
    assert p.area == pytest.approx(a, rel=1e-12)  # exact formulas: round-off only
    assert np.allclose(p.com, com, atol=1e-14)
    assert p.inertia == pytest.approx(20.0 * polar, rel=1e-12)
    # same polygon given clockwise instead of counter-clockwise
    assert ConvexPolygon(hull[::-1]).inertia == pytest.approx(p.inertia / 20 * BRONZE_AREAL_DENSITY)


def test_rounded_triangle_against_column_integrals():
    s, r = 2.0, 1.5e-3
    t = Triangle(s, W, area=A, mass=M, tip_radius=r)
    H = s * W / 2
    zc = H - r * math.sqrt(1 + s * s)  # inscribed circle: distance r from both edges
    xt = r * s / math.sqrt(1 + s * s)  # tangent points (foot of the normal from the centre)

    def C(x):
        return zc + math.sqrt(r * r - x * x) if abs(x) < xt else H - s * abs(x)
    a, com, polar = column_integrals(C, -W / 2, W / 2, -t.tail, points=[-xt, 0.0, xt])
    # adaptive quad with the kinks as breakpoints: 1e-9 relative is well inside its accuracy
    assert t.area == pytest.approx(A, rel=1e-12)
    assert a == pytest.approx(A, rel=1e-9)
    assert np.allclose(t.com, com, atol=1e-11)
    assert t.inertia == pytest.approx(M / a * polar, rel=1e-9)
    assert t.tip[1] == pytest.approx(zc + r - com[1], abs=1e-11)


@pytest.mark.parametrize("k", [0.5, 1.0, 3.0])
def test_ogive_against_column_integrals(k):
    b, L = 0.0465, 0.04
    o = Ogive(k, 2 * b, L, mass=0.25)
    C = lambda x: k * math.sqrt(max(b * b - x * x, 0.0))  # noqa: E731
    a, com, polar = column_integrals(C, -b, b, -L)
    assert a == pytest.approx(math.pi * k * b * b / 2 + 2 * b * L, rel=1e-10)
    # smooth boundary, 64-node quadrature vs adaptive quad of a sqrt edge: 1e-9
    assert o.area == pytest.approx(a, rel=1e-9)
    assert np.allclose(o.com, com, atol=1e-11)
    assert o.inertia == pytest.approx(0.25 / a * polar, rel=1e-9)


def independent_lower(v, x):
    """Lower envelope max z of a convex polygon at each x, and its slope, by edge intersection."""
    z, dz = np.full(len(x), -np.inf), np.zeros(len(x))
    for p, q in zip(v, np.roll(v, -1, axis=0)):
        if q[0] == p[0]:
            continue
        lo, hi = sorted((p[0], q[0]))
        sl = (q[1] - p[1]) / (q[0] - p[0])
        m = (x >= lo) & (x <= hi)
        zz = p[1] + sl * (x[m] - p[0])
        better = zz > z[m]
        idx = np.nonzero(m)[0][better]
        z[idx], dz[idx] = zz[better], sl
    return z, dz


@pytest.mark.parametrize("theta", [0.0, 0.2, -0.5, 1.3])
def test_rotated_lower_boundary_of_polygon(theta):
    t = Triangle(1.5, W, area=A, mass=M, tip_radius=0.0)
    L, H = t.tail, 1.5 * W / 2
    v = np.array([(-W / 2, 0), (0, H), (W / 2, 0), (W / 2, -L), (-W / 2, -L)]) - t.com
    c, s_ = math.cos(theta), math.sin(theta)
    vr = np.c_[v[:, 0] * c + v[:, 1] * s_, -v[:, 0] * s_ + v[:, 1] * c]
    x = np.linspace(vr[:, 0].min() + 1e-9, vr[:, 0].max() - 1e-9, 301)
    z_ref, _ = independent_lower(vr, x)
    assert np.allclose(t.lower_boundary(x, theta), z_ref, atol=1e-14)  # both exact: round-off


def test_circle_lower_boundary_is_rotation_invariant():
    c = Circle(0.1)
    x = np.linspace(-0.049, 0.049, 51)
    for th in (0.0, 0.7, -2.0):
        # bisection on the arc parameter converges to round-off away from the vertical tangents
        assert np.allclose(c.lower_boundary(x, th), np.sqrt(0.05**2 - x**2), atol=1e-12)
    assert np.isnan(c.lower_boundary(0.06))


def test_flipped_triangle_has_flat_bottom():
    t3 = Triangle(3.0, W, area=A, mass=M)
    f = t3.flipped()
    assert f.area == pytest.approx(t3.area) and f.inertia == pytest.approx(t3.inertia, rel=1e-12)
    x = np.linspace(-W / 2 + 1e-6, W / 2 - 1e-6, 7)
    z = f.lower_boundary(x)
    assert np.ptp(z) < 1e-15 and f.tip is None


def test_drawing_returns_figure():
    import matplotlib.figure

    fig = Triangle(1.0, W, area=A).plot(theta=0.2)
    assert isinstance(fig, matplotlib.figure.Figure)
    x, z = Ogive(2, 0.093, 0.05).outline()
    assert x[0] == x[-1] and z[0] == z[-1]


def test_profile_shape_and_convexity():
    b = 0.04
    p = Profile(lambda x: np.sqrt(np.maximum(b * b - x * x, 0.0)), 2 * b, tail=0.03)
    assert p.convex
    assert p.area == pytest.approx(math.pi * b * b / 2 + 2 * b * 0.03, rel=1e-8)
    wavy = Profile(lambda x: 0.01 * np.cos(200 * x), 0.1, tail=0.02)
    assert not wavy.convex
    with pytest.raises(InputError, match="convex"):
        wavy.lower_boundary(0.0, theta=0.1)


@pytest.mark.parametrize(
    "build, match",
    [
        (lambda: Circle(-0.1), "diameter"),
        (lambda: Ogive(0.0, 0.1), "aspect"),
        (lambda: Ogive(2.0, 0.1, tail=-0.01), "tail"),
        (lambda: Triangle(-1.0, W, area=A), "slope"),
        (lambda: Triangle(5.0, W, area=A), "area"),
        (lambda: Triangle(1.0, W), "exactly one"),
        (lambda: Triangle(1.0, W, tail=0.01, tip_radius=0.2), "tip_radius"),
        (lambda: ConvexPolygon([(0, 0), (1, 0), (0.5, 0.1), (1, 1), (0, 1)]), "convex"),
        (lambda: Circle(0.1, mass=-1.0), "mass"),
    ],
)
def test_bad_input(build, match):
    with pytest.raises(InputError, match=match):
        build()
