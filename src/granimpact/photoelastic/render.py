"""Synthetic photoelastic images of run-file snapshots (SI units through ``UnitSystem``).

Each grain's principal-stress difference dsigma (N/m) comes from its contact forces
(:mod:`.stress`); a circular polariscope then shows, per pixel of a grain,

    dark field   I = I0 * L(x, y) * (base + (1 - base) sin^2(pi dsigma / f_sigma))
    bright field I = I0 * L(x, y) * (base + (1 - base) cos^2(pi dsigma / f_sigma))

with f_sigma the material fringe value (N/m; one fringe order per f_sigma of stress times
thickness), ``base`` the light an unloaded grain lets through in dark field (depolarisation,
surface scatter; 0 in an ideal polariscope) and L a linear background-lighting gradient. Gaps
between grains show ``gap_level``. The intruder and the wall particles are opaque (I = 0), drawn
with anti-aliased edges (pixel coverage) so that their position is measurable below one pixel.
Then a Gaussian blur (optics, in px) and Gaussian noise (a fraction of I0) are applied.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numba as nb
import numpy as np

from ..errors import InputError
from ..units import UnitSystem
from .stress import delta_sigma_image

FIELDS = ("dark", "bright")


@dataclass(frozen=True)
class Optics:
    """How grains are imaged.

    f_sigma : material fringe value in N/m (dsigma per fringe order), > 0.
    thickness : grain thickness in m (converts dsigma in N/m to a stress in Pa; the image does
        not depend on it when forces are given in N).
    field : "dark" or "bright" polariscope.
    light : I0, the full-scale light level in [0, 1] of the image.
    base : fraction of I0 an unloaded grain shows in dark field, in [0, 1).
    gap_level : intensity between grains, fraction of I0, in [0, 1].
    gradient : (gx, gy) fractional change of the lighting across the image width and height.
    blur : Gaussian blur sigma in px, >= 0.
    noise : Gaussian noise sigma as a fraction of I0, >= 0.
    seed : noise seed (frame k uses seed + k).
    """

    f_sigma: float = 500.0
    thickness: float = 3.2e-3
    field: str = "dark"
    light: float = 1.0
    base: float = 0.25
    gap_level: float = 0.4
    gradient: tuple = (0.0, 0.0)
    blur: float = 0.7
    noise: float = 0.0
    seed: int = 0

    def __post_init__(self):
        checks = {"f_sigma": self.f_sigma > 0, "thickness": self.thickness > 0,
                  "light": 0 < self.light <= 1, "base": 0 <= self.base < 1,
                  "gap_level": 0 <= self.gap_level <= 1, "blur": self.blur >= 0,
                  "noise": self.noise >= 0}
        ranges = {"f_sigma": "> 0 N/m", "thickness": "> 0 m", "light": "in (0, 1]",
                  "base": "in [0, 1)", "gap_level": "in [0, 1]", "blur": ">= 0 px",
                  "noise": ">= 0 (fraction of full scale)"}
        for name, ok in checks.items():
            if not ok:
                raise InputError(f"{name}: must be {ranges[name]}, got {getattr(self, name)}")
        if self.field not in FIELDS:
            raise InputError(f"field: must be one of {FIELDS}, got {self.field!r}")
        if len(tuple(self.gradient)) != 2:
            raise InputError(f"gradient: must be (gx, gy), got {self.gradient!r}")

    def intensity(self, dsigma):
        """Grain intensity (before lighting, blur and noise) for dsigma in N/m."""
        phase = np.pi * np.asarray(dsigma, float) / self.f_sigma
        fringe = np.sin(phase) ** 2 if self.field == "dark" else np.cos(phase) ** 2
        return self.light * (self.base + (1.0 - self.base) * fringe)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["gradient"] = list(self.gradient)
        return d


@dataclass(frozen=True)
class View:
    """Pixel grid: top-left corner (x0, y0) in m (y up), pixel size in m, shape (rows, cols)."""

    x0: float
    y0: float
    pixel: float
    shape: tuple

    def to_pixel(self, x, y):
        """(col, row) in px (continuous; pixel (0, 0) spans [0, 1)) of points (x, y) in m."""
        return (np.asarray(x) - self.x0) / self.pixel, (self.y0 - np.asarray(y)) / self.pixel

    def to_metres(self, col, row):
        """(x, y) in m of continuous pixel coordinates (col, row)."""
        return self.x0 + np.asarray(col) * self.pixel, self.y0 - np.asarray(row) * self.pixel

    def as_dict(self) -> dict:
        return {"x0": self.x0, "y0": self.y0, "pixel": self.pixel, "shape": list(self.shape)}


def view_for(snapshot, units: UnitSystem, px_per_d: float = 10.0, y_max: float | None = None,
             margin: float = 0.5) -> View:
    """The whole periodic box width, from the lowest body to ``y_max`` (d; default the top of
    the highest grain or intruder, leaving out a high top wall) plus ``margin`` (d), at
    ``px_per_d`` pixels per grain diameter."""
    if not px_per_d > 0:
        raise InputError(f"px_per_d: must be > 0 (pixels per grain diameter d), got {px_per_d}")
    pos, rad = np.asarray(snapshot.pos), np.asarray(snapshot.radius)
    lo = float(np.min(pos[:, 1] - rad)) - margin
    free = np.asarray(snapshot.kind) != 1
    hi = (float(np.max((pos[:, 1] + rad)[free])) if y_max is None else float(y_max)) + margin
    pixel = units.d / px_per_d
    cols = int(math.ceil(snapshot.width * px_per_d))
    rows = int(math.ceil((hi - lo) * px_per_d))
    return View(0.0, hi * units.d, pixel, (rows, cols))


@nb.njit(cache=True)
def _rasterise(shape, x0, y0, pixel, gx, gy, gr, dark):
    """Owner map (nearest disk in units of its radius, -1 none) of the grains, and the light
    transmission (1 - coverage) of the dark bodies. Serial: a few hundred thousand pixels."""
    nr, nc = shape
    owner = np.full((nr, nc), -1, np.int64)
    best = np.full((nr, nc), 1.0)
    trans = np.ones((nr, nc))
    for q in range(gx.size):
        rp = gr[q] / pixel
        cc = (gx[q] - x0) / pixel
        rc = (y0 - gy[q]) / pixel
        c_lo = max(int(math.floor(cc - rp - 1.0)), 0)
        c_hi = min(int(math.ceil(cc + rp + 1.0)), nc - 1)
        r_lo = max(int(math.floor(rc - rp - 1.0)), 0)
        r_hi = min(int(math.ceil(rc + rp + 1.0)), nr - 1)
        for r in range(r_lo, r_hi + 1):
            dy = r + 0.5 - rc
            for c in range(c_lo, c_hi + 1):
                dx = c + 0.5 - cc
                dist = math.sqrt(dx * dx + dy * dy)
                if dark[q]:
                    cover = min(max(rp - dist + 0.5, 0.0), 1.0)
                    trans[r, c] *= 1.0 - cover
                else:
                    u = dist / rp
                    if u < best[r, c]:
                        best[r, c] = u
                        owner[r, c] = q
    return owner, trans


def grain_loads(snapshot, units: UnitSystem):
    """Per body, the loads of its contacts in SI: (start, px, py, fx, fy), CSR by body.

    Load points are the rim points facing each partner, relative to the body centre (m); forces
    (N) point into the body: on i it is fn n + ft t with n from j to i and t = (-ny, nx), on j
    the opposite.
    """
    c = snapshot.contacts
    i, j = np.asarray(c["i"], np.int64), np.asarray(c["j"], np.int64)
    nx, ny = np.asarray(c["nx"], float), np.asarray(c["ny"], float)
    fn, ft = np.asarray(c["fn"], float), np.asarray(c["ft"], float)
    rad = np.asarray(snapshot.radius, float) * units.d
    fx = (fn * nx - ft * ny) * units.force
    fy = (fn * ny + ft * nx) * units.force
    body = np.concatenate([i, j])
    px = np.concatenate([-rad[i] * nx, rad[j] * nx])
    py = np.concatenate([-rad[i] * ny, rad[j] * ny])
    gfx = np.concatenate([fx, -fx])
    gfy = np.concatenate([fy, -fy])
    order = np.argsort(body, kind="stable")
    start = np.zeros(len(rad) + 1, np.int64)
    np.add.at(start, body + 1, 1)
    start = np.cumsum(start)
    return start, px[order], py[order], gfx[order], gfy[order]


def _copies(pos, rad, width, view: View, units: UnitSystem):
    """Disks to draw: each body plus its periodic images that reach into the view."""
    x = pos[:, 0] * units.d
    L = width * units.d
    xs, ys, idx = [x], [pos[:, 1] * units.d], [np.arange(len(x))]
    r = rad * units.d
    x_hi = view.x0 + view.shape[1] * view.pixel
    for shift in (-L, L):
        xx = x + shift
        sel = (xx + r > view.x0) & (xx - r < x_hi)
        xs.append(xx[sel])
        ys.append(ys[0][sel])
        idx.append(idx[0][sel])
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(idx)


@dataclass
class Rendered:
    """One synthetic frame: ``image`` (rows, cols) in [0, 1], the noiseless ``clean`` image,
    ``dsigma`` (N/m per pixel, 0 off grains), ``owner`` (body index per pixel, -1 none),
    the view and the snapshot time ``t`` (s)."""

    image: np.ndarray
    clean: np.ndarray
    dsigma: np.ndarray
    owner: np.ndarray
    view: View
    t: float = 0.0
    meta: dict = field(default_factory=dict)


def finish(clean: np.ndarray, optics: Optics, frame_index: int = 0) -> np.ndarray:
    """Blur and noise applied to a clean image, clipped to [0, 1]."""
    from scipy.ndimage import gaussian_filter

    img = gaussian_filter(clean, optics.blur, mode="nearest") if optics.blur > 0 else clean.copy()
    if optics.noise > 0:
        rng = np.random.default_rng(optics.seed + frame_index)
        img = img + rng.normal(0.0, optics.noise * optics.light, img.shape)
    return np.clip(img, 0.0, 1.0)


def lighting(view: View, optics: Optics) -> np.ndarray:
    """The multiplicative lighting map L(row, col) = 1 + gx (u - 1/2) + gy (v - 1/2)."""
    rows, cols = view.shape
    u = (np.arange(cols) + 0.5) / cols
    v = (np.arange(rows) + 0.5) / rows
    gx, gy = optics.gradient
    return 1.0 + gx * (u[None, :] - 0.5) + gy * (v[:, None] - 0.5)


def polygon_transmission(shape, x0, y0, pixel, outline) -> np.ndarray:
    """Light transmission (1 - pixel coverage) of a dark convex polygon ``outline`` (M, 2,
    closed, in m), anti-aliased over one pixel by the signed distance to its boundary."""
    nr, nc = shape
    trans = np.ones((nr, nc))
    P = np.asarray(outline, float)
    c_lo = max(int(math.floor((P[:, 0].min() - x0) / pixel)) - 1, 0)
    c_hi = min(int(math.ceil((P[:, 0].max() - x0) / pixel)) + 1, nc - 1)
    r_lo = max(int(math.floor((y0 - P[:, 1].max()) / pixel)) - 1, 0)
    r_hi = min(int(math.ceil((y0 - P[:, 1].min()) / pixel)) + 1, nr - 1)
    if c_lo > c_hi or r_lo > r_hi:
        return trans
    cx = x0 + (np.arange(c_lo, c_hi + 1) + 0.5) * pixel
    cy = y0 - (np.arange(r_lo, r_hi + 1) + 0.5) * pixel
    X, Y = np.meshgrid(cx, cy)
    a, b = P[:-1], P[1:]
    e = b - a
    L2 = np.maximum(np.sum(e * e, axis=1), 1e-300)
    dx, dy = X[..., None] - a[:, 0], Y[..., None] - a[:, 1]
    u = np.clip((dx * e[:, 0] + dy * e[:, 1]) / L2, 0.0, 1.0)
    dist = np.min(np.hypot(dx - u * e[:, 0], dy - u * e[:, 1]), axis=-1)
    cross = e[:, 0] * dy - e[:, 1] * dx
    ccw = np.sum(e[:, 0] * (a[:, 1] + b[:, 1])) < 0  # shoelace sign
    inside = np.all(cross >= 0, axis=-1) if ccw else np.all(cross <= 0, axis=-1)
    sd = np.where(inside, -dist, dist) / pixel
    trans[r_lo:r_hi + 1, c_lo:c_hi + 1] = 1.0 - np.clip(0.5 - sd, 0.0, 1.0)
    return trans


def render_snapshot(snapshot, units: UnitSystem | None = None, optics: Optics | None = None,
                    view: View | None = None, frame_index: int = 0,
                    outline: np.ndarray | None = None) -> Rendered:
    """A synthetic photoelastic image of one run-file snapshot (positions in d, forces in
    m d/tau_c^2, converted to SI with ``units``). Grains (kind 0) carry fringes; wall particles
    (kind 1) and the intruder (kind 2) are dark. ``outline``: a shaped intruder's closed world
    outline (M, 2) in d (`granimpact.io.exports.intruder_outline`), drawn instead of the disk
    of its bounding radius."""
    units = units or UnitSystem()
    optics = optics or Optics()
    view = view or view_for(snapshot, units)
    pos = np.asarray(snapshot.pos, float)
    rad = np.asarray(snapshot.radius, float)
    kind = np.asarray(snapshot.kind)
    gx, gy, grain = _copies(pos, rad, snapshot.width, view, units)
    if outline is not None:  # the polygon replaces the intruder's disk
        keep = kind[grain] != 2
        gx, gy, grain = gx[keep], gy[keep], grain[keep]
    gr = rad[grain] * units.d
    dark = kind[grain] != 0
    owner, trans = _rasterise(view.shape, view.x0, view.y0, view.pixel, gx, gy, gr, dark)
    if outline is not None:
        poly = np.asarray(outline, float) * units.d
        for shift in (-snapshot.width * units.d, 0.0, snapshot.width * units.d):
            trans = trans * polygon_transmission(view.shape, view.x0, view.y0, view.pixel,
                                                 poly + np.array([shift, 0.0]))
    start, px, py, fx, fy = grain_loads(snapshot, units)
    ds = delta_sigma_image(owner, view.x0, view.y0, view.pixel, gx, gy, grain.astype(np.int64),
                           start, px, py, fx, fy)
    on = owner >= 0
    clean = np.where(on, optics.intensity(ds), optics.gap_level * optics.light)
    clean = clean * lighting(view, optics) * trans
    body = np.where(on, grain[np.maximum(owner, 0)], -1)
    t = float(snapshot.t) * units.tau_c
    return Rendered(finish(clean, optics, frame_index), clean, ds, body, view, t)
