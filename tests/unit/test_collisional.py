"""Collisional functionals, drag, stability and the Poncelet link against independent references."""

import math
import warnings

import numpy as np
import pytest
from scipy import integrate

from granimpact.errors import InputError
from granimpact.models.collisional import (
    poncelet_law,
    CollisionalModel,
    TipDrag,
    critical_slope,
    dJ_dtheta,
    fit_B0,
    I_functional,
    J_functional,
    ogive_I,
    profile_functionals,
)
from granimpact.models.collisional.shapes import Circle, ConvexPolygon, Ogive, Profile, Triangle

W, A, M = 0.0965, 0.0107, 0.219  # the paper's triangles


def quad(f, a, b, points=None):
    with warnings.catch_warnings():  # sqrt end points of ellipses: quad may warn near 1e-13
        warnings.simplefilter("ignore", integrate.IntegrationWarning)
        return integrate.quad(f, a, b, epsabs=0, epsrel=1e-13, limit=400, points=points)[0]


# ---- I[C] closed forms vs quadrature of int dx/(1+C'^2) -------------------------------------
def test_circle_I():
    D = 0.1016
    R = D / 2
    ref = quad(lambda x: 1 / (1 + (x / math.sqrt(R * R - x * x)) ** 2), -R, R)
    c = Circle(D)
    for method in ("closed", "line", "quad"):
        assert I_functional(c, 0.0, method) == pytest.approx(ref, rel=1e-8)  # issue: 1e-8


@pytest.mark.parametrize("k", [0.4, 0.9, 1.0, 1.5, 2.0, 3.0])
def test_ogive_I(k):
    b = 0.0465
    dC = lambda x: -k * x / math.sqrt(b * b - x * x)  # noqa: E731
    ref = quad(lambda x: 1 / (1 + dC(x) ** 2), -b, b)
    o = Ogive(k, 2 * b, 0.03)
    for method in ("closed", "line", "quad"):
        assert I_functional(o, 0.0, method) == pytest.approx(ref, rel=1e-8)  # issue: 1e-8


def test_ogive_I_over_b_matches_theory_doc():
    # values printed in docs/theory.md 1.3 to 5 decimals
    for k, val in ((1.0, 1.33333), (1.5, 1.10819), (2.0, 0.94560), (3.0, 0.72922)):
        assert ogive_I(k, 1.0) == pytest.approx(val, abs=6e-6)
    # the series used within |k^2 - 1| < 1e-4 joins both branches smoothly (error ~ e^3)
    assert ogive_I(1.0 + 4e-5, 1.0) == pytest.approx(ogive_I(1.0 + 2e-4, 1.0), abs=1e-4)


@pytest.mark.parametrize("s", [0.3, 1.0, 2.5])
def test_triangle_I(s):
    t = Triangle(s, W, area=A, mass=M)
    ref = quad(lambda x: 1 / (1 + (s * np.sign(x)) ** 2), -W / 2, W / 2, points=[0.0])
    for method in ("closed", "edges", "line", "quad"):
        assert I_functional(t, 0.0, method) == pytest.approx(ref, rel=1e-8)  # issue: 1e-8


# ---- J --------------------------------------------------------------------------------------
def test_J_zero_for_circle_at_every_theta():
    c = Circle(0.127)
    for th in np.linspace(-3.0, 3.0, 13):
        for method in ("line", "quad"):
            # the integrand C C' + x vanishes identically; |J| ~ round-off x D^2 ~ 1e-18 m^2
            assert abs(J_functional(c, th, method)) < 1e-15


@pytest.mark.parametrize(
    "shape",
    [
        Ogive(2.0, 0.093, 0.05),
        Triangle(1.5, W, area=A),
        Triangle(3.0, W, area=A).flipped(),
        ConvexPolygon([(-1, 0), (-0.5, 0.8), (0.5, 0.8), (1, 0), (0.5, -0.6), (-0.5, -0.6)]),
        Profile(lambda x: 0.02 - 30 * x**2, 0.05, tail=0.01, dC=lambda x: -60 * x),
    ],
    ids=["ogive", "triangle", "flipped", "hexagon", "parabola"],
)
def test_J_zero_at_theta0_for_symmetric_shapes(shape):
    scale = shape.width**2
    for method in ("auto", "line", "quad"):
        assert abs(J_functional(shape, 0.0, method)) < 1e-13 * scale  # odd integrand: round-off


