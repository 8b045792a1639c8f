"""Intruder shapes: 2D rigid plates of uniform areal density (docs/collisional.md).

Frame: x horizontal, z depth **positive downward**, origin at the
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

from ..._util.validation import check_positive
from ...errors import InputError
from .boundary import (  # noqa: F401  (re-exported: the public names of this topic)
    BRONZE_AREAL_DENSITY, Curve, EllipseArc, LowerPart, PAPER_TIP_RADIUS, Segment, eval_lower,
    lower_parts, rotate
)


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
            self.mass = check_positive("mass", mass)
            self.areal_density = self.mass / area
        else:
            rho = BRONZE_AREAL_DENSITY if areal_density is None else areal_density
            self.areal_density = check_positive("areal_density", rho)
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
        sharp nose), otherwise the true outline.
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
        from ..._util.plotting import new_axes

        if ax is None:
            ax = new_axes((3, 4))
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

    @property
    def summary(self) -> dict:
        """Geometric summary in SI units."""
        return {"shape": self.name, "area": self.area, "mass": self.mass,
                "areal_density": self.areal_density, "inertia": self.inertia,
                "width": self.width}


class Circle(Shape):
    """Disk of diameter D (m), COM at its centre."""

    name = "circle"

    def __init__(self, diameter, mass=None, areal_density=None):
        self.diameter = check_positive("diameter", diameter)
        R = self.diameter / 2
        super().__init__([EllipseArc((0.0, 0.0), R, R, 0.0, 2 * math.pi)], mass, areal_density)


class Ogive(Shape):
    """Half-ellipse nose (semi-axis a along the motion, b = D/2 across) with a rectangular tail.

    Parameters: ``aspect`` a/b (> 0), ``width`` D (m), ``tail`` L (m, >= 0).
    """

    name = "ogive"

    def __init__(self, aspect, width, tail=0.0, mass=None, areal_density=None):
        self.aspect = check_positive("aspect", aspect)
        self.diameter = check_positive("width", width)
        self.tail = check_positive("tail", tail, allow_zero=True)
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
        self.slope = check_positive("slope", slope, allow_zero=True)
        self.half_angle = math.atan2(1.0, self.slope)  # rad; not the force-law exponent alpha
        W = self.W = check_positive("width", width)
        r = self.tip_radius = check_positive("tip_radius", tip_radius, allow_zero=True)
        H, arc, cut = _triangle_nose(self.slope, W, r)
        self.nose_area = self.slope * W * W / 4 - cut
        if (tail is None) == (area is None):
            raise InputError("triangle: give exactly one of tail (m) or area (m^2)")
        if area is not None:
            area = check_positive("area", area)
            L = (area - self.nose_area) / W
            if L < -1e-12 * W:
                raise InputError(f"area: {area} m^2 cannot fit the nose (area {self.nose_area:.6g} "
                                 f"m^2 for slope {self.slope}, width {W} m); area must be >= the "
                                 "nose area, or lower the slope")
            L = max(L, 0.0)
        else:
            L = check_positive("tail", tail, allow_zero=True)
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
        W = self.W = check_positive("width", width)
        L = check_positive("tail", tail, allow_zero=True)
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
