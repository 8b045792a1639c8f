"""Pieces of the shape study: line through the origin, growth rate, critical slope, side drag,
the shape catalogue and the checks (no simulation)."""

import math

import numpy as np
import pandas as pd
import pytest

from granimpact.studies import shapes as st
from granimpact.studies import shapes_checks as sc


def test_origin_line_hand_computed():
    # B = sum(xy)/sum(x^2) = 27.9/14; residuals 0.107143, -0.085714, 0.021429 -> SS = 0.0192857;
    # stderr = sqrt(SS/(n-1)/sum(x^2)) = 0.026245; R^2 = 1 - SS/7.62 (y about its mean 4.0)
    line = sc.fit_origin_line([1, 2, 3], [2.1, 3.9, 6.0])
    assert line.slope == pytest.approx(27.9 / 14, rel=1e-12)
    assert line.stderr == pytest.approx(0.0262445, rel=1e-4)
    assert line.r2 == pytest.approx(1 - 0.0192857 / 7.62, rel=1e-5)
    assert line.n == 3


def test_origin_line_weighted_and_nan():
    # with sigma: B = sum(w x y)/sum(w x^2); an exact line has no scatter -> stderr = 1/sqrt(sxx)
    line = sc.fit_origin_line([1, 2, np.nan], [3, 6, 1], sigma=[1.0, 2.0, 1.0])
    assert line.slope == pytest.approx(3.0)
    assert line.stderr == pytest.approx(1 / math.sqrt(1 + 4 / 4))
    assert line.n == 2


def test_growth_rate_of_an_exponential():
    z = np.linspace(0, 8, 200)
    rate, err = sc.growth_rate(z, 0.02 * np.exp(0.3 * z))
    assert rate == pytest.approx(0.3, rel=1e-10)
    assert err < 1e-8
    # past |theta| = theta_max the record is not used (here it would bend the fit)
    th = 0.02 * np.exp(0.3 * z)
    th[z > 6] = 2.0
    assert sc.growth_rate(z, -th, theta_max=0.5)[0] == pytest.approx(0.3, rel=1e-10)
    assert math.isnan(sc.growth_rate(z[:2], th[:2])[0])
    # a restored tilt decays: negative rate, and the fit stops where theta crosses zero
    th = 0.1 * np.exp(-0.2 * z)
    th[z > 5] = -0.3
    assert sc.growth_rate(z, th)[0] == pytest.approx(-0.2, rel=1e-10)
    assert sc.growth_rate(z, th, z_min=1.0, z_max=4.0)[0] == pytest.approx(-0.2, rel=1e-10)


def test_critical_slope_interpolation():
    s = [0.0, 0.5, 1.0, 1.5]
    assert sc.critical_slope_from(s, [-0.1, -0.02, 0.06, 0.2]) == pytest.approx(0.625)
    # the last crossing counts (the rate must stay above the threshold)
    assert sc.critical_slope_from(s, [-0.1, 0.05, -0.01, 0.2]) == pytest.approx(1 + 0.5 * 0.01 / 0.21)
    assert math.isnan(sc.critical_slope_from(s, [0.1, 0.2, 0.3, 0.4]))  # never stable
    assert math.isnan(sc.critical_slope_from(s, [-1, -1, -1, -1]))
    assert sc.critical_slope_from(s[::-1], [0.2, 0.06, -0.02, -0.1]) == pytest.approx(0.625)
    assert sc.critical_slope_from(s, [0.0, 0.01, 0.03, 0.05], threshold=0.02) == pytest.approx(0.75)


def test_side_drag_regression():
    rng = np.random.default_rng(1)
    z = rng.uniform(0, 10, 500)
    v = rng.uniform(0, 1, 500)
    h, e = sc.side_drag(z, v, 2 + 0.5 * z + 7 * v**2, z_min=1.0)
    assert h == pytest.approx(7.0, rel=1e-10)
    assert e < 1e-8


