"""A small simulated impact filmed synthetically: force signal, G^2 per grain, closed loop."""

import math

import numpy as np
import pytest

from granimpact.analysis.spacetime import SpaceTime, read_frames
from granimpact.photoelastic.closed_loop import SIGNAL_DEPTH_D, SIGNAL_HALF_ANGLE_DEG, _impact
from granimpact.photoelastic.filters import lowpass
from granimpact.photoelastic.frames import Calibration
from granimpact.photoelastic.render import Optics, render_snapshot, view_for
from granimpact.photoelastic.shapes import Outline
from granimpact.photoelastic.signals import (calibrate_g2, g2_spacetime_frames, intensity_signal,
                                             rescale, save_spacetime_npz)
from granimpact.photoelastic.track import track
from granimpact.units import UnitSystem

UNITS = UnitSystem()
PX_PER_D = 12.0
EVERY = 0.1  # tau_c between frames: 14 kHz


@pytest.fixture(scope="module")
def film(tmp_path_factory):
    """A 200-grain bed hit at 0.7 d/tau_c by a 5 d disk, every snapshot rendered (2 % noise)."""
    run = _impact(tmp_path_factory.mktemp("pe"), True, EVERY)
    times = np.asarray(run.snapshot_times)
    n = 1 + int(np.sum(np.cumprod(np.abs(np.diff(times) - EVERY) < 1e-6)))
    snaps = [run.snapshot(k) for k in range(n)]
    ii = snaps[0].intruder_index
    view = view_for(snaps[0], UNITS, PX_PER_D, y_max=snaps[0].pos[ii, 1] + run.radius[ii] + 0.5)
    optics = Optics(noise=0.02, seed=3)
    frames = [render_snapshot(s, UNITS, optics, view, k).image for k, s in enumerate(snaps)]
    return run, snaps, view, optics, frames


def test_intensity_signal_tracks_true_force(film):
    run, snaps, view, optics, frames = film
    t = np.array([s.t for s in snaps]) * UNITS.tau_c
    fps = 1 / (EVERY * UNITS.tau_c)
    cutoff = 0.5 / UNITS.tau_c
    R = run.radius[snaps[0].intruder_index] * PX_PER_D
    tr = track(frames, Outline.disk(R), Calibration(pixel_size=view.pixel, frame_rate=fps, t0=t[0]),
               cutoff=cutoff)
    sig = intensity_signal(frames, tr, depth=SIGNAL_DEPTH_D * PX_PER_D,
                           half_angle=math.radians(SIGNAL_HALF_ANGLE_DEG), cutoff=cutoff)
    s = run.series
    force = lowpass(np.interp(t / UNITS.tau_c, s["t"], s["fy"]), 1 / fps, cutoff)
    after = t >= 0
    a, b, corr = rescale(sig.filtered["all"][after], force[after])
    assert corr >= 0.8, corr     # the task's bar: one linear rescale, correlation >= 0.8
    assert a > 0                 # more light under the intruder = more force


def test_g2_per_grain_feeds_spacetime(film, tmp_path):
    run, snaps, view, optics, frames = film
    k = int(np.argmax([s.load[s.kind == 0].sum() for s in snaps]))
    snap = snaps[k]
    grains = np.flatnonzero(snap.kind == 0)
    col, row = view.to_pixel(snap.pos[grains, 0] * UNITS.d, snap.pos[grains, 1] * UNITS.d)
    centres = np.column_stack([col, row])
    radii = snap.radius[grains] * PX_PER_D
    cal = calibrate_g2(float(np.median(radii)), view.pixel, optics)
    R = run.radius[snap.intruder_index] * PX_PER_D

    class _Pose:   # the intruder where the run has it (tracking is tested elsewhere)
        outline = Outline.disk(R)
        c, r = view.to_pixel(snap.pos[snap.intruder_index, 0] * UNITS.d,
                             snap.pos[snap.intruder_index, 1] * UNITS.d)
        col, row = np.array([c]), np.array([r])

    fr = g2_spacetime_frames([frames[k]], [snap.t * UNITS.tau_c], centres, radii, cal, _Pose,
                             view.pixel, UNITS)
    f_g2 = fr[0].value
    true = snap.load[grains]
    loaded = true > np.quantile(true, 0.5)
    from scipy.stats import spearmanr

    rho = spearmanr(f_g2[loaded], true[loaded]).statistic
    assert rho > 0.6, rho          # G^2 ranks the grains by their load (one fringe range)
    # positions relative to the intruder come back in DEM units (d; y up), as in a simulation
    # (the film's origin is arbitrary; the space-time map only uses relative positions)
    np.testing.assert_allclose(fr[0].pos - fr[0].intruder_pos,
                               snap.pos[grains] - snap.pos[snap.intruder_index], atol=1e-9)
    assert fr[0].intruder_radius == pytest.approx(run.radius[snap.intruder_index])
    assert fr[0].t == pytest.approx(snap.t)
    # the NPZ is what `granimpact analyze spacetime` reads
    path = tmp_path / "g2.npz"
    save_spacetime_npz(path, fr + [type(fr[0])(t=fr[0].t + 1, pos=fr[0].pos, value=fr[0].value,
                                               intruder_pos=fr[0].intruder_pos,
                                               intruder_radius=fr[0].intruder_radius)])
    back = read_frames(path)
    np.testing.assert_allclose(back[0].value, f_g2)
    st = SpaceTime(r_max=8.0).compute(back)
    assert np.isfinite(st.field).any()


def test_closed_loop_quick_passes(tmp_path):  # about 10 s: a 200-grain bed and 135 frames
    """The quick closed loop, run as users run it: `granimpact reproduce photoelastic --quick`."""
    from granimpact.studies.registry import reproduce

    summary = reproduce("photoelastic", tmp_path / "pe", quick=True)
    report = (tmp_path / "pe" / "report.txt").read_text()
    assert summary["all_passed"], report
    assert {c["name"] for c in summary["checks"]} >= {"signal-force correlation",
                                                      "z rms tracked vs true [px]"}
    assert summary["failed"] == 0 and (tmp_path / "pe" / "closed_loop.png").exists()
    # each check's own line in the report says PASS (a FAIL line would name the check)
    for c in summary["checks"]:
        line = next(ln for ln in report.splitlines() if ln.startswith(c["name"]))
        assert line.rstrip().endswith("PASS"), line


@pytest.mark.parametrize("option", ["repeats", "vary", "scheduler", "workers", "cache_dir"])
def test_photoelastic_study_refuses_sweep_options(option, tmp_path):
    from granimpact.errors import InputError
    from granimpact.studies.registry import reproduce

    value = {"repeats": 2, "vary": "x", "scheduler": "tcp://x:1", "workers": 2,
             "cache_dir": tmp_path}[option]
    with pytest.raises(InputError, match=option.replace("_", "-")):
        reproduce("photoelastic", tmp_path / "pe", quick=True, **{option: value})
    assert not (tmp_path / "pe").exists()  # refused before anything ran