def rotated_triangle(s, theta, tip_radius=0.0):
    """The sharp triangle's vertices, rotated about its COM (built here from first principles)."""
    L, H = (A - s * W * W / 4) / W, s * W / 2
    v = np.array([(-W / 2, 0), (0, H), (W / 2, 0), (W / 2, -L), (-W / 2, -L)], float)
    x, z = v[:, 0], v[:, 1]
    cr = x * np.roll(z, -1) - np.roll(x, -1) * z
    a = cr.sum() / 2
    com = np.array([((x + np.roll(x, -1)) * cr).sum(), ((z + np.roll(z, -1)) * cr).sum()]) / (6 * a)
    v = v - com
    c, sn = math.cos(theta), math.sin(theta)
    return np.c_[v[:, 0] * c + v[:, 1] * sn, -v[:, 0] * sn + v[:, 1] * c], com


def J_by_quadrature(vr, kind="J"):
    """int dx (C C' + x)/(1 + C'^2) over the lower envelope of a convex polygon (independent)."""
    xs = np.sort(vr[:, 0])
    pieces = []
    for p, q in zip(vr, np.roll(vr, -1, axis=0)):
        if q[0] != p[0]:
            pieces.append((min(p[0], q[0]), max(p[0], q[0]), p, (q[1] - p[1]) / (q[0] - p[0])))

    def lower(x):
        best = None
        for lo, hi, p, sl in pieces:
            if lo <= x <= hi:
                z = p[1] + sl * (x - p[0])
                if best is None or z > best[0]:
                    best = (z, sl)
        return best

    def f(x):
        C, dC = lower(x)
        return (C * dC + x) / (1 + dC * dC) if kind == "J" else 2 * dC * (C * dC + x) / (1 + dC**2)

    return sum(quad(f, a, b) for a, b in zip(xs[:-1], xs[1:]) if b > a)


@pytest.mark.parametrize("theta", [0.05, 0.3, -0.2, 1.0])
def test_polygon_edge_J_vs_quadrature_rotated_triangle(theta):
    s = 1.5
    t = Triangle(s, W, area=A, mass=M, tip_radius=0.0)
    vr, _ = rotated_triangle(s, theta)
    ref = J_by_quadrature(vr)
    # per-edge sum is exact, quad of a linear integrand per piece too: agreement ~1e-12 relative
    assert J_functional(t, theta, "edges") == pytest.approx(ref, rel=1e-10, abs=1e-16)
    assert J_functional(t, theta, "quad") == pytest.approx(ref, rel=1e-10, abs=1e-16)


def richardson(J, h=1e-4):
    """dJ/dtheta at 0 from J(h), J(2h), J(0) = 0. The vertical tail sides add a theta|theta| term
    (docs/theory.md 1.3), so plain differences err by O(h); this removes it, leaving O(h^2) ~ 1e-8."""
    return 2 * J(h) / h - J(2 * h) / (2 * h)


@pytest.mark.parametrize("s", [0.3, 1.0, 3.0])
def test_dJ_dtheta_triangle(s):
    t = Triangle(s, W, area=A, mass=M, tip_radius=0.0)
    vr, com = rotated_triangle(s, 0.0)
    ref = J_by_quadrature(vr, kind="dJ")  # int 2C'(CC'+x)/(1+C'^2) dx
    fd = richardson(lambda th: J_by_quadrature(rotated_triangle(s, th)[0]))
    for method in ("closed", "edges", "line", "quad"):
        assert dJ_dtheta(t, 0.0, method) == pytest.approx(ref, rel=1e-10)
    assert ref == pytest.approx(fd, rel=1e-6)


def test_dJ_dtheta_ogive_vs_finite_difference():
    o = Ogive(2.0, 0.093, 0.078)
    fd = richardson(lambda th: J_functional(o, th))
    assert dJ_dtheta(o) == pytest.approx(fd, rel=1e-6)
    b, k = 0.0465, 2.0
    # profile formula on the bare nose, COM depth taken from the shape (a 1-D geometric input)
    c0 = -o.com[1]
    pf = profile_functionals(lambda x: c0 + k * math.sqrt(max(b * b - x * x, 0)), -b, b,
                             dC=lambda x: -k * x / math.sqrt(max(b * b - x * x, 1e-300)))
    assert pf["I"] == pytest.approx(ogive_I(k, b), rel=1e-8)
    assert pf["dJ"] == pytest.approx(dJ_dtheta(o), rel=1e-7)


