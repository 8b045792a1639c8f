"""Binary export writers: GSD (HOOMD-blue) and XDMF over HDF5 (ParaView).

Both take `granimpact.io.exports.Frame` objects; the field meanings and units are listed in
that module and in docs/exports.md.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Iterable

import h5py
import numpy as np

from ..fileio import atomic_path
from .exports import KIND_NAMES, Frame


def write_gsd(path: Path, frames: Iterable[Frame]) -> list[Path]:
    """HOOMD GSD: a 2D box (HOOMD boxes are centred on the origin, so positions are shifted
    by the box centre, stored in ``log/granimpact/origin``), typeid = kind with types grain,
    wall, intruder; diameter, mass, velocity, moment of inertia (0, 0, m r^2/2) and the
    angular momentum as HOOMD's conjugate quaternion (0, 0, 0, 2 I omega) for the identity
    orientation (grain orientations are not stored in run files); a shaped intruder's type
    has a ``Polygon`` type shape and its own orientation quaternion. The contact network is
    the bond list (type ``contact``). Extra per-particle and per-bond arrays are log chunks:
    particles/omega, particles/fmag, particles/stress (N, 3), particles/id, bonds/fn,
    bonds/ft. GSD stores particle data in float32."""
    import gsd.hoomd

    with atomic_path(path) as tmp, gsd.hoomd.open(name=str(tmp), mode="w") as traj:
        for fr in frames:
            lo, hi = fr.box_lo, fr.box_hi
            centre = 0.5 * (lo + hi)
            g = gsd.hoomd.Frame()
            g.configuration.step = int(fr.step)
            g.configuration.dimensions = 2
            g.configuration.box = [float(hi[0] - lo[0]), float(hi[1] - lo[1]), 0.0, 0.0, 0.0, 0.0]
            p = g.particles
            p.N = fr.n
            p.types = list(KIND_NAMES)
            p.typeid = fr.kind.astype(np.uint32)
            pos = fr.pos - centre
            p.position = np.column_stack([pos, np.zeros(fr.n)]).astype(np.float32)
            p.diameter = (2.0 * fr.radius).astype(np.float32)
            p.mass = fr.mass.astype(np.float32)
            p.velocity = np.column_stack([fr.vel, np.zeros(fr.n)]).astype(np.float32)
            zeros = np.zeros(fr.n)
            p.moment_inertia = np.column_stack([zeros, zeros, fr.inertia]).astype(np.float32)
            p.angmom = np.column_stack([zeros, zeros, zeros,
                                        2.0 * fr.inertia * fr.omega]).astype(np.float32)
            if fr.shape is not None and fr.intruder >= 0:
                # the intruder type drawn as its polygon, turned by its orientation quaternion
                p.type_shapes = [{}, {}, {"type": "Polygon", "rounding_radius": fr.shape.rounding,
                                          "vertices": fr.shape.vertices.tolist()}]
                q = np.tile([1.0, 0.0, 0.0, 0.0], (fr.n, 1))
                q[fr.intruder] = [np.cos(fr.theta / 2), 0.0, 0.0, np.sin(fr.theta / 2)]
                p.orientation = q.astype(np.float32)
            b = g.bonds
            b.N = len(fr.bonds)
            b.types = ["contact"]
            b.typeid = np.zeros(b.N, np.uint32)
            b.group = fr.bonds.astype(np.uint32).reshape(-1, 2)
            g.log = {
                "particles/id": fr.ids.astype(np.int64),
                "particles/omega": np.asarray(fr.omega, np.float64),
                "particles/fmag": np.asarray(fr.fmag, np.float64),
                "particles/stress": np.asarray(fr.stress, np.float64),
                "bonds/fn": np.asarray(fr.fn, np.float64),
                "bonds/ft": np.asarray(fr.ft, np.float64),
                "granimpact/time": np.array([fr.t]),
                "granimpact/origin": np.array([centre[0], centre[1], 0.0]),
            }
            traj.append(g)
    return [path]


def _ds(group, name, data):
    return group.create_dataset(name, data=data, track_times=False)


def _item(parent, h5name: str, dset, dims: tuple) -> ET.Element:
    kind = dset.dtype.kind
    el = ET.SubElement(parent, "DataItem", Format="HDF", Dimensions=" ".join(map(str, dims)),
                       NumberType="Float" if kind == "f" else "Int",
                       Precision=str(dset.dtype.itemsize))
    el.text = f"{h5name}:{dset.name}"
    return el


def _attribute(grid, h5name, name, dset, center="Node"):
    kind = "Vector" if dset.ndim == 2 else "Scalar"
    a = ET.SubElement(grid, "Attribute", Name=name, AttributeType=kind, Center=center)
    _item(a, h5name, dset, dset.shape)


def write_xdmf(path: Path, frames: Iterable[Frame]) -> list[Path]:
    """XDMF 3 XML at ``path`` over an HDF5 file ``path`` + ".h5" (e.g. run.xdmf.h5).

    Two temporal collections, one grid per snapshot each: ``particles`` (Polyvertex topology,
    one vertex per body, node attributes id, kind, radius, mass, velocity, omega, fmag, sxx,
    syy, sxy) and ``contacts`` (Polyline topology with two nodes per touching pair over the
    same points, cell attributes fn, ft; frames without contacts are left out). Lines of pairs
    that touch across the periodic x boundary span the box."""
    h5path = path.with_name(path.name + ".h5")
    h5name = h5path.name
    root = ET.Element("Xdmf", Version="3.0")
    domain = ET.SubElement(root, "Domain")
    parts = ET.SubElement(domain, "Grid", Name="particles", GridType="Collection",
                          CollectionType="Temporal")
    contacts = ET.SubElement(domain, "Grid", Name="contacts", GridType="Collection",
                             CollectionType="Temporal")
    with atomic_path(h5path) as tmp5:
        with h5py.File(tmp5, "w") as f:
            bodies = None
            for fr in frames:
                if bodies is None:
                    bodies = f.create_group("bodies")
                    const = {"id": fr.ids.astype(np.int32), "kind": fr.kind.astype(np.int32),
                             "radius": fr.radius, "mass": fr.mass,
                             "vertices": np.arange(fr.n, dtype=np.int32)}
                    for k, v in const.items():
                        _ds(bodies, k, v)
                g = f.create_group(f"frames/{fr.index:05d}")
                pts = _ds(g, "points", np.column_stack([fr.pos, np.zeros(fr.n)]))
                grid = ET.SubElement(parts, "Grid", Name=f"particles-{fr.index:05d}",
                                     GridType="Uniform")
                ET.SubElement(grid, "Time", Value=repr(float(fr.t)))
                topo = ET.SubElement(grid, "Topology", TopologyType="Polyvertex",
                                     NumberOfElements=str(fr.n), NodesPerElement="1")
                _item(topo, h5name, bodies["vertices"], (fr.n,))
                geom = ET.SubElement(grid, "Geometry", GeometryType="XYZ")
                _item(geom, h5name, pts, pts.shape)
                for k in ("id", "kind", "radius", "mass"):
                    _attribute(grid, h5name, k, bodies[k])
                arrays = {"velocity": np.column_stack([fr.vel, np.zeros(fr.n)]),
                          "omega": fr.omega, "fmag": fr.fmag, "sxx": fr.stress[:, 0],
                          "syy": fr.stress[:, 1], "sxy": fr.stress[:, 2]}
                for k, v in arrays.items():
                    _attribute(grid, h5name, k, _ds(g, k, np.asarray(v, np.float64)))
                m = len(fr.bonds)
                if m == 0:
                    continue
                conn = _ds(g, "contacts", fr.bonds.astype(np.int32))
                cgrid = ET.SubElement(contacts, "Grid", Name=f"contacts-{fr.index:05d}",
                                      GridType="Uniform")
                ET.SubElement(cgrid, "Time", Value=repr(float(fr.t)))
                ctopo = ET.SubElement(cgrid, "Topology", TopologyType="Polyline",
                                      NumberOfElements=str(m), NodesPerElement="2")
                _item(ctopo, h5name, conn, conn.shape)
                cgeom = ET.SubElement(cgrid, "Geometry", GeometryType="XYZ")
                _item(cgeom, h5name, pts, pts.shape)
                for k, v in (("fn", fr.fn), ("ft", fr.ft)):
                    _attribute(cgrid, h5name, k, _ds(g, f"contact_{k}", np.asarray(v, np.float64)),
                               center="Cell")
        ET.indent(root)
        with atomic_path(path) as tmp:
            tmp.write_text('<?xml version="1.0" ?>\n' + ET.tostring(root, encoding="unicode")
                           + "\n")
    return [path, h5path]
