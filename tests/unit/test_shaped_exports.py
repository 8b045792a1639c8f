"""Shaped intruders in the exports and the photoelastic frames: drawn as their polygon."""

import math

import numpy as np
import pytest

from granimpact.io.exports import Frame, IntruderShape, write_extxyz
from granimpact.photoelastic.render import polygon_transmission


def _frame(theta=0.3):
    n = 3
    shape = IntruderShape(np.array([[-2.0, -1.0], [2.0, -1.0], [2.0, 1.0], [-2.0, 1.0]]), 0.25)
    return Frame(index=0, t=1.5, step=10, kind=np.array([0, 0, 2]), radius=np.array([0.5, 0.5, 2.5]),
                 mass=np.ones(n), pos=np.array([[1.0, 1.0], [3.0, 1.0], [10.0, 5.0]]),
                 vel=np.zeros((n, 2)), omega=np.zeros(n), fmag=np.zeros(n), stress=np.zeros((n, 3)),
                 bonds=np.zeros((0, 2), np.int64), fn=np.zeros(0), ft=np.zeros(0),
                 box_lo=np.array([0.0, 0.0]), box_hi=np.array([20.0, 10.0]), shape=shape,
                 theta=theta)


def test_outline_is_the_rounded_rectangle_turned():
    fr = _frame(theta=math.pi / 2)
    xy = fr.outline()
    # a 4 x 2 core rounded by 0.25 turned by 90 degrees: extent 2.5 x 4.5 about (10, 5)
    assert np.ptp(xy[:, 0]) == pytest.approx(2.5, abs=1e-9)
    assert np.ptp(xy[:, 1]) == pytest.approx(4.5, abs=1e-9)
    assert 0.5 * (xy.min(axis=0) + xy.max(axis=0)) == pytest.approx([10.0, 5.0], abs=1e-9)


def test_extxyz_carries_the_outline(tmp_path):
    fr = _frame()
    (p,) = write_extxyz(tmp_path / "a.xyz", [fr])
    import ase.io

    atoms = ase.io.read(p, index=0)
    assert atoms.info["intruder_theta"] == pytest.approx(0.3)
    xy = np.array(str(atoms.info["intruder_outline"]).split(), float).reshape(-1, 2) \
        if isinstance(atoms.info["intruder_outline"], str) else \
        np.asarray(atoms.info["intruder_outline"], float).reshape(-1, 2)
    assert xy == pytest.approx(fr.outline())


def test_gsd_polygon_type_shape_and_orientation(tmp_path):
    import gsd.hoomd

    from granimpact.io.export_binary import write_gsd

    fr = _frame(theta=0.3)
    (p,) = write_gsd(tmp_path / "a.gsd", [fr])
    with gsd.hoomd.open(str(p), "r") as traj:
        g = traj[0]
        ts = g.particles.type_shapes[2]
        assert ts["type"] == "Polygon"
        assert ts["rounding_radius"] == pytest.approx(0.25)
        assert np.asarray(ts["vertices"]) == pytest.approx(fr.shape.vertices)
        q = g.particles.orientation[2]
        assert q == pytest.approx([math.cos(0.15), 0, 0, math.sin(0.15)], abs=1e-6)
        assert g.particles.orientation[0] == pytest.approx([1, 0, 0, 0])


def test_polygon_coverage_is_its_area():
    # a 3 x 2 rectangle tilted by 0.4 rad: the summed pixel coverage is its area (anti-aliased
    # edges: error ~ perimeter x pixel^2 / 12 per unit length, < 1 % at 0.05 pixels)
    c, s = math.cos(0.4), math.sin(0.4)
    R = np.array([[c, -s], [s, c]])
    sq = np.array([[-1.5, -1], [1.5, -1], [1.5, 1], [-1.5, 1], [-1.5, -1]]) @ R.T + [5.0, 5.0]
    pixel = 0.05
    trans = polygon_transmission((200, 200), 0.0, 10.0, pixel, sq)
    assert (1 - trans).sum() * pixel**2 == pytest.approx(6.0, rel=5e-3)
    # the same outline traversed clockwise
    trans2 = polygon_transmission((200, 200), 0.0, 10.0, pixel, sq[::-1])
    assert trans2 == pytest.approx(trans)
    # a pixel at the centre is fully dark, one far away fully lit
    assert trans[100, 100] == 0.0 and trans[5, 5] == 1.0


def test_outline_matches_the_engine_body():
    """The exports' outline (io may not import the engine) is the engine body's outline."""
    from granimpact.dem.spheropolygon import Spheropolygon

    body = Spheropolygon.triangle(2.0, 8.0, tail=1.0, tip_radius=0.3)
    shape = IntruderShape(body.vertices, body.rounding)
    ours = shape.outline((3.0, -2.0), 0.7, per_arc=16)
    ref = body.outline(0.7, per_arc=16) + [3.0, -2.0]
    assert ours == pytest.approx(ref, abs=1e-12)
