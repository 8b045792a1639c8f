"""Exports read back by independent readers (OVITO, ASE, gsd, meshio / XDMF + h5py).

The run file is written by the package's own RunWriter from arrays made here (no simulation),
so every expected value comes from this module, not from the exporter. Text formats print
17 significant digits (exact float64 round trip): compared to 1e-12 relative. GSD stores
float32 (HOOMD's schema), and OVITO keeps some properties (radius, mass) in float32:
compared to 1e-6 relative (float32 epsilon 6e-8, with margin).
"""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

try:  # the run-file module's home after the package layout change, else before it
    from granimpact.io.runfile import SERIES_COLUMNS, RunWriter, load_run
except ImportError:
    from granimpact.io.runfile import SERIES_COLUMNS, RunWriter, load_run

from granimpact.errors import InputError
from granimpact.io.exports import FORMATS, export_run, parse_frames

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")  # OVITO without a display

WIDTH = 12.0
KIND_NAMES = ["grain", "wall", "intruder"]
OVITO_RTOL = 1e-6  # OVITO stores radius, mass and other properties in float32


def _make_snapshots(rng, n_grain=40, n_wall=8):
    """Three snapshots of a small system: grains, a row of wall particles, one intruder;
    contacts include a pair across the periodic x boundary; the last has no contacts."""
    n = n_grain + n_wall + 1
    kind = np.array([0] * n_grain + [1] * n_wall + [2], np.int8)
    radius = np.where(kind == 0, rng.uniform(0.4, 0.6, n), 0.5)
    radius[-1] = 2.0
    mass = np.where(kind == 2, 16.0, (2 * radius) ** 2)
    snaps = []
    for k in range(3):
        pos = np.column_stack([rng.uniform(0, WIDTH, n), rng.uniform(1.0, 10.0, n)])
        pos[kind == 1, 1] = 0.0
        pos[-1] = [WIDTH / 2, 14.0 - 2 * k]
        vel = rng.normal(size=(n, 2))
        vel[kind == 1] = 0.0
        omega = rng.normal(size=n)
        omega[kind == 1] = 0.0
        m = 0 if k == 2 else 15
        i = np.sort(rng.choice(n - 1, size=m, replace=False)).astype(np.int32)
        j = np.minimum(i + 1 + rng.integers(0, 3, size=m), n - 1).astype(np.int32)
        contacts = {"i": i, "j": j, "fn": rng.uniform(0, 2, m), "ft": rng.normal(size=m),
                    "nx": np.ones(m), "ny": np.zeros(m), "cx": pos[i, 0], "cy": pos[i, 1]}
        snaps.append(dict(t=10.0 * k, step=500 * k, pos=pos, vel=vel, omega=omega,
                          load=rng.uniform(0, 3, n), stress=rng.normal(size=(n, 3)),
                          contacts=contacts))
    return radius, mass, kind, snaps


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    rng = np.random.default_rng(7)
    radius, mass, kind, snaps = _make_snapshots(rng)
    path = tmp_path_factory.mktemp("run") / "tiny.h5"
    w = RunWriter(path, {"run": {"dt": 0.02}, "intruder": {"diameter": 4.0}}, {"d": 0.00635},
                  radius, mass, kind, {"width": WIDTH, "surface_height": 10.0})
    for s in snaps:
        w.snapshot(**s)
    series = {c: np.zeros(3) for c in SERIES_COLUMNS}
    w.close(series, {"intruder_mass": 16.0, "gravity": 1e-3}, csv=False)
    return path, radius, mass, kind, snaps


def _box_y(s, radius):
    return (s["pos"][:, 1] - radius).min(), (s["pos"][:, 1] + radius).max()


def test_frame_selection():
    assert parse_frames("all", 5) == [0, 1, 2, 3, 4]
    assert parse_frames("0:5:2", 5) == [0, 2, 4]
    assert parse_frames("::-1", 3) == [2, 1, 0]
    assert parse_frames("1,-1", 5) == [1, 4]
    assert parse_frames(3, 5) == [3]
    for bad in ("5", "a", "0:3:0", "1:1", "0:x", "-6"):
        with pytest.raises(InputError, match="--frames"):
            parse_frames(bad, 5)


