"""Pieces of the shape study (`granimpact.studies.shapes`): the line through the origin, the
rotation growth rate, the critical-slope interpolation, the side-drag regression, and the trend
checks with their thresholds (fixed here, before any run; DEM units: d, m, tau_c)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .registry import Check

#: Two fit methods agree when |h_a - h_b| <= AGREE_Z * sqrt(err_a^2 + err_b^2).
AGREE_Z = 2.0
#: The h0-vs-I[C] line through the origin must explain at least this share of the scatter (R^2).
R2_MIN = 0.8
#: Measured ratios (ogive h0 ratios, triangle side drag over the flat nose's) must lie within
#: this absolute distance of the predicted ones.
RATIO_TOL = 0.15
#: A growth rate of ln|theta| per depth below this (1/d) counts as "not growing" (stable).
STABLE_MAX = 0.02
#: The measured critical slope must lie within this distance of the model's (with tip).
SC_TOL = 0.5
#: The growth rate is fitted only while |theta| <= THETA_FIT_MAX (rad): beyond it the linear
#: theory of small tilts no longer holds.
THETA_FIT_MAX = 0.5


@dataclass(frozen=True)
class OriginLine:
    """y = B x through the origin: slope, its standard error and R^2 (1 - SS_res/SS_tot,
    SS_tot about the mean of y, so a flat cloud far from the origin scores low)."""

    slope: float
    stderr: float
    r2: float
    n: int


def fit_origin_line(x, y, sigma=None) -> OriginLine:
    """Least-squares slope of y = B x (weights 1/sigma^2 if given). The error is the larger of
    the propagated one (sigma given) and the one from the residual scatter (n >= 2)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    if sigma is not None:
        s = np.asarray(sigma, float)
        ok &= np.isfinite(s) & (s > 0)
        w = 1.0 / s[ok] ** 2
    else:
        w = np.ones(int(ok.sum()))
    x, y = x[ok], y[ok]
    n = x.size
    if n < 1 or not np.any(x != 0):
        return OriginLine(math.nan, math.nan, math.nan, n)
    sxx = float(np.sum(w * x * x))
    B = float(np.sum(w * x * y)) / sxx
    res = y - B * x
    err = math.sqrt(1.0 / sxx) if sigma is not None else 0.0
    if n >= 2:
        scatter = math.sqrt(float(np.sum(w * res**2)) / (n - 1) / sxx)
        err = max(err, scatter) if sigma is not None else scatter
    else:
        err = err if sigma is not None else math.nan
    sst = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(np.sum(res**2)) / sst if sst > 0 else math.nan
    return OriginLine(B, err, r2, n)


def growth_rate(z, theta, z_min: float = 0.0, z_max: float | None = None,
                theta_max: float = THETA_FIT_MAX) -> tuple[float, float]:
    """Slope (1/d) of ln(theta / sign(theta_0)) against depth z: least squares over
    z_min <= z <= z_max, while theta keeps the sign of its first sample and |theta| <=
    ``theta_max``. A tilt that is restored (theta falls back to zero) gives a negative rate;
    one that grows, a positive rate. Returns (rate, its standard error)."""
    z, th = np.asarray(z, float), np.asarray(theta, float)
    if th.size == 0 or th[0] == 0:
        return math.nan, math.nan
    y = th * np.sign(th[0])
    stop = np.nonzero((y <= 0) | (y > theta_max) | ~np.isfinite(y))[0]
    end = int(stop[0]) if stop.size else z.size
    sel = np.zeros(z.size, bool)
    sel[:end] = True
    sel &= z >= z_min
    if z_max is not None:
        sel &= z <= z_max
    if sel.sum() < 3:
        return math.nan, math.nan
    zz, ly = z[sel], np.log(y[sel])
    A = np.vstack([zz, np.ones_like(zz)]).T
    coef, *_ = np.linalg.lstsq(A, ly, rcond=None)
    r = ly - A @ coef
    dof = max(zz.size - 2, 1)
    cov = np.linalg.pinv(A.T @ A) * float(r @ r) / dof
    return float(coef[0]), float(math.sqrt(max(cov[0, 0], 0.0)))


def critical_slope_from(slopes, rates, threshold: float = 0.0) -> float:
    """The slope s at which the growth rate first rises through ``threshold`` and stays above
    it: linear interpolation between the last s with rate <= threshold and the next one; NaN
    when every rate is above (no stable shape) or none is."""
    s, r = np.asarray(slopes, float), np.asarray(rates, float)
    ok = np.isfinite(s) & np.isfinite(r)
    s, r = s[ok], r[ok]
    order = np.argsort(s)
    s, r = s[order], r[order]
    below = np.nonzero(r <= threshold)[0]
    if below.size == 0 or below[-1] == s.size - 1:
        return math.nan
    i = int(below[-1])
    s0, s1, r0, r1 = s[i], s[i + 1], r[i], r[i + 1]
    return float(s0 + (threshold - r0) * (s1 - s0) / (r1 - r0))


