"""[intruder] shape parameters: validation and the DEM body they build (closed forms)."""

from __future__ import annotations

import math

import pytest

from granimpact.config import ImpactConfig, IntruderConfig
from granimpact.dem.impact import intruder_body
from granimpact.dem.state import State
from granimpact.errors import InputError
from granimpact.kinds import INTRUDER


def test_disk_is_the_default_and_builds_no_body():
    ic = IntruderConfig()
    assert ic.shape == "disk" and not ic.shaped and intruder_body(ic) is None


def test_rectangle_body_mass_and_inertia_closed_form():
    """Sharp 6 x 2 d rectangle: area 12 d^2, mass 4/pi m/d^2 times it, I = M (a^2 + b^2)/12."""
    body = intruder_body(IntruderConfig(shape="rectangle", width=6.0, height=2.0))
    M = 12 * 4 / math.pi
    assert body.area == pytest.approx(12.0, rel=1e-12)
    assert body.mass == pytest.approx(M, rel=1e-12)
    assert body.inertia == pytest.approx(M * (36 + 4) / 12, rel=1e-12)


def test_triangle_given_mass_and_regions():
    body = intruder_body(IntruderConfig(shape="triangle", slope=1.0, diameter=8.0, tail=2.0,
                                        mass=50.0))
    assert body.mass == 50.0
    assert body.region_names == ("left", "right", "tip", "tail")


@pytest.mark.parametrize("fields, field", [
    (dict(shape="polygon"), "vertices"),
    (dict(shape="disk", vertices=[(0, 0), (1, 0), (0, 1)]), "vertices"),
    (dict(shape="triangle", slope=0.0), "tail"),
    (dict(shape="triangle", slope=-1.0), "slope"),
    (dict(shape="ogive", aspect=0.0), "aspect"),
    (dict(theta0=4.0), "theta0"),
])
def test_bad_shape_fields_name_the_field(fields, field):
    with pytest.raises((InputError, ValueError), match=field):
        ImpactConfig.model_validate({"intruder": fields})


def test_state_inertia_of_disks_unchanged_and_of_shapes_scaled_with_mass():
    body = intruder_body(IntruderConfig(shape="rectangle", width=4.0, height=4.0))
    s = State(pos=[[0.0, 0.0]], vel=[[0.0, 0.0]], omega=[0.0], radius=[0.6], mass=[1.44],
              kind=[0], width=50.0)
    s.append((10.0, 0.0), (0.0, 0.0), 0.0, 0.0, 2 * body.mass, INTRUDER, shape=body)
    inv = s.inv_inertia
    assert inv[0] == 8.0 / (1.44 * 1.2**2)  # the disk expression, bit for bit
    assert inv[1] == pytest.approx(1.0 / (2 * body.inertia), rel=1e-15)
    assert s.radius[1] == pytest.approx(body.bounding_radius)