def test_catalogue_matches_closed_forms():
    cs = {c.key: c for c in st.cases(quick=False)}
    W, M = st.FULL["width"], st.FULL["mass"]
    for c in cs.values():
        assert c.model.mass == pytest.approx(M)
    for D in (0.8 * W, W, 1.4 * W):  # circle: I = int (1 - x^2/R^2) dx = 4R/3
        assert cs[f"circle-D{round(D, 6):g}"].I == pytest.approx(2 * D / 3, rel=1e-9)
    for s in st.FULL["slopes"]:  # sharp nose: I = W / (1 + s^2)
        assert cs[f"triangle-s{s:g}"].I == pytest.approx(W / (1 + s * s), rel=1e-9)
    # the paper's predicted ogive ratios 1 : 0.709 : 0.547 (quoted to 3 digits)
    I1 = cs["ogive-1"].I
    assert cs["ogive-2"].I / I1 == pytest.approx(0.709, abs=6e-4)
    assert cs["ogive-3"].I / I1 == pytest.approx(0.547, abs=6e-4)


def test_dem_body_is_the_model_outline():
    """The DEM triangle of a case has the model triangle's width, nose and tail."""
    from granimpact.config import ImpactConfig
    from granimpact.dem.impact import intruder_body
    from granimpact.sweep import apply_params

    c = {x.key: x for x in st.cases(False)}["triangle-s2"]
    ic = apply_params(ImpactConfig(), c.params).intruder
    body = intruder_body(ic)
    xy = body.outline(0.0)
    assert np.ptp(xy[:, 0]) == pytest.approx(st.FULL["width"], abs=1e-6)
    # height: nose s W / 2 (to the rounded tip: minus r (sqrt(1+s^2) - 1)) plus the tail
    r, s, W = st.TIP_RADIUS, 2.0, st.FULL["width"]
    assert np.ptp(xy[:, 1]) == pytest.approx(s * W / 2 - r * (math.sqrt(1 + s * s) - 1)
                                             + c.model.tail, abs=1e-3)


def test_spec_sizes_and_meta():
    spec, meta = st.study_spec(quick=True)
    kinds = pd.Series([k for _, k in meta.values()]).value_counts()
    assert kinds["drop"] == 3 * len(st.QUICK["v0"]) * len(st.QUICK["x"])
    assert kinds["tilt"] == len(st.QUICK["slopes"]) * len(st.QUICK["tilt_x"])
    assert len(spec.jobs) == len(meta)
    full, fmeta = st.study_spec(quick=False)
    assert len(full.jobs) == 12 * 12 + 6 * 3
    # the bed is at least twice as wide as the widest intruder (the 1.4 W circle)
    assert full.base.bed.width >= 2 * 1.4 * st.FULL["width"]


def test_checks_fail_on_disagreeing_methods():
    t = pd.DataFrame({"h_global": [10.0, 8.0], "h_global_err": [0.5, 0.5],
                      "h_acceleration": [10.4, 5.0], "h_acceleration_err": [0.5, 0.5],
                      "h_energy": [9.5, 8.2], "h_energy_err": [1.0, 1.0]}, index=["a", "b"])
    ch = {c.name: c for c in sc.check_fits(t)}
    assert ch["h0_positive"].passed
    assert not ch["methods_agree"].passed  # b: (8 - 5)/sqrt(0.5) = 4.2 sigma
    t.loc["b", "h_acceleration"] = 8.5
    assert {c.name: c for c in sc.check_fits(t)}["methods_agree"].passed


def test_rotation_checks():
    ch = {c.name: c for c in sc.check_rotation({0.0: -0.01, 1.0: 0.05, 3.0: 0.2}, 0.6, 0.3)}
    assert ch["flat_stable"].passed and ch["pointed_unstable"].passed
    assert ch["critical_slope"].passed
    ch = {c.name: c for c in sc.check_rotation({0.0: 0.1, 1.0: 0.05, 3.0: 0.01}, 1.5, 0.3)}
    assert not ch["flat_stable"].passed and not ch["pointed_unstable"].passed
    assert not ch["critical_slope"].passed