def side_drag(z, v, force, z_min: float = 0.0) -> tuple[float, float]:
    """h of F = c0 + c1 z + h v^2 (least squares over z >= z_min): the drag coefficient of
    one part of the surface from its vertical contact force; returns (h, standard error)."""
    z, v, F = (np.asarray(a, float) for a in (z, v, force))
    sel = (z >= z_min) & np.isfinite(F) & np.isfinite(v)
    if sel.sum() < 5:
        return math.nan, math.nan
    A = np.vstack([np.ones(int(sel.sum())), z[sel], v[sel] ** 2]).T
    coef, *_ = np.linalg.lstsq(A, F[sel], rcond=None)
    r = F[sel] - A @ coef
    cov = np.linalg.pinv(A.T @ A) * float(r @ r) / max(sel.sum() - 3, 1)
    return float(coef[2]), float(math.sqrt(max(cov[2, 2], 0.0)))


# -- checks ----------------------------------------------------------------------------------
def _f(x, n=2):
    return "nan" if x is None or not np.isfinite(x) else f"{x:.{n}f}"


def check_fits(table) -> list[Check]:
    """``table``: one row per shape with h_global, h_acceleration, h_energy and their *_err."""
    out = []
    h = table["h_global"].to_numpy(float)
    out.append(Check("h0_positive", "every shape's fitted drag coefficient h0 (global fit) is "
                     "positive", bool(len(h) and np.all(h > 0)),
                     ", ".join(f"{k}: {_f(v)}" for k, v in zip(table.index, h))))
    bad, detail = [], []
    for key, r in table.iterrows():
        pairs = []
        for m in ("acceleration", "energy"):
            a, ea = r.get(f"h_{m}", math.nan), r.get(f"h_{m}_err", math.nan)
            g, eg = r["h_global"], r["h_global_err"]
            if not (np.isfinite(a) and np.isfinite(g)):
                bad.append(f"{key} ({m} missing)")
                continue
            zsc = abs(a - g) / math.sqrt(np.nan_to_num(ea) ** 2 + np.nan_to_num(eg) ** 2 or 1e-300)
            pairs.append(f"{m[:5]} {zsc:.1f}σ")
            if zsc > AGREE_Z:
                bad.append(f"{key} ({m} {zsc:.1f}σ)")
        detail.append(f"{key}: " + ", ".join(pairs))
    out.append(Check("methods_agree", f"the three fit methods agree on h for every shape: "
                     f"|h_method - h_global| <= {AGREE_Z:g} combined standard errors",
                     not bad, "; ".join(detail) + (f". Out: {', '.join(bad)}" if bad else "")))
    return out


def check_line(line: OriginLine, circles) -> list[Check]:
    """``circles``: (D, h0) pairs in increasing D."""
    out = [Check("line_through_origin", f"h0 = B0 I[C] through the origin for circles, ogives "
                 f"and triangles (sides only): R^2 >= {R2_MIN:g}",
                 bool(np.isfinite(line.r2) and line.r2 >= R2_MIN),
                 f"B0 = {_f(line.slope, 3)} ± {_f(line.stderr, 3)} m/d², R² = {_f(line.r2, 3)} "
                 f"over {line.n} shapes")]
    if len(circles) >= 2:
        hs = [h for _, h in circles]
        out.append(Check("circles_rise", "among circles of equal mass h0 rises with the diameter",
                         bool(np.all(np.diff(hs) > 0)),
                         ", ".join(f"D = {D:g} d: {_f(h)}" for D, h in circles)))
    return out


def check_ratios(name: str, statement: str, keys, measured, predicted, decreasing=True):
    """Ordering and closeness of measured ratios (first entry 1) to predicted ones."""
    m, p = np.asarray(measured, float), np.asarray(predicted, float)
    detail = ", ".join(f"{k}: {_f(a)} (model {_f(b)})" for k, a, b in zip(keys, m, p))
    order = bool(len(m) >= 2 and np.all(np.isfinite(m)) and
                 np.all(np.diff(m) < 0 if decreasing else np.diff(m) > 0))
    close = bool(len(m) >= 2 and np.all(np.abs(m - p) <= RATIO_TOL))
    return [Check(f"{name}_order", f"{statement} falls as predicted (strictly decreasing)", order,
                  detail),
            Check(f"{name}_ratios", f"{statement}: every measured ratio within {RATIO_TOL:g} of "
                  "the model's", close, detail)]


def check_rotation(rates: dict, s_c_meas: float, s_c_model: float) -> list[Check]:
    """``rates``: slope s -> measured growth rate (1/d)."""
    out = []
    if 0.0 in rates:
        r0 = rates[0.0]
        out.append(Check("flat_stable", f"the flat nose (s = 0) is stable: ln(theta/theta0) "
                         f"grows by less than {STABLE_MAX:g} per d", bool(np.isfinite(r0) and r0 < STABLE_MAX),
                         f"growth rate {_f(r0, 3)} 1/d"))
    top = max(rates) if rates else None
    if top is not None and top > 0:
        rt = rates[top]
        out.append(Check("pointed_unstable", f"the most pointed triangle (s = {top:g}) turns "
                         f"away: growth rate > {STABLE_MAX:g} 1/d",
                         bool(np.isfinite(rt) and rt > STABLE_MAX), f"growth rate {_f(rt, 3)} 1/d"))
    if len(rates) >= 3:
        out.append(Check("critical_slope", f"the measured critical slope lies within {SC_TOL:g} "
                         "of the model's (with tip, same family)",
                         bool(np.isfinite(s_c_meas) and np.isfinite(s_c_model)
                              and abs(s_c_meas - s_c_model) <= SC_TOL),
                         f"measured s_c = {_f(s_c_meas)}, model {_f(s_c_model)}"))
    return out
