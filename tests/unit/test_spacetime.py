"""Space-time maps: geometry, kernels, front speed (v_f within 2 %), decay length, adapters.

The synthetic "bed" is a jittered triangular lattice of unit grains (a dense 2-D packing). Each
grain carries a pulse travelling outward from the intruder surface at a known speed and
decaying exponentially with distance:
    value_i(t) = b + exp(-r_i/L_d) exp(-(t - t_0 - r_i/v_f)^2 / (2 s^2)),
sampled in sparse frames (every 0.5 tau_c, as DEM snapshots may be).
"""

import json
import math
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import hex_points
from scipy.integrate import quad

from granimpact.analysis.spacetime import (
    Frame,
    SpaceTime,
    detect_front,
    fit_decay,
    frames_from_arrays,
    frames_from_run,
    grain_scalar,
    kernel,
    kernel_equivalent_width,
    read_frames,
    relative_polar,
)
from granimpact.errors import InputError

L_BOX = 100.0
R_I = 5.0
V_F = 2.5  # d/tau_c
L_D = 8.0  # d
SIG_T = 1.0  # tau_c
TIMES = np.arange(-4.0, 22.0, 0.5)  # the first frame precedes the pulse (clean baseline)


POS = hex_points(seed=3, width=L_BOX, height=60.0, jitter=0.15)


def surface_distance(pos, centre, width=L_BOX):
    """Independent geometry: distance from the intruder surface, minimum image in x."""
    dx = pos[:, 0] - centre[0]
    dx = (dx + width / 2) % width - width / 2
    return np.sqrt(dx**2 + (pos[:, 1] - centre[1]) ** 2) - R_I


def pulse_frames(x0=30.0, u=0.0, lab=False, times=TIMES):
    """Frames with the intruder descending at speed u. The pulse distance is measured from
    the current intruder surface (lab=False) or from the first frame's (lab=True)."""
    frames = []
    c0 = np.array([x0, R_I + 0.5 - u * times[0]])
    for t in times:
        c = np.array([x0, R_I + 0.5 - u * t])
        r = surface_distance(POS, c0 if lab else c)
        v = 0.05 + np.exp(-r / L_D) * np.exp(-0.5 * ((t - r / V_F) / SIG_T) ** 2)
        frames.append(Frame(t, POS, v, c, R_I, L_BOX))
    return frames


FIT = (2.0, 35.0)


def test_minimum_image_and_angle():
    pos = np.array([[99.0, -3.0], [1.0, 4.0], [5.0, 0.0]])
    r, th = relative_polar(pos, np.array([1.0, 0.0]), 0.0, 100.0, "center")
    np.testing.assert_allclose(r, [math.hypot(2, 3), 4.0, 4.0])
    # theta from straight down: (-2, -3) is below-left, (0, +4) straight up, (+4, 0) to the right
    np.testing.assert_allclose(th, [math.atan2(-2, 3), math.pi, math.pi / 2])


@pytest.mark.parametrize("name, w", [("gaussian", 0.7), ("lucy", 1.3)])
def test_kernels_normalised(name, w):
    assert quad(lambda s: kernel(s, name, w), -10 * w, 10 * w, points=[0.0])[0] == pytest.approx(1.0, rel=1e-8)
    ell = 1.0 / quad(lambda s: kernel(s, name, w) ** 2, -10 * w, 10 * w, points=[0.0])[0]
    assert kernel_equivalent_width(name, w) == pytest.approx(ell, rel=1e-8)
    if name == "lucy":
        assert kernel(1.0001 * w, name, w) == 0.0  # compact support


def test_uniform_field_maps_to_itself():
    frames = [Frame(t, POS, np.full(len(POS), 3.0), np.array([30.0, 5.5]), R_I, L_BOX)
              for t in (0.0, 1.0)]
    st = SpaceTime(r_max=30.0).compute(frames)
    f = st.field
    assert np.all(np.isfinite(f[:, st.r >= 0.5]))
    np.testing.assert_allclose(f[np.isfinite(f)], 3.0, rtol=1e-12)
    # 'sum' is the value per unit distance: ~ grain density x arc length x value (> 0, grows)
    s = SpaceTime(r_max=30.0, normalize="sum").compute(frames).field[0]
    assert s[-10] > s[10] > 0


