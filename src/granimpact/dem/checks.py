"""Set-up checks of an impact config, run before any expensive step (placement, settling).

The config's own validators check each value and the geometry; what needs the contact law
is checked here: the time step against the stability bound of every pair kind the run will
hold (`contact.timestep`), and the stiffness against the overlaps the run will produce (a
contact softer than that is a blow-up found only after the bed has settled).
"""

from __future__ import annotations

import math

from ..config import ImpactConfig
from ..errors import InputError
from ..kinds import GRAIN, INTRUDER, WALL
from .contact.timestep import timestep_bounds

#: The engine stops a run whose worst overlap passes half a diameter (`Simulation`). The
#: estimates below are rough (a head-on hit of a mean grain; a static column), so a set-up
#: is refused only when its estimate passes a whole diameter: surely a blow-up, never a run
#: that would have worked.
OVERLAP_LIMIT = 1.0


def pair_masses_of(cfg: ImpactConfig, intruder: bool = True) -> dict:
    """Reduced masses (m) of the lightest pair of each kind of ``cfg``: grains of diameter
    d(1 - r) weigh (1 - r)^2 m (one areal density), walls are fixed."""
    r = cfg.bed.polydispersity
    g = (1.0 - r) ** 2
    out = {"grain-grain": (GRAIN, GRAIN, g / 2.0), "grain-wall": (GRAIN, WALL, g)}
    if intruder:
        mi = cfg.intruder.mass_value
        out["grain-intruder"] = (GRAIN, INTRUDER, g * mi / (g + mi))
        out["intruder-wall"] = (INTRUDER, WALL, mi)
    return out


def check_setup(cfg: ImpactConfig, intruder: bool = True) -> None:
    """InputError naming the field when ``cfg`` cannot run: ``run.dt`` above the stability
    bound of a pair kind, or ``contact.stiffness`` so soft that the launch (speed
    ``intruder.v0``) or the weight of the bed overlaps contacts by more than
    `OVERLAP_LIMIT` diameters. ``intruder``: include the intruder's pairs (False for a bed)."""
    c = cfg.contact
    speed = max(cfg.intruder.v0 if intruder else 0.0, 0.5)
    b = timestep_bounds(c, pair_masses_of(cfg, intruder), speed)
    if not cfg.run.dt <= b.stability:
        raise InputError(
            f"run.dt = {cfg.run.dt} tau_c is above the stability bound {b.stability:.4g} tau_c "
            f"of the stiffest contact mode ({b.stability_mode}) for contact.stiffness = "
            f"{c.stiffness:g} and the pairs' e: lower run.dt or contact.stiffness, or raise the "
            f"pairs' e")
    k, a = c.stiffness, c.alpha
    # the bottom grains carry the column above them: about bed.height grains of weight g m
    column = cfg.bed.n / cfg.bed.width * c.gravity
    x_static = (column / k) ** (1.0 / a)
    if intruder:
        mi = cfg.intruder.mass_value
        m_eff = mi / (1.0 + mi)  # the intruder striking one mean grain head-on
        # (alpha+1)/2 m_eff v^2 = k x^(alpha+1) at the deepest point
        x_hit = ((a + 1.0) * m_eff * cfg.intruder.v0**2 / (2.0 * k)) ** (1.0 / (a + 1.0))
        # weight of the intruder resting on the grains under it
        x_rest = (mi * c.gravity / k) ** (1.0 / a)
        x_static = max(x_static, x_rest)
    else:
        x_hit = 0.0
    worst = max(x_hit, x_static)
    if not math.isfinite(worst) or worst > OVERLAP_LIMIT:
        what, fix = (("the launch at intruder.v0", "or lower intruder.v0") if x_hit >= x_static
                     else ("the weight of the bed", "or lower bed.n / bed.width"))
        raise InputError(
            f"contact.stiffness = {k:g} is too soft: {what} would overlap the grains "
            f"by {worst:.3g} diameters (limit {OVERLAP_LIMIT}); raise contact.stiffness {fix}")


__all__ = ["check_setup", "pair_masses_of", "OVERLAP_LIMIT"]
