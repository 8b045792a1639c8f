"""Tracking rendered synthetic drops; the track CSV read back by the Poncelet fit."""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from typer.testing import CliRunner

from granimpact.analysis.poncelet_fit import load_trajectories
from granimpact.cli import app
from granimpact.photoelastic._runs import load_run
from granimpact.photoelastic.frames import Calibration
from granimpact.photoelastic.render import Optics, finish, render_snapshot, view_for
from granimpact.photoelastic.shapes import Outline
from granimpact.photoelastic.track import track
from granimpact.units import UnitSystem

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "golden_model1.h5"
UNITS = UnitSystem()
PX_PER_D = 10.0


@pytest.fixture(scope="module")
def bed():
    snap = load_run(GOLDEN).snapshot(1)        # a loaded bed: fringes next to the intruder
    ii = snap.intruder_index
    top = snap.pos[ii, 1] + 4 + snap.radius[ii] + 1
    return snap, view_for(snap, UNITS, PX_PER_D, y_max=top)


def disk_drop(bed, rows, cols, noise):
    """Frames with the intruder at (col, row) px (sub-pixel), over the loaded bed."""
    snap, view = bed
    ii = snap.intruder_index
    frames = []
    for k, (c, r) in enumerate(zip(cols, rows)):
        x, y = view.to_metres(c, r)
        pos = snap.pos.copy()
        pos[ii] = (x / UNITS.d, y / UNITS.d)
        frames.append(render_snapshot(dataclasses.replace(snap, pos=pos), UNITS,
                                      Optics(noise=noise, seed=k), view, k).image)
    return frames


@pytest.mark.parametrize("noise, limit", [(0.0, 0.1), (0.05, 0.5)])
def test_disk_centre_sub_pixel(bed, noise, limit):
    snap, view = bed
    k = np.arange(25)
    rows = 30.0 + 1.37 * k + 0.011 * k ** 2          # a decelerating drop, sub-pixel steps
    cols = 100.3 + 0.031 * k
    frames = disk_drop(bed, rows, cols, noise)
    R = snap.radius[snap.intruder_index] * PX_PER_D
    tr = track(frames, Outline.disk(R), Calibration(pixel_size=view.pixel, frame_rate=1e4), cutoff=None)
    rms = math.sqrt(np.mean((tr.col - cols) ** 2 + (tr.row - rows) ** 2))
    assert rms < limit, rms          # task: 0.1 px rms without noise, 0.5 px with 5 % noise


def test_triangle_centre_and_angle(bed):
    snap, view = bed
    ii = snap.intruder_index
    pos = snap.pos.copy()
    pos[ii] = (-50.0, -50.0)                          # the disk intruder out of the picture
    base = render_snapshot(dataclasses.replace(snap, pos=pos), UNITS, Optics(), view).clean
    tri = Outline.triangle(36.0, 30.0)                # px
    optics = Optics(noise=0.02)
    k = np.arange(12)
    truth = np.column_stack([95.2 + 0.4 * k, 30.3 + 1.7 * k, np.deg2rad(3.0 + 0.8 * k)])
    frames = [finish(base * (1 - tri.coverage(p, base.shape, supersample=8)), optics, j)
              for j, p in enumerate(truth)]
    tr = track(frames, tri, Calibration(pixel_size=view.pixel, frame_rate=1e4), cutoff=None)
    assert np.max(np.abs(np.rad2deg(tr.theta - truth[:, 2]))) < 0.5      # task: 0.5 degrees
    assert math.sqrt(np.mean((tr.col - truth[:, 0]) ** 2 + (tr.row - truth[:, 1]) ** 2)) < 0.5


M, F0, B, G, V0 = 1.2e-3, 0.1, 0.2, 9.81, 1.0     # SI: a light intruder, f = f0, h = b


def poncelet_drop(fs):
    """z(t) (m) of the Poncelet law m a = m g - f0 - b v^2 from impact to rest, free fall before."""
    rhs = lambda t, y: [y[1], G - F0 / M - B / M * y[1] * abs(y[1])]  # noqa: E731
    stop = lambda t, y: y[1]  # noqa: E731
    stop.terminal, stop.direction = True, -1
    sol = solve_ivp(rhs, (0, 1), [0.0, V0], rtol=1e-11, atol=1e-13, events=stop, dense_output=True)
    ts = sol.t_events[0][0]
    t = np.arange(-0.003, ts + 0.003, 1 / fs)
    z = np.where(t < 0, V0 * t + 0.5 * G * t ** 2, sol.y_events[0][0][0])
    inside = (t >= 0) & (t <= ts)
    z[inside] = sol.sol(t[inside])[0]
    return t, z


def test_track_csv_feeds_poncelet_fit(bed, tmp_path):
    snap, view = bed
    fs = 1e4
    t, z = poncelet_drop(fs)
    surface_row = 60.0
    R = snap.radius[snap.intruder_index] * PX_PER_D
    rows = surface_row + z / view.pixel - R          # the lowest point is z below the surface
    frames = disk_drop(bed, rows, np.full(t.size, 100.0), 0.01)
    cal = Calibration(pixel_size=view.pixel, frame_rate=fs, t0=float(t[0]), surface_row=surface_row)
    tr = track(frames, Outline.disk(R), cal, cutoff=2000.0)
    assert np.sqrt(np.mean((tr.z - z) ** 2)) < 0.1 * view.pixel
    csv = tmp_path / "track.csv"
    tr.save_csv(csv)
    ts = load_trajectories([csv], mass=M, g=G, units="SI")
    np.testing.assert_allclose(ts[0].t, tr.t, rtol=1e-9)
    np.testing.assert_allclose(ts[0].z, tr.z, rtol=1e-8, atol=1e-12)
    out = tmp_path / "fit"
    res = CliRunner().invoke(app, ["poncelet", "fit", str(csv), "--mass", str(M), "--g", str(G),
                                   "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout.strip().splitlines()[-1])
    glob = summary["methods"]["global"]
    # the law the frames were made from, within what a 1 % noise film allows
    assert glob["f0"] == pytest.approx(F0, rel=0.15)
    assert glob["b"] == pytest.approx(B, rel=0.15)
