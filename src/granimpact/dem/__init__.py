"""The 2D DEM engine: state, contact law, neighbour search, kernels, the driver with its writers
and stop conditions, beds, impacts and the binary-collision check. Importing it loads numba."""

from .bed import Bed, prepare_bed
from .collision import binary_collision
from .impact import ImpactResult, run_impact
from .simulation import Simulation
from .state import ContactList, State

__all__ = ["Bed", "prepare_bed", "binary_collision", "ImpactResult", "run_impact",
           "Simulation", "ContactList", "State"]