# ---- stability ------------------------------------------------------------------------------
def test_flat_bottom_is_not_unstable():
    bodies = [Triangle(3.0, W, area=A, mass=M).flipped(),
              ConvexPolygon([(-0.05, 0.02), (0.05, 0.02), (0.05, -0.1), (-0.05, -0.1)]),
              Triangle(0.0, W, area=A, mass=M)]
    for body in bodies:
        for approx in ("constant-speed", "drag-deceleration"):
            st = CollisionalModel(approximation=approx).stability(body)
            assert st.gamma2 <= 1e-12 and not st.unstable  # J_theta = 0 up to round-off


def test_gamma2_triangle_independent():
    s, B0 = 1.0, 7.6
    t = Triangle(s, W, area=A, mass=M, tip_radius=0.0)
    vr, com = rotated_triangle(s, 0.0)
    x, z = vr[:, 0], vr[:, 1]
    x1, z1 = np.roll(x, -1), np.roll(z, -1)
    cr = x * z1 - x1 * z
    polar = abs((((x * x + x * x1 + x1 * x1) + (z * z + z * z1 + z1 * z1)) * cr).sum() / 12)
    inertia = M / A * polar
    ct = s * W / 2 - com[1]  # apex depth below the COM
    Jt = s * W * (2 * s * ct / (1 + s * s) - W / 2)  # closed form derived in docs/collisional.md
    htip = 0.2 * (1 - math.exp(-2 * s))
    g2 = (B0 * Jt + htip * ct) / inertia
    st = CollisionalModel().stability(t)
    assert st.gamma2 == pytest.approx(g2, rel=1e-10)  # same formulas, independent geometry
    assert st.lambda_plus == pytest.approx(math.sqrt(g2), rel=1e-10)
    # approximation (b): lambda_+ is the larger root of l^2 - (h/m) l - Gamma^2 = 0
    h = B0 * W / (1 + s * s) + htip
    roots = np.roots([1.0, -h / M, -g2])
    stb = CollisionalModel(approximation="drag-deceleration").stability(t)
    assert stb.lambda_plus == pytest.approx(roots.max(), rel=1e-10)
    assert stb.lambda_minus == pytest.approx(roots.min(), rel=1e-8)


def test_gamma2_changes_sign_exactly_once_along_triangle_family():
    for model, lo, hi in ((CollisionalModel(), 0.12, 0.25), (CollisionalModel(tip=None), 0.35, 0.5)):
        res = critical_slope(W, A, M, model=model, n=40)
        assert res.sign_changes == 1
        assert np.all(res.gamma2[res.slopes < res.s_c] < 0) and np.all(res.gamma2[res.slopes > res.s_c] > 0)
        # docs/theory.md 1.4: s_c ~ 0.2 with the tip and ~ 0.4 without (values read off a plot)
        assert lo < res.s_c < hi
        st = model.stability(Triangle(res.s_c, W, area=A, mass=M))
        assert abs(st.gamma2) < 1e-6  # brentq xtol 1e-10 in s, |dGamma^2/ds| ~ 200 /m^2
    with_tip = critical_slope(W, A, M).s_c
    assert with_tip < critical_slope(W, A, M, model=CollisionalModel(tip=None)).s_c  # trend 15


def test_growth_rate_rises_and_plateaus():
    lam = [CollisionalModel().stability(Triangle(s, W, area=A, mass=M)).lambda_plus
           for s in (0.5, 1.0, 1.5, 2.0, 2.5)]
    assert lam[0] < lam[1] < lam[2] and abs(lam[4] - lam[3]) < 0.05 * lam[3]  # trend 14


def test_torque_sign_and_circle():
    assert np.allclose(CollisionalModel().torque(Circle(0.1), np.linspace(-1, 1, 5), v=3.0), 0,
                       atol=1e-12)
    m = CollisionalModel(tip=None)
    assert m.torque(Triangle(2.0, W, area=A), 0.01) > 0  # unstable: pushes theta further
    assert m.torque(Triangle(0.2, W, area=A), 0.01) < 0  # stable: restoring
    t = Triangle(1.0, W, area=A)
    tip = CollisionalModel()
    extra = tip.torque(t, 0.1, v=2.0) - m.torque(t, 0.1, v=2.0)
    assert extra == pytest.approx(tip.tip_drag(t) * 4.0 * t.tip[1] * math.sin(0.1), rel=1e-12)