def test_extxyz_read_by_ovito_and_ase(run_file, tmp_path):
    ovito_io = pytest.importorskip("ovito.io")
    aseio = pytest.importorskip("ase.io")
    path, radius, mass, kind, snaps = run_file
    out = tmp_path / "t.xyz"
    res = export_run(path, "extxyz", out=out, frames="0:3")
    assert res.frames == [0, 1, 2] and res.files == [out]
    pipe = ovito_io.import_file(str(out))
    assert pipe.source.num_frames == 3
    frames = aseio.read(str(out), index=":", format="extxyz")
    for k, s in enumerate(snaps):
        d = pipe.compute(k)
        p = d.particles
        types = p["Particle Type"]
        names = [types.type_by_id(t).name for t in types[...]]
        assert names == [KIND_NAMES[c] for c in kind]
        np.testing.assert_array_equal(p["Particle Identifier"][...], np.arange(1, len(kind) + 1))
        np.testing.assert_allclose(p["Position"][...][:, :2], s["pos"], rtol=OVITO_RTOL)
        np.testing.assert_allclose(p["Radius"][...], radius, rtol=OVITO_RTOL)
        np.testing.assert_allclose(p["Mass"][...], mass, rtol=OVITO_RTOL)
        np.testing.assert_allclose(p["Velocity"][...][:, :2], s["vel"], rtol=OVITO_RTOL)
        np.testing.assert_allclose(p["Angular Velocity"][...][:, 2], s["omega"], rtol=OVITO_RTOL)
        np.testing.assert_allclose(p["fmag"][...], s["load"], rtol=OVITO_RTOL)
        np.testing.assert_allclose(np.column_stack([p["sxx"], p["syy"], p["sxy"]]),
                                   s["stress"], rtol=OVITO_RTOL)
        assert d.attributes["Time"] == pytest.approx(s["t"])
        cell = d.cell[...]
        y_lo, y_hi = _box_y(s, radius)
        assert cell[0, 0] == pytest.approx(WIDTH) and cell[1, 1] == pytest.approx(y_hi - y_lo)
        assert cell[1, 3] == pytest.approx(y_lo) and tuple(d.cell.pbc) == (True, False, False)

        a = frames[k]
        np.testing.assert_allclose(a.positions[:, :2], s["pos"], rtol=1e-12)
        np.testing.assert_allclose(a.arrays["velo"][:, :2], s["vel"], rtol=1e-12)
        np.testing.assert_allclose(a.arrays["radius"], radius, rtol=1e-12)
        assert list(a.arrays["type"]) == [KIND_NAMES[c] for c in kind]
        assert list(a.pbc) == [True, False, False]


def test_lammps_dump_read_by_ovito(run_file, tmp_path):
    ovito_io = pytest.importorskip("ovito.io")
    path, radius, mass, kind, snaps = run_file
    out = tmp_path / "t.lammpstrj"
    export_run(path, "lammps-dump", out=out, frames=[2, 0])
    pipe = ovito_io.import_file(str(out))
    assert pipe.source.num_frames == 2
    for k, s in zip(range(2), (snaps[2], snaps[0])):
        d = pipe.compute(k)
        p = d.particles
        order = np.argsort(p["Particle Identifier"][...])
        np.testing.assert_array_equal(p["Particle Identifier"][...][order], np.arange(1, len(kind) + 1))
        np.testing.assert_array_equal(p["Particle Type"][...][order], kind + 1)
        np.testing.assert_allclose(p["Position"][...][order, :2], s["pos"], rtol=OVITO_RTOL)
        np.testing.assert_allclose(p["Radius"][...][order], radius, rtol=OVITO_RTOL)
        np.testing.assert_allclose(p["Velocity"][...][order, :2], s["vel"], rtol=OVITO_RTOL)
        np.testing.assert_allclose(p["Angular Velocity"][...][order, 2], s["omega"], rtol=OVITO_RTOL)
        np.testing.assert_allclose(p["fmag"][...][order], s["load"], rtol=OVITO_RTOL)
        assert d.attributes["Timestep"] == s["step"]
        assert d.attributes["Time"] == pytest.approx(s["t"])
        y_lo, _ = _box_y(s, radius)
        assert d.cell[1, 3] == pytest.approx(y_lo) and d.cell.pbc[0] and not d.cell.pbc[1]


