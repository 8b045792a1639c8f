"""Checkpoint files: the full state and contact list of a simulation, for a restart."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from ..fileio import atomic_path

CHECKPOINT_FORMAT = "granimpact-checkpoint"


def write_checkpoint(path: Path, arrays: dict, config_json: str) -> None:
    """Write ``arrays`` (numpy arrays as datasets, scalars as attributes) atomically."""
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"] = CHECKPOINT_FORMAT
        f.attrs["config"] = config_json
        g = f.create_group("checkpoint")
        for k, v in arrays.items():
            if isinstance(v, np.ndarray):
                g.create_dataset(k, data=v, track_times=False)
            else:
                g.attrs[k] = v


def read_checkpoint(path: Path) -> tuple[dict, str]:
    """The arrays and scalars of a checkpoint file, and its config (JSON); InputError when
    it is not a readable checkpoint file."""
    from ..errors import InputError

    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != CHECKPOINT_FORMAT:
                raise InputError(f"{path} is not a granimpact checkpoint file")
            g = f["checkpoint"]
            out = {k: g[k][()] for k in g}
            out.update({k: g.attrs[k] for k in g.attrs})
            return out, str(f.attrs["config"])
    except InputError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
        raise InputError(f"{path}: damaged checkpoint file: {type(exc).__name__}: {exc}") from None