# ---- drag, tip, fit -------------------------------------------------------------------------
def test_drag_tip_term():
    d = CollisionalModel().drag(Triangle(1.0, W, area=A))
    assert d.h0_sides == pytest.approx(7.6 * W / 2, rel=1e-12)
    assert d.h0_tip == pytest.approx(0.2 * (1 - math.exp(-2)), rel=1e-12)
    assert d.h0 == pytest.approx(d.h0_sides + d.h0_tip)
    assert CollisionalModel().drag(Circle(0.1)).h0_tip == 0.0
    assert CollisionalModel(tip=TipDrag(h_inf=0.5)).drag(Triangle(3.0, W, area=A)).h0_tip == \
        pytest.approx(0.5 * (1 - math.exp(-6)))
    assert CollisionalModel(tip=lambda s: 0.1).tip_drag(Triangle(1.0, W, area=A)) == 0.1
    with pytest.raises(InputError, match="B0"):
        CollisionalModel(B0=-1.0)


def test_fit_B0_zero_intercept():
    rng = np.random.default_rng(1)
    I = np.linspace(0.01, 0.14, 12)
    h = 7.6 * I + rng.normal(0, 0.02, I.size)
    fit = fit_B0(I, h0=h)
    coef, res, *_ = np.linalg.lstsq(I[:, None], h, rcond=None)  # independent least squares
    se = math.sqrt(res[0] / (I.size - 1) / np.sum(I * I))
    assert fit.B0 == pytest.approx(coef[0], rel=1e-12) and fit.stderr == pytest.approx(se, rel=1e-10)
    assert abs(fit.B0 - 7.6) < 4 * fit.stderr
    # shapes: the model tip drag is removed before fitting, so exact model data give B0 back
    shapes = [Circle(0.0635), Ogive(2, 0.093, 0.05), Triangle(2.0, W, area=A)]
    h0 = [CollisionalModel(B0=7.0).drag(s).h0 for s in shapes]
    assert fit_B0(list(zip(shapes, h0))).B0 == pytest.approx(7.0, rel=1e-12)
    with pytest.raises(InputError):
        fit_B0([0.1], h0=[0.7])


# ---- Poncelet link --------------------------------------------------------------------------
def test_poncelet_link_stopping_depth():
    pytest.importorskip("granimpact.models.poncelet")
    s, v0, g = 1.0, 3.0, 9.81
    t = Triangle(s, W, area=A, mass=M)
    f0 = 1.35 * M * g
    b = 7.6 * W / (1 + s * s) + 0.2 * (1 - math.exp(-2 * s))  # h0 by hand
    law = poncelet_law(t, f0=f0)
    ref = M / (2 * b) * math.log(1 + b * v0**2 / (f0 - M * g))  # docs/theory.md 1.2 item 6
    assert law.z_stop(v0) == pytest.approx(ref, rel=1e-9)
    from granimpact.models.collisional import predict_impact

    p = predict_impact(t, v0, f0=f0, n=201)
    assert p.h0 == pytest.approx(b, rel=1e-12) and p.z_stop == pytest.approx(ref, rel=1e-9)
    assert p.trajectory.z[-1] == pytest.approx(ref, rel=1e-6)  # ODE rtol 1e-10
    no_tip = poncelet_law(t, f0=f0, tip=False, B0=8.0)
    b2 = 8.0 * W / (1 + s * s)
    assert no_tip.z_stop(v0) == pytest.approx(M / (2 * b2) * math.log(1 + b2 * v0**2 / (f0 - M * g)),
                                              rel=1e-9)


def test_methods_and_errors():
    with pytest.raises(InputError, match="method"):
        I_functional(Circle(0.1), 0.0, "bogus")
    with pytest.raises(InputError, match="edges"):
        I_functional(Ogive(2, 0.1), 0.0, "edges")
    with pytest.raises(InputError, match="closed"):
        J_functional(Ogive(2, 0.1), 0.3, "closed")
