"""Intruder shapes: 2D rigid plates of uniform areal density (docs/collisional.md).

Frame (docs/theory.md §1.1): x horizontal, z depth **positive downward**, origin at the
centre of mass (COM). The lower boundary ``C(x)`` is the depth of the lowest body point below the
COM at abscissa x. A rotation by ``theta`` about ŷ = ẑ × x̂ maps
``(x, z) -> (x cos(theta) + z sin(theta), -x sin(theta) + z cos(theta))``.

A boundary is a closed chain of pieces (straight segments, elliptic arcs, user curves), each
parametrised by u in [0, 1] and traversed so that the outward normal is ``N = (-z_u, x_u)/|r_u|``
(the bottom runs left to right). A piece belongs to the lower boundary where ``N_z > 0``, i.e.
where the rotated abscissa increases along it. All lengths are in m, masses in kg.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import integrate, optimize

from ..errors import InputError

#: Areal density of the paper's bronze sheet: 8.91 g/cm^3 x 0.23 cm, in kg/m^2.
BRONZE_AREAL_DENSITY = 8910.0 * 0.0023
#: Tip radius of the paper's triangular noses (m).
PAPER_TIP_RADIUS = 1.5e-3

_GL_X, _GL_W = np.polynomial.legendre.leggauss(64)


def rotate(x, z, theta: float):
    """Rotate points (or tangent vectors) by ``theta`` (rad) about ŷ (docs/theory.md §1.1)."""
    c, s = math.cos(theta), math.sin(theta)
    return x * c + z * s, -x * s + z * c


def _positive(name: str, value, allow_zero: bool = False) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: must be a number, got {value!r}") from None
    ok = value >= 0 if allow_zero else value > 0
    if not (math.isfinite(value) and ok):
        rng = ">= 0" if allow_zero else "> 0"
        raise InputError(f"{name}: must be finite and {rng}, got {value}")
    return value


# --------------------------------------------------------------------------------------------
# Boundary pieces
# --------------------------------------------------------------------------------------------
class Segment:
    """Straight edge from ``p0`` to ``p1`` (m)."""

    curved = False

    def __init__(self, p0, p1):
        self.p0 = np.asarray(p0, float)
        self.p1 = np.asarray(p1, float)

    def point(self, u):
        u = np.asarray(u, float)
        return self.p0[0] + u * (self.p1[0] - self.p0[0]), self.p0[1] + u * (self.p1[1] - self.p0[1])

    def deriv(self, u):
        u = np.asarray(u, float)
        d = self.p1 - self.p0
        return np.full_like(u, d[0]), np.full_like(u, d[1])

    def transformed(self, theta=0.0, dx=0.0, dz=0.0):
        """The piece shifted by (dx, dz), then rotated by theta."""
        return Segment(rotate(self.p0[0] + dx, self.p0[1] + dz, theta),
                       rotate(self.p1[0] + dx, self.p1[1] + dz, theta))

    def moments(self):
        return _gl_moments(self, 3)  # polynomial integrands of degree <= 4: 3 nodes are exact


class EllipseArc:
    """Arc ``x = cx - ax cos t, z = cz + az sin t`` for t from t0 to t1 (t0 < t1), rotated by phi.

    With t increasing the arc runs left to right across its bottom (t = pi/2).
    """

    curved = True

    def __init__(self, center, ax, az, t0, t1, phi=0.0):
        self.c = np.asarray(center, float)
        self.ax, self.az, self.t0, self.t1, self.phi = float(ax), float(az), float(t0), float(t1), phi

    def _t(self, u):
        return self.t0 + np.asarray(u, float) * (self.t1 - self.t0)

    def point(self, u):
        t = self._t(u)
        x, z = rotate(-self.ax * np.cos(t), self.az * np.sin(t), self.phi)
        return self.c[0] + x, self.c[1] + z

    def deriv(self, u):
        t, dt = self._t(u), self.t1 - self.t0
        return rotate(self.ax * np.sin(t) * dt, self.az * np.cos(t) * dt, self.phi)

    def transformed(self, theta=0.0, dx=0.0, dz=0.0):
        c = rotate(self.c[0] + dx, self.c[1] + dz, theta)
        return EllipseArc(c, self.ax, self.az, self.t0, self.t1, self.phi + theta)

    def moments(self):
        return _gl_moments(self, 64)  # trigonometric polynomials: 64 nodes reach round-off


class Curve:
    """User curve ``z = f(x)`` for x from x0 to x1 (x0 < x1), shifted by (dx, dz), rotated by phi."""

    curved = True

    def __init__(self, f, x0, x1, df=None, dx=0.0, dz=0.0, phi=0.0):
        self.f, self.df = f, df
        self.x0, self.x1, self.dx, self.dz, self.phi = float(x0), float(x1), dx, dz, phi
        self._h = 1e-6 * (self.x1 - self.x0)

    def _slope(self, x):
        if self.df is not None:
            return np.asarray(self.df(x), float) + 0.0 * x
        h = self._h  # central difference, relative error ~1e-10 for smooth f
        return (np.asarray(self.f(x + h), float) - np.asarray(self.f(x - h), float)) / (2 * h)

    def point(self, u):
        x = self.x0 + np.asarray(u, float) * (self.x1 - self.x0)
        z = np.asarray(self.f(x), float) + 0.0 * x
        xr, zr = rotate(x + self.dx, z + self.dz, self.phi)
        return xr, zr

    def deriv(self, u):
        x = self.x0 + np.asarray(u, float) * (self.x1 - self.x0)
        L = self.x1 - self.x0
        return rotate(np.full_like(x, L), self._slope(x) * L, self.phi)

    def transformed(self, theta=0.0, dx=0.0, dz=0.0):
        if self.phi != 0.0:  # shift in the rotated frame: express it in the curve's frame
            dx, dz = rotate(dx, dz, -self.phi)
        return Curve(self.f, self.x0, self.x1, self.df, self.dx + dx, self.dz + dz, self.phi + theta)

    def moments(self):
        out = np.zeros(5)
        with warnings.catch_warnings():  # a user curve may limit the reachable precision
            warnings.simplefilter("ignore", integrate.IntegrationWarning)
            for k in range(5):
                out[k] = integrate.quad(lambda u: _moment_integrand(self, u)[k], 0.0, 1.0,
                                        epsabs=0.0, epsrel=1e-11, limit=200)[0]
        return out


def _moment_integrand(piece, u):
    """Green's-theorem integrands for [A, Sx, Sz, Ixx, Izz] in the boundary orientation used here."""
    x, z = piece.point(u)
    xu, zu = piece.deriv(u)
    return np.array([z * xu, -0.5 * x**2 * zu, 0.5 * z**2 * xu, -x**3 / 3 * zu, z**3 / 3 * xu])


