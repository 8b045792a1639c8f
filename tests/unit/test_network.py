"""Participation ratio P between the intruder and the front.

Expected values are counted directly in the test with its own geometry (minimum image, angle
from straight down), never taken from the code under test.
"""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import hex_points

from granimpact.analysis.network import Participation, participation_ratio
from granimpact.analysis.spacetime import Frame, SpaceTime
from granimpact.errors import InputError

L_BOX = 60.0
R_I = 5.0


POS = hex_points(seed=1, width=L_BOX, height=40.0, jitter=0.15)


def geometry(centre):
    """(distance from the intruder surface, angle from straight down) with minimum image."""
    dx = POS[:, 0] - centre[0]
    dx = dx - L_BOX * np.round(dx / L_BOX)
    dy = POS[:, 1] - centre[1]
    return np.hypot(dx, dy) - R_I, np.arctan2(dx, -dy)


def strong_weak_values(centre, r_front, every=3, strong=10.0, weak=0.2, outside=1.0):
    """Every ``every``-th grain (by index) inside the region is strong; the rest weak."""
    r, th = geometry(centre)
    region = (r >= 0) & (r <= r_front) & (np.abs(th) <= math.pi / 2)
    v = np.full(len(POS), outside)
    idx = np.flatnonzero(region)
    v[idx] = weak
    v[idx[::every]] = strong
    return v, region


@pytest.mark.parametrize("x0", [30.0, 2.0])  # x0 = 2: the region wraps across x = 0
def test_participation_counts_region(x0):
    centre = np.array([x0, R_I + 0.3])
    v, region = strong_weak_values(centre, 12.0)
    frame = Frame(1.0, POS, v, centre, R_I, L_BOX)
    pa = Participation(threshold=2.0).compute([frame], 12.0)
    ref = v.mean()  # 'bed' reference: all grains of the frame
    expected = np.sum(v[region] > 2.0 * ref) / region.sum()
    assert 10.0 > 2 * ref > 0.2  # the construction separates strong from weak
    assert pa.P[0] == pytest.approx(expected, rel=1e-12)
    assert pa.n_region[0] == region.sum()
    assert pa.P[0] == pytest.approx(1 / 3, abs=1 / region.sum())  # every third grain


def test_reference_choices_and_saturation():
    centre = np.array([30.0, R_I + 0.3])
    v, region = strong_weak_values(centre, 10.0, every=1)  # dense front: every grain strong
    f = Frame(0.0, POS, v, centre, R_I, L_BOX)
    assert Participation().compute([f], 10.0).P[0] == 1.0  # P -> 1
    # 'region' reference: all region grains equal the region mean -> none exceeds 2x it
    assert Participation(reference="region").compute([f], 10.0).P[0] == 0.0
    # a fixed reference force (e.g. the pre-impact bed mean)
    assert Participation(reference=6.0, threshold=1.0).compute([f], 10.0).P[0] == 1.0
    assert Participation(reference=11.0, threshold=1.0).compute([f], 10.0).P[0] == 0.0
    # strict inequality: f > 1.5 * 2 = 3 counts 5 and 7, not 3
    assert participation_ratio([1.0, 3.0, 5.0, 7.0], reference=2.0, threshold=1.5) == 0.5


def test_front_object_and_growing_region():
    # frames at t = 1..6 with r_front = v_f (t - t0); compare with the independent count
    v_f, t0 = 2.0, 0.5
    centre = np.array([30.0, R_I + 0.3])
    r, th = geometry(centre)
    frames, expected = [], []
    rng = np.random.default_rng(4)
    for t in np.arange(1.0, 7.0):
        v = rng.exponential(1.0, len(POS))
        frames.append(Frame(t, POS, v, centre, R_I, L_BOX))
        reg = (r >= 0) & (r <= v_f * (t - t0)) & (np.abs(th) <= math.pi / 2)
        expected.append(np.mean(v[reg] > 2.0 * v.mean()))
    fake = _linear_front(v_f, t0)
    pa = Participation().compute(frames, fake)
    np.testing.assert_allclose(pa.P, expected, rtol=1e-12)
    np.testing.assert_allclose(pa.r_front, v_f * (np.arange(1.0, 7.0) - t0))
    # an exponential force distribution has e^-2 = 13.5 % above twice its mean
    assert pa.P_pooled == pytest.approx(math.exp(-2), abs=0.03)  # ~1000 grains: sd 0.011
    # r_max caps the region; a tiny region gives NaN
    capped = Participation(r_max=3.0).compute(frames, fake)
    assert np.all(capped.r_front <= 3.0)
    assert math.isnan(Participation(min_grains=10**6).compute(frames, fake).P_mean)
    assert pa.plot() is not None


