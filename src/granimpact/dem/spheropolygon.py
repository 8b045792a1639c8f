"""Rigid intruder shapes for the DEM: spheropolygons (rounded convex polygons), in DEM units.

A spheropolygon is the set of points within a rounding radius ``r`` of a convex *core* polygon
(the Minkowski sum of the polygon and a disk of radius r). One vertex gives a disk, two a
stadium; triangles with a rounded tip, flat bottoms, rectangles and polygonised ogives or user
noses are all spheropolygons.

Frame and units. Body frame with the origin at the centre of mass (COM), x to the right,
**y up**, core vertices counter-clockwise; lengths in d (the mean grain diameter), masses in m
(the mean grain mass), moments of inertia in m d^2. A body at orientation ``phi`` (rad,
counter-clockwise) maps a body point b to world ``X + R(phi) b``.

Conversion from the collisional model's frame (`granimpact.models.collisional.shapes`: metres, z depth
positive *down*, its own rotation sense) is :func:`model_to_dem`:
``(x, y) = (x_m, -z_m) / length_scale``. The model rotation by theta,
``(x, z) -> (x cos + z sin, -x sin + z cos)``, becomes ``(x, y) -> R(theta) (x, y)`` under this
map, so a model tilt ``theta`` is the DEM orientation ``phi = +theta`` (counter-clockwise as
seen with y up), and the model's torque about y-hat is the DEM torque about z-hat (out of the
page). A nose that points down in the model (largest z) points down in the DEM (lowest y).

Mass properties are exact for uniform areal density: the body splits into the core polygon,
one r-wide rectangle on each edge and one circular sector at each vertex, the sectors together
forming one disk (area ``A + P r + pi r^2``, P the core perimeter).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError

#: Areal density of the mean grain: a disk of diameter d has mass m, so 4 / pi m/d^2.
GRAIN_AREAL_DENSITY = 4.0 / math.pi


def model_to_dem(x_m, z_m, length_scale: float):
    """Model-frame points (m, z down) to DEM body-frame points (d, y up)."""
    return np.asarray(x_m, float) / length_scale, -np.asarray(z_m, float) / length_scale


def model_theta_to_phi(theta: float) -> float:
    """DEM orientation (rad, counter-clockwise, y up) of a model tilt ``theta`` (rad)."""
    return float(theta)


def rotation(phi: float) -> np.ndarray:
    """Counter-clockwise rotation matrix R(phi) of the DEM frame."""
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s], [s, c]])


def _check_number(name: str, value, lo: float = 0.0, strict: bool = True) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: must be a number, got {value!r}") from None
    ok = v > lo if strict else v >= lo
    if not (math.isfinite(v) and ok):
        raise InputError(f"{name}: must be finite and {'>' if strict else '>='} {lo}, got {v}")
    return v


def edge_normals(v: np.ndarray) -> np.ndarray:
    """Outward unit normals of the edges v_k -> v_{k+1} of a counter-clockwise polygon."""
    e = np.roll(v, -1, axis=0) - v
    L = np.hypot(e[:, 0], e[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        n = np.stack([e[:, 1], -e[:, 0]], axis=1) / L[:, None]
    return np.where(np.isfinite(n), n, 0.0)


def spheropolygon_moments(v: np.ndarray, r: float) -> tuple[float, np.ndarray, float]:
    """Area, centroid and polar second moment about the centroid (unit areal density) of the
    spheropolygon with counter-clockwise core vertices ``v`` (any number >= 1) and rounding r."""
    v = np.asarray(v, float)
    n = len(v)
    x, y = v[:, 0], v[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cr = x * y1 - x1 * y
    a = 0.5 * cr.sum()
    s = np.array([((x + x1) * cr).sum() / 6.0, ((y + y1) * cr).sum() / 6.0])
    j = (cr * (x * x + x * x1 + x1 * x1 + y * y + y * y1 + y1 * y1)).sum() / 12.0
    if r > 0.0:
        e = np.roll(v, -1, axis=0) - v
        L = np.hypot(e[:, 0], e[:, 1])
        nrm = edge_normals(v)
        # rectangles L x r on the edges
        ar = L * r
        cen = 0.5 * (v + np.roll(v, -1, axis=0)) + 0.5 * r * nrm
        a += ar.sum()
        s += (ar[:, None] * cen).sum(axis=0)
        j += (ar * (L * L + r * r) / 12.0 + ar * (cen**2).sum(axis=1)).sum()
        # sectors at the vertices, from the normal of the edge before to that of the edge after
        if n == 1:
            alpha = np.array([2.0 * math.pi])
            bis = np.zeros((1, 2))
        else:
            n0, n1 = np.roll(nrm, 1, axis=0), nrm
            alpha = np.arctan2(n0[:, 0] * n1[:, 1] - n0[:, 1] * n1[:, 0], (n0 * n1).sum(axis=1))
            alpha = np.where(alpha < 0, alpha + 2 * math.pi, alpha)  # n = 2: each sector is pi
            b = n0 + n1
            bl = np.hypot(b[:, 0], b[:, 1])
            # antiparallel normals (n = 2): the bisector is n0 turned by +90 degrees
            perp = np.stack([-n0[:, 1], n0[:, 0]], axis=1)
            safe = bl > 1e-12
            bis = np.where(safe[:, None], b / np.where(safe, bl, 1.0)[:, None], perp)
        asec = 0.5 * alpha * r * r
        s_apex = (2.0 / 3.0) * r**3 * np.sin(0.5 * alpha)[:, None] * bis
        a += asec.sum()
        s += (asec[:, None] * v + s_apex).sum(axis=0)
        j += (alpha * r**4 / 4.0 + 2.0 * (v * s_apex).sum(axis=1) + asec * (v**2).sum(axis=1)).sum()
    c = s / a
    return float(a), c, float(j - a * (c @ c))


def _convex_ccw(v: np.ndarray, name: str) -> np.ndarray:
    """Orient counter-clockwise, check convexity, and drop repeated and collinear points."""
    return _convex_ccw_index(v, name)[0]


def _convex_ccw_index(v: np.ndarray, name: str):
    """`_convex_ccw` and the indices of the kept points in the (re-oriented) input."""
    v = np.asarray(v, float)
    if v.ndim != 2 or v.shape[1] != 2 or len(v) < 1 or not np.all(np.isfinite(v)):
        raise InputError(f"{name}: need finite (x, y) points in d, shape (n, 2) with n >= 1")
    idx = np.arange(len(v))
    if len(v) >= 2:
        keep = np.hypot(*(np.roll(v, -1, axis=0) - v).T) > 1e-12 * max(np.ptp(v), 1e-300)
        v, idx = (v[keep], idx[keep]) if keep.any() else (v[:1], idx[:1])
    if len(v) < 3:
        return v, idx
    def turning(v):  # sine of the turning angle at each vertex (edge before -> edge after)
        e = np.roll(v, -1, axis=0) - v
        e0 = np.roll(e, 1, axis=0)
        return (e0[:, 0] * e[:, 1] - e0[:, 1] * e[:, 0]) / (np.hypot(*e0.T) * np.hypot(*e.T))

    turn = turning(v)
    if np.all(turn <= 1e-10):
        v, idx = v[::-1].copy(), idx[::-1].copy()
        turn = turning(v)
    if np.any(turn < -1e-10) or np.count_nonzero(turn > 1e-10) < 3:
        raise InputError(f"{name}: the polygon is not convex (or is degenerate); "
                         "a convex polygon is required")
    # a straight angle would tie two edges in the closest-point search: merge them
    keep = turn > 1e-10
    return v[keep], idx[keep]


def inset(v: np.ndarray, r: float) -> np.ndarray:
    """Core of a counter-clockwise convex polygon moved inward by r on every edge, so that the
    spheropolygon (core, r) has the same straight edges as ``v`` and its corners rounded by r."""
    if r == 0.0:
        return v.copy()
    if len(v) < 3:
        raise InputError("rounding: an inset needs a polygon with at least 3 vertices")
    nrm = edge_normals(v)
    n0 = np.roll(nrm, 1, axis=0)
    core = v - r * (n0 + nrm) / (1.0 + (n0 * nrm).sum(axis=1))[:, None]
    e_old = np.roll(v, -1, axis=0) - v
    e_new = np.roll(core, -1, axis=0) - core
    if np.any((e_old * e_new).sum(axis=1) < -1e-12 * (e_old**2).sum(axis=1)):
        raise InputError(f"rounding: {r} d is too large for this polygon (an edge would vanish); "
                         "lower the rounding radius")
    return core


@dataclass
class Spheropolygon:
    """A rigid rounded convex polygon in DEM units (see the module docstring for the frame).

    Attributes: ``vertices`` (n, 2) core vertices in the body frame (COM origin, CCW, d);
    ``normals`` (n, 2) outward unit normal of edge k (v_k -> v_{k+1}); ``rounding`` r (d);
    ``mass`` (m); ``inertia`` about the COM (m d^2); ``area`` (d^2); ``bounding_radius`` (d,
    largest distance of a surface point from the COM); ``core_radius`` (d, largest |v_k|);
    ``feature_region`` (2n,) int: region of feature f (f < n: edge f, f >= n: vertex f - n);
    ``region_names``; ``origin`` (2,) position of the COM in the construction frame (d).
    """

    vertices: np.ndarray
    rounding: float
    mass: float
    inertia: float
    area: float
    feature_region: np.ndarray
    region_names: tuple
    origin: np.ndarray
    name: str = "polygon"
    normals: np.ndarray = field(init=False)

    def __post_init__(self):
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float64)
        self.normals = np.ascontiguousarray(edge_normals(self.vertices))
        self.feature_region = np.ascontiguousarray(self.feature_region, dtype=np.int64)

    # -- constructors ----------------------------------------------------------------
    @classmethod
    def from_core(cls, core, rounding: float = 0.0, mass: float | None = None,
                  areal_density: float | None = None, feature_region=None,
                  region_names=("surface",), name: str = "polygon") -> "Spheropolygon":
        """From core vertices (d, any orientation, convex) and rounding r (d). Give ``mass``
        (m) or ``areal_density`` (m/d^2; default the grains', 4/pi)."""
        r = _check_number("rounding", rounding, strict=False)
        v = _convex_ccw(core, "vertices")
        if len(v) < 3 and r == 0.0:
            raise InputError("rounding: a body with fewer than 3 core vertices needs rounding > 0")
        a, c, j = spheropolygon_moments(v, r)
        if mass is not None:
            m = _check_number("mass", mass)
        else:
            rho = GRAIN_AREAL_DENSITY if areal_density is None else areal_density
            m = _check_number("areal_density", rho) * a
        nf = 2 * len(v)
        reg = np.zeros(nf, np.int64) if feature_region is None else np.asarray(feature_region)
        if reg.shape != (nf,) or reg.min() < 0 or reg.max() >= len(region_names):
            raise InputError(f"feature_region: need {nf} labels in [0, {len(region_names)})")
        return cls(v - c, r, m, m / a * j, a, reg, tuple(region_names), c, name)

    @classmethod
    def polygon(cls, vertices, rounding: float = 0.0, inset_core: bool = True,
                **kw) -> "Spheropolygon":
        """Convex polygon ``vertices`` (d). With ``inset_core`` (default) they are the sharp
        outline: the core is moved inward by ``rounding`` so the body keeps the given edges and
        lies inside the given polygon; otherwise they are the core itself."""
        v = _convex_ccw(vertices, "vertices")
        r = _check_number("rounding", rounding, strict=False)
        core = inset(v, r) if inset_core else v
        return cls.from_core(core, r, **kw)

    @classmethod
    def regular(cls, n: int, circumradius: float, rounding: float = 0.0, angle: float = 0.0,
                **kw) -> "Spheropolygon":
        """Regular n-gon core of ``circumradius`` (d), first vertex at ``angle`` (rad), grown
        outward by ``rounding`` (d). n = 1 with rounding R is a disk of radius R."""
        if int(n) != n or n < 1:
            raise InputError(f"n: the number of vertices must be an integer >= 1, got {n}")
        R = _check_number("circumradius", circumradius, strict=int(n) > 1)
        t = angle + 2 * math.pi * np.arange(int(n)) / int(n)
        kw.setdefault("name", f"{int(n)}-gon")
        return cls.from_core(np.stack([R * np.cos(t), R * np.sin(t)], axis=1), rounding, **kw)

    @classmethod
    def rectangle(cls, width: float, height: float, rounding: float = 0.0,
                  **kw) -> "Spheropolygon":
        """Axis-aligned rectangle of outer ``width`` x ``height`` (d), corners rounded by r."""
        w = _check_number("width", width) / 2
        h = _check_number("height", height) / 2
        kw.setdefault("name", "rectangle")
        return cls.polygon([(-w, -h), (w, -h), (w, h), (-w, h)], rounding, **kw)

    @classmethod
    def triangle(cls, slope: float, width: float, tail: float = 0.0, tip_radius: float = 0.0,
                 **kw) -> "Spheropolygon":
        """Triangular nose pointing down (edge slope s, base ``width`` W in d) on a rectangular
        tail of length ``tail`` (d) above it; every corner rounded by ``tip_radius`` (d), which
        is the tip's radius of curvature. Regions: left side, right side, tip, tail (s = 0:
        bottom, tail)."""
        s = _check_number("slope", slope, strict=False)
        W = _check_number("width", width)
        L = _check_number("tail", tail, strict=False)
        r = _check_number("tip_radius", tip_radius, strict=False)
        if s == 0 and L == 0:
            raise InputError("tail: a flat (slope 0) triangle needs tail > 0 d")
        H = s * W / 2
        top = [(W / 2, L), (-W / 2, L)] if L > 0 else []
        if s > 0:
            pts = [(-W / 2, 0.0), (0.0, -H), (W / 2, 0.0)] + top
            names = ("left", "right", "tip", "tail")
            n = len(pts)
            edges = [0, 1] + [3] * (n - 2)            # edge 0 left side, edge 1 right side
            verts = [0, 2, 1] + [3] * (n - 3)         # vertex 0 base-left, 1 tip, 2 base-right
            if L == 0:
                verts = [0, 2, 1]
        else:
            pts = [(-W / 2, 0.0), (W / 2, 0.0)] + top
            names = ("bottom", "tail")
            edges = [0, 1, 1, 1]
            verts = [0, 0, 1, 1]
        kw.setdefault("name", "triangle")
        return cls.polygon(pts, r, feature_region=edges + verts, region_names=names, **kw)

    @classmethod
    def from_shape(cls, shape, length_scale: float, rounding: float | None = None,
                   n_vertices: int = 64, fit: str = "area", mass: float | None = None,
                   areal_density: float | None = None) -> "Spheropolygon":
        """The DEM body of a `granimpact.models.collisional.shapes` object (Circle, Ogive, Triangle,
        ConvexPolygon, Profile), with ``length_scale`` metres per d.

        ``rounding`` (d): default the tip radius for a Triangle, else 0. Curved outlines are
        polygonised with about ``n_vertices`` vertices on the curves (points on the curve, so
        the polygon is inscribed); ``fit="area"`` then scales the core about its centroid so
        the body's area equals the shape's (keeps mass at equal density), ``fit="inscribed"``
        keeps the body inside the true outline. Straight outlines are exact. The core is
        always inset by the rounding, so rounding never grows the outline. Mass: ``mass`` (m),
        else ``areal_density`` (m/d^2, default the grains')."""
        from ..models.collisional import shapes as ms

        Ls = _check_number("length_scale", length_scale)
        if fit not in ("area", "inscribed"):
            raise InputError(f"fit: must be 'area' or 'inscribed', got {fit!r}")
        kw = dict(mass=mass, areal_density=areal_density)
        if isinstance(shape, ms.Triangle):
            r = shape.tip_radius / Ls if rounding is None else rounding
            return cls.triangle(shape.slope, shape.W / Ls, shape.tail / Ls, r, **kw)
        r = 0.0 if rounding is None else _check_number("rounding", rounding, strict=False)
        if isinstance(shape, ms.ConvexPolygon):
            x, y = model_to_dem(shape.vertices[:, 0], shape.vertices[:, 1], Ls)
            return cls.polygon(np.stack([x, y], axis=1), r, name="polygon", **kw)
        if not isinstance(shape, ms.Shape):
            raise InputError(f"shape: expected a granimpact.models.collisional.shapes object, got {type(shape).__name__}")
        if not shape.convex:
            raise InputError(f"shape: {shape.name} is not convex; a DEM body must be convex")
        nv = int(n_vertices)
        if nv < 3:
            raise InputError(f"n_vertices: must be >= 3, got {n_vertices}")
        pts, reg = _sample_outline(shape, nv)
        x, y = model_to_dem(pts[:, 0], pts[:, 1], Ls)
        # the model runs its bottom left to right (clockwise with z down): with y up that is
        # counter-clockwise, so edge k (v_k -> v_{k+1}) is the model edge that starts at v_k
        v, idx = _convex_ccw_index(np.stack([x, y], axis=1), "outline")
        if len(idx) > 1 and (np.diff(idx) < 0).sum() > 1:
            raise InputError("outline: unexpected orientation of the polygonised outline")
        edge_reg = reg[idx]  # a merged (collinear) edge keeps the label of its first part
        core = inset(v, r)
        if fit == "area":
            # scale the core by q about its centroid: q^2 A + q P r + pi r^2 = target area
            ca, c, _ = spheropolygon_moments(core, 0.0)
            cp = _perimeter(core)
            a0 = shape.area / Ls**2
            q = (-cp * r + math.sqrt((cp * r) ** 2 + 4 * ca * (a0 - math.pi * r * r))) / (2 * ca)
            core = c + q * (core - c)
        names = ("nose", "tail") if isinstance(shape, (ms.Ogive, ms.Profile)) else ("surface",)
        if names == ("surface",):
            edge_reg = np.zeros_like(edge_reg)
        prev = np.roll(edge_reg, 1)
        vert_reg = np.minimum(prev, edge_reg)  # a corner between nose and tail counts as nose
        return cls.from_core(core, r, feature_region=np.concatenate([edge_reg, vert_reg]),
                             region_names=names, name=shape.name, **kw)

    # -- geometry --------------------------------------------------------------------
    @property
    def n(self) -> int:
        return len(self.vertices)

    @property
    def core_radius(self) -> float:
        return float(np.max(np.hypot(self.vertices[:, 0], self.vertices[:, 1])))

    @property
    def bounding_radius(self) -> float:
        return self.core_radius + self.rounding

    @property
    def perimeter(self) -> float:
        """Perimeter of the rounded outline (d)."""
        return _perimeter(self.vertices) + 2 * math.pi * self.rounding

    def feature_name(self, f: int) -> str:
        """'edge k' or 'vertex k' for feature id f."""
        return f"edge {f}" if f < self.n else f"vertex {f - self.n}"

    def region(self, f: int) -> str:
        return self.region_names[int(self.feature_region[f])]

    def lowest_point(self, phi: float = 0.0) -> float:
        """y of the lowest surface point below the COM at orientation phi (d, negative)."""
        yv = (self.vertices @ rotation(phi).T)[:, 1]
        return float(yv.min() - self.rounding)

    def outline(self, phi: float = 0.0, per_arc: int = 32) -> np.ndarray:
        """Closed rounded outline (m, 2) in the COM frame at orientation phi (d)."""
        v, nrm, r = self.vertices, self.normals, self.rounding
        pts = []
        for k in range(self.n):
            if r > 0:
                n0 = nrm[k - 1] if self.n > 1 else np.array([1.0, 0.0])
                a0 = math.atan2(n0[1], n0[0])
                a1 = math.atan2(nrm[k][1], nrm[k][0]) if self.n > 1 else a0 + 2 * math.pi
                da = (a1 - a0) % (2 * math.pi) if self.n > 1 else 2 * math.pi
                t = a0 + da * np.linspace(0.0, 1.0, per_arc)
                pts.append(v[k] + r * np.stack([np.cos(t), np.sin(t)], axis=1))
            else:
                pts.append(v[k][None, :])
        out = np.concatenate(pts) @ rotation(phi).T
        return np.vstack([out, out[:1]])

    def summary(self) -> dict:
        return {"shape": self.name, "vertices": self.n, "rounding": self.rounding,
                "area": self.area, "mass": self.mass, "inertia": self.inertia,
                "bounding_radius": self.bounding_radius, "regions": list(self.region_names)}


def _perimeter(v: np.ndarray) -> float:
    e = np.roll(v, -1, axis=0) - v
    return float(np.hypot(e[:, 0], e[:, 1]).sum()) if len(v) > 1 else 0.0


def _sample_outline(shape, nv: int):
    """Points along the model outline (m, model frame, model order) and, per point, the region
    (0 nose, 1 tail) of the model edge that starts at it. Curved pieces get vertices in
    proportion to their length; straight pieces keep their end points."""
    curved = [p for p in shape.pieces if p.curved]
    lengths = []
    for p in curved:
        x, z = p.point(np.linspace(0.0, 1.0, 257))
        lengths.append(float(np.hypot(np.diff(x), np.diff(z)).sum()))
    total = sum(lengths)
    pts, reg = [], []
    for p in shape.pieces:
        if p.curved:
            m = max(2, int(round(nv * lengths[curved.index(p)] / total)))
            x, z = p.point(np.linspace(0.0, 1.0, m + 1)[:-1])
            pts += list(zip(np.atleast_1d(x), np.atleast_1d(z)))
            reg += [0] * m
        else:
            pts.append(tuple(p.p0))
            reg.append(1)
    return np.asarray(pts, float), np.asarray(reg, np.int64)
