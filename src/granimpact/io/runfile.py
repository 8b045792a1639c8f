"""Run files: one HDF5 file per impact run, plus a CSV of the intruder time series.

Layout (documented in docs/runfile.md):

    /                     attrs: format, version, config (JSON), units (JSON), summary (JSON),
                                 box (JSON), timing (JSON: wall time, speed), created
    /series/<column>      intruder time series, one float64 dataset per column (a shaped
                          intruder adds fx_<region>, fy_<region>: contact force by region)
    /bodies/{radius,mass,kind}   per-body constants (kind: 0 grain, 1 wall, 2 intruder)
    /snapshots/NNNNN      attrs: t (tau_c since first contact), step
        pos, vel, omega, force, stress        per body (force: load magnitude, `Snapshot.load`)
        contacts/{i,j,fn,ft,nx,ny,cx,cy}      touching pairs
    /checkpoint           (only in checkpoint files) full state + contact list

Series and body arrays are chunked and gzip-compressed; snapshot arrays are stored
uncompressed, one chunk each, with a Fletcher-32 checksum (gzip saved about 15 % of their
size at three times the write time); dataset timestamps are off so that the same run gives
the same contents apart from the wall-clock attributes ``timing`` and ``created``.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import pandas as pd

from ..kinds import INTRUDER
from ..units import unit_labels
from ..errors import InputError
from ..fileio import atomic_path, remove_stale_temporaries
from .._util.provenance import provenance

RUN_FORMAT = "granimpact-run"
RUN_VERSION = 1

SERIES_COLUMNS = ("t", "z", "vz", "az", "x", "y", "vx", "vy", "omega", "theta", "fx", "fy",
                  "torque", "e_kin", "e_el", "e_pot", "e_diss")
SERIES_UNITS = unit_labels("DEM", {
    "t": "time", "z": "length", "vz": "velocity", "az": "acceleration", "x": "length",
    "y": "length", "vx": "velocity", "vy": "velocity", "omega": "frequency", "theta": "angle",
    "fx": "force", "fy": "force", "torque": "torque", "e_kin": "energy", "e_el": "energy",
    "e_pot": "energy", "e_diss": "energy"})
CONTACT_FIELDS = ("i", "j", "fn", "ft", "nx", "ny", "cx", "cy")


def series_columns(series) -> list:
    """The standard columns, then any others of ``series`` (a shaped intruder's force by
    region, fx_<region> / fy_<region>) in their order."""
    return list(SERIES_COLUMNS) + [k for k in series if k not in SERIES_COLUMNS]


def series_csv(series, columns) -> str:
    """The series as CSV text: a header of the column names, then one line per row, each
    value as ``%.10g`` (10 significant digits) and a missing value (NaN) as an empty field.
    Formatted a row at a time with one format string: pandas' ``to_csv`` with a float
    format calls Python once per value, a tenth of a 100 tau_c impact's wall time."""
    rows = np.column_stack([np.asarray(series[k], np.float64) for k in columns])
    line = ",".join(["%.10g"] * len(columns))
    text = [line % tuple(r) for r in rows.tolist()]
    # a NaN (none in an impact's own series) is an empty field: mend those lines
    for n in np.flatnonzero(np.isnan(rows).any(axis=1)):
        text[n] = ",".join("" if v != v else "%.10g" % v for v in rows[n].tolist())
    return "\n".join([",".join(columns), *text]) + "\n"


#: largest snapshot array kept in one chunk (HDF5 allows up to 4 GiB per chunk)
ONE_CHUNK_BYTES = 1 << 30


def _ds(group, name, data, compress: bool = True):
    """A dataset; larger ones chunked and gzip-compressed, or (``compress=False``, snapshots)
    stored plain with a Fletcher-32 checksum, so that damage is still detected on reading.
    A snapshot array is one chunk (up to `ONE_CHUNK_BYTES`): h5py's default chunks are a few
    tens of kB, each with its own checksum and index entry, which made a snapshot of the
    default bed take about twice as long to write; snapshots are read whole."""
    data = np.asarray(data)
    kw = {}
    if data.size > 64:
        one = data.shape if data.nbytes <= ONE_CHUNK_BYTES else True
        kw = ({"compression": "gzip", "compression_opts": 4, "shuffle": True, "chunks": True}
              if compress else {"fletcher32": True, "chunks": one})
    return group.create_dataset(name, data=data, track_times=False, **kw)


