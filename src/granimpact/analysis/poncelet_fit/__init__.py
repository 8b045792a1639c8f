"""Sets of impact trajectories: loading, smoothing, and fits of the Poncelet law.

The Poncelet law is m a = m g - f(z) - h(z) v^2 on the way down, with z the
depth (positive down, z = 0 at first contact) and v = dz/dt > 0. This module measures f(z) and h(z)
from a set of trajectories of the same intruder (same mass) at different impact speeds:

* :func:`fit_acceleration` - in each depth bin, a against v^2 across trajectories (slope -h/m,
  intercept g - f/m), the paper's figure "a versus v^2";
* :func:`fit_energy` - at each depth, K(z) = S(z) K0 + Q(z) across trajectories; then
  h = -(m/2) d ln S/dz and f = m g - dQ/dz - (2h/m) Q (velocities only);
* :func:`fit_global` - one least-squares fit of (f0, k, b) of f = f0 + k z, h = b to the v(z) of all
  trajectories at once (closed-form K(z), one nuisance speed per trajectory);
* :func:`fit_stop_depth` - z_stop = a ln(b' K0 + 1) + c, with h_eff = m/(2a), f0_eff = m g + 1/(a b').

Only the descending part of each trajectory is used: from the impact (first sample with smoothed
z >= 0) up to the first zero of the smoothed v, minus ``trim`` at both ends (filter edge effects
at the impact kink and at the stop). DEM overshoot and rebound (z falling after z_max) is never used.

Units: "SI" (s, m, kg, N) or "DEM" (tau_c, d, grain mass m); every table and plot states them.
"""

from .acceleration import AccelerationFit, fit_acceleration
from .combined import PonceletFit, fit_all
from .data import Trajectory, from_arrays, load_csv, load_runfile, load_trajectories, TrajectorySet, MIN_DESCENT_POINTS, UNIT_LABELS
from .energy import EnergyFit, fit_energy
from .global_fit import GlobalFit, energy_regression, fit_global
from .smoothing import Smoothing, Descent, PreparedSet, smooth, descent, prepare
from .stop_depth import StopDepthFit, fit_stop_depth

__all__ = ['AccelerationFit', 'Descent', 'EnergyFit', 'GlobalFit', 'MIN_DESCENT_POINTS', 'PonceletFit', 'PreparedSet', 'Smoothing', 'StopDepthFit', 'Trajectory', 'TrajectorySet', 'UNIT_LABELS', 'descent', 'energy_regression', 'fit_acceleration', 'fit_all', 'fit_energy', 'fit_global', 'fit_stop_depth', 'from_arrays', 'load_csv', 'load_runfile', 'load_trajectories', 'prepare', 'smooth']
