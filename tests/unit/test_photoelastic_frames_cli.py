"""Frame readers (folder, TIFF stack, video), the calibration file, and the CLI commands."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import tifffile
from typer.testing import CliRunner

from granimpact.cli import app
from granimpact.errors import InputError
from granimpact.photoelastic.frames import Calibration, open_frames, write_frame

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "golden_model1.h5"


def run_main(*args):
    return subprocess.run([sys.executable, "-c", "from granimpact.cli import main; main()", *args],
                          capture_output=True, text=True, timeout=120)


def test_folder_tiff_stack_and_calibration(tmp_path):
    rng = np.random.default_rng(0)
    imgs = rng.uniform(0, 1, (3, 12, 17))
    for k, im in enumerate(imgs):
        write_frame(tmp_path / "f" / f"frame_{k:03d}.png", im)
    stack = open_frames(tmp_path / "f")
    assert len(stack) == 3
    np.testing.assert_allclose(stack[1], imgs[1], atol=0.5 / 65535 + 1e-12)  # 16-bit rounding
    tifffile.imwrite(tmp_path / "s.tif", np.round(imgs * 65535).astype(np.uint16), photometric="minisblack")
    tif = open_frames(tmp_path / "s.tif", Calibration(pixel_size=1e-4, frame_rate=1e4, roi=(2, 10, 3, 9)))
    assert len(tif) == 3 and tif[2].shape == (8, 6)
    np.testing.assert_allclose(tif[2], imgs[2, 2:10, 3:9], atol=0.5 / 65535 + 1e-12)
    cal = Calibration(pixel_size=2e-4, frame_rate=2e4, t0=-1e-3, surface_row=40.5)
    back = Calibration.load(cal.save(tmp_path / "cal.json"))
    assert back == cal
    np.testing.assert_allclose(back.times(3), [-1e-3, -1e-3 + 5e-5, -1e-3 + 1e-4])


def test_bad_inputs_name_the_field(tmp_path):
    with pytest.raises(InputError, match="pixel_size"):
        Calibration(pixel_size=0, frame_rate=1e4)
    with pytest.raises(InputError, match="roi"):
        Calibration(pixel_size=1e-4, frame_rate=1e4, roi=(5, 2, 0, 3))
    with pytest.raises(InputError, match="no images"):
        open_frames(tmp_path)
    from granimpact.photoelastic.render import Optics

    with pytest.raises(InputError, match="f_sigma"):
        Optics(f_sigma=-1)


def test_render_track_cli_and_video(tmp_path):
    out = tmp_path / "film"
    res = CliRunner().invoke(app, ["photoelastic", "render", str(GOLDEN), "--out", str(out),
                                   "--movie", str(out / "impact.mp4"), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout.strip().splitlines()[-1])
    assert summary["frames"] == 4        # the evenly spaced snapshots of the run
    assert summary["units"]["pixel_size_m"] == "m" and summary["units"]["frame_rate_hz"] == "Hz"
    frames = sorted((out / "frames").iterdir())
    assert len(frames) == 4 and all(p.suffix == ".png" for p in frames)
    assert sorted(p.name for p in out.iterdir()) == ["calibration.json", "frames", "impact.mp4", "truth.csv"]
    video = open_frames(out / "impact.mp4")
    assert len(video) == 4
    assert abs(video[0].shape[0] - summary["shape"][0]) <= 1
    res = CliRunner().invoke(app, ["track", str(out / "frames"), "--calibration", str(out / "calibration.json"),
                                   "--radius-px", str(summary["intruder_radius_px"]), "--cutoff", "0",
                                   "--out", str(tmp_path / "t.csv"), "--json"])
    assert res.exit_code == 0, res.output
    tsum = json.loads(res.stdout.strip().splitlines()[-1])
    assert (tsum["units"]["z_max_m"], tsum["units"]["v_max_m_s"]) == ("m", "m/s")
    import pandas as pd

    tr = pd.read_csv(tmp_path / "t.csv")
    truth = pd.read_csv(out / "truth.csv")
    assert list(tr.columns[:4]) == ["t", "z", "v", "a"]
    np.testing.assert_allclose(tr["col"], truth["col"], atol=0.2)
    np.testing.assert_allclose(tr["row"], truth["row"], atol=0.2)
    res = CliRunner().invoke(app, ["photoelastic", "signal", str(out / "frames"), "--track", str(tmp_path / "t.csv"),
                                   "--calibration", str(out / "calibration.json"),
                                   "--radius-px", str(summary["intruder_radius_px"]), "--depth", "0.004",
                                   "--cutoff", "0", "--out", str(tmp_path / "s.csv"), "--json"])
    assert res.exit_code == 0, res.output
    sig = pd.read_csv(tmp_path / "s.csv")
    # plumbing only (signal vs force is tested on a finely sampled film in tests/integration):
    # the first frame is the background, and light appears under the intruder once it pushes
    assert sig["I_all"][0] == 0.0
    assert sig["I_all"][1] > 1.0 and list(sig.columns) == ["t", "I_all", "I_all_filtered"]


def test_cli_help_and_exit_codes(tmp_path):
    for cmd in (["photoelastic", "render"], ["track"], ["photoelastic", "invert"],
                ["photoelastic", "g2"], ["photoelastic", "signal"], ["photoelastic", "closed-loop"]):
        res = CliRunner().invoke(app, [*cmd, "--help"])
        assert res.exit_code == 0 and "--json" in res.output
    bad = run_main("photoelastic", "render", str(GOLDEN), "--out", str(tmp_path / "x"), "--f-sigma", "-3")
    assert bad.returncode == 2 and "f_sigma" in bad.stderr
    bad = run_main("track", str(tmp_path), "--pixel-size", "1e-4", "--frame-rate", "1e4", "--radius-px", "10")
    assert bad.returncode == 2 and "no images" in bad.stderr


def test_render_is_reproducible_and_g2_cli_feeds_spacetime(tmp_path):
    from granimpact.analysis.spacetime import read_frames
    from granimpact.photoelastic._runs import load_run
    from granimpact.photoelastic.render import Optics, render_snapshot, view_for
    from granimpact.units import UnitSystem

    run = load_run(GOLDEN)
    snap = run.snapshot(1)
    u = UnitSystem()
    view = view_for(snap, u, 10.0)
    a = render_snapshot(snap, u, Optics(noise=0.03, seed=5), view, 2).image
    b = render_snapshot(snap, u, Optics(noise=0.03, seed=5), view, 2).image
    assert np.array_equal(a, b)
    out = tmp_path / "film"
    assert CliRunner().invoke(app, ["photoelastic", "render", str(GOLDEN), "--out", str(out)]).exit_code == 0
    r_px = float(run.radius[snap.intruder_index]) * 10
    assert CliRunner().invoke(app, ["track", str(out / "frames"), "--calibration", str(out / "calibration.json"),
                                    "--radius-px", str(r_px), "--cutoff", "0", "--out", str(tmp_path / "t.csv")]).exit_code == 0
    grains = np.flatnonzero(snap.kind == 0)
    first = run.snapshot(0)   # the render command frames the box from the first snapshot
    ii = first.intruder_index
    film_view = view_for(first, u, 10.0, y_max=first.pos[ii, 1] + run.radius[ii])
    # grain centres as an experimenter finds them: in the first frame, before the impact
    col, row = film_view.to_pixel(first.pos[grains, 0] * u.d, first.pos[grains, 1] * u.d)
    import pandas as pd

    pd.DataFrame({"col": col, "row": row, "radius_px": snap.radius[grains] * 10}).to_csv(tmp_path / "g.csv", index=False)
    res = CliRunner().invoke(app, ["photoelastic", "g2", str(out / "frames"), "--grains", str(tmp_path / "g.csv"),
                                   "--track", str(tmp_path / "t.csv"), "--calibration", str(out / "calibration.json"),
                                   "--radius-px", str(r_px), "--out", str(tmp_path / "g2.npz"), "--json"])
    assert res.exit_code == 0, res.output
    frames = read_frames(tmp_path / "g2.npz")
    assert len(frames) == 4 and frames[0].value.shape == (len(grains),)
    # the loaded snapshot (frame 1, during the impact) carries more G^2 force than the one before
    assert frames[1].value.sum() > 2 * frames[0].value.sum()


def test_invert_cli(tmp_path):
    import pandas as pd

    from granimpact.photoelastic.frames import write_frame
    from granimpact.photoelastic.render import Optics
    from granimpact.photoelastic.signals import diametral_image

    optics = Optics(f_sigma=200.0)
    f, radius, pixel = 0.2, 25.0, 1e-4
    img, (c, r) = diametral_image(f, radius, pixel, optics)
    write_frame(tmp_path / "g.png", img)
    pd.DataFrame({"grain": [1, 1], "col": [c, c], "row": [r, r], "radius_px": [radius, radius],
                  "beta_deg": [90.0, 270.0]}).to_csv(tmp_path / "c.csv", index=False)
    res = CliRunner().invoke(app, ["photoelastic", "invert", str(tmp_path / "g.png"), "--grains", str(tmp_path / "c.csv"),
                                   "--pixel-size", str(pixel), "--f-sigma", "200", "--out", str(tmp_path / "f.csv"), "--json"])
    assert res.exit_code == 0, res.output
    out = pd.read_csv(tmp_path / "f.csv")
    # the diametral pair comes back (16-bit PNG rounding only): 1 % and 1 degree
    np.testing.assert_allclose(out["f_N"], [f, f], rtol=0.01)
    assert np.all(np.abs(out["alpha_deg"]) < 1.0)