class RunWriter:
    """Writes a run file incrementally into a temporary file; `close()` renames it."""

    def __init__(self, path, config: dict, units: dict, radius, mass, kind, box: dict):
        self.path = Path(path)
        if self.path.parent.is_dir():  # temporaries of this run left by a killed writer
            remove_stale_temporaries(self.path.parent, f".{self.path.stem}.*.tmp")
        self._ctx = atomic_path(self.path)
        self._tmp = self._ctx.__enter__()
        self.f = h5py.File(self._tmp, "w", track_order=True)
        a = self.f.attrs
        a["format"] = RUN_FORMAT
        a["version"] = RUN_VERSION
        a["config"] = json.dumps(config, sort_keys=True)
        a["units"] = json.dumps(units, sort_keys=True)
        a["box"] = json.dumps(box, sort_keys=True)
        a["series_units"] = json.dumps(SERIES_UNITS)
        a["provenance"] = json.dumps(provenance(), sort_keys=True)
        b = self.f.create_group("bodies")
        _ds(b, "radius", radius)
        _ds(b, "mass", mass)
        _ds(b, "kind", np.asarray(kind, np.int8))
        self.snaps = self.f.create_group("snapshots")
        self.n_snap = 0

    def snapshot(self, t: float, step: int, pos, vel, omega, load, stress, contacts: dict):
        """Store one snapshot; ``t`` is the simulation time (made relative to first contact by
        `close`). ``load``: per body, the sum of its contact-force magnitudes (stored as the
        dataset ``force``)."""
        g = self.snaps.create_group(f"{self.n_snap:05d}")
        g.attrs["t"] = float(t)
        g.attrs["step"] = int(step)
        for name, arr in (("pos", pos), ("vel", vel), ("omega", omega), ("force", load),
                          ("stress", stress)):
            _ds(g, name, arr, compress=False)
        c = g.create_group("contacts")
        for k in CONTACT_FIELDS:
            _ds(c, k, contacts[k], compress=False)
        self.n_snap += 1

    def close(self, series: dict, summary: dict, csv: bool = True, t_offset: float = 0.0,
              timing: dict | None = None) -> Path:
        """Write the series and summary, shift snapshot times by ``-t_offset`` (the time of
        first contact) and rename the file into place. ``timing`` (wall-clock numbers) goes
        into its own attribute, beside ``created``, so that reruns differ only there."""
        for g in self.snaps.values():
            g.attrs["t"] = float(g.attrs["t"] - t_offset)
        s = self.f.create_group("series")
        columns = series_columns(series)
        for k in columns:
            _ds(s, k, np.asarray(series[k], np.float64))
        extra = [k for k in columns if k not in SERIES_COLUMNS]
        if extra:
            self.f.attrs["series_units"] = json.dumps(
                {**SERIES_UNITS, **{k: SERIES_UNITS["fx"] for k in extra}})
        self.f.attrs["summary"] = json.dumps(summary, sort_keys=True)
        self.f.attrs["timing"] = json.dumps(timing or {}, sort_keys=True)
        self.f.attrs["created"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        self.f.close()
        # Commit order: the run file's rename comes last and marks the run complete. Both
        # files are whole under temporary names first; an older run file of the same name
        # goes before the new CSV takes its name, so a kill at any point leaves either the
        # old pair, or no run file (the run counts as not done), or the new pair.
        try:
            if csv:
                with atomic_path(self.path.with_suffix(".csv")) as tmp:
                    Path(tmp).write_text(series_csv(series, columns))
                    if self.path.exists():
                        self.path.unlink()
        except BaseException as exc:
            self._ctx.__exit__(type(exc), exc, None)  # drops the run file's temporary
            raise
        self._ctx.__exit__(None, None, None)
        return self.path

    def abort(self, exc) -> None:
        """Drop the temporary file (nothing half-written keeps the final name)."""
        try:
            self.f.close()
        finally:
            self._ctx.__exit__(type(exc), exc, None)


@dataclass
class Snapshot:
    """All bodies and touching pairs at one instant (DEM units)."""

    t: float
    step: int
    pos: np.ndarray
    vel: np.ndarray
    omega: np.ndarray
    radius: np.ndarray
    mass: np.ndarray
    kind: np.ndarray
    load: np.ndarray       # (N,) sum of contact-force magnitudes on each body, m d/tau_c^2
    stress: np.ndarray     # (N, 3): sxx, syy, sxy, Love-Weber, compression positive
    contacts: dict
    width: float

    @property
    def intruder_index(self) -> int:
        idx = np.flatnonzero(self.kind == INTRUDER)
        return int(idx[0]) if idx.size else -1


class Run:
    """A run file read back: config, summary, the intruder time series and snapshots."""

    def __init__(self, path):
        self.path = Path(path)
        try:
            f = h5py.File(self.path, "r")
        except (OSError, FileNotFoundError) as exc:
            raise InputError(f"cannot open run file {self.path}: {exc}") from None
        try:
            with f:
                self._read(f)
        except InputError:
            raise
        except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:  # truncated, garbled, foreign
            raise InputError(f"{self.path}: damaged or incomplete run file: "
                             f"{type(exc).__name__}: {exc}") from None

    def _read(self, f) -> None:
        if f.attrs.get("format") != RUN_FORMAT:
            raise InputError(f"{self.path} is not a granimpact run file")
        self.config = json.loads(f.attrs["config"])
        self.units = json.loads(f.attrs["units"])
        self.summary = json.loads(f.attrs["summary"])
        self.summary.update(json.loads(f.attrs.get("timing", "{}")))
        self.box = json.loads(f.attrs["box"])
        self.series = pd.DataFrame({k: f["series"][k][()] for k in series_columns(f["series"])})
        self.radius = f["bodies/radius"][()]
        self.mass = f["bodies/mass"][()]
        self.kind = f["bodies/kind"][()]
        self.snapshot_times = np.array([f["snapshots"][k].attrs["t"] for k in f["snapshots"]])
        self._snap_names = list(f["snapshots"])

    @property
    def intruder_mass(self) -> float:
        return float(self.summary["intruder_mass"])

    @property
    def intruder_diameter(self) -> float:
        return float(self.config["intruder"]["diameter"])

    @property
    def g(self) -> float:
        return float(self.summary["gravity"])

    @property
    def dt(self) -> float:
        return float(self.config["run"]["dt"])

    @property
    def n_snapshots(self) -> int:
        return len(self._snap_names)

    def snapshot(self, k: int) -> Snapshot:
        """Snapshot ``k``; InputError naming it when its data cannot be read (a damaged
        chunk)."""
        try:
            return self._snapshot(k)
        except InputError:
            raise
        except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
            raise InputError(f"{self.path}: snapshot {k} is damaged: "
                             f"{type(exc).__name__}: {exc}") from None

    def _snapshot(self, k: int) -> Snapshot:
        with h5py.File(self.path, "r") as f:
            g = f["snapshots"][self._snap_names[k]]
            c = g["contacts"]
            return Snapshot(t=float(g.attrs["t"]), step=int(g.attrs["step"]),
                            pos=g["pos"][()], vel=g["vel"][()], omega=g["omega"][()],
                            radius=self.radius, mass=self.mass, kind=self.kind,
                            load=g["force"][()], stress=g["stress"][()],
                            contacts={k: c[k][()] for k in CONTACT_FIELDS},
                            width=float(self.box["width"]))

    def snapshots(self):
        for k in range(self.n_snapshots):
            yield self.snapshot(k)


def load_run(path: str | Path) -> Run:
    """Read a run file back into arrays (one call)."""
    return Run(path)
