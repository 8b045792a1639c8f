"""Bed preparation: packing statistics, surface height and the bed cache."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from granimpact.config import ImpactConfig
from granimpact.dem import Bed, prepare_bed
from granimpact.dem.contact import GRAIN, WALL


def bed_config(model: int = 2, **bed) -> ImpactConfig:
    cfg = ImpactConfig.model_validate({"bed": bed, "run": {"threads": 1}})
    return cfg.model_copy(update={"contact": cfg.contact.with_model(model)})


REDUCED = dict(n=800, width=25.0, height=40.0)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("beds")


@pytest.fixture(scope="module")
def reduced(cache):
    t0 = time.perf_counter()
    bed = prepare_bed(bed_config(**REDUCED), cache_dir=cache, threads=1)
    return bed, time.perf_counter() - t0


def check_bed(bed: Bed, surface_tol: float = 1.0):
    s, st = bed.state, bed.stats
    g = s.kind == GRAIN
    assert st["settled"]
    assert st["grains"] == bed.config.n == int(g.sum())
    # random loose-to-dense 2-D polydisperse packing (paper: 0.85-0.86)
    assert 0.82 <= st["packing_fraction"] <= 0.88
    # mechanically stable frictional packing: isostatic z = 3 (mu > 0) to 4 (mu = 0)
    assert st["coordination"] > 3
    # the grains' area spread over the width at the bulk packing fraction, on top of the bottom
    # wall (its particles' tops at wall_diameter/2); the looser layers next to the wall and
    # at the rough surface make the real surface up to ~1 d higher
    area = float(np.sum(math.pi * s.radius[g] ** 2))
    expected = area / (st["packing_fraction"] * s.width) + 0.5 * bed.config.wall_diameter
    assert st["surface_height"] == pytest.approx(expected, abs=surface_tol)
    assert st["surface_height"] >= expected - 0.2
    # all grains inside the box, the walls where they were put, bed at rest when handed out
    assert np.all((s.pos[:, 0] >= 0) & (s.pos[:, 0] < s.width))
    assert np.all(s.pos[g, 1] > 0) and np.all(s.pos[g, 1] < bed.config.height + bed.config.top_gap)
    assert np.all(s.vel == 0) and np.all(s.omega == 0)
    assert s.count(WALL) > 0


@pytest.mark.slow  # settles a bed or runs thousands of steps (seconds)
def test_reduced_bed_statistics(reduced):
    bed, _ = reduced
    check_bed(bed)
    assert bed.state.width == REDUCED["width"]
    # polydispersity r = 0.2: diameters uniform in [0.8, 1.2]
    d = 2 * bed.state.radius[bed.state.kind == GRAIN]
    assert d.min() >= 0.8 and d.max() <= 1.2
    assert d.mean() == pytest.approx(1.0, abs=0.02)


@pytest.mark.slow  # settles a bed or runs thousands of steps (seconds)
def test_bed_cache_hit(reduced, cache):
    bed, t_prepare = reduced
    cfg = bed_config(**REDUCED)
    files = list(cache.glob("bed-*.h5"))
    assert [p.name for p in files] == [f"bed-{cfg.bed_key()}.h5"]
    stamp = files[0].stat().st_mtime_ns
    again = prepare_bed(cfg, cache_dir=cache, threads=1)
    assert files[0].stat().st_mtime_ns == stamp  # read, not rewritten
    for name in ("pos", "vel", "omega", "radius", "mass", "kind"):
        assert np.array_equal(getattr(again.state, name), getattr(bed.state, name)), name
    assert again.state.width == bed.state.width
    assert again.stats == bed.stats
    assert again.key == bed.key == cfg.bed_key()
    assert again.config == bed.config and again.contact == bed.contact


def test_bed_key_depends_on_inputs():
    base = bed_config(**REDUCED)
    assert bed_config(**REDUCED).bed_key() == base.bed_key()
    assert bed_config(seed=1, **REDUCED).bed_key() != base.bed_key()
    assert bed_config(model=1, **REDUCED).bed_key() != base.bed_key()
    # the intruder and the run length do not change the bed
    other = base.model_copy(update={"intruder": base.intruder.model_copy(update={"v0": 0.1})})
    assert other.bed_key() == base.bed_key()


@pytest.mark.slow
@pytest.mark.parametrize("model", [1, 2])
def test_default_bed(model, cache):
    """The paper's system: 6000 grains, L = 100 d, placed in W = 60 d, settling to ~56 d with
    packing 0.85-0.86 (docs/theory.md section 1.7)."""
    bed = prepare_bed(bed_config(model), cache_dir=cache, threads=1)
    check_bed(bed)
    assert bed.config.n == 6000 and bed.state.width == 100.0
    assert 55.0 <= bed.surface_height <= 57.5
    assert 0.84 <= bed.stats["packing_fraction"] <= 0.87
