"""Tracking a dark intruder in frames: sub-pixel centre, orientation, filtered v and a.

Per frame: (1) a coarse position by normalised cross-correlation (scikit-image
``match_template``) with the intruder's dark silhouette, over angles for polygons; (2) a
sub-pixel refinement: along rays from the current centre, the edge is where the intensity is
half-way between the intruder's interior and the light just outside it (for an opaque body with
anti-aliased or optically blurred edges this is the outline itself, whatever the light outside);
the outline is then fitted to these edge points by robust least squares (soft-L1), three times.
Rays whose outside is as dark as the intruder (gaps, unloaded grains in an ideal dark field)
carry no edge and are dropped.

The depth z of the intruder's lowest point is measured from the calibration's surface row
(positive down), the time axis from the frame rate; z is then low-pass filtered without phase
lag and differentiated (:mod:`.filters`), with errors propagated from each frame's fit.
The result writes a CSV (columns t, z, v, a in s, m, m/s, m/s^2, plus errors, x, theta) that
``granimpact poncelet fit`` reads as it is (give ``--mass`` and ``--g``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..fileio import atomic_path
from .filters import DEFAULT_CUTOFF_HZ, derivatives, propagated_errors
from .frames import Calibration
from .shapes import Outline


def _template(outline: Outline, theta: float, ring: float):
    """Silhouette template (1 - coverage) and the position of the centre in it (col, row)."""
    ext = outline.extent[1] + ring
    n = int(math.ceil(2 * ext)) + 1
    c = n / 2.0
    return 1.0 - outline.coverage((c, c, theta), (n, n), supersample=3), c


def _subpixel_peak(res, i, j):
    def off(m, c, p):
        den = m - 2 * c + p
        return 0.0 if den >= 0 else 0.5 * (m - p) / den

    di = off(res[i - 1, j], res[i, j], res[i + 1, j]) if 0 < i < res.shape[0] - 1 else 0.0
    dj = off(res[i, j - 1], res[i, j], res[i, j + 1]) if 0 < j < res.shape[1] - 1 else 0.0
    return i + di, j + dj


def coarse_locate(image, outline: Outline, thetas=(0.0,), near=None, search: float = 20.0):
    """Best (col, row, theta) of the silhouette by normalised cross-correlation; ``near``
    (col, row) restricts the search to +-``search`` px around it."""
    from skimage.feature import match_template

    ring = max(3.0, 0.3 * outline.extent[1])
    best = (-np.inf, None)
    r0 = c0 = 0
    sub = image
    for th in thetas:
        T, c = _template(outline, th, ring)
        if near is not None:
            h = T.shape[0]
            c0 = max(int(near[0] - c - search), 0)
            r0 = max(int(near[1] - c - search), 0)
            sub = image[r0:int(near[1] - c + search) + h + 1, c0:int(near[0] - c + search) + h + 1]
        if sub.shape[0] < T.shape[0] or sub.shape[1] < T.shape[1]:
            continue
        res = match_template(sub, T)
        i, j = np.unravel_index(int(np.argmax(res)), res.shape)
        if res[i, j] > best[0]:
            pi, pj = _subpixel_peak(res, i, j)
            best = (res[i, j], (c0 + pj + c, r0 + pi + c, float(th)))
    if best[1] is None:
        raise InputError("track: the intruder template does not fit in the frame; check the "
                         "radius / outline size (px) and the region of interest")
    return best[1]


def _ray_edges(image, outline: Outline, pose, n_rays: int, window: float, min_contrast: float):
    """Sub-pixel edge points (m, 2) (col, row) along rays from the pose's centre."""
    from scipy.ndimage import map_coordinates

    phi = 2 * np.pi * (np.arange(n_rays) + 0.5) / n_rays
    u = np.column_stack([np.cos(phi), np.sin(phi)])
    lo_e, hi_e = outline.extent
    s_max = hi_e + window + 4
    s = np.arange(0.3 * lo_e, s_max, 0.25)
    pts = pose[:2] + s[None, :, None] * u[:, None, :]                      # (rays, samples, 2)
    prof = map_coordinates(image, [pts[..., 1].ravel() - 0.5, pts[..., 0].ravel() - 0.5],
                           order=1, mode="nearest").reshape(n_rays, s.size)
    # predicted edge distance along each ray: first sample outside the outline
    d_out = outline.boundary_distance(pose, pts.reshape(-1, 2)).reshape(n_rays, s.size)
    if not outline.is_disk:
        from matplotlib.path import Path as MPath

        inside = MPath(outline.polygon(pose)).contains_points(pts.reshape(-1, 2)).reshape(d_out.shape)
    else:
        inside = d_out < 0
    first_out = np.argmax(~inside, axis=1)
    s_pred = s[first_out]
    interior = prof[inside & (np.abs(d_out) > window)]
    level_in = float(np.median(interior)) if interior.size else float(prof[:, 0].min())
    edges = []
    for k in range(n_rays):
        sp = s_pred[k]
        out = (s > sp + 1.5) & (s < sp + 3.5)
        if not out.any():
            continue
        level_out = float(np.median(prof[k, out]))
        if level_out - level_in < min_contrast:
            continue
        half = level_in + 0.5 * (level_out - level_in)
        win = np.flatnonzero((s >= sp - window) & (s <= sp + 2.0))
        above = win[prof[k, win] >= half]
        if above.size == 0 or above[0] == 0 or above[0] == win[0]:
            continue
        j = above[0]
        f = (half - prof[k, j - 1]) / (prof[k, j] - prof[k, j - 1])
        edges.append(pose[:2] + (s[j - 1] + f * (s[j] - s[j - 1])) * u[k])
    return np.array(edges).reshape(-1, 2)


