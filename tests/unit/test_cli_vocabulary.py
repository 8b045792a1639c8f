"""One vocabulary across the command line (docs/cli.md): walks every command of
``granimpact.cli.app`` and fails on a new inconsistency."""

from __future__ import annotations

import re

import pytest
import typer

from granimpact.cli import app

#: names that must not come back, and the flag that means the same thing
RETIRED = {"--cache": "--cache-dir", "--m": "--mass", "--v": "--v0", "--velocity": "--v0",
           "--speed": "--v0", "--output": "--out", "--out-dir": "--out", "--nthreads": "--threads",
           "--n-threads": "--threads", "--gravity": "--g", "--seeds": "--seed"}

#: flags of a physical quantity: their help must give the unit in brackets, e.g. [d/tau_c]
WITH_UNIT = {"--v0", "--mass", "--diameter", "--dt", "--t-max", "--g", "--f0", "--k", "--b",
             "--snapshot-every", "--window", "--cutoff", "--trim", "--z-min", "--z-max",
             "--t-min", "--width", "--height", "--tip-radius", "--angle", "--z-offset"}
UNIT = re.compile(r"\[[^\]]+\]")


def commands():
    root = typer.main.get_command(app)

    def walk(cmd, path):
        if hasattr(cmd, "commands"):  # a group (typer may wrap click's Group class)
            for name, sub in cmd.commands.items():
                yield from walk(sub, path + [name])
        else:
            yield " ".join(path), cmd

    return list(walk(root, []))


def options(cmd):
    return [p for p in cmd.params if p.param_type_name == "option"]


def _kind(p) -> str:
    """The value type of an option (typer's own parameter classes keep the annotation)."""
    ann = getattr(getattr(p, "type_descriptor", None), "annotation", None)
    if ann is None and hasattr(p, "type"):
        return p.type.name
    ann = getattr(ann, "__name__", None) if isinstance(ann, type) else ann
    # Optional[X] and List[X] or list[X] (a repeatable flag; typer keeps the spelling of the
    # annotation) have the meaning of X
    return re.sub(r"^(Optional|List|list)\[", "", str(ann).replace("typing.", "")).rstrip("]")


def test_there_are_commands():
    names = [n for n, _ in commands()]
    assert {"impact", "bed", "export", "cache list", "poncelet fit", "sweep"} <= set(names)


@pytest.mark.parametrize("name, cmd", commands(), ids=[n for n, _ in commands()])
def test_every_command_has_json(name, cmd):
    flags = {f for p in options(cmd) for f in p.opts}
    assert "--json" in flags, f"{name}: every command prints its summary with --json"


@pytest.mark.parametrize("name, cmd", commands(), ids=[n for n, _ in commands()])
def test_no_retired_names(name, cmd):
    for p in options(cmd):
        for f in p.opts + p.secondary_opts:
            assert f not in RETIRED, f"{name} {f}: use {RETIRED[f]} (docs/cli.md)"


def test_one_flag_per_concept():
    """A parameter name is spelled as the same flag everywhere, and a flag always means the
    same kind of value (same type, same lower bound)."""
    by_param, by_flag = {}, {}
    for name, cmd in commands():
        for p in options(cmd):
            long = next(f for f in p.opts if f.startswith("--"))
            by_param.setdefault(p.name, set()).add(long)
            by_flag.setdefault(long, set()).add((_kind(p), getattr(p, "min", None)))
    # a few parameters keep a short Python name for a flag spelled out (e.g. as_json -> --json)
    clash = {k: v for k, v in by_param.items() if len(v) > 1}
    assert clash == {}, f"one parameter, several flags: {clash}"
    clash = {k: v for k, v in by_flag.items() if len(v) > 1 and k not in {"--out", "--format"}}
    assert clash == {}, f"one flag, several meanings: {clash}"


@pytest.mark.parametrize("name, cmd", commands(), ids=[n for n, _ in commands()])
def test_quantities_give_their_unit(name, cmd):
    for p in options(cmd):
        long = next(f for f in p.opts if f.startswith("--"))
        if long in WITH_UNIT:
            assert UNIT.search(p.help or ""), f"{name} {long}: give the unit as [unit] in the help"


def test_threads_accepts_zero_everywhere():
    for name, cmd in commands():
        for p in options(cmd):
            if "--threads" in p.opts:
                assert getattr(p, "min", None) == 0, f"{name} --threads: 0 = all cores"


#: summary keys retired for the one vocabulary (docs/cli.md): paths are named like the flag
#: that sets them (out, files, cache_dir, trajectory), the unit system is unit_system
RETIRED_KEYS = {"path", "out_dir", "run_file", "plots", "csv", "trajectory_file", "unit_labels",
                "t_max"}


def _keys(obj) -> set:
    if isinstance(obj, dict):
        return set(obj) | {k for v in obj.values() for k in _keys(v)}
    if isinstance(obj, list):
        return {k for v in obj for k in _keys(v)}
    return set()


@pytest.mark.parametrize("args", [
    ["poncelet", "predict", "--mass", "0.2", "--f0", "2.65", "--b", "0.5", "--v0", "3"],
    ["shape", "circle", "--diameter", "0.02"],
    ["cache", "path"],
    ["cache", "list"],
])
def test_json_summaries_use_the_vocabulary(args, tmp_path):
    import json

    from typer.testing import CliRunner

    r = CliRunner().invoke(app, args + ["--json"], env={"GRANIMPACT_CACHE": str(tmp_path)})
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert not RETIRED_KEYS & set(s), RETIRED_KEYS & set(s)
    if "units" in s:
        assert isinstance(s["units"], dict)
        assert set(s["units"]) <= _keys(s), "units are keyed like the values (at any depth)"
    if args[0] == "poncelet":
        assert s["units"] == {"mass": "kg", "f0": "N", "k": "N/m", "b": "kg/m", "g": "m/s^2",
                              "v0": "m/s", "K0": "J", "z_stop": "m", "t_stop": "s"}