def _gsd_expected(s, radius):
    y_lo, y_hi = _box_y(s, radius)
    return np.array([WIDTH / 2, 0.5 * (y_lo + y_hi)]), y_hi - y_lo


def test_gsd_read_by_gsd_and_ovito(run_file, tmp_path):
    gsd_hoomd = pytest.importorskip("gsd.hoomd")
    ovito_io = pytest.importorskip("ovito.io")
    path, radius, mass, kind, snaps = run_file
    out = tmp_path / "t.gsd"
    export_run(path, "gsd", out=out)
    tol = 1e-6 * 20  # float32 storage, coordinates up to ~20 d
    pipe = ovito_io.import_file(str(out))
    with gsd_hoomd.open(str(out), "r") as traj:
        assert len(traj) == 3
        for k, s in enumerate(snaps):
            f = traj[k]
            centre, ly = _gsd_expected(s, radius)
            assert f.configuration.step == s["step"] and f.configuration.dimensions == 2
            np.testing.assert_allclose(f.configuration.box[:2], [WIDTH, ly], rtol=1e-6)
            assert [f.particles.types[t] for t in f.particles.typeid] == [KIND_NAMES[c] for c in kind]
            np.testing.assert_allclose(f.particles.position[:, :2] + centre, s["pos"], atol=tol)
            np.testing.assert_allclose(f.particles.diameter, 2 * radius, rtol=1e-6)
            np.testing.assert_allclose(f.particles.velocity[:, :2], s["vel"], rtol=1e-6, atol=1e-7)
            inertia = 0.5 * mass * radius**2  # a uniform disk
            np.testing.assert_allclose(f.particles.angmom[:, 3], 2 * inertia * s["omega"],
                                       rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose(f.log["particles/omega"], s["omega"], rtol=1e-15)
            c = s["contacts"]
            np.testing.assert_array_equal(f.bonds.group, np.column_stack([c["i"], c["j"]]))
            assert f.bonds.N == len(c["i"])
            np.testing.assert_array_equal(np.asarray(f.log["bonds/fn"]).ravel(), c["fn"])

            d = pipe.compute(k)
            names = [d.particles["Particle Type"].type_by_id(t).name
                     for t in d.particles["Particle Type"][...]]
            assert names == [KIND_NAMES[c] for c in kind]
            np.testing.assert_allclose(d.particles["Position"][...][:, :2] + centre, s["pos"],
                                       atol=tol)
            np.testing.assert_allclose(d.particles["Radius"][...], radius, rtol=1e-6)
            bonds = d.particles.bonds
            n_bonds = 0 if bonds is None else bonds.count
            assert n_bonds == len(c["i"])
            if n_bonds:
                np.testing.assert_array_equal(bonds["Topology"][...],
                                              np.column_stack([c["i"], c["j"]]))


def _resolve(item, folder):
    """Array of an XDMF DataItem 'file.h5:/path' (Format HDF), read with h5py."""
    fname, dset = item.text.strip().split(":", 1)
    with h5py.File(folder / fname, "r") as f:
        data = f[dset][()]
    dims = tuple(int(x) for x in item.get("Dimensions").split())
    assert data.shape == dims
    return data


def test_xdmf_read_by_xml_h5py_and_meshio(run_file, tmp_path):
    path, radius, mass, kind, snaps = run_file
    out = tmp_path / "t.xdmf"
    res = export_run(path, "xdmf", out=out, frames="all")
    assert res.files == [out, tmp_path / "t.xdmf.h5"]
    domain = ET.parse(out).getroot().find("Domain")
    particles, contacts = domain.findall("Grid")
    assert particles.get("CollectionType") == contacts.get("CollectionType") == "Temporal"
    pgrids, cgrids = particles.findall("Grid"), contacts.findall("Grid")
    assert len(pgrids) == 3 and len(cgrids) == 2  # the last snapshot has no contacts
    for s, g in zip(snaps, pgrids):
        assert float(g.find("Time").get("Value")) == s["t"]
        assert g.find("Topology").get("TopologyType") == "Polyvertex"
        pts = _resolve(g.find("Geometry/DataItem"), tmp_path)
        np.testing.assert_array_equal(pts[:, :2], s["pos"])
        attrs = {a.get("Name"): _resolve(a.find("DataItem"), tmp_path) for a in g.findall("Attribute")}
        np.testing.assert_array_equal(attrs["radius"], radius)
        np.testing.assert_array_equal(attrs["kind"], kind)
        np.testing.assert_array_equal(attrs["velocity"][:, :2], s["vel"])
        np.testing.assert_array_equal(attrs["omega"], s["omega"])
        np.testing.assert_array_equal(attrs["sxy"], s["stress"][:, 2])
    for s, g in zip(snaps[:2], cgrids):
        assert g.find("Topology").get("TopologyType") == "Polyline"
        conn = _resolve(g.find("Topology/DataItem"), tmp_path)
        c = s["contacts"]
        np.testing.assert_array_equal(conn, np.column_stack([c["i"], c["j"]]))

    # meshio reads single grids (not moving temporal collections): each grid, alone in an
    # XDMF document (without its Time, which meshio does not take there), must be a valid
    # mesh for it
    meshio = pytest.importorskip("meshio")
    for grid, s in ((pgrids[1], snaps[1]), (cgrids[1], snaps[1])):
        grid = copy.deepcopy(grid)
        grid.remove(grid.find("Time"))
        doc = ET.Element("Xdmf", Version="3.0")
        ET.SubElement(doc, "Domain").append(grid)
        single = tmp_path / "single.xdmf"
        single.write_text(ET.tostring(doc, encoding="unicode"))
        mesh = meshio.read(single)
        np.testing.assert_array_equal(mesh.points[:, :2], s["pos"])
        block = mesh.cells[0]
        if block.type == "vertex":
            np.testing.assert_array_equal(block.data.ravel(), np.arange(len(kind)))
            np.testing.assert_array_equal(mesh.point_data["radius"], radius)
        else:
            assert block.type == "line"
            c = s["contacts"]
            np.testing.assert_array_equal(block.data, np.column_stack([c["i"], c["j"]]))
            np.testing.assert_array_equal(mesh.cell_data["fn"][0], c["fn"])


def test_bad_input_names_the_field(run_file, tmp_path):
    path = run_file[0]
    with pytest.raises(InputError, match="--format"):
        export_run(path, "pdb")
    with pytest.raises(InputError, match="--out"):
        export_run(path, "extxyz", out=path)
    assert sorted(FORMATS) == ["extxyz", "gsd", "lammps-dump", "xdmf"]


def _cli(*args):
    return subprocess.run([sys.executable, "-c", "from granimpact.cli import main; main()", *args],
                          capture_output=True, text=True, timeout=300)


def test_cli_export_json_and_exit_codes(run_file, tmp_path):
    path = run_file[0]
    out = tmp_path / "c.xyz"
    r = _cli("export", str(path), "--format", "extxyz", "--frames", "1", "--out", str(out), "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["frames"] == [1] and summary["out"] == str(out) and out.exists()
    n_lines = len(out.read_text().splitlines())
    assert n_lines == 2 + len(load_run(path).radius)
    for flag, value in (("--format", "pdb"), ("--frames", "9")):
        args = {"--format": "extxyz", "--frames": "all"} | {flag: value}
        r = _cli("export", str(path), "--format", args["--format"], "--frames", args["--frames"],
                 "--out", str(tmp_path / "bad.xyz"))
        assert r.returncode == 2 and flag in r.stderr and r.stdout == ""
        assert not (tmp_path / "bad.xyz").exists()
    r = _cli("export", "--help")
    for word in ("--format", "--frames", "--out", "--json", "[d]", "[1/tau_c]"):
        assert word in r.stdout