def _gl_moments(piece, n):
    if n == 64:
        xg, wg = _GL_X, _GL_W
    else:
        xg, wg = np.polynomial.legendre.leggauss(n)
    u = 0.5 * (xg + 1.0)
    return 0.5 * (_moment_integrand(piece, u) @ wg)


# --------------------------------------------------------------------------------------------
# Lower parts of a rotated boundary
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LowerPart:
    """A stretch ``u in [ua, ub]`` of a rotated piece that faces down; x runs from xa to xb."""

    piece: object
    ua: float
    ub: float
    xa: float
    xb: float


def lower_parts(pieces, theta: float = 0.0) -> list[LowerPart]:
    """The downward-facing stretches (N_z > 0) of ``pieces`` rotated by theta, sorted by x."""
    parts = []
    for p in pieces:
        q = p.transformed(theta)
        if not q.curved:
            d = q.p1 - q.p0
            if d[0] > 1e-14 * np.hypot(*d):
                parts.append(LowerPart(q, 0.0, 1.0, q.p0[0], q.p1[0]))
            continue
        for ua, ub in _positive_runs(lambda u, q=q: q.deriv(u)[0], 129):
            xa, xb = float(q.point(ua)[0]), float(q.point(ub)[0])
            if xb > xa:
                parts.append(LowerPart(q, ua, ub, xa, xb))
    parts.sort(key=lambda p: p.xa)
    return parts