def _linear_front(v_f, t0):
    """A Front as measured by SpaceTime on a synthetic pulse moving at v_f, t_a = t0 + r/v_f."""
    times = np.arange(-4.0, 12.0, 0.25)
    r_grid = np.arange(0.0, 20.0, 0.5)
    field = np.exp(-0.5 * ((times[:, None] - t0 - r_grid[None, :] / v_f) / 0.7) ** 2)
    from granimpact.analysis.spacetime import detect_front

    front = detect_front(times, r_grid, field, method="peak", baseline="none")
    assert front.v_f == pytest.approx(v_f, rel=1e-3) and front.t0 == pytest.approx(t0, abs=0.01)
    return lambda t: v_f * (t - t0)  # the exact front, so the expected counts are exact


def test_participation_with_measured_front():
    # end to end: a front measured by SpaceTime feeds Participation directly
    centre = np.array([30.0, R_I + 0.3])
    r, _ = geometry(centre)
    frames = [Frame(t, POS, 1.0 + 5.0 * np.exp(-0.5 * ((t - r / 2.0) / 0.8) ** 2), centre, R_I,
                    L_BOX) for t in np.arange(-3.0, 10.0, 0.5)]
    front = SpaceTime(r_max=20.0).compute(frames).front(r_range=(2.0, 18.0))
    pa = Participation().compute(frames, front)
    assert front.v_f == pytest.approx(2.0, rel=0.02)
    assert np.nanmax(pa.P) > 0.2 and set(pa.summary) >= {"P_mean", "P_max", "P_pooled"}


def test_bad_input():
    with pytest.raises(InputError, match="threshold"):
        Participation(threshold=0.0)
    with pytest.raises(InputError, match="reference"):
        Participation(reference="median")
    f = Frame(0.0, POS, np.ones(len(POS)), np.array([30.0, 5.3]), R_I, L_BOX)
    with pytest.raises(InputError, match="front"):
        Participation().compute([f, f], np.array([1.0, 2.0, 3.0]))


@pytest.mark.slow  # a CLI subprocess (interpreter and imports: seconds)
def test_cli_participation(tmp_path):
    centre = np.array([30.0, R_I + 0.3])
    v, region = strong_weak_values(centre, 12.0)
    np.savez(tmp_path / "f.npz", t=[0.0, 1.0], pos=np.stack([POS, POS]), value=np.stack([v, v]),
             intruder_pos=np.stack([centre, centre]), intruder_radius=R_I, width=L_BOX)
    cmd = [sys.executable, "-c", "from granimpact.cli import main; main()", "analyze",
           "participation", str(tmp_path / "f.npz")]
    # r_front = 12 (t - 0) at t = 1 is the region above; at t = 0 it is empty (NaN)
    res = subprocess.run(cmd + ["--front-speed", "12", "--json", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    s = json.loads(res.stdout)
    expected = np.sum(v[region] > 2.0 * v.mean()) / region.sum()
    assert s["P"][0] is None and s["P"][1] == pytest.approx(expected, rel=1e-12)
    assert s["front_source"] == "given"
    assert s["units"]["v_f"] == "d/tau_c" and s["units"]["P"] == "1"
    assert (tmp_path / "participation.png").stat().st_size > 0
    bad = subprocess.run(cmd + ["--reference", "median"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "reference" in bad.stderr
