"""Contact law: power-law normal spring with a dashpot, Cundall-Strack tangential spring.

Small sub-laws (`normal`, `damping`, `tangential`) are composed into one numba function,
`contact_force`, which the CPU pair kernel inlines and a GPU backend can reuse; `ContactTable`
turns a `ContactConfig` into per-pair-kind parameter rows (kinds: 0 grain, 1 wall particle,
2 intruder); `timestep` gives the time-step bounds of the configured pairs.

Normal force on i (n from j to i, overlap x > 0, v_n = (v_i - v_j).n): F_n = k x^alpha -
eta_n v_n, optionally clamped at 0. Tangential: spring xi from the contact-point relative
velocity, trial force -k_t x^(alpha-1) xi - eta_t v_t with eta_t = eta_n / 2, Coulomb cap
mu |F_n|. Torque on i: -(lever arm) n x F_t with lever arm r_i - x/2 or r_i.
"""

from .damping import (MODE_MASS_VELOCITY, MODE_SCALE_FREE, gamma_exact, gamma_paper,
                      scale_free_coefficient)
from .law import LAW_LINEAR_MV, LAW_NO_SPRING, contact_force, law_flags, law_of, law_tag
from .table import (ETA_T_RATIO, GRAIN, INTRUDER, KIND_NAMES, N_PARAMS, P_ACTIVE, P_ALPHA,
                    P_CLAMP, P_DAMP, P_K, P_KT, P_LEVER, P_MODE, P_MU, P_ROTATE, P_SLIDE_DAMP,
                    WALL, ContactTable, damping_row, pair_table)

__all__ = ["GRAIN", "WALL", "INTRUDER", "KIND_NAMES", "ContactTable", "contact_force",
           "law_flags", "law_of", "law_tag", "LAW_LINEAR_MV", "LAW_NO_SPRING",
           "gamma_paper", "gamma_exact", "scale_free_coefficient", "damping_row", "pair_table",
           "MODE_MASS_VELOCITY", "MODE_SCALE_FREE", "ETA_T_RATIO", "N_PARAMS", "P_K", "P_ALPHA",
           "P_DAMP", "P_MODE", "P_KT", "P_MU", "P_ACTIVE", "P_LEVER", "P_ROTATE",
           "P_SLIDE_DAMP", "P_CLAMP"]
