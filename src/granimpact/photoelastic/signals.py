"""Force signals from frames: summed intensity under the intruder, and G^2 per grain.

* :func:`intensity_signal` - the background-corrected intensity summed over a region that moves
  with the tracked intruder: a band of ``depth`` px outside its outline and below its centre
  (within ``half_angle`` of straight down); for polygons also split into the part within
  ``tip_size`` px of the lowest vertex ("tip") and the rest ("sides"). Background correction:
  minus a background frame (before the impact), divided by a flat lighting frame if given.
  The signal is low-pass filtered exactly like the acceleration; it is proportional to the force
  only after a linear rescale (:func:`rescale`).
* :func:`g2_image` and :func:`grain_g2` - the squared intensity gradient
  G^2 = (g1^2/4 + g2^2/4 + g3^2/8 + g4^2/8) / 4 with g1, g2 the horizontal and vertical and
  g3, g4 the diagonal differences across a pixel, averaged over each grain (inside
  ``margin`` px of its rim, so that neither the stencil nor the blur reaches its edge).
* :func:`calibrate_g2` - G^2 against |F| for synthetic diametral loads: the linear law that
  turns G^2 into a force.
* :func:`g2_spacetime_frames` - per-grain forces from G^2 in each frame as the ``Frame`` objects
  of the space-time analysis (also written as an ``.npz`` that ``granimpact analyze spacetime``
  reads), so the front speed is measured from a film as from a simulation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..units import UnitSystem
from .filters import lowpass
from .render import Optics, finish
from .stress import delta_sigma
from .shapes import Outline


def region_masks(shape, outline: Outline, pose, depth: float, half_angle: float = math.radians(60),
                 tip_size: float | None = None) -> dict:
    """Boolean masks of the region under the intruder at ``pose``: "all", and for polygons
    "tip" and "sides"."""
    rows, cols = shape
    lo_e, hi_e = outline.extent
    r0, r1 = max(int(pose[1] - hi_e - depth), 0), min(int(pose[1] + hi_e + depth) + 2, rows)
    c0, c1 = max(int(pose[0] - hi_e - depth), 0), min(int(pose[0] + hi_e + depth) + 2, cols)
    R, C = np.mgrid[r0:r1, c0:c1]
    pts = np.column_stack([C.ravel() + 0.5, R.ravel() + 0.5])
    d = outline.boundary_distance(pose, pts)
    cover = outline.coverage(pose, (rows, cols))[r0:r1, c0:c1].ravel() if not outline.is_disk else None
    outside = (d > 0) if outline.is_disk else (cover == 0)
    ang = np.arctan2(pts[:, 0] - pose[0], pts[:, 1] - pose[1])  # 0 = straight down
    band = outside & (np.abs(d) <= depth) & (np.abs(ang) <= half_angle)
    masks = {"all": band}
    if not outline.is_disk:
        P = outline.polygon(pose)
        tip = P[np.argmax(P[:, 1])]
        near = np.hypot(pts[:, 0] - tip[0], pts[:, 1] - tip[1]) <= (tip_size or depth)
        masks["tip"] = band & near
        masks["sides"] = band & ~near
    full = {}
    for k, m in masks.items():
        img = np.zeros(shape, bool)
        img[r0:r1, c0:c1] = m.reshape(R.shape)
        full[k] = img
    return full


@dataclass
class IntensitySignal:
    """Summed corrected intensity per frame (``raw`` and low-passed ``filtered``, per region),
    times ``t`` (s) and the ``cutoff`` (Hz)."""

    t: np.ndarray
    raw: dict
    filtered: dict
    cutoff: float

    @property
    def summary(self) -> dict:
        return {"frames": int(self.t.size), "cutoff_hz": self.cutoff, "regions": sorted(self.raw),
                "max_filtered": {k: float(np.max(v)) for k, v in self.filtered.items()}}

    def to_frame(self):
        import pandas as pd

        cols = {"t": self.t}
        for k in self.raw:
            cols[f"I_{k}"] = self.raw[k]
            cols[f"I_{k}_filtered"] = self.filtered[k]
        return pd.DataFrame(cols)

    def plot(self, ax=None):
        from .._util.plotting import new_axes

        a = new_axes() if ax is None else ax
        fig = a.figure
        for k in self.raw:
            a.plot(self.t, self.raw[k], lw=0.5, alpha=0.5)
            a.plot(self.t, self.filtered[k], lw=1.5, label=k)
        a.set_xlabel("t [s]")
        a.set_ylabel("summed intensity [a.u.]")
        a.legend()
        return fig


def intensity_signal(frames, track, depth: float, background=None, flat=None,
                     half_angle: float = math.radians(60), tip_size: float | None = None,
                     cutoff: float | None = None) -> IntensitySignal:
    """The summed intensity under the tracked intruder in every frame (see the module doc).

    depth : band width in px outside the outline. background : a frame to subtract (default
    the first frame). flat : lighting frame to divide by (None: no flat-field). cutoff : Hz,
    default the track's cutoff.
    """
    if not depth > 0:
        raise InputError(f"depth: must be > 0 px, got {depth}")
    bg = np.asarray(frames[0] if background is None else background, float)
    fl = None if flat is None else np.maximum(np.asarray(flat, float), 1e-6)
    out: dict = {}
    for k in range(len(frames)):
        img = np.asarray(frames[k], float) - bg
        if fl is not None:
            img = img / fl
        pose = (track.col[k], track.row[k], track.theta[k])
        for name, m in region_masks(img.shape, track.outline, pose, depth, half_angle, tip_size).items():
            out.setdefault(name, []).append(float(img[m].sum()))
    raw = {k: np.asarray(v) for k, v in out.items()}
    fc = track.cutoff if cutoff is None else cutoff
    dt = float(np.median(np.diff(track.t)))
    filt = {k: (lowpass(v, dt, fc) if np.isfinite(fc) else v.copy()) for k, v in raw.items()}
    return IntensitySignal(track.t.copy(), raw, filt, float(fc))


def rescale(signal, force):
    """Least-squares (a, b) with force ~ a signal + b, and the correlation coefficient."""
    s, f = np.asarray(signal, float), np.asarray(force, float)
    A = np.column_stack([s, np.ones_like(s)])
    (a, b), *_ = np.linalg.lstsq(A, f, rcond=None)
    return float(a), float(b), float(np.corrcoef(s, f)[0, 1])


# ---------------------------------------------------------------------------------------------
# G^2
# ---------------------------------------------------------------------------------------------


def g2_image(image) -> np.ndarray:
    """Per-pixel G^2 of the standard four-direction stencil (0 on the outermost pixels)."""
    I = np.asarray(image, float)
    g = np.zeros_like(I)
    g1 = I[1:-1, :-2] - I[1:-1, 2:]
    g2 = I[:-2, 1:-1] - I[2:, 1:-1]
    g3 = I[:-2, 2:] - I[2:, :-2]
    g4 = I[2:, 2:] - I[:-2, :-2]
    g[1:-1, 1:-1] = (g1 ** 2 / 4 + g2 ** 2 / 4 + g3 ** 2 / 8 + g4 ** 2 / 8) / 4
    return g


def grain_g2(image, centres, radii, margin: float = 2.5) -> np.ndarray:
    """Mean G^2 over each grain: centres (n, 2) as (col, row) px, radii (n,) px; pixels more
    than ``margin`` px inside the rim (at least the inner half of the grain): the stencil
    reaches 1 px and the blur about 2 sigma, and the grain's edge must not count as a fringe."""
    G = g2_image(image)
    rows, cols = G.shape
    centres = np.asarray(centres, float)
    radii = np.broadcast_to(np.asarray(radii, float), (len(centres),))
    out = np.full(len(centres), np.nan)
    for k, ((c, r), rad) in enumerate(zip(centres, radii)):
        rr = max(rad - margin, 0.5 * rad)
        r0, r1 = max(int(r - rr), 0), min(int(r + rr) + 2, rows)
        c0, c1 = max(int(c - rr), 0), min(int(c + rr) + 2, cols)
        R, C = np.mgrid[r0:r1, c0:c1]
        m = (C + 0.5 - c) ** 2 + (R + 0.5 - r) ** 2 < rr ** 2
        if m.any():
            out[k] = float(G[r0:r1, c0:c1][m].mean())
    return out


