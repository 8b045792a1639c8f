"""All four methods on one trajectory set, with one table and one figure."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np

from ..._util.plotting import save
from ._common import _new_figure
from ...errors import InputError
from .acceleration import AccelerationFit, fit_acceleration
from .data import UNIT_LABELS
from .energy import EnergyFit, fit_energy
from .global_fit import GlobalFit, fit_global
from .smoothing import PreparedSet, Smoothing, _common_range, prepare
from .stop_depth import StopDepthFit, fit_stop_depth


# ==============================================================================================
# everything at once
# ==============================================================================================
@dataclass
class PonceletFit:
    """All fit methods on one prepared set; methods that cannot run are listed in ``skipped``."""

    prepared: PreparedSet
    acceleration: Optional[AccelerationFit]
    energy: Optional[EnergyFit]
    global_: Optional[GlobalFit]
    stop_depth: Optional[StopDepthFit]
    skipped: dict

    @property
    def units(self):
        return self.prepared.units

    def _trajectories_frame(self):
        import pandas as pd

        L = UNIT_LABELS[self.units]
        ds = self.prepared.descents
        return pd.DataFrame({"label": [d.label for d in ds],
                             f"v0 [{L['v']}]": [d.v0 for d in ds],
                             f"K0 [{L['K']}]": [d.K0 for d in ds],
                             f"z_stop [{L['z']}]": [d.z_stop for d in ds],
                             f"t_stop [{L['t']}]": [d.t_stop for d in ds],
                             "v0_source": [d.v0_source for d in ds],
                             "samples_used": [d.z.size for d in ds]})

    def to_frame(self, which: str = "fits"):
        """``which='fits'``: one row per method with (f0, k, b) and their standard errors, units
        in the headers; ``'trajectories'``: one row per trajectory (v0, K0, z_stop, t_stop)."""
        import pandas as pd

        if which == "trajectories":
            return self._trajectories_frame()
        if which != "fits":
            raise InputError(f"which: must be 'fits' or 'trajectories', got {which!r}")

        L = UNIT_LABELS[self.units]
        rows = []
        for name, res in (("acceleration", self.acceleration), ("energy", self.energy),
                          ("global", self.global_)):
            if res is not None:
                rows.append({"method": name, f"f0 [{L['f']}]": res.f0,
                             f"f0_err [{L['f']}]": res.f0_err, f"k [{L['k']}]": res.k,
                             f"k_err [{L['k']}]": res.k_err, f"b [{L['h']}]": res.b,
                             f"b_err [{L['h']}]": res.b_err})
        if self.stop_depth is not None:
            sd = self.stop_depth
            rows.append({"method": "stop_depth (k = 0 reading)", f"f0 [{L['f']}]": sd.f0_eff,
                         f"f0_err [{L['f']}]": sd.f0_eff_err, f"k [{L['k']}]": 0.0,
                         f"k_err [{L['k']}]": np.nan, f"b [{L['h']}]": sd.h_eff,
                         f"b_err [{L['h']}]": sd.h_eff_err})
        return pd.DataFrame(rows)

    @property
    def summary(self) -> dict:
        ps = self.prepared
        methods = {}
        for name, res in (("acceleration", self.acceleration), ("energy", self.energy),
                          ("global", self.global_), ("stop_depth", self.stop_depth)):
            if res is not None:
                methods[name] = res.summary
        return {"units": ps.units, "unit_labels": UNIT_LABELS[ps.units],
                "n_trajectories": len(ps), "mass": ps.mass, "g": ps.g,
                "smoothing": ps.smoothing, "methods": methods, "skipped": dict(self.skipped)}

    def plot(self, ax=None):
        """f(z) and h(z) of every method that ran, on two shared axes."""
        fig, axs = _new_figure(ax, 1, 2, figsize=(10.0, 4.0))
        L = UNIT_LABELS[self.units]
        for name, res in (("acceleration", self.acceleration), ("energy", self.energy)):
            if res is not None:
                axs[0].plot(res.z, res.f, "o-", ms=3, label=name)
                axs[1].plot(res.z, res.h, "o-", ms=3, label=name)
        if self.global_ is not None:
            for a, (f0, k) in zip(axs, ((self.global_.f0, self.global_.k), (self.global_.b, 0.0))):
                lim = a.get_xlim() if a.lines else (0.0, 1.0)
                z = np.linspace(*lim, 2)
                a.plot(z, f0 + k * z, "k--", label="global")
        axs[0].set_xlabel(f"z [{L['z']}]")
        axs[0].set_ylabel(f"f [{L['f']}]")
        axs[1].set_xlabel(f"z [{L['z']}]")
        axs[1].set_ylabel(f"h [{L['h']}]")
        for a in axs:
            a.legend(frameon=False, fontsize=8)
        return fig

    def save(self, out_dir: str | Path, dpi: int = 110) -> list:
        """Write the tables (CSV) and plots (PNG) into ``out_dir`` atomically; returns the paths."""
        from ...fileio import atomic_path

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        written = []

        def table(df, name):
            p = out / name
            with atomic_path(p) as tmp:
                df.to_csv(tmp, index=False)
            written.append(p)

        def figure(fig, name):
            written.extend(save(fig, out / name, ("png",), dpi=dpi))

        table(self.to_frame(), "poncelet_fit.csv")
        table(self.to_frame("trajectories"), "trajectories.csv")
        if self.acceleration is not None:
            table(self.acceleration.to_frame(), "acceleration_bins.csv")
            figure(self.acceleration.plot("a_vs_v2"), "a_vs_v2.png")
            figure(self.acceleration.plot("fh"), "f_h_acceleration.png")
        if self.energy is not None:
            table(self.energy.to_frame(), "energy_profile.csv")
            figure(self.energy.plot("fh"), "f_h_energy.png")
        if self.global_ is not None:
            table(self.global_.to_frame(), "global_fit.csv")
            figure(self.global_.plot(), "global_fit.png")
        if self.stop_depth is not None:
            table(self.stop_depth.to_frame(), "stop_depth.csv")
            figure(self.stop_depth.plot(), "z_stop_vs_K0.png")
        return written


def fit_all(data, *, smoothing: Optional[Smoothing] = None, bins=12, fit_range=None,
            n_boot: int = 200, seed: int = 0, v_ref: str = "fit") -> PonceletFit:
    """Run every fit method; a method that needs more trajectories is skipped (reason kept).

    Bad trajectories (NaN, time not increasing, too few points), mixed masses and
    non-overlapping depth ranges raise :class:`~granimpact.errors.InputError`.
    """
    ps = prepare(data, smoothing)
    skipped = {}
    if len(ps) >= 3:
        _common_range(ps, 3, "fit")  # non-overlapping depth ranges are an input error
    results = {}
    calls = {
        "acceleration": lambda: fit_acceleration(ps, bins=bins, fit_range=fit_range,
                                                 n_boot=n_boot, seed=seed),
        "energy": lambda: fit_energy(ps, fit_range=fit_range, n_boot=n_boot, seed=seed),
        "global": lambda: fit_global(ps, z_range=fit_range, v_ref=v_ref),
        "stop_depth": lambda: fit_stop_depth(ps),
    }
    for name, call in calls.items():
        try:
            results[name] = call()
        except InputError as exc:
            results[name] = None
            skipped[name] = str(exc)
    if all(v is None for v in results.values()):
        raise InputError("fit: no method could run: " + "; ".join(f"{k}: {v}" for k, v in skipped.items()))
    return PonceletFit(prepared=ps, acceleration=results["acceleration"], energy=results["energy"],
                       global_=results["global"], stop_depth=results["stop_depth"], skipped=skipped)


__all__ = [
    "Trajectory", "TrajectorySet", "Smoothing", "Descent", "PreparedSet", "from_arrays",
    "load_csv", "load_runfile", "load_trajectories", "smooth", "descent", "prepare",
    "fit_acceleration", "fit_energy", "fit_global", "fit_stop_depth", "fit_all",
    "energy_regression", "AccelerationFit", "EnergyFit", "GlobalFit", "StopDepthFit",
    "PonceletFit", "UNIT_LABELS",
]
