"""The runner's model cache: one model per distinct model data in a process, shared by
runs (a sweep's pre-check fills it before its local workers fork), with its RK4 step
checks; bounded."""

from __future__ import annotations

import numpy as np
import pytest

import flexrun.run.build as build
import flexrun.run.simulate as runner
from flexrun.config import parse_config

pytestmark = pytest.mark.usefixtures("empty_models")


def iii(**extra):
    return parse_config({"preset": "III", "solver": {"t_end": 0.05}, **extra})


def test_runs_equal_in_model_data_share_one_model_and_others_do_not():
    a = build.build_model(iii())
    b = build.build_model(iii(solver={"t_end": 0.1, "dt": 5e-4},
                               input={"type": "constant", "amplitude": 0.1}))
    c = build.build_model(iii(payload={"mass": 0.3}))
    assert a is b and c is not a
    fresh = type(a).from_data(iii(payload={"mass": 0.3}).resolved())
    for name in ("M0", "K", "D", "beta", "omega"):
        np.testing.assert_array_equal(getattr(c, name), getattr(fresh, name), err_msg=name)
    assert build.model_key(iii()) != build.model_key(iii(payload={"mass": 0.3}))


def test_the_step_check_runs_once_per_model_initial_state_and_step(monkeypatch):
    calls = []
    real = runner.rk4_substeps

    def counting(model, x0, dt, policy):
        calls.append(dt)
        return real(model, x0, dt, policy)

    monkeypatch.setattr(runner, "rk4_substeps", counting)
    first = runner.preflight(iii())
    again = runner.preflight(iii(input={"type": "constant", "amplitude": 0.1}))
    assert calls == [1e-3] and again.substeps == first.substeps
    runner.preflight(iii(solver={"t_end": 0.05, "dt": 5e-4}))
    runner.preflight(iii(initial={"theta": [0.5, 0.0]}))
    assert len(calls) == 3
    res = runner.simulate(iii())   # the run itself takes the stored verdict
    assert res.ok and len(calls) == 3


def test_the_cache_is_bounded(monkeypatch):
    monkeypatch.setattr(build, "_MODELS_MAX", 3)
    models = [build.build_model(iii(payload={"mass": 0.1 * k})) for k in range(5)]
    assert len(build._MODELS) == 3
    assert build.build_model(iii(payload={"mass": 0.4})) is models[4]
    assert build.build_model(iii(payload={"mass": 0.0})) is not models[0]   # evicted


def test_a_sweep_precheck_leaves_every_point_model_built():
    from flexrun.sweeps import build_sweep
    from flexrun.sweeps.precheck import check_points

    sweep = build_sweep({"preset": "III", "solver": {"t_end": 0.05},
                         "sweep": {"params": {"payload.mass": [0.0, 0.1, 0.2]}}}, "s.toml")
    check_points(sweep.points)
    assert {build.model_key(p.config) for p in sweep.points} <= set(build._MODELS)