def diametral_image(force: float, radius_px: float, pixel: float, optics: Optics,
                    angle: float = 0.0, frame_index: int = 0):
    """Image (and pixel centres) of one grain squeezed by +-force (N) across a diameter at
    ``angle`` (rad from vertical), radius in px, pixel size in m; the grain fills the image."""
    n = int(math.ceil(2 * radius_px)) + 4
    c = n / 2.0
    R, C = np.mgrid[0:n, 0:n]
    x = (C + 0.5 - c) * pixel
    y = (c - R - 0.5) * pixel
    rad = radius_px * pixel
    inside = x ** 2 + y ** 2 < rad ** 2
    ux, uy = math.sin(angle), math.cos(angle)
    ds = delta_sigma(x[inside], y[inside], [rad * ux, -rad * ux], [rad * uy, -rad * uy],
                     [-force * ux, force * ux], [-force * uy, force * uy])
    clean = np.full((n, n), optics.gap_level * optics.light)
    clean[inside] = optics.intensity(ds)
    return finish(clean, optics, frame_index), (c, c)


@dataclass
class G2Calibration:
    """G^2 = slope |F| + intercept (|F| in N) for grains of ``radius_px``; ``r2`` of the fit."""

    slope: float
    intercept: float
    r2: float
    radius_px: float
    forces: np.ndarray
    g2: np.ndarray

    def force(self, g2) -> np.ndarray:
        """|F| (N) from G^2: the linear law over the calibrated range; below the G^2 measured
        at its smallest load (G^2 starts from 0 faster than linearly) a straight line from
        (0, 0) to that point, so that an unloaded grain reads 0."""
        g2 = np.asarray(g2, float)
        lin = np.maximum((g2 - self.intercept) / self.slope, 0.0)
        g_lo, f_lo = float(self.g2[0]), float(self.forces[0])
        return np.where(g2 < g_lo, np.clip(g2, 0.0, None) / g_lo * f_lo, np.maximum(lin, f_lo))

    @property
    def summary(self) -> dict:
        return {"slope": self.slope, "intercept": self.intercept, "r2": self.r2,
                "radius_px": self.radius_px, "f_max_N": float(self.forces.max())}


