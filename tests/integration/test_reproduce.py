"""The paper's studies: trend checks on synthetic tables (each must be able to fail), the
study definitions, and `granimpact reproduce speeds --quick` end to end."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pandas as pd
import pytest

from granimpact.errors import InputError
from granimpact.studies.impacts import (FRICTION_ORDER, OWN, STUDIES, check_friction, check_restitution,
                                  check_speeds, grains_for, study_spec)


def by_name(checks):
    return {c.name: c for c in checks}


# -- speeds --------------------------------------------------------------------------------
def speeds_table(z_max, rebound, std=0.3):
    v0 = [0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0]
    return pd.DataFrame({"v0": v0, "z_max_mean": z_max, "z_max_std": std,
                         "z_final_mean": [z - r for z, r in zip(z_max, rebound)],
                         "z_final_std": std, "rebound_mean": rebound, "rebound_std": 0.05})


GOOD_Z = [4.2, 5.0, 6.2, 7.6, 10.5, 12.7, 16.1]
GOOD_R = [0.0, 0.0, 0.1, 0.2, 0.6, 1.3, 2.1]


def test_speeds_checks_pass_on_paper_like_data():
    ch = by_name(check_speeds(speeds_table(GOOD_Z, GOOD_R), diameter=10.0))
    assert set(ch) == {"depth_rises", "slow_shallow", "fast_buried", "fast_overshoot"}
    assert all(c.passed for c in ch.values()), [c.detail for c in ch.values()]
    assert "16.10" in ch["depth_rises"].detail  # the numbers are in the report


@pytest.mark.parametrize("z_max, rebound, failing", [
    ([4.2, 5.0, 6.2, 6.1, 10.5, 12.7, 16.1], GOOD_R, "depth_rises"),    # not monotonic
    ([10.2, 10.5, 11, 12, 13, 14, 16.1], GOOD_R, "slow_shallow"),       # slow ones too deep
    ([4.2, 5.0, 6.2, 7.0, 8.0, 9.0, 9.5], GOOD_R, "fast_buried"),       # fast not buried
    (GOOD_Z, [0, 0, 0, 0, 0, 0.05, 0.3], "fast_overshoot"),              # 0.7 does not rebound
])
def test_speeds_checks_fail(z_max, rebound, failing):
    ch = by_name(check_speeds(speeds_table(z_max, rebound), diameter=10.0))
    assert not ch[failing].passed
    assert all(c.passed for n, c in ch.items() if n != failing)


def test_speeds_checks_fail_without_slow_or_fast_speeds():
    t = speeds_table(GOOD_Z, GOOD_R).iloc[2:5]  # 0.2 .. 0.5 only
    ch = by_name(check_speeds(t, diameter=10.0))
    assert ch["depth_rises"].passed
    assert not ch["slow_shallow"].passed and not ch["fast_buried"].passed
    assert not ch["fast_overshoot"].passed


# -- restitution ---------------------------------------------------------------------------
def e_table(z, reb):
    return pd.DataFrame({"e": [0.9, 0.5, 0.1], "z_max_mean": z, "z_max_std": 0.2,
                         "rebound_mean": reb, "rebound_std": 0.1})


def test_restitution_checks_both_ways():
    ok = by_name(check_restitution(e_table([20.0, 15.0, 12.0], [2.0, 1.2, 0.8])))
    assert ok["depth_order"].passed and ok["all_overshoot"].passed
    bad = by_name(check_restitution(e_table([20.0, 11.0, 12.0], [2.0, 1.2, 0.8])))
    assert not bad["depth_order"].passed and bad["all_overshoot"].passed
    bad = by_name(check_restitution(e_table([20.0, 15.0, 12.0], [2.0, 1.2, 0.02])))
    assert bad["depth_order"].passed and not bad["all_overshoot"].passed
    # the order is by e, whatever the row order
    shuffled = e_table([20.0, 15.0, 12.0], [2.0, 1.2, 0.8]).iloc[[2, 0, 1]]
    assert by_name(check_restitution(shuffled))["depth_order"].passed


# -- friction ------------------------------------------------------------------------------
def fr_table(z, reb):
    return pd.DataFrame({"z_max_mean": z, "z_max_std": 0.3, "rebound_mean": reb,
                         "rebound_std": 0.1}, index=FRICTION_ORDER)


def test_friction_checks_pass():
    ch = by_name(check_friction(fr_table([16, 14, 13.5, 12.5, 8.0], [1.5, 1.4, 1.3, 1.2, 0.05])))
    assert all(c.passed for c in ch.values()), [c.detail for c in ch.values()]
    assert ch["caption_order"].informational


@pytest.mark.parametrize("z, reb, failing", [
    ([16, 14, 13.5, 12.5, 11.5], [1.5, 1.4, 1.3, 1.2, 0.05], "static_much_shallower_mu0.5"),
    ([16, 14, 11.0, 12.5, 8.0], [1.5, 1.4, 1.3, 1.2, 0.05], "close_mu0.1"),
    ([16, 14, 13.5, 12.5, 8.0], [1.5, 1.4, 1.3, 1.2, 0.9], "overshoot_removed"),
])
def test_friction_checks_fail(z, reb, failing):
    ch = by_name(check_friction(fr_table(z, reb)))
    assert not ch[failing].passed
    assert all(c.passed for n, c in ch.items() if n not in (failing, "caption_order"))


def test_friction_strongly_reduced_overshoot_passes_and_missing_condition_fails():
    ch = by_name(check_friction(fr_table([16, 14, 13.5, 12.5, 8.0], [1.5, 1.4, 1.3, 1.2, 0.5])))
    assert ch["overshoot_removed"].passed  # 0.5 <= 0.5 x 1.2
    short = fr_table([16, 14, 13.5, 12.5, 8.0], [1.5, 1.4, 1.3, 1.2, 0.0]).drop("mu0.5-stat")
    out = check_friction(short)
    assert len(out) == 1 and not out[0].passed and "mu0.5-stat" in out[0].detail


def fr_both(z, reb, z_own, reb_own):
    own = pd.DataFrame({"z_max_mean": z_own, "z_max_std": 0.3, "rebound_mean": reb_own,
                        "rebound_std": 0.1}, index=[k + OWN for k in FRICTION_ORDER[1:]])
    return pd.concat([fr_table(z, reb), own])


def test_friction_checks_on_both_bed_preparations():
    good = ([16, 14, 13.5, 12.5, 8.0], [1.5, 1.4, 1.3, 1.2, 0.05])
    ch = by_name(check_friction(fr_both(*good, [14.5, 14.0, 13.0, 9.0], [1.4, 1.3, 1.2, 0.0])))
    assert all(c.passed for c in ch.values()), [c.detail for c in ch.values()]
    own = {n for n in ch if n.endswith(OWN)}
    assert own == {"static_much_shallower_mu0.5-own", "close_mu0.1-own", "overshoot_removed-own",
                   "caption_order-own"}
    assert all(ch[n].informational for n in own)  # the frictionless beds decide
    assert "beds settled with the material's friction" in ch["close_mu0.1-own"].statement
    # the own-friction checks can fail without touching the frictionless ones
    ch = by_name(check_friction(fr_both(*good, [14.5, 11.0, 12.5, 11.5], [1.4, 1.3, 1.2, 0.9])))
    assert not ch["close_mu0.1-own"].passed and not ch["static_much_shallower_mu0.5-own"].passed
    assert not ch["overshoot_removed-own"].passed
    assert all(ch[n].passed for n in ("static_much_shallower_mu0.5", "close_mu0.1",
                                      "overshoot_removed"))
    # and the other way round
    ch = by_name(check_friction(fr_both([16, 14, 13.5, 12.5, 11.5], good[1],
                                        [14.5, 14.0, 13.0, 9.0], [1.4, 1.3, 1.2, 0.0])))
    assert not ch["static_much_shallower_mu0.5"].passed and ch["static_much_shallower_mu0.5-own"].passed


# -- study definitions ---------------------------------------------------------------------
def test_registry_and_study_definitions():
    assert {"speeds", "restitution", "friction"} <= set(STUDIES)
    assert grains_for(100, 60) == 6000
    _, sp, conds = study_spec("speeds")
    assert [c.params["intruder.v0"] for c in conds] == [0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0]
    assert len(sp.jobs) == 21 and len({j.bed_key for j in sp.jobs}) == 1  # drop positions
    c = sp.jobs[0].config
    assert (c.bed.n, c.bed.width, c.bed.height, c.intruder.diameter) == (6000, 100, 60, 10)
    assert (c.contact.grain.e, c.contact.grain.mu, c.contact.grain.kt_ratio, c.contact.k_n) == \
        (0.5, 0.5, 0.0, 4000)
    _, sp, _ = study_spec("restitution")
    c = sp.jobs[0].config
    assert (c.bed.width, c.bed.height, c.intruder.v0) == (200, 200, 0.7) and c.bed.n >= 40000
    assert sorted({j.config.contact.pair("intruder").e for j in sp.jobs}) == [0.1, 0.5, 0.9]
    assert {j.config.contact.wall.e for j in sp.jobs} == {0.1}
    _, sp, _ = study_spec("friction", vary="seed", repeats=2)
    # 5 conditions on frictionless-settled beds + 4 on beds settled with their own friction
    # (mu = 0 has one bed either way), times 2 seeds
    assert len(sp.jobs) == 18 and len({j.bed_key for j in sp.jobs}) == 18
    prep = {(j.name.split("_")[0], j.config.bed.settle_mu) for j in sp.jobs}
    assert prep == {("mu0", 0.0), ("mu0.1-kin", 0.0), ("mu0.1-stat", 0.0), ("mu0.5-kin", 0.0),
                    ("mu0.5-stat", 0.0), ("mu0.1-kin-own", None), ("mu0.1-stat-own", None),
                    ("mu0.5-kin-own", None), ("mu0.5-stat-own", None)}
    combos = {(j.config.contact.grain.mu, j.config.contact.grain.kt_ratio,
               j.config.contact.pair("intruder").mu, j.config.contact.pair("intruder").kt_ratio)
              for j in sp.jobs}
    assert combos == {(0.0, 0.0, 0.0, 0.0), (0.1, 0.0, 0.1, 0.0), (0.1, 0.8, 0.1, 0.8),
                      (0.5, 0.0, 0.5, 0.0), (0.5, 0.8, 0.5, 0.8)}
    assert {(j.config.contact.wall.mu, j.config.contact.wall.kt_ratio) for j in sp.jobs} == {(0.9, 0.0)}
    with pytest.raises(InputError):
        study_spec("nonsense")
    with pytest.raises(InputError):
        study_spec("speeds", vary="angle")


# -- end to end ----------------------------------------------------------------------------
def test_reproduce_speeds_quick_writes_figure_table_and_report(tmp_path):
    exe = os.path.join(os.path.dirname(sys.executable), "granimpact")
    env = dict(os.environ, GRANIMPACT_CACHE=str(tmp_path / "beds"))
    r = subprocess.run([exe, "reproduce", "speeds", "--quick", "--out", str(tmp_path / "s"),
                        "--json"], capture_output=True, text=True, timeout=170, env=env)
    assert r.returncode == 0, r.stderr
    js = json.loads(r.stdout)
    for k in ("figure_png", "figure_pdf", "table", "curves", "report", "results"):
        assert os.path.getsize(js[k]) > 0, k
    assert open(js["figure_png"], "rb").read(4) == b"\x89PNG"
    assert open(js["figure_pdf"], "rb").read(4) == b"%PDF"
    assert js["runs"] == 3 and js["ok"] == 3 and js["failed"] == 0
    names = {c["name"] for c in js["checks"]}
    assert names == {"depth_rises", "slow_shallow", "fast_buried", "fast_overshoot"}
    report = open(js["report"]).read()
    for c in js["checks"]:
        assert (("**PASS**" if c["passed"] else "**FAIL**") + f" `{c['name']}`") in report
    table = pd.read_csv(js["table"])
    assert list(table["v0"]) == [0.05, 0.3, 1.0] and (table["n"] == 1).all()
    assert table["z_max_mean"].is_monotonic_increasing  # even the small bed shows the trend
    curves = pd.read_csv(js["curves"])
    assert {"t", "v0=0.05:mean", "v0=1:std"} <= set(curves.columns)


@pytest.mark.slow
@pytest.mark.skipif(not os.environ.get("GRANIMPACT_FULL_STUDIES"),
                    reason="full paper study (minutes); set GRANIMPACT_FULL_STUDIES=1")
def test_full_speeds_study_passes(tmp_path):
    from granimpact.studies.registry import reproduce

    s = reproduce("speeds", tmp_path / "speeds")
    assert s["all_passed"], s["checks"]


def test_first_rebound_sees_an_overshoot_that_sinks_again():
    import numpy as np

    from granimpact.studies.impacts import first_rebound

    t = np.linspace(0, 400, 4001)
    # stops at z = 7 at t = 55, rises to 5.7, then sinks to 7.7 (as static friction does)
    z = np.interp(t, [0, 55, 110, 250, 400], [0, 7.0, 5.7, 7.7, 7.6])
    assert abs(first_rebound(t, z, 55.0, 7.0) - 1.3) < 1e-9
    assert z.max() - z[-1] < 0.11  # while z_max - z_final hardly sees it
    mono = np.interp(t, [0, 100, 400], [0, 5.0, 5.0])
    assert first_rebound(t, mono, 100.0, 5.0) == 0.0
    assert np.isnan(first_rebound(t, mono, float("nan"), float("nan")))


def test_friction_first_stop_check_is_informational_both_ways():
    base = fr_table([16, 14, 13.5, 12.5, 8.0], [1.5, 1.4, 1.3, 1.2, 0.05])
    for first, expect in (([1.5, 1.4, 1.3, 1.2, 1.3], False), ([1.5, 1.4, 1.3, 1.2, 0.05], True)):
        ch = by_name(check_friction(base.assign(rebound_first_mean=first, rebound_first_std=0.1)))
        assert ch["first_stop_rebound_reduced"].informational
        assert ch["first_stop_rebound_reduced"].passed is expect