def _positive_runs(g, n):
    """Maximal u-intervals of [0, 1] on which g(u) > 0 (sampled on n points, edges refined)."""
    u = np.linspace(0.0, 1.0, n)
    v = np.asarray(g(u), float)
    tol = 1e-12 * max(np.max(np.abs(v)), 1e-300)
    pos = v > tol
    runs, i = [], 0
    while i < n:
        if not pos[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and pos[j + 1]:
            j += 1
        ua = u[i] if i == 0 else _edge(g, u[i], u[i - 1], v[i - 1])
        ub = u[j] if j == n - 1 else _edge(g, u[j], u[j + 1], v[j + 1])
        runs.append((float(ua), float(ub)))
        i = j + 1
    return runs


def _edge(g, u_in, u_out, v_out):
    """Where g turns from positive (at u_in) to non-positive (at u_out)."""
    if v_out < 0:
        a, b = sorted((u_in, u_out))
        return optimize.brentq(lambda t: float(g(np.array(t))), a, b, xtol=1e-15, rtol=1e-15)
    return u_out  # g is (numerically) zero at the sample itself


def eval_lower(parts, x):
    """Lower boundary at x for the sorted lower parts: depth z and tangent (tx, tz) per point.

    Points outside the parts get NaN.
    """
    x = np.atleast_1d(np.asarray(x, float))
    z, tx, tz = (np.full(x.shape, np.nan) for _ in range(3))
    for p in parts:
        m = (x >= p.xa) & (x <= p.xb) & np.isnan(z)
        if not m.any():
            continue
        q = p.piece
        if not q.curved:
            d = q.p1 - q.p0
            u = (x[m] - q.p0[0]) / d[0]
        else:  # x increases monotonically on a lower part: bisection to round-off
            lo, hi = np.full(m.sum(), p.ua), np.full(m.sum(), p.ub)
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                below = q.point(mid)[0] < x[m]
                lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
            u = 0.5 * (lo + hi)
        z[m] = q.point(u)[1]
        tx[m], tz[m] = q.deriv(u)
    return z, tx, tz


# --------------------------------------------------------------------------------------------
# Shapes
# --------------------------------------------------------------------------------------------
class Shape:
    """A convex (or, for user profiles, possibly non-convex) 2D plate of uniform areal density.

    Build from boundary ``pieces`` given in any frame; they are shifted so the COM is the origin.
    Give ``mass`` (kg) or ``areal_density`` (kg/m^2); the default is the paper's bronze sheet.

    Attributes: ``area`` (m^2), ``mass`` (kg), ``areal_density`` (kg/m^2), ``com`` (COM in the
    construction frame, m), ``inertia`` (moment of inertia about the COM, kg m^2), ``pieces``
    (boundary in the COM frame), ``tip`` (lowest point of a sharp nose in the COM frame, or None),
    ``tip_slope`` (its edge slope s, or None).
    """

    name = "shape"
    convex = True

    def __init__(self, pieces, mass=None, areal_density=None, name=None, collision_pieces=None,
                 tip=None, tip_slope=None):
        if name is not None:
            self.name = name
        mom = sum(p.moments() for p in pieces)
        area = float(mom[0])
        if not area > 0:
            raise InputError(f"area: the shape must enclose a positive area, got {area} m^2")
        cx, cz = mom[1] / area, mom[2] / area
        self.area, self.com = area, np.array([cx, cz])
        if mass is not None:
            self.mass = _positive("mass", mass)
            self.areal_density = self.mass / area
        else:
            rho = BRONZE_AREAL_DENSITY if areal_density is None else areal_density
            self.areal_density = _positive("areal_density", rho)
            self.mass = self.areal_density * area
        polar = mom[3] + mom[4] - area * (cx**2 + cz**2)
        self.inertia = float(self.areal_density * polar)
        self.pieces = tuple(p.transformed(0.0, -cx, -cz) for p in pieces)
        cp = pieces if collision_pieces is None else collision_pieces
        self.collision_pieces = tuple(p.transformed(0.0, -cx, -cz) for p in cp)
        self.tip = None if tip is None else np.asarray(tip, float) - self.com
        self.tip_slope = tip_slope

    # -- geometry ------------------------------------------------------------------------
    @property
    def width(self) -> float:
        """Horizontal extent at theta = 0 (m)."""
        lo, hi = self.lower_extent(0.0)
        return float(hi - lo)

    def outline(self, theta: float = 0.0, n: int = 200):
        """Closed outline (x, z) in the COM frame after rotation by theta (n points per curve)."""
        xs, zs = [], []
        for p in self.pieces:
            q = p.transformed(theta)
            u = np.linspace(0.0, 1.0, n if q.curved else 2)
            x, z = q.point(u)
            xs.append(np.atleast_1d(x)[:-1])
            zs.append(np.atleast_1d(z)[:-1])
        x, z = np.concatenate(xs), np.concatenate(zs)
        return np.append(x, x[0]), np.append(z, z[0])

    def _require_convex(self, theta):
        if theta != 0.0 and not self.convex:
            raise InputError(f"{self.name}: rotated lower boundary needs a convex shape; "
                             "this profile is not convex (only theta = 0 is supported)")

    def lower_extent(self, theta: float = 0.0, collision: bool = False):
        """(x_min, x_max) of the lower boundary after rotation by theta (m)."""
        parts = lower_parts(self.collision_pieces if collision else self.pieces, theta)
        return parts[0].xa, max(p.xb for p in parts)

    def lower_boundary(self, x, theta: float = 0.0, slope: bool = False, collision: bool = False):
        """C(x, theta): depth (m, downward) of the lower boundary below the COM after rotating the
        body by theta (rad). NaN outside the body. With ``slope=True`` also return C'(x).

        ``collision=True`` uses the boundary seen by the collisional model (for triangles: the
        sharp nose, docs/theory.md §1.3), otherwise the true outline.
        """
        self._require_convex(theta)
        parts = lower_parts(self.collision_pieces if collision else self.pieces, theta)
        z, tx, tz = eval_lower(parts, x)
        scalar = np.ndim(x) == 0
        with np.errstate(divide="ignore", invalid="ignore"):
            c1 = tz / tx
        if scalar:
            z, c1 = float(z[0]), float(c1[0])
        return (z, c1) if slope else z

    def flipped(self, name=None) -> "Shape":
        """The same plate turned upside down (rotated by pi about its COM); no sharp nose."""
        return Shape([p.transformed(math.pi) for p in self.pieces], mass=self.mass,
                     name=name or f"{self.name} (flipped)")

    def plot(self, ax=None, theta: float = 0.0, offset=(0.0, 0.0), **style):
        """Draw the plate (z down) with its COM; returns the Figure."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(3, 4))
        x, z = self.outline(theta)
        kw = dict(alpha=0.5, edgecolor="k")
        kw.update(style)
        ax.fill(x + offset[0], z + offset[1], **kw)
        ax.plot([offset[0]], [offset[1]], "k+")
        ax.set_aspect("equal")
        if not ax.yaxis_inverted():
            ax.invert_yaxis()
        ax.set_xlabel("x (m)")
        ax.set_ylabel("z (m, down)")
        return ax.figure

    def summary(self) -> dict:
        """Geometric summary in SI units."""
        return {"shape": self.name, "area": self.area, "mass": self.mass,
                "areal_density": self.areal_density, "inertia": self.inertia,
                "width": self.width}

    def poncelet_law(self, f0: float = 0.0, k: float = 0.0, mass=None, g: float = 9.81,
                     B0: float | None = None, tip: bool = True, model=None):
        """Poncelet law f = f0 + k z (N), h = h0 of this shape (kg/m); see
        :func:`granimpact.models.collisional.poncelet_law`."""
        from .collisional import poncelet_law

        return poncelet_law(self, f0=f0, k=k, mass=mass, g=g, B0=B0, tip=tip, model=model)


class Circle(Shape):
    """Disk of diameter D (m), COM at its centre."""

    name = "circle"

    def __init__(self, diameter, mass=None, areal_density=None):
        self.diameter = _positive("diameter", diameter)
        R = self.diameter / 2
        super().__init__([EllipseArc((0.0, 0.0), R, R, 0.0, 2 * math.pi)], mass, areal_density)


class Ogive(Shape):
    """Half-ellipse nose (semi-axis a along the motion, b = D/2 across) with a rectangular tail.

    Parameters: ``aspect`` a/b (> 0), ``width`` D (m), ``tail`` L (m, >= 0).
    """

    name = "ogive"

    def __init__(self, aspect, width, tail=0.0, mass=None, areal_density=None):
        self.aspect = _positive("aspect", aspect)
        self.diameter = _positive("width", width)
        self.tail = _positive("tail", tail, allow_zero=True)
        self.b = self.diameter / 2
        self.a = self.aspect * self.b
        b, L = self.b, self.tail
        pieces = [EllipseArc((0.0, 0.0), b, self.a, 0.0, math.pi)]
        corners = [(b, 0.0), (b, -L), (-b, -L), (-b, 0.0)] if L > 0 else [(b, 0.0), (-b, 0.0)]
        pieces += [Segment(p, q) for p, q in zip(corners[:-1], corners[1:])]
        super().__init__(pieces, mass, areal_density)


def _triangle_nose(s, W, r):
    """Corner points and arc of a rounded triangular nose in the base frame (base at z = 0)."""
    H = s * W / 2
    if s == 0 or r == 0:
        return H, None, 0.0
    root = math.sqrt(1 + s * s)
    xt = r * s / root
    if xt >= W / 2:
        raise InputError(f"tip_radius: {r} m is too large for width {W} m and slope {s}; "
                         f"must be < {W / 2 * root / s} m")
    zc = H - r * root
    half = math.atan2(1.0, s)  # half angle alpha, s = cot(alpha)
    cut = r * r * s - 0.5 * r * r * (math.pi - 2 * half)
    return H, (zc, half, xt, zc + r / root), cut


def triangle_nose_area(slope: float, width: float, tip_radius: float = PAPER_TIP_RADIUS) -> float:
    """Area (m^2) of a triangular nose of slope s and base width W with a rounded tip."""
    return slope * width * width / 4 - _triangle_nose(slope, width, tip_radius)[2]


class Triangle(Shape):
    """Triangular nose of edge slope s (s = cot of the half angle) on a rectangular tail.

    Parameters: ``slope`` s (>= 0), ``width`` W (m), and either ``tail`` L (m) or total ``area``
    A (m^2; the tail length then follows), ``tip_radius`` r (m) rounding the tip (geometry only:
    the collisional functionals use the sharp nose, the tip is modelled by a tip drag).
    """

    name = "triangle"

    def __init__(self, slope, width, tail=None, area=None, tip_radius=PAPER_TIP_RADIUS,
                 mass=None, areal_density=None):
        self.slope = _positive("slope", slope, allow_zero=True)
        self.half_angle = math.atan2(1.0, self.slope)  # rad; not the force-law exponent alpha
        W = self.W = _positive("width", width)
        r = self.tip_radius = _positive("tip_radius", tip_radius, allow_zero=True)
        H, arc, cut = _triangle_nose(self.slope, W, r)
        self.nose_area = self.slope * W * W / 4 - cut
        if (tail is None) == (area is None):
            raise InputError("triangle: give exactly one of tail (m) or area (m^2)")
        if area is not None:
            area = _positive("area", area)
            L = (area - self.nose_area) / W
            if L < -1e-12 * W:
                raise InputError(f"area: {area} m^2 cannot fit the nose (area {self.nose_area:.6g} "
                                 f"m^2 for slope {self.slope}, width {W} m); area must be >= the "
                                 "nose area, or lower the slope")
            L = max(L, 0.0)
        else:
            L = _positive("tail", tail, allow_zero=True)
        self.tail = L
        sharp = [(-W / 2, 0.0), (0.0, H), (W / 2, 0.0)]
        top = [(W / 2, -L), (-W / 2, -L)] if L > 0 else []
        if self.slope == 0:
            sharp = [(-W / 2, 0.0), (W / 2, 0.0)]
        poly = sharp + top
        collision = [Segment(p, q) for p, q in zip(poly, poly[1:] + poly[:1])]
        if arc is None:
            pieces, tip = collision, (0.0, H)
        else:
            zc, half, xt, zt = arc
            pts_l = [(-W / 2, 0.0), (-xt, zt)]
            pts_r = [(xt, zt), (W / 2, 0.0)] + top + [(-W / 2, 0.0)]
            pieces = [Segment(*pts_l), EllipseArc((0.0, zc), r, r, half, math.pi - half)]
            pieces += [Segment(p, q) for p, q in zip(pts_r[:-1], pts_r[1:])]
            tip = (0.0, zc + r)
        if self.slope == 0:
            tip = None
        super().__init__(pieces, mass, areal_density, collision_pieces=collision, tip=tip,
                         tip_slope=self.slope if self.slope > 0 else None)
        #: Depth of the sharp apex below the COM (m), used by the closed-form J_theta.
        self.apex_depth = H - self.com[1]


def _convex_check(x, z):
    """Signed turning of a closed polygon: +1/-1 if convex (collinear points allowed), else 0."""
    dx1, dz1 = np.roll(x, -1) - x, np.roll(z, -1) - z
    cross = dx1 * np.roll(dz1, -1) - dz1 * np.roll(dx1, -1)
    scale = np.max(np.abs(cross)) if cross.size else 0.0
    if np.all(cross >= -1e-12 * scale):
        return 1
    if np.all(cross <= 1e-12 * scale):
        return -1
    return 0


class ConvexPolygon(Shape):
    """Convex polygon from ``vertices`` [(x, z), ...] in m (z down), in either orientation."""

    name = "polygon"

    def __init__(self, vertices, mass=None, areal_density=None):
        v = np.asarray(vertices, float)
        if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3 or not np.all(np.isfinite(v)):
            raise InputError("vertices: need at least 3 finite (x, z) points in m")
        keep = np.hypot(*(np.roll(v, -1, axis=0) - v).T) > 0
        v = v[keep]
        turn = _convex_check(v[:, 0], v[:, 1]) if len(v) >= 3 else 0
        if turn == 0:
            raise InputError("vertices: the polygon is not convex (or is degenerate); "
                             "a convex polygon is required")
        # the boundary convention here has cross < 0 in (x, z) (bottom run left to right)
        if turn > 0:
            v = v[::-1]
        self.vertices = v
        pieces = [Segment(p, q) for p, q in zip(v, np.roll(v, -1, axis=0))]
        super().__init__(pieces, mass, areal_density)


class Profile(Shape):
    """User nose ``z = C(x)`` (m, downward) on [-W/2, W/2], vertical sides and a flat top.

    The top is at ``min(C(-W/2), C(W/2)) - tail``. ``dC`` (optional) is C'(x). Non-convex
    profiles are accepted; for them only theta = 0 quantities are available.
    """

    name = "profile"

    def __init__(self, C, width, tail=0.0, dC=None, mass=None, areal_density=None):
        W = self.W = _positive("width", width)
        L = _positive("tail", tail, allow_zero=True)
        self.C, self.dC = C, dC
        xs = np.linspace(-W / 2, W / 2, 401)
        zs = np.asarray(C(xs), float) + 0.0 * xs
        if not np.all(np.isfinite(zs)):
            raise InputError("C: the profile must be finite on [-W/2, W/2]")
        zl, zr = zs[0], zs[-1]
        ztop = min(zl, zr) - L
        if np.any(zs <= ztop):
            raise InputError("tail: the profile rises above the top; increase tail (m)")
        second = zs[2:] - 2 * zs[1:-1] + zs[:-2]
        self.convex = bool(np.all(second <= 1e-9 * max(np.ptp(zs), W) / len(xs)))
        pieces = [Curve(C, -W / 2, W / 2, dC)]
        corners = [(W / 2, zr), (W / 2, ztop), (-W / 2, ztop), (-W / 2, zl)]
        pieces += [Segment(p, q) for p, q in zip(corners[:-1], corners[1:])
                   if math.hypot(q[0] - p[0], q[1] - p[1]) > 0]
        super().__init__(pieces, mass, areal_density)
