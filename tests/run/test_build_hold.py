"""Held models (:func:`flexrun.run.build.hold_model`): a sweep's pre-check on a worker keeps
the model of every point it checked, beyond the cache's bound, until the point's run there
releases it; bounded by bytes, and by one holder at a time."""

from __future__ import annotations

import pytest

import flexrun.run.build as build
import flexrun.run.simulate as runner
from flexrun.config import parse_config

pytestmark = pytest.mark.usefixtures("empty_models")


def iii(mass: float):
    return parse_config({"preset": "III", "solver": {"t_end": 0.02},
                         "payload": {"mass": mass}})


@pytest.fixture
def builds(monkeypatch):
    """The models built from their data (not taken from a cache)."""
    made = []
    cls = type(build.build_model(iii(0.9)))
    real = cls.from_data.__func__

    def counting(c, data):
        made.append(data["payload"]["mass"])
        return real(c, data)

    monkeypatch.setattr(cls, "from_data", classmethod(counting))
    build._MODELS.clear()
    build._MEMOS.clear()
    return made


def test_held_models_outlive_the_cache_bound_until_their_runs_release_them(builds, monkeypatch):
    monkeypatch.setattr(build, "_MODELS_MAX", 3)
    configs = [iii(0.05 * k) for k in range(8)]
    for c in configs:                       # a worker's pre-check of 8 points
        runner.preflight(c)
        assert build.hold_model(c, "sweep-1")
    assert len(builds) == 8 and len(build._HELD) == 8
    for c in configs:                       # their runs, on that worker
        assert runner.simulate(c).ok
        build.release_model(c)
    assert len(builds) == 8                 # nothing built again
    assert not build._HELD and len(build._MODELS) == 3   # back in the bounded cache
    assert build._held["bytes"] == 0


def test_a_held_model_keeps_its_step_check(monkeypatch, builds):
    monkeypatch.setattr(build, "_MODELS_MAX", 1)
    checks = []
    real = runner.rk4_substeps
    monkeypatch.setattr(runner, "rk4_substeps", lambda *a: checks.append(1) or real(*a))
    a, b = iii(0.1), iii(0.2)
    for c in (a, b):
        runner.preflight(c)
        build.hold_model(c, "s")
    runner.simulate(a)
    runner.simulate(b)
    assert len(checks) == 2 and len(builds) == 2


def test_two_points_of_one_model_release_it_twice(builds):
    a, twin = iii(0.3), iii(0.3).model_copy(update={"name": "twin"})
    for c in (a, twin):
        runner.preflight(c)
        build.hold_model(c, "s")
    build.release_model(a)
    assert build.model_key(a) in build._HELD
    build.release_model(twin)
    assert not build._HELD
    build.release_model(a)                  # not held any more: nothing happens
    assert build.model_key(a) in build._MODELS


def test_a_new_holder_releases_the_holds_of_the_last(builds):
    old, new = iii(0.1), iii(0.2)
    for c, holder in ((old, "sweep-1"), (new, "sweep-2")):
        runner.preflight(c)
        assert build.hold_model(c, holder)
    assert set(build._HELD) == {build.model_key(new)}


def test_the_held_models_are_bounded_by_their_bytes(builds, monkeypatch):
    runner.preflight(iii(0.1))
    size = build._footprint(build.build_model(iii(0.1)))
    assert size > 8192                      # its arrays counted
    monkeypatch.setattr(build, "HELD_BYTES", 2 * size)
    held = []
    for k in range(4):
        c = iii(0.1 * k)
        runner.preflight(c)
        held.append(build.hold_model(c, "s"))
    assert held == [True, True, False, False]
    assert build._held["bytes"] == 2 * size


def test_a_model_not_built_here_is_not_held(builds):
    assert not build.hold_model(iii(0.4), "s")
    assert not build._HELD and not builds
