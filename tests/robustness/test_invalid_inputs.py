"""Property-based bad input: every config field and CLI flag, drawn invalid values.

Each must give InputError (the API) or exit 2 (the CLI) with the field or flag named, and
write nothing.
"""

from __future__ import annotations

import math
import os

import annotated_types as at
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from granimpact.config import ImpactConfig, apply_params
from granimpact.errors import InputError

from cli_fixture import cli  # noqa: F401  (fixture)

SETTINGS = settings(max_examples=300, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])


def _fields(model, prefix=""):
    """(dotted name, annotation, constraints) of every scalar field of a config model."""
    from pydantic import BaseModel

    out = []
    for name, info in model.model_fields.items():
        ann = info.annotation
        sub = [a for a in getattr(ann, "__args__", (ann,)) if isinstance(a, type)
               and issubclass(a, BaseModel)]
        if sub:
            out += _fields(sub[0], f"{prefix}{name}.")
            continue
        out.append((f"{prefix}{name}", info))
    return out


FIELDS = _fields(ImpactConfig)


def _kind(info) -> str:
    text = repr(info.annotation)
    if "Literal" in text:
        return "literal"
    if "bool" in text.lower():
        return "bool"
    if "int" in text:
        return "int"
    return "float"


def _bounds(info):
    lo = hi = None
    for m in info.metadata:
        if isinstance(m, (at.Gt, at.Ge)):
            lo = (m.gt if isinstance(m, at.Gt) else m.ge, isinstance(m, at.Gt))
        if isinstance(m, (at.Lt, at.Le)):
            hi = (m.lt if isinstance(m, at.Lt) else m.le, isinstance(m, at.Lt))
    return lo, hi


@st.composite
def invalid(draw):
    """(field, value) with a value the field must refuse."""
    name, info = draw(st.sampled_from(FIELDS))
    kind = _kind(info)
    options = [st.text(max_size=5).filter(lambda s: True), st.lists(st.integers(), max_size=2)]
    if kind in ("int", "float"):
        options += [st.booleans(), st.sampled_from([math.inf, -math.inf, math.nan])]
        lo, hi = _bounds(info)
        if lo is not None:
            v, strict = lo
            below = st.floats(max_value=v, exclude_max=not strict, allow_nan=False,
                              allow_infinity=False, min_value=v - 1e6)
            options.append(below.map(int) if kind == "int" else below)
        if hi is not None:
            v, strict = hi
            above = st.floats(min_value=v, exclude_min=not strict, allow_nan=False,
                              allow_infinity=False, max_value=v + 1e6)
            options.append(above.map(lambda x: int(math.ceil(x)) + (0 if strict else 1))
                           if kind == "int" else above)
    if kind == "int":
        options.append(st.floats(allow_nan=False, allow_infinity=False, min_value=1,
                                 max_value=100).map(lambda x: x + 0.5))
        options.append(st.integers(1, 50).map(float))  # 3.0 is not an int
    if kind == "bool":
        options += [st.integers(0, 1), st.sampled_from(["true", "yes", 1.0])]
    if kind == "literal":
        options.append(st.sampled_from(["", "PAPER", "none", "exactly"]))
    value = draw(st.one_of(options))
    if kind == "int" and isinstance(value, int) and not isinstance(value, bool):
        lo, hi = _bounds(info)
        ok_lo = lo is None or (value > lo[0] if lo[1] else value >= lo[0])
        ok_hi = hi is None or (value < hi[0] if hi[1] else value <= hi[0])
        if ok_lo and ok_hi:  # an in-range int drawn from the float branch: push it out
            value = (lo[0] - 1) if lo is not None else hi[0] + 1
    return name, value


PROBES = {"api": 0, "cli": 0}


@SETTINGS
@given(invalid())
def test_every_field_refuses_invalid_values(case):
    field, value = case
    PROBES["api"] += 1
    if field.startswith("contact.intruder.") or field == "contact.intruder":
        pass
    with pytest.raises(InputError) as info:
        apply_params(ImpactConfig(), {field: value})
    assert field in str(info.value), (field, value, str(info.value))


