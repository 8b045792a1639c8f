"""The public API: every name in granimpact.__all__ resolves, errors share one base class, and
the result objects share `.summary` (a dict), `.to_frame()` (a DataFrame) and `.plot()`."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from conftest import hex_points

import granimpact as gi


def test_all_names_resolve_and_unknown_names_fail():
    for name in gi.__all__:
        assert getattr(gi, name) is not None, name
    with pytest.raises(AttributeError, match="no_such_name"):
        gi.no_such_name  # noqa: B018


def test_one_base_error_class():
    assert issubclass(gi.InputError, gi.GranimpactError)
    assert issubclass(gi.SimulationBlowup, gi.GranimpactError)
    assert issubclass(gi.InputError, ValueError)  # callers catching ValueError still work
    assert (gi.GRAIN, gi.WALL, gi.INTRUDER) == (0, 1, 2)  # the run-file convention


def _shares_the_result_interface(obj):
    assert isinstance(obj.summary, dict) and obj.summary
    frame = obj.to_frame()
    assert isinstance(frame, pd.DataFrame) and len(frame) > 0
    fig = obj.plot()
    assert fig.axes


def test_force_fluctuations_result():
    rng = np.random.default_rng(0)
    t = 0.05 * np.arange(4000)
    F = 1.0 + 0.01 * t + np.convolve(rng.standard_normal(t.size), np.ones(10) / 10, "same")
    _shares_the_result_interface(gi.ForceFluctuations().compute(t, F))


def test_space_time_participation_front_and_decay_results():
    from granimpact.analysis.spacetime import Frame

    L, R, v_f = 60.0, 5.0, 4.0
    pos = hex_points(seed=2, width=L, height=30.0)
    centre = np.array([30.0, R + 0.5])
    r = np.hypot(pos[:, 0] - centre[0], pos[:, 1] - centre[1]) - R
    frames = [Frame(t, pos, 0.05 + np.exp(-r / 8.0) * np.exp(-0.5 * ((t - r / v_f) / 0.5) ** 2),
                    centre, R, L) for t in np.arange(-2.0, 8.0, 0.25)]
    st = gi.SpaceTime(r_max=20.0).compute(frames)
    _shares_the_result_interface(st)
    front = st.front()
    assert front.v_f == pytest.approx(v_f, rel=0.1)  # a synthetic pulse at v_f
    _shares_the_result_interface(front)
    _shares_the_result_interface(st.decay(None, (2.0, 15.0)))
    _shares_the_result_interface(gi.Participation().compute(frames, front))


def test_poncelet_fit_result():
    from granimpact.analysis.poncelet_fit import from_arrays

    m, g, f0, b = 0.2, 9.81, 3.0, 0.3
    law = gi.PonceletLaw.linear(m, f0=f0, b=b, g=g)
    trajs = []
    for v0 in (1.0, 2.0, 3.0, 4.0):
        p = law.trajectory(v0, n=400)
        trajs.append(from_arrays(p.t, p.z, p.v, mass=m, g=g, label=f"v0={v0}"))
    fit = gi.fit_all(trajs)
    assert isinstance(fit.summary, dict)
    assert len(fit.to_frame()) >= 2 and len(fit.to_frame("trajectories")) == 4
    assert fit.plot().axes
    assert math.isfinite(fit.global_.b)


def test_every_study_is_in_the_one_registry():
    from granimpact.studies.registry import STUDIES, get_study

    for name in ("speeds", "restitution", "friction", "propagation"):
        assert get_study(name).name == name
    assert set(STUDIES) >= {"speeds", "restitution", "friction", "propagation"}
    with pytest.raises(gi.InputError, match="unknown study"):
        gi.reproduce("no-such-study")


def test_an_option_a_study_cannot_use_is_refused(tmp_path):
    # the propagation study repeats over bed seeds or drop positions only
    with pytest.raises(gi.InputError, match="vary"):
        gi.reproduce("propagation", tmp_path, vary="diagonal")
    with pytest.raises(gi.InputError, match="vary"):
        gi.reproduce("speeds", tmp_path, vary="diagonal")
    assert not any(tmp_path.iterdir())  # refused before anything ran or was written