def refine(image, outline: Outline, pose, n_rays: int | None = None, window: float = 4.0,
           min_contrast: float = 0.06, iterations: int = 3):
    """Sub-pixel pose (col, row, theta) and its standard errors, from edge points."""
    from scipy.optimize import least_squares

    pose = np.asarray(pose, float)
    n_rays = n_rays or max(64, int(2 * np.pi * outline.extent[1] / 1.0))
    free = [0, 1] if outline.is_disk else [0, 1, 2]
    err = np.full(3, np.nan)
    for _ in range(iterations):
        pts = _ray_edges(image, outline, pose, n_rays, window, min_contrast)
        if len(pts) < len(free) + 5:
            raise InputError(f"track: only {len(pts)} edge points found around the intruder; "
                             "is it darker than its surroundings? (lower --min-contrast)")

        def resid(p, pts=pts):
            q = pose.copy()
            q[free] = p
            return outline.boundary_distance(q, pts)

        sol = least_squares(resid, pose[free], loss="soft_l1", f_scale=0.3, x_scale=1.0)
        pose[free] = sol.x
    r = resid(pose[free])
    good = np.abs(r) < max(3 * 1.4826 * np.median(np.abs(r - np.median(r))), 0.05)
    J = sol.jac[good]
    s2 = float(np.sum(r[good] ** 2) / max(good.sum() - len(free), 1))
    try:
        err[free] = np.sqrt(np.diag(np.linalg.inv(J.T @ J)) * s2)
    except np.linalg.LinAlgError:
        pass
    return pose, err


@dataclass
class Track:
    """A tracked intruder (SI units): per frame t (s), centre (col, row) px, theta (rad), the
    depth z (m, lowest point below the surface, positive down) and its filtered z_f, v, a with
    standard errors; ``cutoff`` (Hz) of the filter."""

    t: np.ndarray
    col: np.ndarray
    row: np.ndarray
    theta: np.ndarray
    z: np.ndarray
    z_err: np.ndarray
    z_f: np.ndarray
    v: np.ndarray
    a: np.ndarray
    v_err: np.ndarray
    a_err: np.ndarray
    pixel_size: float
    cutoff: float
    outline: Outline
    info: dict = field(default_factory=dict)

    @property
    def summary(self) -> dict:
        return {"frames": int(self.t.size), "cutoff_hz": self.cutoff, "pixel_size_m": self.pixel_size,
                "z_max_m": float(np.max(self.z_f)), "v_max_m_s": float(np.max(self.v)),
                "a_max_m_s2": float(np.max(np.abs(self.a))),
                "centre_err_px_median": float(np.nanmedian(self.z_err) / self.pixel_size),
                **self.info}

    def to_frame(self):
        import pandas as pd

        return pd.DataFrame({"t": self.t, "z": self.z, "v": self.v, "a": self.a,
                             "z_filtered": self.z_f, "z_err": self.z_err, "v_err": self.v_err,
                             "a_err": self.a_err, "x": self.col * self.pixel_size,
                             "theta": self.theta, "col": self.col, "row": self.row})

    def save_csv(self, path):
        """CSV readable by ``granimpact poncelet fit --mass M --g 9.81`` (SI columns)."""
        with atomic_path(path) as tmp:
            self.to_frame().to_csv(tmp, index=False, float_format="%.10g")
        return path

    @classmethod
    def from_csv(cls, path, outline: Outline, pixel_size: float, cutoff: float = math.nan) -> "Track":
        """A track read back from the CSV of :meth:`save_csv` (for the signal and G^2 steps)."""
        import pandas as pd

        try:
            df = pd.read_csv(path)
        except Exception as exc:  # pandas raises many types
            raise InputError(f"track: cannot read {path}: {exc}") from None
        need = {"t", "z", "v", "a", "col", "row", "theta"}
        if not need <= set(df.columns):
            raise InputError(f"track: {path} needs the columns {sorted(need)} of 'granimpact track'")
        col = {k: df[k].to_numpy(float) for k in df.columns if k in need | {"z_filtered", "z_err", "v_err", "a_err"}}
        nan = np.full(len(df), np.nan)
        return cls(t=col["t"], col=col["col"], row=col["row"], theta=col["theta"], z=col["z"],
                   z_err=col.get("z_err", nan), z_f=col.get("z_filtered", col["z"]), v=col["v"],
                   a=col["a"], v_err=col.get("v_err", nan), a_err=col.get("a_err", nan),
                   pixel_size=float(pixel_size), cutoff=float(cutoff), outline=outline)

    def to_trajectory(self, mass: float, g: float = 9.81, label: str = "tracked"):
        """The raw depth as a Poncelet-fit trajectory (SI)."""
        from ..analysis.poncelet_fit.data import from_arrays

        return from_arrays(self.t, self.z, mass=mass, g=g, units="SI", label=label)

    def plot(self, ax=None):
        from .._util.plotting import new_figure

        if ax is None:
            fig = new_figure((6, 6))
            axs = fig.subplots(3, 1, sharex=True)
        else:
            fig, axs = ax[0].figure, ax
        for a_, y, e, lab in ((axs[0], self.z, self.z_err, "z [m]"), (axs[1], self.v, self.v_err, "v [m/s]"),
                              (axs[2], self.a, self.a_err, "a [m/s$^2$]")):
            a_.plot(self.t, y, lw=1)
            a_.fill_between(self.t, y - e, y + e, alpha=0.3)
            a_.set_ylabel(lab)
        axs[0].plot(self.t, self.z_f, "k--", lw=0.8)
        axs[-1].set_xlabel("t [s]")
        return fig


