"""granimpact: grain-scale simulation and analysis of granular impact.

The DEM works in the paper's dimensionless units: length d (mean grain diameter), mass m
(mass of a grain of diameter d), time tau_c = pi*sqrt(d/(2 g k_n)). See `granimpact.units`.
"""

__version__ = "0.1.0"
