"""Shared fixtures: a tiny settled bed (cached once per session) and lattice builders."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

#: A 300-grain bed (settling shortened: KE threshold 1e-6 and 20 tau_c of relaxation, ~2 s)
#: and a D = 4 intruder at the default v0 = 0.7, followed for 30 tau_c after first contact.
TINY = dict(bed=dict(n=300, width=20.0, height=20.0, settle_ke=1e-6, relax_time=20.0),
            intruder=dict(diameter=4.0),
            run=dict(t_max=30.0, threads=1, snapshot_every=10.0))


def config_from(base: dict, **sections):
    """The impact config ``base`` (a dict of sections) with some sections updated."""
    from granimpact.config import ImpactConfig

    data = json.loads(json.dumps(base))
    for sec, upd in sections.items():
        data.setdefault(sec, {}).update(upd)
    return ImpactConfig.model_validate(data)


def tiny_config(**sections):
    """The tiny impact config with some sections updated, e.g. ``run={"t_max": 5.0}``."""
    return config_from(TINY, **sections)


@pytest.fixture(scope="session")
def tiny_cache(tmp_path_factory):
    """A bed cache folder holding the settled tiny bed."""
    from granimpact.dem.bed import prepare_bed

    path = tmp_path_factory.mktemp("tiny-beds")
    prepare_bed(tiny_config(), cache_dir=path, threads=1)
    return path


@pytest.fixture(scope="session")
def tiny_bed(tiny_cache):
    from granimpact.dem.bed import prepare_bed

    return prepare_bed(tiny_config(), cache_dir=tiny_cache, threads=1)


def hex_points(seed: int = 1, width: float = 60.0, height: float = 40.0,
               jitter: float = 0.15) -> np.ndarray:
    """Centres of a hexagonal lattice of unit spacing below y = 0 (``width`` columns,
    ``height`` deep), each moved by Gaussian noise of rms ``jitter``."""
    rng = np.random.default_rng(seed)
    rows, cols = int(height / (math.sqrt(3) / 2)), int(width)
    j, i = np.meshgrid(np.arange(cols), np.arange(rows))
    pts = np.column_stack([(j + 0.5 * (i % 2)).ravel(), (-i * math.sqrt(3) / 2).ravel()])
    return pts + rng.normal(0.0, jitter, pts.shape)


@pytest.fixture
def hex_lattice():
    """The `hex_points` builder."""
    return hex_points


def pytest_collection_modifyitems(config, items):
    """Everything under tests/integration runs end to end (files, CLI subprocesses, Dask):
    marked `integration` and `slow`, so ``-m "not slow"`` is the fast path."""
    for item in items:
        if "integration" in item.path.parts:
            item.add_marker(pytest.mark.integration)
            item.add_marker(pytest.mark.slow)