def track(frames, outline: Outline, calibration: Calibration, start=None,
          cutoff: float | None = DEFAULT_CUTOFF_HZ, search: float = 15.0, min_contrast: float = 0.06,
          order: int = 4, progress=None) -> Track:
    """Track the intruder through ``frames`` (a sequence of grey images in [0, 1]).

    outline : the intruder's silhouette in px. start : (col, row) near the intruder in the first
    frame (default: searched over the whole frame). cutoff : low-pass cutoff in Hz (default
    133 Hz, for films of about 10 kHz); None: no filtering. search : px around the predicted
    position searched in each later frame. min_contrast : the light just outside the intruder
    must exceed its interior by this (fraction of full scale) for a ray to carry an edge.
    """
    n = len(frames)
    if n < 4:
        raise InputError(f"frames: need at least 4 frames to track, got {n}")
    thetas0 = (0.0,) if outline.is_disk else tuple(np.deg2rad(np.arange(0, 360, 2.0)))
    poses, errs = [], []
    for k in range(n):
        img = frames[k]
        if k == 0:
            guess = coarse_locate(img, outline, thetas0, near=start, search=max(search, 40.0)
                                  if start is not None else search)
        else:
            pred = poses[-1] + (poses[-1] - poses[-2] if k > 1 else 0.0)
            ths = (pred[2],) if outline.is_disk else tuple(pred[2] + np.deg2rad(np.arange(-4, 5, 1.0)))
            guess = coarse_locate(img, outline, ths, near=pred[:2], search=search)
        pose, err = refine(img, outline, guess, min_contrast=min_contrast)
        poses.append(pose)
        errs.append(err)
        if progress is not None:
            progress(k)
    P, E = np.array(poses), np.array(errs)
    t = calibration.times(n)
    px = calibration.pixel_size
    low = np.array([outline.lowest_row(p) for p in P])
    surface = calibration.surface_row if calibration.surface_row is not None else low[0]
    z = (low - surface) * px
    z_err = np.nan_to_num(E[:, 1], nan=np.nanmedian(E[:, 1])) * px
    dt = 1.0 / calibration.frame_rate
    if cutoff is None:
        zf, v, a = z, np.gradient(z, dt), np.gradient(np.gradient(z, dt), dt)
        ez = z_err
        ev = np.sqrt(2) * z_err / (2 * dt)
        ea = np.sqrt(6) * z_err / dt ** 2
    else:
        zf, v, a = derivatives(z, dt, cutoff, order)
        ez, ev, ea = propagated_errors(z_err, dt, cutoff, order)
    return Track(t=t, col=P[:, 0], row=P[:, 1], theta=P[:, 2], z=z, z_err=z_err, z_f=zf, v=v,
                 a=a, v_err=ev, a_err=ea, pixel_size=px, cutoff=cutoff if cutoff else math.nan,
                 outline=outline, info={"theta_err_rad_median": float(np.nanmedian(E[:, 2]))
                                        if not outline.is_disk else 0.0})
