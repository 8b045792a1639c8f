"""The engine's command line: exit codes, JSON summaries, help texts, the demo."""

import json
import math
import subprocess
import sys

import pytest

from granimpact.config import ImpactConfig, load_toml


def cli(*args, cwd=None, env_cache=None):
    env = None
    if env_cache is not None:
        import os

        env = dict(os.environ, GRANIMPACT_CACHE=str(env_cache))
    return subprocess.run([sys.executable, "-c", "from granimpact.cli import main; main()", *args],
                          capture_output=True, text=True, cwd=cwd, env=env, timeout=600)


@pytest.mark.parametrize("args, field", [
    (["impact", "--e", "1.5"], "contact.grain.e"),
    (["impact", "--e", "0"], "contact.grain.e"),
    (["impact", "--mu", "-0.1"], "contact.grain.mu"),
    (["bed", "--polydispersity", "1.0"], "bed.polydispersity"),
    (["bed", "--n", "0"], "bed.n"),
    (["impact", "--dt", "0.5"], "run.dt"),
    (["impact", "--diameter", "150"], "intruder.diameter"),
    (["impact", "--x", "1.5"], "intruder.x"),
])
def test_bad_values_exit_2_naming_the_field(args, field):
    r = cli(*args)
    assert r.returncode == 2, r.stderr
    assert field in r.stderr
    assert r.stdout == ""


def test_unknown_toml_key_exits_2(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[intruder]\nvelocity = 0.7\n")
    r = cli("bed", "--config", str(p))
    assert r.returncode == 2
    assert "intruder.velocity" in r.stderr


def test_config_roundtrip(tmp_path):
    r = cli("config")
    assert r.returncode == 0
    p = tmp_path / "c.toml"
    p.write_text(r.stdout)
    assert load_toml(p) == ImpactConfig()


def test_contact_check_json():
    r = cli("contact-check", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    # the paper's gamma_n = -2 ln e gives e_actual = exp(-L / sqrt(1 - L^2/pi^2)) (docs/theory.md 1.7)
    L = math.log(2.0)
    assert out["restitution"] == pytest.approx(math.exp(-L / math.sqrt(1 - L**2 / math.pi**2)), rel=5e-3)
    assert out["duration"] > 1.0


@pytest.mark.parametrize("cmd", ["bed", "impact", "contact-check", "demo", "config"])
def test_help_states_units(cmd):
    r = cli(cmd, "--help")
    assert r.returncode == 0
    assert "--json" in r.stdout
    if cmd in ("impact", "bed"):
        assert "[d]" in r.stdout
    if cmd == "impact":
        assert "[d/tau_c]" in r.stdout and "[tau_c]" in r.stdout


def test_impact_json_summary(tmp_path):
    p = tmp_path / "tiny.toml"
    p.write_text("[bed]\nn = 300\nwidth = 20.0\nheight = 20.0\n\n[intruder]\ndiameter = 4.0\n\n"
                 "[run]\nt_max = 20.0\nsnapshot_every = 10.0\n")
    r = cli("impact", "--config", str(p), "--v0", "0.5", "--json", "--out", str(tmp_path / "runs"),
            "--cache-dir", str(tmp_path / "cache"))
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    for k in ("z_stop", "t_stop", "z_max", "z_final", "steps", "particles", "wall_s",
              "particle_steps_per_s"):
        assert k in s
    assert s["v0"] == 0.5
    assert (tmp_path / "runs").joinpath(s["out"].split("/")[-1]).exists()
    # one vocabulary (docs/cli.md): units keyed like the values, paths under out/files
    assert s["units"]["z_stop"] == "d" and s["units"]["t_at_z_max"] == "tau_c"
    assert s["units"]["wall_s"] == "s" and s["files"][0] == s["out"]


def test_demo_quick(tmp_path):
    r = cli("demo", "--quick", "--json", "--out", str(tmp_path / "demo"), env_cache=tmp_path / "cache")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    for name in ("depth.png", "forces.png", "impact.h5", "impact.csv"):
        assert (tmp_path / "demo" / name).exists()
    assert s["z_max"] > 0
