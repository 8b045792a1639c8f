"""granimpact: grain-scale simulation and analysis of granular impact.

The DEM works in the paper's dimensionless units: length d (mean grain diameter), mass m
(mass of a grain of diameter d), time tau_c = pi*sqrt(d/(2 g k_n)). See `granimpact.units`.

The public API (``import granimpact as gi``) is listed in ``__all__``. Names are imported on
first use, so ``import granimpact`` stays light: the numba engine loads only when a simulation
name (``gi.prepare_bed``, ``gi.run_impact``, ...) is touched.
"""

from __future__ import annotations

import importlib
from typing import Any

from ._version import __version__

#: public name -> module that defines it
_API = {
    # configuration, units, errors
    "ImpactConfig": "granimpact.config", "BedConfig": "granimpact.config",
    "ContactConfig": "granimpact.config", "IntruderConfig": "granimpact.config",
    "RunConfig": "granimpact.config", "load_toml": "granimpact.config",
    "apply_params": "granimpact.config", "UnitSystem": "granimpact.units",
    "GranimpactError": "granimpact.errors", "InputError": "granimpact.errors",
    "SimulationBlowup": "granimpact.errors",
    # files
    "load_run": "granimpact.io.runfile", "Run": "granimpact.io.runfile",
    "Snapshot": "granimpact.io.runfile",
    # body kinds
    "GRAIN": "granimpact.kinds", "WALL": "granimpact.kinds", "INTRUDER": "granimpact.kinds",
    # the engine
    "Bed": "granimpact.dem.bed", "prepare_bed": "granimpact.dem.bed",
    "run_impact": "granimpact.dem.impact", "ImpactResult": "granimpact.dem.impact",
    "Simulation": "granimpact.dem.simulation", "State": "granimpact.dem.state",
    "binary_collision": "granimpact.dem.collision",
    # models
    "PonceletLaw": "granimpact.models.poncelet", "CollisionalModel": "granimpact.models.collisional",
    # analyses
    "ForceFluctuations": "granimpact.analysis.signals", "SpaceTime": "granimpact.analysis.spacetime",
    "Participation": "granimpact.analysis.network", "PonceletFit": "granimpact.analysis.poncelet_fit",
    "fit_all": "granimpact.analysis.poncelet_fit",
    "load_trajectories": "granimpact.analysis.poncelet_fit",
    # sweeps and studies
    "SweepSpec": "granimpact.sweep", "parse_spec": "granimpact.sweep", "run_sweep": "granimpact.sweep",
    "reproduce": "granimpact.studies.registry", "get_study": "granimpact.studies.registry",
    "Check": "granimpact.studies.registry",
}

__all__ = sorted(_API) + ["__version__"]


def __getattr__(name: str) -> Any:
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'granimpact' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))
