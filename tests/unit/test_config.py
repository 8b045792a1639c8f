"""Config validation: every invalid value is an InputError that names the dotted field."""

from __future__ import annotations

import pytest

from granimpact.config import ImpactConfig, load_toml, set_path
from granimpact.errors import InputError

SMALL_BED = "[bed]\nn = 300\nwidth = 20.0\nheight = 20.0\n"

INVALID = [
    # (TOML text, dotted field the message must name)
    ("[contact.grain]\ne = 0.0\n", "contact.grain.e"),
    ("[contact.grain]\ne = -0.3\n", "contact.grain.e"),
    ("[contact.grain]\ne = 1.01\n", "contact.grain.e"),
    ("[contact.wall]\ne = 2.0\n", "contact.wall.e"),
    ("[contact.intruder]\ne = 0.0\n", "contact.intruder.e"),
    ("[contact.grain]\nmu = -0.1\n", "contact.grain.mu"),
    ("[contact.wall]\nmu = -1.0\n", "contact.wall.mu"),
    ("[bed]\npolydispersity = 1.0\n", "bed.polydispersity"),
    ("[bed]\npolydispersity = -0.1\n", "bed.polydispersity"),
    ("[bed]\nn = 0\n", "bed.n"),
    ("[bed]\nn = -5\n", "bed.n"),
    ("[run]\ndt = 0.2\n", "run.dt"),
    ("[run]\ndt = 0.1000001\n", "run.dt"),
    ("[run]\ndt = 0.0\n", "run.dt"),
    (SMALL_BED + "[intruder]\ndiameter = 20.0\n", "intruder.diameter"),
    (SMALL_BED + "[intruder]\ndiameter = 35.0\n", "intruder.diameter"),
    ("[bed]\nfoo = 1\n", "bed.foo"),
    ("[contact.grain]\nfriction = 0.5\n", "contact.grain.friction"),
    ("[run]\nd_t = 0.01\n", "run.d_t"),
    ("unknown_top = 3\n", "unknown_top"),
    ("[intruders]\nv0 = 1.0\n", "intruders"),
]


@pytest.mark.parametrize("text,field", INVALID, ids=[f for _, f in INVALID])
def test_invalid_value_names_field(tmp_path, text, field):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        load_toml(path)
    msg = str(info.value)
    assert field in msg, msg
    assert str(path) in msg  # the message says which file


def test_boundary_values_are_accepted(tmp_path):
    path = tmp_path / "ok.toml"
    path.write_text(SMALL_BED + "polydispersity = 0.0\n"
                    "[contact.grain]\ne = 1.0\nmu = 0.0\n"
                    "[run]\ndt = 0.1\n"
                    "[intruder]\ndiameter = 19.9\n")
    cfg = load_toml(path)
    assert cfg.contact.grain.e == 1.0 and cfg.contact.grain.mu == 0.0
    assert cfg.run.dt == 0.1 and cfg.bed.polydispersity == 0.0


def test_round_trip_through_toml(tmp_path):
    cfg = ImpactConfig.model_validate({"bed": {"n": 300, "width": 20.0, "height": 20.0},
                                       "contact": {"grain": {"e": 0.9, "mu": 0.1, "kt_ratio": 0.8}},
                                       "intruder": {"diameter": 4.0, "v0": 0.3}})
    path = tmp_path / "cfg.toml"
    path.write_text(cfg.to_toml())
    assert load_toml(path) == cfg


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_toml(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[bed\nn = 3\n")
    with pytest.raises(InputError, match="TOML"):
        load_toml(bad)


@pytest.mark.parametrize("field,value", [("contact.grain.e", 0.0), ("bed.polydispersity", 1.0),
                                         ("run.dt", 0.5), ("contact.intruder.mu", -1.0)])
def test_set_path_validates(field, value):
    with pytest.raises(InputError) as info:
        set_path(ImpactConfig(), field, value)
    assert field in str(info.value)


def test_set_path_unknown_field():
    with pytest.raises(InputError, match="contact.grain.nope"):
        set_path(ImpactConfig(), "contact.grain.nope", 1.0)
