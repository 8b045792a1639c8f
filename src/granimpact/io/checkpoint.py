"""Checkpoint files: the full state and contact list of a simulation, for a restart.

A checkpoint ``NAME.checkpoint.h5`` holds, in its group ``/checkpoint``, every array of the
driver (datasets) and its scalars (attributes); the group ``/checkpoint/resume`` holds what
the impact's writers and stop conditions need to carry on (arrays as datasets, the rest as
one JSON attribute ``state``). The snapshots already taken live beside it in the spool folder
``NAME.checkpoint.d/`` (one ``NNNNN.npz`` per snapshot, written when it is taken), because the
run file itself is a temporary until the run ends and a killed process leaves it unreadable.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np

from ..errors import InputError
from ..fileio import atomic_path

CHECKPOINT_FORMAT = "granimpact-checkpoint"


def checkpoint_path(run_path: str | Path) -> Path:
    """The checkpoint kept beside the run file ``run_path`` while the run goes on."""
    return Path(run_path).with_suffix(".checkpoint.h5")


def spool_path(run_path: str | Path) -> Path:
    """The folder of snapshots taken so far by the run ``run_path``."""
    return Path(run_path).with_suffix(".checkpoint.d")


def write_checkpoint(path: Path, arrays: dict, config_json: str, resume: dict | None = None) -> None:
    """Write ``arrays`` (numpy arrays as datasets, scalars as attributes) atomically, and the
    writers' ``resume`` state (arrays as datasets, everything else JSON)."""
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"] = CHECKPOINT_FORMAT
        f.attrs["config"] = config_json
        g = f.create_group("checkpoint")
        for k, v in arrays.items():
            if isinstance(v, np.ndarray):
                g.create_dataset(k, data=v, track_times=False)
            else:
                g.attrs[k] = v
        if resume is not None:
            r = g.create_group("resume")
            plain = {}
            for k, v in resume.items():
                if isinstance(v, np.ndarray):
                    r.create_dataset(k, data=v, track_times=False)
                else:
                    plain[k] = v
            r.attrs["state"] = json.dumps(plain)  # floats round-trip exactly through repr


def read_checkpoint(path: Path) -> tuple[dict, str]:
    """The arrays and scalars of a checkpoint file, and its config (JSON). The writers'
    state, when present, is under the key ``"resume"`` (a dict). InputError when it is not a
    readable checkpoint file."""
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != CHECKPOINT_FORMAT:
                raise InputError(f"{path} is not a granimpact checkpoint file")
            g = f["checkpoint"]
            out = {k: g[k][()] for k in g if isinstance(g[k], h5py.Dataset)}
            out.update({k: g.attrs[k] for k in g.attrs})
            if "resume" in g:
                r = g["resume"]
                res = json.loads(r.attrs["state"])
                res.update({k: r[k][()] for k in r})
                out["resume"] = res
            return out, str(f.attrs["config"])
    except InputError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
        raise InputError(f"{path}: damaged checkpoint file: {type(exc).__name__}: {exc}") from None


class SnapshotSpool:
    """Snapshots kept one file each (``NNNNN.npz``, written atomically) so that a restart can
    put the ones taken before its checkpoint back into the new run file."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)

    def put(self, k: int, fields: dict) -> None:
        """Store snapshot ``k``: keyword arguments of `RunWriter.snapshot` (a dict value is
        stored with its keys prefixed by the field name and a dot)."""
        flat = {}
        for name, v in fields.items():
            if isinstance(v, dict):
                flat.update({f"{name}.{sub}": np.asarray(a) for sub, a in v.items()})
            else:
                flat[name] = np.asarray(v)
        self.folder.mkdir(parents=True, exist_ok=True)
        with atomic_path(self.folder / f"{k:05d}.npz") as tmp, open(tmp, "wb") as fh:
            np.savez(fh, **flat)

    def get(self, k: int) -> dict:
        """Snapshot ``k`` as stored by `put` (0-d arrays back as Python scalars)."""
        path = self.folder / f"{k:05d}.npz"
        if not path.exists():
            raise InputError(f"snapshot {k} of the interrupted run is missing ({path}): "
                             "the run cannot be resumed bit for bit")
        out: dict = {}
        with np.load(path) as z:
            for key in z.files:
                a = z[key]
                a = a.item() if a.ndim == 0 else a
                if "." in key:
                    name, sub = key.split(".", 1)
                    out.setdefault(name, {})[sub] = a
                else:
                    out[key] = a
        return out

    def remove(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)
