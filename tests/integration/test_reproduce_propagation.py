"""The force-propagation study (issue 6): plan, outputs of the 'tiny' size, and the trend checks.

The checks are tested on synthetic run tables built from the theory they test, so that each
can be seen to PASS on data that obeys the paper's statement and to FAIL on data that does not:

* exponent: v_f = A v0^(1/6) (docs/theory.md 1.5, alpha = 1.4) passes; v_f independent of v0 (what a
  linear contact gives) and v_f ~ v0^(1/2) fail;
* constant: v_f t_c/d = 2 within 2 % passes; v_f ~ v_b at fixed stiffness (so v_f t_c/d ~
  t_c ~ v0^(-1/6), a spread of 1.47 over a decade of v0, coefficient of variation 0.16) fails;
* growth above M' = 0.4: +30 % passes; equal or smaller fails;
* P: increasing with M' passes; decreasing or flat fails.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from granimpact.errors import InputError
from granimpact.models.propagation import C, collision_time
from granimpact.studies import propagation as rp

SIXTH = 1.0 / 6.0


def _table(v0s, ks=(8.2, 148.0), vf=None, materials=("soft", "hard")):
    rows = []
    for mat, k in zip(materials, ks):
        for v0 in v0s:
            tc = collision_time(k, 1.4, 0.5, v0)
            rows.append({"material": mat, "stiffness": k, "v0": v0, "t_c": tc, "m_prime": v0 * tc,
                         "v_b": math.sqrt(math.pi * k / 4)})
    t = pd.DataFrame(rows)
    if vf is not None:
        t["v_f"] = [vf(r) for _, r in t.iterrows()]
        t["v_f_err"] = 0.01 * t["v_f"]
        t["vf_tc"] = t["v_f"] * t["t_c"]
        t["vf_tc_err"] = t["v_f_err"] * t["t_c"]
    return t


def test_plan_time_step_and_m_prime_range():
    runs = rp.plan("full")
    assert len(runs) == 15
    for p in runs:
        tc = collision_time(p.stiffness, 1.4, 0.5, p.v0)
        assert p.config.run.dt == pytest.approx(min(0.02, tc / 50))
        assert p.config.contact.k_n == 4000.0           # gravity the same for all materials
        assert p.config.contact.gravity == pytest.approx(math.pi**2 / 8000)
    # one bed per material: the bed key includes the contact, and only the stiffness differs
    keys = {(p.material, p.bed_config.bed_key()) for p in runs}
    assert len(keys) == 3 and len({k for _, k in keys}) == 3
    mp = [p.m_prime for p in runs]
    # the issue asks for M' from about 0.05 to 1
    assert min(mp) < 0.05 and max(mp) == pytest.approx(1.0, rel=1e-9)
    # M' = C(a) (v0/v_b)^(2/(a+1)) with v_b = sqrt(pi k/4) (docs/theory.md 1.5)
    for p in runs:
        assert p.m_prime == pytest.approx(C(1.4) * (p.v0 / math.sqrt(math.pi * p.stiffness / 4))
                                          ** (2 / 2.4), rel=1e-9)
    with pytest.raises(InputError):
        rp.plan("huge")
    with pytest.raises(InputError):
        rp.plan("quick", seeds=0)


def test_convention_table():
    conv = rp.convention_table(2.0)
    assert conv["a"] == pytest.approx(2.0)
    assert conv["d"] == pytest.approx(4.0)  # C_d = 2 C_a (docs/theory.md 1.5)
    assert conv["b"] == pytest.approx(2.0 * 2 ** (1 / 2.4))


def test_exponent_check_passes_and_fails():
    v0s = (0.1, 0.2, 0.4, 0.7, 1.0)
    good = _table(v0s, vf=lambda r: 2.0 * r["v0"] ** SIXTH * (1 + 0.01 * np.sin(7 * r["v0"])))
    assert rp.check_v0_exponent(good)[0].passed
    flat = _table(v0s, vf=lambda r: 3.0)
    assert not rp.check_v0_exponent(flat)[0].passed
    steep = _table(v0s, vf=lambda r: 3.0 * r["v0"] ** 0.5)
    assert not rp.check_v0_exponent(steep)[0].passed


def test_constant_check_passes_and_fails():
    v0s = (0.1, 0.2, 0.4, 0.7, 1.0)
    # v_f = 2 d/t_c with +-2 % noise: passes, and the constant is reported
    good = _table(v0s, vf=lambda r: 2.0 / r["t_c"] * (1 + 0.02 * np.cos(11 * r["v0"])))
    res = rp.check_low_m_constant(good)
    low = good[good["m_prime"] < rp.M_SPLIT]
    assert res[0].passed and f"= {low['vf_tc'].mean():.3f} ±" in res[0].detail
    # v_f proportional to v_b (no v0 dependence, like linear springs)
    lin = _table(v0s, vf=lambda r: 0.8 * r["v_b"])
    low = lin[lin["m_prime"] < rp.M_SPLIT]
    assert (low["vf_tc"].std(ddof=1) / low["vf_tc"].mean()) > rp.CONST_CV
    assert not rp.check_low_m_constant(lin)[0].passed
    assert not rp.check_low_m_constant(good.iloc[:2])[0].passed  # too few runs


def test_growth_check_passes_and_fails():
    v0s = (0.1, 0.2, 0.4, 0.7, 1.0)

    def faster(r):
        return (2.0 if r["m_prime"] < rp.M_SPLIT else 2.6) / r["t_c"]

    assert rp.check_high_m_faster(_table(v0s, vf=faster))[0].passed
    assert not rp.check_high_m_faster(_table(v0s, vf=lambda r: 2.0 / r["t_c"]))[0].passed

    def slower(r):
        return (2.0 if r["m_prime"] < rp.M_SPLIT else 1.6) / r["t_c"]

    assert not rp.check_high_m_faster(_table(v0s, vf=slower))[0].passed
    # a material offset (soft faster than hard at every M') is not growth with M'
    offset = _table(v0s, vf=lambda r: (2.4 if r["material"] == "soft" else 2.0) / r["t_c"])
    assert not rp.check_high_m_faster(offset)[0].passed
    # ... although pooling all materials would read it as growth (why `within` is the default)
    assert rp.check_high_m_faster(offset, within=False)[0].passed
    assert not rp.check_material_collapse(offset)[0].passed
    assert rp.check_material_collapse(_table(v0s, vf=lambda r: 2.0 / r["t_c"]))[0].passed
    only_low = _table((0.1, 0.2), vf=lambda r: 2.0 / r["t_c"])
    assert not rp.check_high_m_faster(only_low)[0].passed


def test_participation_check_passes_and_fails():
    t = _table((0.1, 0.3, 1.0))
    t["P"] = 0.3 + 0.5 * t["m_prime"]
    assert rp.check_p_rises(t)[0].passed
    t["P"] = 0.9 - 0.5 * t["m_prime"]
    assert not rp.check_p_rises(t)[0].passed
    t["P"] = 0.5
    assert not rp.check_p_rises(t)[0].passed


def test_low_prestress_checks_are_informational():
    v0s = (0.1, 0.2, 0.4, 0.7, 1.0)
    t = _table(v0s, vf=lambda r: 2.0 * r["v0"] ** SIXTH)
    t["P"] = 0.3 + 0.2 * t["m_prime"]
    t["static_over_F_c"] = 0.05 / t["v0"]  # only v0 = 0.7 and 1 are below 0.1
    checks = rp.propagation_checks(t)
    sub = [c for c in checks if c.name.endswith("@low_prestress")]
    assert sub and all(c.informational for c in sub)
    assert all("4 runs with static/F_c < 0.1" in c.statement for c in sub)


def test_ld_tau_check():
    g = pd.DataFrame({"v0": [0.3, 1.0], "v_intruder": [0.2, 0.6], "ld_over_tau": [1.0, 1.2],
                      "v_f": [2.0, 2.1]})
    assert rp.check_ld_tau(g)[0].passed
    g.loc[1, "ld_over_tau"] = 2.5
    assert not rp.check_ld_tau(g)[0].passed
    g["ld_over_tau"] = np.nan
    assert not rp.check_ld_tau(g)[0].passed


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("prop")
    calls = []
    summary = rp.run_propagation(root / "out", size="tiny", threads=1, cache_dir=root / "cache",
                                 progress=lambda d, n, label: calls.append((d, n, label)))
    return root, summary, calls


def test_tiny_study_writes_outputs(tiny):
    root, s, calls = tiny
    out = root / "out"
    assert s["size"] == "tiny" and s["n_runs"] == 2
    assert calls and calls[-1][0] == calls[-1][1]
    for name in ("propagation.csv", "report.md", "summary.json"):
        assert (out / name).stat().st_size > 0
    for fig in ("mprime", "scaling", "spacetime", "snapshots"):
        for ext in ("png", "pdf"):
            assert (out / f"propagation-{fig}.{ext}").stat().st_size > 1000, fig
    table = pd.read_csv(out / "propagation.csv")
    assert len(table) == 2
    # a front was found in every run, and it is O(1) grains per collision time
    assert np.all(np.isfinite(table["v_f"]))
    assert np.all((table["vf_tc"] > 0.5) & (table["vf_tc"] < 10))
    assert np.all((table["P"] >= 0) & (table["P"] <= 1))
    report = (out / "report.md").read_text()
    lines = report.splitlines()
    for c in s["checks"]:  # every check has its own line, tagged with its own result
        tag = "**PASS**" if c["passed"] else "**FAIL**"
        assert any(tag in ln and f"`{c['name']}`" in ln for ln in lines), c["name"]


def test_tiny_study_resumes_without_rerunning(tiny):
    root, s, _ = tiny
    again = rp.run_propagation(root / "out", size="tiny", threads=1, cache_dir=root / "cache")
    assert again["bed_wall_s"] == 0.0  # run files reused, no bed needed
    a = pd.DataFrame(s["runs"])["v_f"].to_numpy()
    b = pd.DataFrame(again["runs"])["v_f"].to_numpy()
    np.testing.assert_allclose(a, b)


def test_fluctuation_statistics_on_tiny_runs(tiny):
    root, s, _ = tiny
    files = [root / "out" / r["file"] for r in s["runs"]]
    res = rp.fluctuation_statistics(files, out=root / "fl", r_fit=(2.0, 9.0))
    assert res["pooled"]["n_runs"] == 2
    assert res["pooled"]["tau_d"] > 0
    assert len(res["by_v0"]) == 2
    assert all(r["dense"] for r in res["runs"])
    for name in ("fluctuations.csv", "fluctuations-by-v0.csv", "fluctuations.png",
                 "fluctuations.pdf", "fluctuations.md"):
        assert (root / "fl" / name).exists()
    assert {c["name"] for c in res["checks"]} == {"ld_over_tau", "eta_tail"}


def test_resolution_check_counts_samples():
    """Synthetic table: 2 speeds below and 2 above M' = 0.4 in one material, 4 samples each
    with deviations +5, -5, +5, -5 % from their mean: s^2 = 16 * 0.05^2 / (16 - 4) =
    0.003333, s = 5.77 %. SE of the difference = 5.77 % sqrt((1/2 + 1/2)/4) = 2.89 %, so a
    12 % step is 4.2 sigma; 3 sigma needs 9 * 0.003333 * 1 / 0.12^2 = 2.08 -> 3 samples per
    speed. A 3 % step: 1.0 sigma (FAIL), 9 * 0.003333 / 0.03^2 = 33.3 -> 34 samples."""
    def table(step):
        rows = []
        for mp, base in ((0.1, 2.0), (0.2, 2.0), (0.6, 2.0 * (1 + step)), (0.9, 2.0 * (1 + step))):
            for dev in (0.05, -0.05, 0.05, -0.05):
                rows.append({"material": "hard", "v0": mp, "m_prime": mp,
                             "vf_tc": base * (1 + dev), "vf_tc_err": 0.0})
        return pd.DataFrame(rows)

    ok = rp.check_resolution(table(0.12))[0]
    assert ok.passed and "scatter 5.8 %" in ok.detail and "± 2.9 %" in ok.detail
    assert "(4.2 σ)" in ok.detail and "3 samples per speed would" in ok.detail
    weak = rp.check_resolution(table(0.03))[0]
    assert not weak.passed and "(1.0 σ)" in weak.detail and "34 samples per speed" in weak.detail


def test_preload_check():
    t = pd.DataFrame({"run_id": ["a", "b"], "preload_ratio": [0.01, 0.05]})
    assert rp.check_preload(t)[0].passed
    t.loc[1, "preload_ratio"] = 0.3
    c = rp.check_preload(t)[0]
    assert not c.passed and "b" in c.detail


def test_fluctuation_statements_on_synthetic_groups():
    from granimpact.studies.propagation_fluct import fluctuation_statements

    t = pd.DataFrame({"m_prime": [0.1, 0.8], "tau_d_over_t_c": [1.4, 5.0],
                      "tail_rate": [1.0, 4.6], "L_d": [10.0, 3.0], "ld_over_tau": [2.0, 0.1],
                      "v_intruder": [0.1, 0.2], "v_f": [3.0, 3.0], "tau_d": [1.4, 5.0]})
    st = {c.name: c for c in fluctuation_statements(t)}
    for name in ("tau_d", "eta_tail", "L_d", "ld_over_tau"):
        assert not st[name].passed                      # the second group fails each
        assert "holds in 1/2 groups (M′ 0.1–0.1)" in st[name].detail
        assert "fails at M′ 0.8" in st[name].detail
    assert all(c.passed for c in fluctuation_statements(t.iloc[:1]))


def test_plan_variants_and_positions():
    assert rp.drop_positions(1) == [0.5]
    assert rp.drop_positions(3) == pytest.approx([1 / 6, 0.5, 5 / 6])
    with pytest.raises(InputError):
        rp.drop_positions(0)
    low = rp.plan("full", variant="low_preload", positions=3)
    grav = rp.plan("full", variant="gravity", positions=3)
    assert len(low) == len(grav) == 45
    assert {p.config.bed.gravity_after for p in low} == {0.05}
    assert {p.config.bed.gravity_after for p in grav} == {1.0}
    # the impact runs at the lowered gravity; the contact (and tau_c) is unchanged
    assert low[0].config.gravity == pytest.approx(0.05 * math.pi**2 / 8000)
    assert sorted({p.config.intruder.x for p in low}) == pytest.approx([1 / 6, 0.5, 5 / 6])
    # drop positions share the bed; the variants do not
    assert len({p.bed_config.bed_key() for p in low}) == 3
    assert not {p.bed_config.bed_key() for p in low} & {p.bed_config.bed_key() for p in grav}
    # the centre position keeps the id of a one-position plan (resuming reuses its runs)
    one = {p.run_id for p in rp.plan("full", variant="low_preload", positions=1)}
    assert one <= {p.run_id for p in low}
    with pytest.raises(InputError):
        rp.plan("quick", variant="moon")
