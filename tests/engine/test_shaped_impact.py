"""Shaped intruders dropped on beds: the disk limit of a 64-gon, mirror symmetry, and the
sign of the tilt instability against the collisional model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granimpact.config import ContactConfig, ImpactConfig
from granimpact.dem.impact import run_impact
from granimpact.dem.simulation import Simulation
from granimpact.dem.spheropolygon import Spheropolygon
from granimpact.dem.state import State
from granimpact.kinds import GRAIN, INTRUDER, WALL

SMALL_BED = dict(n=300, width=20.0, height=20.0, settle_ke=1e-6, relax_time=20.0)


def regular_outline_of_area(n: int, area: float, rounding: float) -> np.ndarray:
    """Vertices of a regular n-gon whose rounded body (`Spheropolygon.polygon`) has ``area``."""
    t = 2 * math.pi * np.arange(n) / n
    lo, hi = 0.5 * math.sqrt(area / math.pi), 2 * math.sqrt(area / math.pi)
    for _ in range(60):  # bisection on the circumradius: the area grows with it
        R = 0.5 * (lo + hi)
        v = np.stack([R * np.cos(t), R * np.sin(t)], axis=1)
        lo, hi = (R, hi) if Spheropolygon.polygon(v, rounding).area < area else (lo, R)
    return v


@pytest.fixture(scope="module")
def bed_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("beds")


@pytest.mark.parametrize("n_vertices", [128, 256])
def test_many_sided_polygon_reproduces_the_disk_intruder(bed_cache, n_vertices):
    """A regular n-gon (rounding 0.05 d) of the disk's area and mass follows the disk's z(t)
    at v0 = 0.7 within 2 % of the disk's largest depth over 100 tau_c after contact.

    Window: on this small bed (D = 4 d, 300 grains) the intruder stops after ~17 tau_c, then
    rebounds and rocks on the shallow bed; 100 tau_c covers penetration, stop and the rocking,
    where any difference in the intruder's rotation shows. The disk run itself is not chaotic
    at this level (a drop 1e-7 d to the side changes z by < 1e-4 of z_max). Facets are not
    free: each flat edge lets the normal force turn the body (measured, same bed: a 64-gon
    rotates ~1.7x faster than the disk and departs by 9 % of z_max over 100 tau_c, 2.3 %
    over the penetration; 128-gon 1.4 %, 256-gon 1.0 %), so the disk limit is asserted for
    128 and 256 vertices."""
    D = 4.0
    cache = bed_cache
    base = dict(bed=SMALL_BED, run=dict(t_max=100.0, threads=1, snapshot_every=200.0))
    disk = ImpactConfig.model_validate({**base, "intruder": dict(diameter=D, v0=0.7)})
    v = regular_outline_of_area(n_vertices, math.pi * D * D / 4, 0.05)
    poly = ImpactConfig.model_validate({**base, "intruder": dict(
        diameter=D, v0=0.7, shape="polygon", vertices=v.tolist(), rounding=0.05, mass=D * D)})
    rd = run_impact(disk, cache_dir=cache)
    rp = run_impact(poly, cache_dir=cache)
    assert rp.summary["intruder_mass"] == pytest.approx(D * D)
    td, zd = rd.series["t"].to_numpy(), rd.series["z"].to_numpy()
    tp, zp = rp.series["t"].to_numpy(), rp.series["z"].to_numpy()
    win = (td >= 0) & (td <= 100.0)
    diff = np.abs(np.interp(td[win], tp, zp) - zd[win])
    zmax = zd[win].max()
    assert zmax > 1.0  # a real penetration
    assert diff.max() < 0.02 * zmax, (diff.max(), zmax)


# -- a mirror-symmetric bed ----------------------------------------------------------------
def lattice_bed(cols=30, rows=10) -> State:
    """A triangular lattice of unit grains on a floor of fixed unit particles, in a periodic
    box of width ``cols`` d; mirror symmetric about x = cols / 2 (even rows at x = i + 1/2,
    odd rows at x = i)."""
    pts, kinds = [], []
    h = math.sqrt(3) / 2
    for r in range(rows + 1):
        for i in range(cols):
            pts.append(((i + 0.5) if r % 2 == 0 else float(i), 0.5 + r * h))
            kinds.append(WALL if r == 0 else GRAIN)
    n = len(pts)
    return State(pos=np.array(pts), vel=np.zeros((n, 2)), omega=np.zeros(n),
                 radius=np.full(n, 0.5), mass=np.ones(n), kind=np.array(kinds), width=float(cols))


def drop_triangle(theta0: float, slope: float = 1.0, t_after=50.0):
    """A triangle of ``slope`` (width 8 d, tail 2 d, tip radius 0.2 d) dropped at 0.7 d/tau_c on the axis of
    the lattice bed; returns theta(t) from first contact over ``t_after`` tau_c."""
    s = lattice_bed()
    body = Spheropolygon.triangle(slope, 8.0, tail=2.0, tip_radius=0.2)
    top = s.pos[:, 1].max() + 0.5
    y = top - body.lowest_point(theta0) + 0.05
    s.append(pos=(s.width / 2, y), vel=(0.0, -0.7), omega=0.0, radius=1.0, mass=body.mass,
             kind=INTRUDER, shape=body, theta=theta0)
    sim = Simulation(s, ContactConfig(), dt=0.02, threads=1)
    i = s.n - 1
    while s.force[i, 1] == 0.0:
        sim.run(1)
    thetas = []
    for _ in range(int(t_after / 0.02)):
        sim.run(1)
        thetas.append(s.theta[i])
    return np.array(thetas), s


def test_symmetric_drop_keeps_theta_zero():
    """Symmetric triangle, symmetric bed, dropped on the axis: no rotation beyond round-off
    (|theta| < 1e-6 rad over 50 tau_c; mirror pairs are summed in different orders, so exact
    zero is not expected)."""
    th, s = drop_triangle(0.0)
    assert np.max(np.abs(th)) < 1e-6
    assert s.pos[-1, 1] < s.pos[:, 1][s.kind == GRAIN].max() + 4.0  # it did penetrate


def test_tilted_drop_rotates_with_the_model_sign():
    """A slope-2 triangle tilted by 0.02 rad turns, during its penetration (the first
    10 tau_c after contact), in the sense of the collisional model's torque at that tilt
    (the DEM orientation is the model's theta, torque about z = the model's about y; for
    this outline the model, without tip drag, gives an overturning torque at s = 2)."""
    from granimpact.models.collisional import CollisionalModel
    from granimpact.models.collisional.shapes import Triangle

    shape = Triangle(2.0, 8.0, tail=2.0, tip_radius=0.2)
    model_torque = CollisionalModel(B0=1.0).torque(shape, 0.02)
    assert model_torque > 0
    th, _ = drop_triangle(0.02, 2.0)
    early = th[: int(10.0 / 0.02)] - 0.02
    change = early[np.argmax(np.abs(early))]
    assert abs(change) > 1e-2  # far beyond the symmetric run's round-off (1e-13)
    assert np.sign(change) == np.sign(model_torque)