# -- the CLI: every numeric flag of `impact`, `bed` and `contact-check` --------------------------
FLAGS = {
    "impact": {"--v0": "intruder.v0", "--e": "contact.grain.e", "--mu": "contact.grain.mu",
               "--alpha": "contact.alpha", "--x": "intruder.x", "--diameter": "intruder.diameter",
               "--mass": "intruder.mass", "--t-max": "run.t_max", "--dt": "run.dt",
               "--record-every": "run.record_every", "--snapshot-every": "run.snapshot_every",
               "--n": "bed.n", "--width": "bed.width", "--height": "bed.height",
               "--seed": "bed.seed", "--threads": "run.threads", "--model": "--model"},
    "bed": {"--n": "bed.n", "--width": "bed.width", "--height": "bed.height",
            "--polydispersity": "bed.polydispersity", "--seed": "bed.seed",
            "--e": "contact.grain.e", "--mu": "contact.grain.mu", "--alpha": "contact.alpha",
            "--threads": "run.threads", "--model": "--model"},
    "contact-check": {"--v0": "--v0", "--angle": "--angle", "--diameter": "--diameter",
                      "--dt": "--dt", "--e": "contact.grain.e", "--mu": "contact.grain.mu",
                      "--alpha": "contact.alpha", "--model": "--model"},
}
INT_FLAGS = {"--record-every", "--n", "--seed", "--threads", "--model"}
BAD = {"--v0": ["-1", "21", "inf", "nan"], "--e": ["0", "1.5", "-inf", "nan"],
       "--mu": ["-0.1", "inf"], "--alpha": ["0.5", "3.5", "inf"], "--x": ["-0.1", "1.1", "nan"],
       "--diameter": ["0", "-1", "inf", "1e9"], "--mass": ["0", "-3", "inf"],
       "--t-max": ["0", "inf", "-1"], "--dt": ["0", "0.5", "inf", "nan"],
       "--record-every": ["0", "-2"], "--snapshot-every": ["0", "1e-300", "inf"],
       "--n": ["0", "-5", "100000000"], "--width": ["inf", "2", "nan"],
       "--height": ["inf", "0.5"], "--seed": ["-1"], "--threads": ["-3"],
       "--polydispersity": ["1", "-0.1", "nan"], "--model": ["0", "3"],
       "--v0": ["-1", "inf", "nan"], "--angle": ["2", "-2", "inf"]}


@st.composite
def bad_flag(draw):
    cmd = draw(st.sampled_from(sorted(FLAGS)))
    flag = draw(st.sampled_from(sorted(FLAGS[cmd])))
    values = BAD.get(flag, []) + ["abc", ""]
    if flag in INT_FLAGS:
        values.append("2.5")
    return cmd, flag, draw(st.sampled_from(values))