@pytest.mark.parametrize(
    "options",
    [
        dict(),  # Gaussian kernel, mean, threshold arrival
        dict(kernel="lucy", kernel_width=2.0),
        dict(normalize="sum"),
        dict(method="peak"),
        dict(slice_width=math.pi / 4),
    ],
)
def test_front_speed_recovered_within_2_percent(options):
    method = options.pop("method", "threshold")
    st = SpaceTime(r_max=40.0, **options).compute(pulse_frames())
    front = st.front(method=method, r_range=FIT)
    # the requirement: v_f within 2 %; the reported error must cover the deviation
    assert front.v_f == pytest.approx(V_F, rel=0.02)
    assert abs(front.v_f - V_F) < 3 * front.v_f_err
    assert front.v_f_err < 0.02 * V_F
    assert front.n_fit >= 20


def test_front_in_moving_and_fixed_frames():
    # intruder descending at u = 0.4 d/tau_c, pulse moving at V_F relative to the intruder
    u = 0.4
    st = SpaceTime(r_max=40.0).compute(pulse_frames(u=u))
    assert st.intruder_speed() == pytest.approx(u, rel=1e-9)
    assert st.front(r_range=FIT).v_f == pytest.approx(V_F, rel=0.02)
    # pulse moving at V_F in the lab frame: origin='fixed' measures V_F; the co-moving
    # distance grows at V_F - u straight below (cos theta > 0.98 in a pi/8 slice)
    lab = pulse_frames(u=u, lab=True)
    fixed = SpaceTime(r_max=40.0, origin="fixed").compute(lab).front(r_range=FIT)
    assert fixed.v_f == pytest.approx(V_F, rel=0.02)
    moving = SpaceTime(r_max=40.0).compute(lab).front(r_range=(2.0, 25.0))
    assert moving.v_f + u == pytest.approx(V_F, rel=0.02)


def test_front_across_periodic_boundary():
    # intruder at x = 1: half of the slice's grains sit near x = 99 (minimum image needed)
    st = SpaceTime(r_max=40.0).compute(pulse_frames(x0=1.0))
    assert st.front(r_range=FIT).v_f == pytest.approx(V_F, rel=0.02)


def test_decay_length_recovered():
    st = SpaceTime(r_max=40.0).compute(pulse_frames())
    dec = st.decay(r_range=FIT)
    # The time integral of each pulse is the same at every r, so I(r) ~ exp(-r/L_d) and the
    # area-weighted kernel mean of exp(-r_i/L_d) is exp(-r/L_d) times a constant; what is left
    # is the scatter of the jittered lattice (measured 0.002 %, reported error 0.1 %). 1 %.
    assert dec.L_d == pytest.approx(L_D, rel=0.01)
    assert abs(dec.L_d - L_D) < 3 * dec.L_d_err
    peak = st.decay(r_range=FIT, intensity="peak")  # sparse frames sample the peak: 1 %
    assert peak.L_d == pytest.approx(L_D, rel=0.01)


def test_detect_front_on_analytic_field():
    # phi(t, r) = exp(-(t - r/v)^2/2) on a coarse grid: half-max crossings lie on
    # t = r/v - sqrt(2 ln 2); linear interpolation errors are periodic in r and average out
    t = np.arange(-3.0, 20.0, 0.5)
    r = np.arange(0.0, 30.0, 0.5)
    v = 1.7
    field = np.exp(-0.5 * (t[:, None] - r[None, :] / v) ** 2)
    front = detect_front(t, r, field, baseline="none")
    assert front.v_f == pytest.approx(v, rel=0.005)
    assert front.t0 == pytest.approx(-math.sqrt(2 * math.log(2)), abs=0.05)
    dec = fit_decay(t, r, field * np.exp(-r / 4.0)[None, :], baseline="none", r_range=(0, 25))
    assert dec.L_d == pytest.approx(4.0, rel=1e-3)  # exact up to the finite time window


def test_decay_skips_bins_missing_in_some_frames():
    t = np.arange(0.0, 10.0, 0.5)
    r = np.arange(0.0, 20.0, 0.5)
    field = np.exp(-r / 5.0)[None, :] * np.exp(-0.5 * (t[:, None] - 5.0) ** 2)
    field[-3:, r > 15] = np.nan  # the bottom wall comes within reach in the last frames
    dec = fit_decay(t, r, field, baseline="none")
    assert np.all(np.isnan(dec.intensity[r > 15])) and not dec.used[r > 15].any()
    assert dec.L_d == pytest.approx(5.0, rel=1e-6)  # the complete bins are exact


def test_front_errors():
    t = np.arange(5.0)
    r = np.arange(10.0)
    with pytest.raises(InputError, match="front"):
        detect_front(t, r, np.ones((5, 10)))  # nothing moves
    with pytest.raises(InputError, match="shape"):
        detect_front(t, r, np.ones((4, 10)))
    with pytest.raises(InputError, match="threshold"):
        detect_front(t, r, np.ones((5, 10)), threshold=1.5)
    with pytest.raises(InputError, match="slice_width"):
        SpaceTime(slice_width=0.0)
    with pytest.raises(InputError, match="pos"):
        Frame(0.0, np.zeros((3, 3)), np.zeros(3), np.zeros(2))


