"""A single binary collision, simulated with the engine: measured restitution and duration.

Users need this because the paper's damping formula does not give exactly the requested e, and for alpha != 1 the duration depends on the impact speed.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import ContactConfig
from ..errors import InputError
from ..kinds import GRAIN, INTRUDER, WALL
from .simulation import Simulation
from .state import State


def binary_collision(contact: ContactConfig, pair: str = "grain", speed: float = 0.1,
                     angle: float = 0.0, diameters: tuple[float, float] = (1.0, 1.0),
                     dt: float = 0.002, omega: tuple[float, float] = (0.0, 0.0),
                     max_contact: float = 50.0) -> dict:
    """Collide body A (a grain) with body B of kind ``pair`` (grain, wall or intruder).

    A moves at ``speed`` (d/tau_c) and meets B with the line of centres at ``angle`` (radians)
    from its velocity; B is at rest (a wall particle is fixed). Gravity is off. Returns the
    normal restitution (normal relative speed after, along the final normal, over before), the
    contact duration (tau_c, overlap zero crossings interpolated linearly), the normal and
    tangential impulses (time integrals of the pair force, m d/tau_c), and the kinetic energy
    ratio after/before.
    """
    kinds = {"grain": GRAIN, "wall": WALL, "intruder": INTRUDER}
    if pair not in kinds:
        raise InputError(f"pair must be one of {sorted(kinds)}, got {pair!r}")
    if not speed > 0:
        raise InputError(f"speed must be > 0 d/tau_c, got {speed}")
    if not -math.pi / 2 < angle < math.pi / 2:
        raise InputError(f"angle must be in (-pi/2, pi/2), got {angle}")
    ra, rb = 0.5 * diameters[0], 0.5 * diameters[1]
    width = 50.0 * (ra + rb) + 10.0
    gap = 1e-3
    # A moves along +x; at first touch the line of centres makes ``angle`` with its velocity.
    xb, yb = 0.5 * width, 10.0
    xa = xb - (ra + rb + gap) * math.cos(angle)
    ya = yb - (ra + rb + gap) * math.sin(angle)
    v = np.array([speed, 0.0])
    state = State(pos=[[xa, ya], [xb, yb]], vel=[v, [0.0, 0.0]], omega=list(omega),
                  radius=[ra, rb], mass=[diameters[0] ** 2, diameters[1] ** 2],
                  kind=[GRAIN, kinds[pair]], width=width)
    sim = Simulation(state, contact, dt=dt, gravity=0.0, skin=0.2 * (ra + rb), skin_big=0.2 * (ra + rb),
                     threads=1, check_every=0)
    s = sim.state

    def overlap():
        return ra + rb - math.hypot(*(s.pos[0] - s.pos[1]))

    n0 = (s.pos[1] - s.pos[0]) / np.linalg.norm(s.pos[1] - s.pos[0])  # from A to B
    v_rel0 = s.vel[0] - s.vel[1]
    vn_before = float(v_rel0 @ n0)
    ek0 = _kinetic(s, sim)
    t_in = t_out = None
    jn = jn_abs = jt = 0.0  # impulses on A, summed from the pair force
    prev_x, prev_t = overlap(), s.time
    max_steps = int(max_contact / dt)
    for _ in range(max_steps):
        sim.run(1)
        fp = sim.pair_forces()
        if len(fp):
            fn, ft = fp[0, 2], fp[0, 3]
            jn += fn * dt
            jn_abs += abs(fn) * dt
            jt += ft * dt
        x = overlap()
        if t_in is None and x > 0 >= prev_x:
            t_in = prev_t + (s.time - prev_t) * (-prev_x) / (x - prev_x)
        if t_in is not None and x <= 0 < prev_x:
            t_out = prev_t + (s.time - prev_t) * prev_x / (prev_x - x)
            break
        prev_x, prev_t = x, s.time
    separated = t_out is not None
    if t_in is None:
        raise RuntimeError(f"the bodies did not touch within {max_contact} tau_c")
    n1 = (s.pos[1] - s.pos[0]) / np.linalg.norm(s.pos[1] - s.pos[0])
    vn_after = float((s.vel[0] - s.vel[1]) @ n1)
    return {
        "pair": pair,
        "restitution": -vn_after / vn_before,
        # an overdamped contact (e.g. the paper's formula for e = 0.1 against a wall) creeps
        # towards zero overlap and never separates: duration is then infinite
        "duration": (t_out - t_in) if separated else math.inf,
        "separated": separated,
        "impulse_normal": float(jn),
        # the Coulomb cap is mu |F_n|: the linear dashpot turns attractive near separation,
        # so the cap bounds the tangential impulse by mu times this integral of |F_n|
        "impulse_normal_abs": float(jn_abs),
        "impulse_tangential": float(abs(jt)),
        "energy_ratio": _kinetic(s, sim) / ek0,
        "speed": speed,
        "angle": angle,
        "dt": dt,
    }


def _kinetic(s, sim) -> float:
    mob = s.kind != WALL
    ek = 0.5 * np.sum(s.mass[mob] * np.sum(s.vel[mob] ** 2, axis=1))
    ek += 0.5 * np.sum((s.omega**2)[mob] / sim.inv_inertia[mob])
    return float(ek)


def pair_survey(contact: ContactConfig, polydispersity: float = 0.2,
                intruder_diameter: float = 10.0, speed: float = 0.1, dt: float = 0.002) -> list[dict]:
    """Head-on collisions of every pair kind: grain-grain for the smallest, mean and largest
    grains (diameters 1 -+ ``polydispersity``, in d), a mean grain against a wall particle and
    against an intruder of ``intruder_diameter`` d (mass = diameter^2, in m). Each result of
    `binary_collision` gets a ``case`` name, the requested e of its pair and a ``note`` (None,
    or why the time-step guard leaves the pair out: its damping mode gives less than half the
    requested e however small dt is, see `granimpact.dem.contact.timestep`)."""
    from .contact.timestep import UNREACHABLE

    r = float(polydispersity)
    cases = [("grain-grain smallest", "grain", (1 - r, 1 - r)),
             ("grain-grain mean", "grain", (1.0, 1.0)),
             ("grain-grain largest", "grain", (1 + r, 1 + r)),
             ("grain-wall", "wall", (1.0, 1.0)),
             ("grain-intruder", "intruder", (1.0, float(intruder_diameter)))]
    out = []
    for name, pair, diam in cases:
        res = binary_collision(contact, pair, speed=speed, diameters=diam, dt=dt)
        e_req = contact.pair(pair).e
        note = None
        if res["restitution"] < UNREACHABLE * e_req or not res["separated"]:
            note = (f"the {contact.damping!r} damping cannot reach e = {e_req:g} for this pair at "
                    "any dt; the time-step accuracy guard ignores it")
        res.update(case=name, diameters=list(diam), requested_e=e_req, note=note)
        out.append(res)
    return out