@settings(max_examples=120, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(bad_flag())
def test_every_flag_refuses_invalid_values(cli, tmp_path_factory, case):
    cmd, flag, value = case
    PROBES["cli"] += 1
    tmp = tmp_path_factory.mktemp("bad")
    extra = []
    if cmd in ("impact", "bed"):
        extra = ["--cache-dir", tmp / "cache"] + (["--out", tmp / "out"] if cmd == "impact" else [])
    r = cli(cmd, flag, value, *extra)
    assert r.code == 2, (cmd, flag, value, r.code, r.err)
    named = FLAGS[cmd][flag]
    # typer names the flag for unparsable values; the config names the field
    assert named in r.err or flag in r.err, (cmd, flag, value, r.err)
    assert "Traceback" not in r.err
    assert list(tmp.iterdir()) == []  # nothing written, not even the folders


# -- the exact probes that once failed (exit 1 with a traceback, or a late failure) -----------
ISSUE_PROBES = [
    (["impact", "--t-max", "inf"], "run.t_max"),
    (["bed", "--width", "inf"], "bed.width"),
    (["contact-check", "--diameter", "0"], "--diameter"),
    (["contact-check", "--diameter", "-1"], "--diameter"),
    (["contact-check", "--diameter", "inf"], "--diameter"),
    (["contact-check", "--v0", "inf"], "--v0"),
    (["impact", "--name", "../x"], "--name"),
    (["impact", "--name", "a/b"], "--name"),
    (["impact", "--snapshot-every", "1e-300"], "run.snapshot_every"),
]
CONFIG_PROBES = [
    ("[bed]\nrelax_time = inf\n", "bed.relax_time"),
    ("[contact]\nk_n = inf\n", "contact.k_n"),
    ("[bed]\nwidth = nan\n", "bed.width"),
    ("[bed]\nn = true\n", "bed.n"),
    ("[bed]\nn = 400.0\n", "bed.n"),
    ("[run]\nt_max = inf\n", "run.t_max"),
    ("[run]\nstop_at_rest = 1\n", "run.stop_at_rest"),
    ("[contact]\nstiffness = 1e-6\n", "contact.stiffness"),   # too soft: refused before settling
    ("[contact]\nstiffness = 1e6\n", "run.dt"),              # too stiff for dt
    ("[contact.grain]\ne = 1e-300\n", "run.dt"),             # overdamped beyond the step
    ("[bed]\ntop_gap = 5.0\n[intruder]\ndiameter = 10.0\n", "bed.top_gap"),  # hits the top wall
]


@pytest.mark.parametrize("args,named", ISSUE_PROBES, ids=[" ".join(a) for a, _ in ISSUE_PROBES])
def test_issue_probes_exit_2(cli, tmp_path, args, named):
    extra = ["--cache-dir", tmp_path / "cache"] if args[0] in ("impact", "bed") else []
    if args[0] == "impact":
        extra += ["--out", tmp_path / "out"]
    r = cli(*args, *extra)
    assert r.code == 2 and named in r.err and "Traceback" not in r.err, (r.code, r.err)
    assert r.err.count("\n") == 1  # one line
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("text,named", CONFIG_PROBES, ids=[n for _, n in CONFIG_PROBES])
def test_config_file_probes_exit_2_before_any_work(cli, tmp_path, text, named):
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    r = cli("impact", "--config", cfg, "--cache-dir", tmp_path / "cache", "--out", tmp_path / "out")
    assert r.code == 2 and named in r.err and "Traceback" not in r.err, (r.code, r.err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml"]  # no bed settled, no run


def test_unreadable_config_files_exit_2(cli, tmp_path):
    (tmp_path / "bin.toml").write_bytes(bytes(range(256)))
    (tmp_path / "latin.toml").write_bytes("[bed]\n# caf\xe9\n".encode("latin-1"))
    for path, words in ((tmp_path, "directory"), (tmp_path / "bin.toml", "UTF-8"),
                        (tmp_path / "latin.toml", "UTF-8"), (tmp_path / "none.toml", "not found")):
        r = cli("config", "--config", path)
        assert r.code == 2 and words in r.err and str(path) in r.err, r.err


def test_empty_config_is_the_defaults_with_a_note(cli, tmp_path):
    import json

    (tmp_path / "e.toml").write_text("")
    r = cli("config", "--config", tmp_path / "e.toml", "--json")
    assert r.code == 0 and "empty" in r.err
    assert json.loads(r.out) == ImpactConfig().model_dump()


def test_unwritable_out_and_cache_exit_2(cli, tmp_path):
    (tmp_path / "file").write_text("x")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        for flag, path in (("--out", tmp_path / "file"), ("--cache-dir", tmp_path / "file"),
                           ("--out", ro / "sub"), ("--cache-dir", ro)):
            args = ["--cache-dir", tmp_path / "c", "--out", tmp_path / "o"]
            args[args.index(flag) + 1] = path
            r = cli("impact", "--n", "60", "--width", "12", "--height", "10", *args)
            if os.geteuid() == 0 and path.is_relative_to(ro):
                continue  # root writes anywhere
            assert r.code == 2 and flag in r.err and "Traceback" not in r.err, (flag, r.err)
    finally:
        ro.chmod(0o700)


def test_verbose_flag_adds_the_traceback(cli, tmp_path):
    r = cli("-v", "bed", "--width", "inf", "--cache-dir", tmp_path)
    assert r.code == 2 and "Traceback" in r.err
