"""A pre-check's controller is the one its run takes (:func:`flexrun.run.build.
build_controller` with ``spare``): built once for a checked run, never shared by two runs,
and the run's result the same bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

import flexrun.run.build as build
import flexrun.run.simulate as runner
from flexrun.config import load_config, parse_config

CASE = "experiments/paper/model4_pd.toml"


pytestmark = pytest.mark.usefixtures("empty_models")


def pd(**extra):
    return load_config(CASE, [f"{k}={v}" for k, v in {"solver.t_end": 0.05, **extra}.items()])


@pytest.fixture
def builds(monkeypatch):
    calls = []
    real = build._build_controller

    def counting(config, model, reference):
        controller = real(config, model, reference)
        calls.append(controller)
        return controller

    monkeypatch.setattr(build, "_build_controller", counting)
    return calls


def test_the_run_of_a_checked_config_takes_its_controller_once(builds):
    checked = runner.preflight(pd())
    assert len(builds) == 1 and not checked.controller.is_open_loop
    first = runner.simulate(pd())
    assert len(builds) == 1          # the pre-check's
    second = runner.simulate(pd())
    assert len(builds) == 2          # a second run builds its own
    for key in first.data:
        np.testing.assert_array_equal(first.data[key], second.data[key], err_msg=key)
    assert first.metrics.keys() == second.metrics.keys()


def test_the_solver_does_not_matter_but_the_controller_data_does(builds):
    runner.preflight(pd())
    runner.simulate(pd(**{"solver.t_end": 0.02}))
    assert len(builds) == 1
    runner.preflight(pd())
    runner.simulate(pd(**{"controller.Kp": "[50.0, 50.0]"}))   # another law: its own controller
    assert len(builds) == 3


def test_open_loop_controllers_are_not_kept(builds):
    cfg = parse_config({"preset": "III", "solver": {"t_end": 0.05}})
    runner.preflight(cfg)
    runner.simulate(cfg)
    assert len(builds) == 2
    assert "controllers" not in build.model_memo(build.build_model(cfg))


def test_the_spares_are_bounded(builds, monkeypatch):
    monkeypatch.setattr(build, "SPARES_MAX", 3)
    for k in range(5):
        runner.preflight(pd(**{"controller.Kp": f"[{40.0 + k}, 10.0]"}))
    spares = build.model_memo(build.build_model(pd()))["controllers"]
    assert len(spares) == 3
    runner.simulate(pd(**{"controller.Kp": "[40.0, 10.0]"}))   # evicted: built again
    assert len(builds) == 6
