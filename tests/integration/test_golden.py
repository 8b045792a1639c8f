"""Bit identity across refactors: rerun the fixed small impacts of tests/data/make_golden.py and
compare every dataset and attribute of the run file with the stored ones.

The stored files pin the results to the last bit: any change in the order of floating-point
operations shows up here as a failed `np.array_equal`. They were made again (tests/data/
make_golden.py) when the force passes were compiled per contact law and rewritten as one loop
over the pair slots, which changed the last bits of each force (the compiler's fused
multiply-adds are formed differently). The impacts of the old and the new engine started from
the same bed agreed to 2.5e-13 d (model 1) and 2.1e-14 d (model 2) in the intruder's height
over the 30 tau_c; the stored files differ more because the 300-grain bed itself is settled
over some 50,000 steps, which turns round-off into a different packing. They were made again
when the law's tangential part became a scalar along t (the ``rotate`` spring stored as its
component along the tangent, the spring-free law's cap on one component): impacts of the two
engines from the same bed agreed to 1.6e-13 d (model 1) and 3.6e-14 d (model 2) in the
intruder's depth, and with the default conventions to 2.8e-13 d and 4.4e-14 d. They were made
again when more of the fastest grains were searched with the large skin (256 rather than 64):
every dataset stayed the same to the bit except the elastic energy e_el and e_diss, which
moved by at most 4.4e-16 and 8.9e-16 (of up to 3.5), as the extra listed pairs, each adding an
exact 0, move other pairs between the lanes of the energy sum.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

DATA = Path(__file__).resolve().parents[1] / "data"
#: the stored files' beds were made by the settle method (pinned: it is not the only one)
BASE = dict(bed=dict(n=300, width=20.0, height=20.0, settle_ke=1e-6, relax_time=20.0,
                     method="settle"),
            intruder=dict(diameter=4.0),
            run=dict(t_max=30.0, threads=1, snapshot_every=10.0))
#: the contact conventions the stored files were made with (the defaults then)
FORMER_CONVENTIONS = dict(lever_arm="radius", spring="project", slide_reset="elastic")
#: attributes that differ between reruns by design (clock, machine), or that record the code
#: rather than the result (provenance; the configs, which gained fields: compared key by key)
WALL_CLOCK = {"created", "timing", "provenance"}
#: summary entries that name the code version (the bed-cache key includes an engine salt)
CODE_KEYS = {"bed_key"}
#: keys of the summary attribute renamed since the files were made (old name: new name)
RENAMED = {"t_max": "t_at_z_max"}


def _walk(f: h5py.File) -> dict:
    items = {}
    f.visititems(lambda name, obj: items.__setitem__(name, obj))
    return items


def _attrs(obj) -> dict:
    return {k: obj.attrs[k] for k in obj.attrs if k not in WALL_CLOCK}


def _subset(old, new, renamed=None) -> bool:
    """Every entry of ``old`` is in ``new`` with the same value (``new`` may have more);
    ``renamed`` maps former top-level keys to their new names."""
    renamed = renamed or {}
    if isinstance(old, dict):
        return isinstance(new, dict) and all(
            renamed.get(k, k) in new and _subset(v, new[renamed.get(k, k)])
            for k, v in old.items() if k not in CODE_KEYS)
    if isinstance(old, float) and isinstance(new, float) and old != old:
        return new != new  # NaN (no rest reached, say) is NaN in both
    return old == new


def _same_attr(a, b, renamed=None) -> bool:
    if isinstance(a, str) and a[:1] in "{[":
        return _subset(json.loads(a), json.loads(b), renamed)
    return bool(np.array_equal(np.asarray(a), np.asarray(b)))


@pytest.mark.slow
@pytest.mark.parametrize("model", [1, 2])
def test_run_file_bit_identical(model, tmp_path):
    import granimpact as gi

    cfg = gi.ImpactConfig.model_validate(BASE)
    contact = cfg.contact.with_model(model).model_copy(update=FORMER_CONVENTIONS)
    cfg = cfg.model_copy(update={"contact": contact})
    bed = gi.prepare_bed(cfg, cache_dir=tmp_path / "beds", threads=1)
    bed.history = None  # the former engine started the impact without the bed's springs
    new = gi.run_impact(cfg, out=tmp_path / f"model{model}.h5", bed=bed).path
    with h5py.File(DATA / f"golden_model{model}.h5", "r") as fo, h5py.File(new, "r") as fn:
        old_items, new_items = _walk(fo), _walk(fn)
        assert sorted(old_items) == sorted(new_items)
        a_old, a_new = _attrs(fo), _attrs(fn)
        assert sorted(a_old) == sorted(a_new)
        for k in a_old:
            renamed = RENAMED if k == "summary" else None
            assert _same_attr(a_old[k], a_new[k], renamed), f"root attribute {k} differs"
        n_datasets = 0
        for name, obj in old_items.items():
            other = new_items[name]
            o_at, n_at = _attrs(obj), _attrs(other)
            assert sorted(o_at) == sorted(n_at), name
            for k in o_at:
                assert _same_attr(o_at[k], n_at[k]), f"{name} attribute {k} differs"
            if isinstance(obj, h5py.Dataset):
                assert obj.dtype == other.dtype, name
                assert np.array_equal(obj[()], other[()]), f"dataset {name} differs"
                n_datasets += 1
        assert n_datasets > 20  # series columns, bodies and snapshots were all compared
