"""Participation ratio P: the fraction of grains carrying a large force behind the front.

The seed paper defines P as "the fraction of particles carrying large forces" in the region
reached by the propagating front, and finds that P rises with M' and saturates near 1 where
v_f departs from d/t_c; it does not say what "large" means. Here (see ``docs/analysis.md``):

Region (frame k)
    Grains whose distance r from the intruder (``distance='surface'``, default, or 'center',
    minimum image in x) satisfies ``r_min <= r <= r_front(t_k)`` (capped at ``r_max``) and whose
    angle from straight down is within ``slice_width/2`` of ``direction`` (default
    ``slice_width = pi``: the whole lower half-plane below the intruder's centre). The origin
    is the intruder's position in each frame, as in :class:`~granimpact.analysis.spacetime.
    SpaceTime` with ``origin='intruder'``, whose front gives ``r_front(t) = v_f (t - t0)``.
Large force
    ``f_i > threshold * f_ref`` with f_i the per-grain scalar (for run files: the sum of the
    contact-force magnitudes on the grain) and ``f_ref`` (``reference``):
    ``'bed'`` (default) the mean of f over all grains of the same frame; ``'region'`` the mean
    over the region itself; or a number (e.g. the bed mean before impact). Default
    ``threshold = 2``: in a static packing with a roughly exponential force distribution about
    e^-2 = 14 % of the grains pass it, so P well above that signals the dynamic network.
P(t_k) = n_strong / n_region; frames with fewer than ``min_grains`` grains in the region get
NaN. :attr:`Participation.P_mean` averages the defined frames.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

from ..errors import InputError
from .._util.validation import check_choice, check_range
from ._base import Computed, axes
from .spacetime import DISTANCES, Frame, Front, _wrap, relative_polar


def participation_ratio(values, reference: float, threshold: float = 2.0) -> float:
    """Fraction of ``values`` above ``threshold * reference`` (NaN for an empty region)."""
    v = np.asarray(values, float)
    if v.size == 0:
        return math.nan
    return float(np.mean(v > threshold * reference))


class Participation(Computed):
    """Participation ratio P(t) between the intruder and the front (freud-like).

    Parameters
    ----------
    threshold : float > 0, "large" means f > threshold * f_ref (default 2).
    reference : 'bed' (default) | 'region' | a positive number (f_ref itself).
    slice_width, direction : angular sector of the region (radians; default pi, 0).
    r_min, r_max : distance limits (d); r_max caps the front distance (None: no cap).
    distance : 'surface' (default) | 'center'.
    min_grains : frames whose region holds fewer grains get P = NaN (default 5).

    ``compute(frames, front)``: ``front`` is a :class:`Front` (r_front = v_f (t - t0)), a
    callable t -> r_front, a number (fixed distance) or an array with one value per frame.
    """

    def __init__(self, threshold=2.0, reference="bed", slice_width=math.pi, direction=0.0,
                 r_min=0.0, r_max=None, distance="surface", min_grains=5):
        self._thr = check_range("threshold", threshold, 0, lo_open=True)
        if isinstance(reference, str):
            self._ref = check_choice("reference", reference, ("bed", "region"))
        else:
            self._ref = check_range("reference", reference, 0, lo_open=True)
        self._slice = check_range("slice_width", slice_width, 0, 2 * math.pi, lo_open=True)
        self._dir = check_range("direction", direction, -math.pi, math.pi)
        self._r_min = check_range("r_min", r_min)
        self._r_max = None if r_max is None else check_range("r_max", r_max, self._r_min, lo_open=True)
        self._distance = check_choice("distance", distance, DISTANCES)
        self._min = int(check_range("min_grains", min_grains, 1))

    def _front_distances(self, front, ts):
        if isinstance(front, Front):
            rf = front.front_distance(ts)
        elif callable(front):
            rf = np.array([float(front(t)) for t in ts])
        else:
            rf = np.asarray(front, float)
            if rf.ndim == 0:
                rf = np.full(ts.size, float(rf))
            elif rf.shape != ts.shape:
                raise InputError(f"front: need one distance per frame ({ts.size}), got {rf.shape}")
        if self._r_max is not None:
            rf = np.minimum(rf, self._r_max)
        return rf

    def compute(self, frames: Sequence[Frame], front: Front | Callable | float | np.ndarray):
        frames = sorted(frames, key=lambda f: f.t)
        if not frames:
            raise InputError("frames: need at least one frame")
        ts = np.array([f.t for f in frames])
        rf = self._front_distances(front, ts)
        P = np.full(ts.size, np.nan)
        n_reg = np.zeros(ts.size, int)
        n_str = np.zeros(ts.size, int)
        refs = np.full(ts.size, np.nan)
        for k, f in enumerate(frames):
            r, th = relative_polar(f.pos, f.intruder_pos, f.intruder_radius, f.width, self._distance)
            region = (np.abs(_wrap(th - self._dir)) <= 0.5 * self._slice) & (r >= self._r_min) & (r <= rf[k])
            vals = f.value[region]
            n_reg[k] = vals.size
            if self._ref == "bed":
                ref = float(np.mean(f.value)) if f.value.size else math.nan
            elif self._ref == "region":
                ref = float(np.mean(vals)) if vals.size else math.nan
            else:
                ref = self._ref
            refs[k] = ref
            if vals.size >= self._min and ref > 0:
                strong = vals > self._thr * ref
                n_str[k] = int(strong.sum())
                P[k] = n_str[k] / vals.size
        self._t, self._P, self._nreg, self._nstr, self._rf, self._refs = ts, P, n_reg, n_str, rf, refs
        self._done = True
        return self

    t = property(lambda self: (self._need(), self._t.copy())[1])
    P = property(lambda self: (self._need(), self._P.copy())[1], doc="P per frame (NaN: undefined).")
    n_region = property(lambda self: (self._need(), self._nreg.copy())[1])
    n_strong = property(lambda self: (self._need(), self._nstr.copy())[1])
    r_front = property(lambda self: (self._need(), self._rf.copy())[1])
    reference_force = property(lambda self: (self._need(), self._refs.copy())[1])
    threshold = property(lambda self: self._thr)
    reference = property(lambda self: self._ref)

    @property
    def P_mean(self) -> float:
        """Mean of P over the frames where it is defined (NaN if none)."""
        self._need()
        ok = np.isfinite(self._P)
        return float(self._P[ok].mean()) if ok.any() else math.nan

    @property
    def P_max(self) -> float:
        self._need()
        ok = np.isfinite(self._P)
        return float(self._P[ok].max()) if ok.any() else math.nan

    @property
    def P_pooled(self) -> float:
        """sum n_strong / sum n_region over the defined frames (weights frames by region size)."""
        self._need()
        ok = np.isfinite(self._P)
        return float(self._nstr[ok].sum() / self._nreg[ok].sum()) if ok.any() else math.nan

    @property
    def summary(self) -> dict:
        return {"P_mean": self.P_mean, "P_max": self.P_max, "P_pooled": self.P_pooled,
                "n_frames_defined": int(np.isfinite(self._P).sum()), "threshold": self._thr,
                "reference": self._ref, "slice_width": self._slice}

    def to_frame(self):
        """One row per frame: t, P, grains in the region and strong ones, r_front, f_ref."""
        import pandas as pd

        self._need()
        return pd.DataFrame({"t": self._t, "P": self._P, "n_region": self._nreg,
                             "n_strong": self._nstr, "r_front": self._rf,
                             "reference_force": self._refs})

    def plot(self, ax=None):
        """P(t) (left axis) and the number of grains in the region (right axis)."""
        self._need()
        fig, (a,) = axes(ax, 1)
        a.plot(self._t, self._P, "o-", ms=3, label="P")
        a.set_ylim(0, 1.05)
        a.set_xlabel(r"t [$\tau_c$]")
        a.set_ylabel(f"P (f > {self._thr:g} f_ref, ref = {self._ref})")
        b = a.twinx()
        b.plot(self._t, self._nreg, color="grey", lw=0.8)
        b.set_ylabel("grains in region", color="grey")
        return fig
