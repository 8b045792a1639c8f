"""The parameter table of the contact law: one row per pair of body kinds.

Kinds: 0 grain, 1 wall particle (fixed), 2 intruder. Wall-wall pairs are inactive. The row
layout (``P_*`` columns) is what `contact_force` reads; conventions are stored as 0/1 flags.
"""

from __future__ import annotations

import numpy as np

from ...config import ContactConfig
from ...kinds import GRAIN, INTRUDER, KIND_NAMES, WALL
from .damping import (MODE_MASS_VELOCITY, MODE_SCALE_FREE, gamma_exact, gamma_paper,
                      scale_free_coefficient)


# Column layout of params[ki, kj, :].
(P_K, P_ALPHA, P_DAMP, P_MODE, P_KT, P_MU, P_ACTIVE, P_LEVER, P_ROTATE, P_SLIDE_DAMP,
 P_CLAMP) = range(11)
N_PARAMS = 11
KT_RATIO_MIN = 1e-12  # k_t / k below this is no tangential spring (see ContactTable)
ETA_T_RATIO = 0.5  # eta_t = eta_n / 2 (the paper's gamma_t = gamma_n / 2)


def pair_table(cfg: ContactConfig) -> dict:
    """The PairParams of each active (kind, kind) pair; intruder-wall uses the wall's."""
    return {(GRAIN, GRAIN): cfg.grain, (GRAIN, WALL): cfg.wall,
            (GRAIN, INTRUDER): cfg.pair("intruder"), (INTRUDER, WALL): cfg.wall,
            (INTRUDER, INTRUDER): cfg.pair("intruder")}


def damping_row(cfg: ContactConfig, e: float) -> tuple[float, float]:
    """(mode, coefficient) of the normal dashpot for restitution e under ``cfg.damping``:
    a rate gamma_n (1/tau_c, mass-velocity form) or the dimensionless c (scale-free form)."""
    if cfg.alpha == 1.0 and cfg.damping == "paper":
        return MODE_MASS_VELOCITY, gamma_paper(e)
    if cfg.alpha == 1.0 and cfg.damping == "exact":
        return MODE_MASS_VELOCITY, gamma_exact(e, cfg.stiffness)
    return MODE_SCALE_FREE, scale_free_coefficient(cfg.alpha, e)


class ContactTable:
    """Parameter arrays of the contact law built from a `ContactConfig` (``.params``,
    shape (3, 3, N_PARAMS))."""

    def __init__(self, cfg: ContactConfig):
        self.config = cfg
        p = np.zeros((3, 3, N_PARAMS))
        for (a, b), pp in pair_table(cfg).items():
            row = np.zeros(N_PARAMS)
            row[P_K] = cfg.stiffness
            row[P_ALPHA] = cfg.alpha
            # a spring softer than KT_RATIO_MIN k cannot hold a contact, and its length at the
            # Coulomb limit (F / k_t) would overflow: it counts as no spring
            row[P_KT] = pp.kt_ratio * cfg.stiffness if pp.kt_ratio >= KT_RATIO_MIN else 0.0
            row[P_MU] = pp.mu
            row[P_ACTIVE] = 1.0
            row[P_MODE], row[P_DAMP] = damping_row(cfg, pp.e)
            row[P_LEVER] = float(cfg.lever_arm == "contact_point")
            row[P_ROTATE] = float(cfg.spring == "rotate")
            row[P_SLIDE_DAMP] = float(cfg.slide_reset == "with_damping")
            row[P_CLAMP] = float(cfg.clamp_damping)
            p[a, b] = p[b, a] = row
        self.params = p

    @property
    def rows(self) -> np.ndarray:
        """The table as (9, N_PARAMS): row 3 ki + kj is the pair of kinds (ki, kj); a view,
        so edits of ``params`` show here."""
        return self.params.reshape(-1, N_PARAMS)

    def describe(self) -> dict:
        out = {}
        for a, b in [(0, 0), (0, 1), (0, 2)]:
            r = self.params[a, b]
            out[f"{KIND_NAMES[a]}-{KIND_NAMES[b]}"] = {
                "k": r[P_K], "alpha": r[P_ALPHA], "damping": r[P_DAMP],
                "damping_form": ("gamma*m_eff" if r[P_MODE] == MODE_MASS_VELOCITY
                                 else "c*sqrt(m_eff*k)*x^((alpha-1)/2)"),
                "k_t": r[P_KT], "mu": r[P_MU]}
        return out
