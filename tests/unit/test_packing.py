"""The geometric packing of the 'compact' bed preparation, and the bed method's config."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from granimpact.config import BedConfig, ImpactConfig, apply_params
from granimpact.dem.packing import random_packing, remove_overlaps, tile_order
from granimpact.errors import InputError


def _max_overlap(pos, rad, width):
    """Largest overlap over all pairs, by an independent search (periodic k-d tree)."""
    p = pos.copy()
    p[:, 1] -= p[:, 1].min()
    tree = cKDTree(p, boxsize=[width, 1e6])
    pairs = tree.query_pairs(2 * rad.max(), output_type="ndarray")
    d = p[pairs[:, 0]] - p[pairs[:, 1]]
    d[:, 0] -= width * np.round(d[:, 0] / width)
    return float(np.max(rad[pairs[:, 0]] + rad[pairs[:, 1]] - np.hypot(d[:, 0], d[:, 1])))


def test_random_packing_dense_and_within_tolerance():
    n, width, height = 2000, 50.0, 41.0  # 0.78 of the placement region covered
    pos, diam, log = random_packing(n, width, 0.5, height, 0.2, seed=3, tol=0.1)
    rad = 0.5 * diam
    # the sweeps stop once an overlap-free sweep met nothing above tol
    assert log["place_overlap"] < 0.1
    assert _max_overlap(pos, rad, width) < 0.1 + 1e-9
    assert np.all(pos[:, 1] >= 0.5 + rad - 1e-12)  # never below the wall's top
    assert np.all((pos[:, 0] >= 0) & (pos[:, 0] < width))
    # sizes: the settle method's draws, uniform in d(1 +- 0.2)
    rng = np.random.default_rng(3)
    np.testing.assert_array_equal(diam, 1.0 + 0.2 * (2.0 * rng.random(n) - 1.0))


def test_random_packing_deterministic():
    a = random_packing(500, 30.0, 0.5, 20.0, 0.2, seed=1, tol=0.05)[0]
    b = random_packing(500, 30.0, 0.5, 20.0, 0.2, seed=1, tol=0.05)[0]
    c = random_packing(500, 30.0, 0.5, 20.0, 0.2, seed=2, tol=0.05)[0]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize("width", [2.5, 3.0, 7.0])
def test_remove_overlaps_narrow_boxes(width):
    """Fewer than three cell columns: each neighbour column is visited once, the periodic
    image is still seen (two disks straddling the seam end apart)."""
    rng = np.random.default_rng(0)
    n = int(width * 4)
    rad = np.full(n, 0.5)
    pos = np.column_stack([rng.random(n) * width, 0.5 + rng.random(n) * 4.0])
    sweeps, worst = remove_overlaps(pos, rad, np.full(n, 0.5), width, tol=1e-3, max_sweeps=5000)
    assert worst < 1e-3
    assert _max_overlap(pos, rad, width) < 1e-3 + 1e-9


def test_tile_order_is_a_permutation_with_local_blocks():
    rng = np.random.default_rng(0)
    pos = np.column_stack([rng.random(1000) * 200.0, rng.random(1000) * 10.0])
    o = tile_order(pos, tile=32.0)
    np.testing.assert_array_equal(np.sort(o), np.arange(1000))
    assert np.all(np.diff(np.floor(pos[o, 0] / 32.0)) >= 0)  # one column block after another


def test_method_validated_with_its_field_name():
    with pytest.raises(InputError, match="bed.method"):
        apply_params(ImpactConfig(), {"bed.method": "lattice"})
    with pytest.raises(InputError, match="bed.compact_dt"):
        apply_params(ImpactConfig(), {"bed.compact_dt": 0.5})
    with pytest.raises(InputError, match="bed.compact_damp_dt"):
        apply_params(ImpactConfig(), {"bed.compact_damp_dt": 0.0})


def test_bed_key_separates_methods_and_keeps_settle_keys():
    base = ImpactConfig()
    settle = apply_params(base, {"bed.method": "settle"})
    compact = apply_params(base, {"bed.method": "compact"})
    assert settle.bed_key() == base.bed_key()
    assert compact.bed_key() != settle.bed_key()
    # compact-only fields do not enter a settle bed's key, and do enter a compact one's
    assert apply_params(settle, {"bed.compact_dt": 0.04}).bed_key() == settle.bed_key()
    assert apply_params(compact, {"bed.compact_dt": 0.04}).bed_key() != compact.bed_key()
    assert apply_params(settle, {"bed.compact_damp_dt": 0.05}).bed_key() == settle.bed_key()
    assert apply_params(compact, {"bed.compact_damp_dt": 0.05}).bed_key() != compact.bed_key()
    # a settle bed's stored config has no method fields (bed files stay as before)
    assert "method" not in BedConfig().stored()
    assert BedConfig(method="compact").stored()["method"] == "compact"
