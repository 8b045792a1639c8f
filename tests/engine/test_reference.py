"""The engine against an independent brute-force numpy implementation of the same model.

`reference_dem.ReferenceDEM` is written from docs/theory.md section 1.7 and the contact.py docstring
only. Both integrate the same equations with the same velocity-Verlet scheme, so they differ only
by the order of floating-point summations (the engine sums pair forces per body in slot order,
the reference with np.bincount): about 1e-16 per step. The system is made mildly dissipative
(e = 0.5 grains, 0.1 walls), slow (random speeds ~0.05 d/tau_c) and short (1000 steps of
0.02 tau_c = 20 tau_c), so chaotic amplification of that round-off stays far below the 1e-10
tolerance of the issue (measured: ~1e-13 after 1000 steps for both friction models).
"""

from __future__ import annotations

import numpy as np
import pytest

from granimpact.config import ContactConfig
from granimpact.dem import Simulation, State

from reference_dem import ReferenceDEM, lattice_system

WIDTH = 16.0
# Gravity 16x the paper's value (1.23e-3 for k_n = 4000): the loose lattice then collapses into
# a dense, frictional pile (~300 contacts, tens of them sliding) within the 20 tau_c compared.
GRAVITY = 0.02
DT = 0.02
TOL = 1e-10


def max_overlap(system):
    """Largest overlap of a pair with at least one grain (the wall row itself touches)."""
    pos, radius, kind, width = (system[k] for k in ("pos", "radius", "kind", "width"))
    d = pos[:, None] - pos[None]
    d[..., 0] -= width * np.round(d[..., 0] / width)
    r = np.hypot(d[..., 0], d[..., 1])
    r[(kind[:, None] == 1) & (kind[None] == 1)] = np.inf
    np.fill_diagonal(r, np.inf)
    return float((radius[:, None] + radius[None] - r).max())


def contact(kt, damping="paper"):
    # the numpy reference implements the former conventions
    return ContactConfig(damping=damping, grain=dict(e=0.5, mu=0.5, kt_ratio=kt),
                         wall=dict(e=0.1, mu=0.9, kt_ratio=kt), lever_arm="radius",
                         spring="project", slide_reset="elastic")


def deviations(sim, ref):
    s = sim.state
    dp = s.pos - ref.pos
    dp[:, 0] -= s.width * np.round(dp[:, 0] / s.width)
    return (float(np.abs(dp).max()), float(np.abs(s.vel - ref.vel).max()),
            float(np.abs(s.omega - ref.omega).max()))


def run_both(system, cfg, nsteps, block=100, **ref_kw):
    state = State(**{k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in system.items()})
    sim = Simulation(state, cfg, dt=DT, gravity=GRAVITY, threads=1)
    ref = ReferenceDEM(contact=cfg, dt=DT, gravity=GRAVITY, **system, **ref_kw)
    sliding = 0
    worst = (0.0, 0.0, 0.0)
    for _ in range(nsteps // block):
        sim.run(block)
        ref.step(block)
        sliding += ref.n_sliding
        worst = tuple(max(a, b) for a, b in zip(worst, deviations(sim, ref)))
    return sim, ref, worst, sliding


@pytest.mark.parametrize("kt,damping", [(0.8, "paper"), (0.0, "paper"), (0.8, "exact")],
                         ids=["model1", "model2", "model1-exact"])
@pytest.mark.slow  # settles a bed or runs thousands of steps (seconds)
def test_engine_matches_reference(kt, damping):
    system = lattice_system()
    assert max_overlap(system) < 0  # contacts form in the run
    sim, ref, (dpos, dvel, domega), sliding = run_both(system, contact(kt, damping), 1000)
    # the comparison is meaningful: a dense pile with many (and sliding) contacts
    assert ref.n_contacts > 200
    assert len(sim.contacts()["i"]) == ref.n_contacts
    if kt > 0:
        assert sliding > 50  # Coulomb cap hits summed over the sampled steps
    assert dpos < TOL, f"positions differ by {dpos:.3g}"
    assert dvel < TOL, f"velocities differ by {dvel:.3g}"
    assert domega < TOL, f"angular velocities differ by {domega:.3g}"


def test_contacts_present_at_start_match_reference():
    """Contacts that exist when the Simulation is built (lowest row overlapping the wall, with
    random spins, so v_t != 0): the spring of a contact is the integral of v_t from its start,
    so xi = 0 at t0 and the force of the first half kick is -eta_t v_t, with no k_t v_t dt term
    (LAMMPS' gran/history pair styles likewise skip the shear update during setup)."""
    system = lattice_system(y0=1.0)
    assert max_overlap(system) > 0
    sim, ref, (dpos, dvel, domega), _ = run_both(system, contact(0.8), 300)
    assert max(dpos, dvel, domega) < TOL, (
        f"max deviation pos {dpos:.3g}, vel {dvel:.3g}, omega {domega:.3g}: "
        "the engine's construction-time force pass advances the springs by v_t dt")