def calibrate_g2(radius_px: float, pixel: float, optics: Optics, f_max: float | None = None,
                 n: int = 12, margin: float = 2.5, min_r2: float = 0.99) -> G2Calibration:
    """Linear G^2(|F|) from synthetic diametral loads f_max/n, ..., f_max (N).

    Default f_max: the centre reaches one fringe order (dsigma = f_sigma, 8 f / (D f_sigma) =
    pi), the range where G^2 is close to linear in |F| for well-resolved grains (about 20 px
    radius and more). On coarser images the fringes near the contacts merge sooner, so the fit
    keeps the largest range of the smallest forces (at least 5 of them) with R^2 >= ``min_r2``;
    ``forces`` records the range used.
    """
    D = 2 * radius_px * pixel
    f_max = f_max or math.pi * D * optics.f_sigma / 8.0
    forces = np.linspace(f_max / n, f_max, n)
    g2 = []
    for k, f in enumerate(forces):
        img, c = diametral_image(f, radius_px, pixel, optics, frame_index=k)
        g2.append(grain_g2(img, [c], [radius_px], margin)[0])
    g2 = np.asarray(g2)
    for m in range(n, min(5, n) - 1, -1):
        slope, icpt = np.polyfit(forces[:m], g2[:m], 1)
        res = g2[:m] - (slope * forces[:m] + icpt)
        r2 = 1 - np.sum(res ** 2) / np.sum((g2[:m] - g2[:m].mean()) ** 2)
        if r2 >= min_r2:
            break
    return G2Calibration(float(slope), float(icpt), float(r2), float(radius_px), forces[:m], g2[:m])


def g2_spacetime_frames(frames, times, centres, radii, calibration: G2Calibration, track,
                        pixel: float, units: UnitSystem | None = None, width: float | None = None):
    """Space-time ``Frame`` objects (DEM units: d, tau_c, force m d/tau_c^2) with each grain's
    force from G^2. centres (n, 2) px (fixed, or (F, n, 2) per frame), radii px, times s,
    ``width`` the periodic width in m (None: not periodic)."""
    from ..analysis.frames import Frame

    units = units or UnitSystem()
    centres = np.asarray(centres, float)
    out = []
    for k in range(len(frames)):
        ck = centres[k] if centres.ndim == 3 else centres
        g2 = grain_g2(frames[k], ck, radii)
        f = calibration.force(np.nan_to_num(g2, nan=calibration.intercept)) / units.force
        pos = np.column_stack([ck[:, 0], -ck[:, 1]]) * pixel / units.d
        ipos = np.array([track.col[k], -track.row[k]]) * pixel / units.d
        R = (track.outline.radius if track.outline.is_disk else track.outline.extent[1]) * pixel / units.d
        out.append(Frame(t=float(times[k]) / units.tau_c, pos=pos, value=f, intruder_pos=ipos,
                         intruder_radius=R, width=None if width is None else width / units.d))
    return out


def save_spacetime_npz(path, frames) -> None:
    """Write space-time frames as the ``.npz`` that ``granimpact analyze spacetime`` reads."""
    from ..fileio import atomic_path

    with atomic_path(path, suffix=".npz") as tmp:
        np.savez(tmp, t=np.array([f.t for f in frames]), pos=np.stack([f.pos for f in frames]),
                 value=np.stack([f.value for f in frames]),
                 intruder_pos=np.stack([f.intruder_pos for f in frames]),
                 intruder_radius=frames[0].intruder_radius,
                 **({} if frames[0].width is None else {"width": frames[0].width}))
