"""The 2D DEM engine: state, contact law, neighbour search, kernels, beds, impacts, run files."""

from .bed import Bed, prepare_bed
from .collision import binary_collision
from .impact import ImpactResult, run_impact
from .runfile import Run, Snapshot, load_run
from .simulation import Simulation
from .state import ContactList, State

__all__ = ["Bed", "prepare_bed", "binary_collision", "ImpactResult", "run_impact", "Run",
           "Snapshot", "load_run", "Simulation", "ContactList", "State"]
