"""Dimensionless DEM units and their conversion to SI.

The DEM uses the units of Clark et al. (docs/theory.md §1.7):

* length  ``d``      the mean grain diameter,
* mass    ``m``      the mass of a grain of diameter exactly ``d`` (one areal density for all grains),
* time    ``tau_c = pi * sqrt(d / (2 g k_n))``, the undamped binary collision time of two such grains.

In these units the linear contact stiffness is ``k = pi**2 / 2`` for every ``k_n`` and gravity is
``g = pi**2 / (2 k_n)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Linear normal stiffness in DEM units (m / tau_c**2): two grains of mass m collide for tau_c.
K_LINEAR = math.pi**2 / 2.0


def gravity_dem(k_n: float) -> float:
    """Gravity in DEM units (d / tau_c**2) for the dimensionless stiffness ``k_n``."""
    if not k_n > 0:
        raise ValueError(f"k_n must be > 0, got {k_n}")
    return math.pi**2 / (2.0 * k_n)


@dataclass(frozen=True)
class UnitSystem:
    """SI scale of the DEM units.

    Parameters
    ----------
    d : float
        Mean grain diameter in metres (paper default 4 mm).
    k_n : float
        Dimensionless normal stiffness, k = k_n m g / d (paper default 4000).
    g : float
        Gravity in m/s^2.
    grain_mass : float
        Mass of a grain of diameter d, in kg. The paper does not give it; the default is a
        photoelastic disk 3.2 mm thick with density 1.2 g/cm^3 (an assumption, replaceable).
    """

    d: float = 4e-3
    k_n: float = 4000.0
    g: float = 9.81
    grain_mass: float = 1200.0 * math.pi * (4e-3) ** 2 / 4 * 3.2e-3

    def __post_init__(self):
        for name in ("d", "k_n", "g", "grain_mass"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")

    @property
    def tau_c(self) -> float:
        """Time unit in seconds."""
        return math.pi * math.sqrt(self.d / (2.0 * self.g * self.k_n))

    @property
    def velocity(self) -> float:
        """Velocity unit d/tau_c in m/s."""
        return self.d / self.tau_c

    @property
    def acceleration(self) -> float:
        """Acceleration unit d/tau_c^2 in m/s^2."""
        return self.d / self.tau_c**2

    @property
    def force(self) -> float:
        """Force unit m d / tau_c^2 in N."""
        return self.grain_mass * self.acceleration

    @property
    def energy(self) -> float:
        """Energy unit m d^2 / tau_c^2 in J."""
        return self.grain_mass * self.velocity**2

    @property
    def g_dem(self) -> float:
        """Gravity in DEM units."""
        return gravity_dem(self.k_n)

    _DIMS = {
        "length": ("d", 1, 0, 0),
        "time": (None, 0, 0, 1),
        "mass": (None, 0, 1, 0),
        "velocity": (None, 1, 0, -1),
        "acceleration": (None, 1, 0, -2),
        "force": (None, 1, 1, -2),
        "energy": (None, 2, 1, -2),
        "stiffness": (None, 0, 1, -2),
        "drag": (None, -1, 1, 0),  # h in kg/m
        "torque": (None, 2, 1, -2),
    }

    def scale(self, quantity: str) -> float:
        """SI value of one DEM unit of ``quantity`` (length, time, mass, velocity, ...)."""
        try:
            _, L, M, T = self._DIMS[quantity]
        except KeyError:
            raise ValueError(
                f"quantity must be one of {sorted(self._DIMS)}, got {quantity!r}"
            ) from None
        return self.d**L * self.grain_mass**M * self.tau_c**T

    def to_si(self, value, quantity: str):
        """Convert ``value`` from DEM units to SI."""
        return value * self.scale(quantity)

    def from_si(self, value, quantity: str):
        """Convert ``value`` from SI to DEM units."""
        return value / self.scale(quantity)

    def as_dict(self) -> dict:
        return {
            "d_m": self.d,
            "k_n": self.k_n,
            "g_m_s2": self.g,
            "grain_mass_kg": self.grain_mass,
            "tau_c_s": self.tau_c,
            "velocity_m_s": self.velocity,
        }