def fake_run():
    """A duck-typed DEM run: 3 grains, 1 wall particle, the intruder (index 4)."""
    pos = np.array([[0.0, -6.0], [1.0, -7.0], [50.0, -3.0], [0.0, -30.0], [0.0, 0.0]])
    stress = np.array([[1.0, 3.0, 1.0], [2.0, 2.0, 0.0], [0.0, 0.0, 0.0], [9.0, 9.0, 9.0],
                       [0.0, 0.0, 0.0]])

    def snapshot(k):
        return SimpleNamespace(
            t=0.5 * k, pos=pos + [0.0, -0.1 * k], vel=np.zeros((5, 2)), omega=np.zeros(5),
            radius=np.array([0.5, 0.5, 0.5, 0.5, 5.0]), kind=np.array([0, 0, 0, 1, 2], np.int8),
            load=np.array([1.0, 2.0, 3.0, 99.0, 50.0]) * (k + 1), stress=stress,
            intruder_index=4, width=100.0, contacts=None,
        )

    return SimpleNamespace(snapshot_times=np.array([0.0, 0.5, 1.0]), snapshot=snapshot,
                           series=None, config={})


def test_frames_from_run_adapter():
    frames = frames_from_run(fake_run(), "force")
    assert len(frames) == 3
    f = frames[2]
    assert f.t == 1.0 and f.intruder_radius == 5.0 and f.width == 100.0
    np.testing.assert_allclose(f.value, [3.0, 6.0, 9.0])  # grains only (no wall, no intruder)
    np.testing.assert_allclose(f.intruder_pos, [0.0, -0.2])
    shear = grain_scalar(fake_run().snapshot(0), "shear")
    np.testing.assert_allclose(shear[:3], [math.sqrt(4 + 4), 0.0, 0.0])  # sqrt((sxx-syy)^2+4sxy^2)
    pressure = grain_scalar(fake_run().snapshot(0), "pressure")
    np.testing.assert_allclose(pressure[:3], [2.0, 2.0, 0.0])


def write_npz(path, frames):
    np.savez(path, t=[f.t for f in frames], pos=np.stack([f.pos for f in frames]),
             value=np.stack([f.value for f in frames]),
             intruder_pos=np.stack([f.intruder_pos for f in frames]), intruder_radius=R_I,
             width=L_BOX)


def test_npz_roundtrip_and_plot(tmp_path):
    frames = pulse_frames()
    write_npz(tmp_path / "f.npz", frames)
    back = read_frames(tmp_path / "f.npz")
    assert len(back) == len(frames)
    np.testing.assert_array_equal(back[3].value, frames[3].value)
    again = frames_from_arrays([f.t for f in frames], [f.pos for f in frames],
                               [f.value for f in frames], [f.intruder_pos for f in frames], R_I, L_BOX)
    assert again[5].t == frames[5].t
    st = SpaceTime(r_max=40.0).compute(back)
    front = st.front(r_range=FIT)
    assert st.plot(front=front) is not None
    assert front.plot() is not None and st.decay(r_range=FIT).plot() is not None


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-c", "from granimpact.cli import main; main()", "analyze", *args],
        capture_output=True, text=True, timeout=60,
    )


@pytest.mark.slow  # a CLI subprocess (interpreter and imports: seconds)
def test_cli_spacetime(tmp_path):
    write_npz(tmp_path / "f.npz", pulse_frames())
    res = _cli("spacetime", str(tmp_path / "f.npz"), "--r-max", "40", "--fit-r-min", "2",
               "--fit-r-max", "35", "--json", "--out", str(tmp_path / "plots"))
    assert res.returncode == 0, res.stderr
    s = json.loads(res.stdout)
    assert s["v_f"] == pytest.approx(V_F, rel=0.02)
    assert s["L_d"] == pytest.approx(L_D, rel=0.01)
    assert s["v_f_lab"] == pytest.approx(s["v_f"])  # the intruder does not move here
    assert (s["units"]["v_f"], s["units"]["L_d"], s["units"]["slice_width"]) == ("d/tau_c", "d", "rad")
    assert (tmp_path / "plots" / "spacetime.png").stat().st_size > 0
    assert _cli("spacetime", str(tmp_path / "nope.h5"), "--json").returncode == 2
    assert _cli("spacetime", str(tmp_path / "f.npz"), "--kernel", "box").returncode == 2
