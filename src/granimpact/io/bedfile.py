"""Bed files: a settled bed (bodies, its configs and statistics) in the bed cache.

Version 2 adds the contact history: the group ``contacts`` holds ``i``, ``j`` (body ids,
i < j) and ``spring`` (P x 2, d) of every pair with a nonzero tangential spring, so a bed
settled with static friction starts its impact with the springs that hold it up. Version 1
files (no springs) are still read; their ``history`` is None.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import numpy as np

from .._util.provenance import provenance
from ..errors import InputError
from ..fileio import atomic_path

BED_FORMAT = "granimpact-bed"
BED_VERSION = 2
HISTORY_FIELDS = ("i", "j", "spring")
BED_ARRAYS = ("pos", "vel", "omega", "radius", "mass", "kind")


def default_cache_dir() -> Path:
    """Bed cache: $GRANIMPACT_CACHE, else ~/.cache/granimpact/beds."""
    env = os.environ.get("GRANIMPACT_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "granimpact" / "beds"


def bed_path(cache_dir: str | Path | None, key: str) -> Path:
    """Where the bed with cache key ``key`` lives in ``cache_dir`` (None: the default cache)."""
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    return cache / f"bed-{key}.h5"


def write_bed(path: str | Path, arrays: dict, width: float, bed_config: dict, contact_config: dict,
              stats: dict, key: str, history: dict | None = None) -> Path:
    """Write a bed file atomically (``arrays``: the `BED_ARRAYS` per body; ``history``: the
    contact history {"i", "j", "spring"}, None for none)."""
    path = Path(path)
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"] = BED_FORMAT
        f.attrs["version"] = BED_VERSION
        f.attrs["bed_config"] = json.dumps(bed_config)
        f.attrs["contact_config"] = json.dumps(contact_config)
        f.attrs["stats"] = json.dumps(stats)
        f.attrs["key"] = key
        f.attrs["width"] = width
        f.attrs["provenance"] = json.dumps(provenance(), sort_keys=True)
        for name in BED_ARRAYS:
            f.create_dataset(name, data=np.asarray(arrays[name]), track_times=False)
        g = f.create_group("contacts")
        h = history or {"i": np.zeros(0, np.int32), "j": np.zeros(0, np.int32),
                        "spring": np.zeros((0, 2))}
        g.create_dataset("i", data=np.asarray(h["i"], np.int32), track_times=False)
        g.create_dataset("j", data=np.asarray(h["j"], np.int32), track_times=False)
        g.create_dataset("spring", data=np.asarray(h["spring"], np.float64).reshape(-1, 2),
                         track_times=False)
    return path


def read_bed(path: str | Path) -> dict:
    """The contents of a bed file: arrays, width, bed_config, contact_config, stats, key,
    version and history (the contact history; None in a version-1 file).

    InputError when the file is not a readable bed file of a version this granimpact reads."""
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != BED_FORMAT:
                raise InputError(f"{path} is not a granimpact bed file")
            version = int(f.attrs.get("version", -1))
            if not 1 <= version <= BED_VERSION:
                raise InputError(f"{path}: bed file format version {version}, this version of "
                                 f"granimpact reads versions 1 to {BED_VERSION}")
            history = None
            if version >= 2 and "contacts" in f:
                history = {k: f["contacts"][k][()] for k in HISTORY_FIELDS}
            return {"arrays": {k: f[k][()] for k in BED_ARRAYS}, "width": float(f.attrs["width"]),
                    "bed_config": json.loads(f.attrs["bed_config"]),
                    "contact_config": json.loads(f.attrs["contact_config"]),
                    "stats": json.loads(f.attrs["stats"]), "key": str(f.attrs["key"]),
                    "version": version, "history": history}
    except InputError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:  # truncated, garbled, missing parts
        raise InputError(f"{path}: unreadable bed file: {type(exc).__name__}: {exc}") from None


def validate_bed(contents: dict, key: str, bed_config: dict, contact_config: dict,
                 n_grains: int, n_walls: int) -> None:
    """InputError unless the `read_bed` ``contents`` are the bed of cache key ``key``: the same
    key, the same stored configs, a body count of ``n_grains`` + ``n_walls``, every array of
    that length with its shape, finite values, positive radii and masses."""
    problems = []
    if contents.get("key") != key:
        problems.append(f"key {contents.get('key')!r} instead of {key!r}")
    if contents.get("bed_config") != bed_config:
        problems.append("its stored bed config differs from the requested one")
    stored = dict(contents.get("contact_config") or {})
    stored.pop("intruder", None)  # the grain-intruder pair is not part of the bed
    if stored != {k: v for k, v in contact_config.items() if k != "intruder"}:
        problems.append("its stored contact config differs from the requested one")
    width = contents.get("width")
    if not (isinstance(width, float) and np.isfinite(width) and width == bed_config.get("width")):
        problems.append(f"box width {width!r} instead of {bed_config.get('width')!r}")
    n = n_grains + n_walls
    shapes = {"pos": (n, 2), "vel": (n, 2), "omega": (n,), "radius": (n,), "mass": (n,),
              "kind": (n,)}
    arrays = contents.get("arrays", {})
    for name, shape in shapes.items():
        a = np.asarray(arrays.get(name))
        if a.shape != shape:
            problems.append(f"{name} has shape {a.shape}, expected {shape}")
        elif not (a.dtype.kind in "fiu" and np.all(np.isfinite(a))):
            problems.append(f"{name} holds non-finite values")
    if not problems:
        if not (np.all(arrays["radius"] > 0) and np.all(arrays["mass"] > 0)):
            problems.append("non-positive radii or masses")
        kinds = np.asarray(arrays["kind"])
        if int(np.count_nonzero(kinds == 0)) != n_grains:
            problems.append(f"{int(np.count_nonzero(kinds == 0))} grains instead of {n_grains}")
    if problems:
        raise InputError("not the requested bed: " + "; ".join(problems))


def bed_info(path: str | Path) -> dict:
    """What a cache listing shows of one bed file, read from its attributes only: path, key,
    grains, size (bytes), created (file time, UTC ISO 8601), granimpact and engine versions
    (None for files written before provenance was recorded), error (None if readable)."""
    import datetime

    path = Path(path)
    st = path.stat()
    info = {"path": str(path), "key": None, "grains": None, "size": st.st_size,
            "created": datetime.datetime.fromtimestamp(st.st_mtime, datetime.timezone.utc)
            .isoformat(timespec="seconds"), "granimpact": None, "engine_version": None,
            "error": None}
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != BED_FORMAT:
                raise InputError("not a granimpact bed file")
            info["key"] = str(f.attrs["key"])
            info["grains"] = json.loads(f.attrs["stats"]).get("grains")
            prov = json.loads(f.attrs.get("provenance", "{}"))
            info["granimpact"] = prov.get("granimpact")
            info["engine_version"] = prov.get("engine_version")
    except (OSError, KeyError, ValueError, InputError) as exc:
        info["error"] = str(exc)
    return info
