"""The compiled closed loop against the Python one (the reference implementation).

Every shipped controlled case, and variations that reach every branch of the compiled laws
(sampling, saturation, the open-loop input added, gain schedules, each quasi-steady state,
the rotor PD, a run that blows up), is simulated both ways; every time series must agree
to 1e-10 of its range (the two differ only in the order of summation of a few matrix
products)."""

from pathlib import Path

import numpy as np
import pytest

from flexrun.config import load_config
from flexrun.controllers.composite import CompositeSP
from flexrun.controllers.pd import PD
from flexrun.run.build import build_controller, build_model, build_reference
from flexrun.run.simulate import simulate

REPO = Path(__file__).resolve().parents[2]
SHIPPED = sorted(str(p.relative_to(REPO)) for p in (REPO / "experiments" / "paper").glob(
    "model4_*.toml") if "bangbang" not in p.name) + [
    "experiments/examples/three_link_composite.toml"]

TOL = 1e-10

#: Shipped cases compared over a shorter horizon than they ship with: the three-link chain
#: needs RK4 at 0.1 ms, so its Python loop costs 13 s of CPU over the shipped 4 s. Its plan
#: ends at 2.0 s (t_d 1.5 s + path_extend 0.5 s); 2.5 s runs every phase of the law (the
#: plan, its end, the hold after it), and after that the same steps repeat.
HORIZON = {"experiments/examples/three_link_composite.toml": ["solver.t_end=2.5"]}


def _worst(a, b) -> tuple[float, str]:
    """Largest difference of two runs, relative to each series' range."""
    assert a.data.keys() == b.data.keys()
    worst, where = 0.0, ""
    for key, y in b.data.items():
        x = a.data[key]
        assert x.shape == y.shape, key
        span = np.nanmax(y, axis=0) - np.nanmin(y, axis=0)
        span = np.where(span > 0, span, 1.0)
        d = float(np.nanmax(np.abs(x - y) / span)) if y.size else 0.0
        assert np.array_equal(np.isnan(x), np.isnan(y)), key
        if d > worst:
            worst, where = d, key
    return worst, where


def _both(path, overrides=()):
    cfg = load_config(REPO / path, list(overrides))
    fast, slow = simulate(cfg), simulate(cfg, compiled=False)
    assert fast.info["closed_loop"] == "compiled"
    assert slow.info["closed_loop"] == "python"
    return fast, slow


@pytest.mark.parametrize("path", SHIPPED)
def test_shipped_case_compiled_equals_python(path):
    fast, slow = _both(path, HORIZON.get(path, ()))
    assert fast.ok and slow.ok
    np.testing.assert_array_equal(fast.time, slow.time)
    worst, where = _worst(fast, slow)
    assert worst <= TOL, f"{where}: {worst:.3g} of its range"
    assert fast.info["nfev"] == slow.info["nfev"]
    for k, v in slow.metrics.items():
        np.testing.assert_allclose(fast.metrics[k], v, rtol=1e-8, atol=1e-12, err_msg=k)


VARIANTS = {
    # both torques saturate until 1.84 s, the reference ends at 2 s: 3 s of the shipped 5 s
    # run in and out of saturation and hold after the end (the law at every RK4 stage in
    # Python costs 7 s of CPU over 5 s)
    "composite quintic, continuous, saturated": (
        "experiments/paper/model4_composite.toml",
        ['controller.path="reference"', 'controller.sampling="continuous"',
         "controller.saturation=[3.0, 1.0]", "solver.t_end=3.0"]),
    "composite plan, saturated": (
        "experiments/paper/model4_composite.toml", ["controller.saturation=[4.0, 3.0]"]),
    "composite plan, trajectory schedule, continuous": (
        "experiments/paper/model4_composite.toml",
        ['controller.schedule="trajectory"', "controller.schedule_points=4",
         'controller.sampling="continuous"', "solver.t_end=2.0"]),
    "composite quintic, reference quasi-steady state with rates, trajectory schedule": (
        "experiments/paper/model4_composite.toml",
        ['controller.path="reference"', 'controller.quasi_static="reference"',
         'controller.schedule="trajectory"', "controller.quasi_static_rates=true"]),
    "composite quintic, reference quasi-steady state, velocity terms": (
        "experiments/paper/model4_composite.toml",
        ['controller.path="reference"', 'controller.quasi_static="reference"',
         "controller.quasi_static_rates=false", "controller.velocity_terms=true"]),
    "composite plan, no quasi-steady state, velocity terms": (
        "experiments/paper/model4_composite.toml",
        ['controller.quasi_static="none"', "controller.velocity_terms=true",
         "solver.t_end=3.0"]),
    "composite quintic, commanded without rates": (
        "experiments/paper/model4_composite.toml",
        ['controller.path="reference"', "controller.quasi_static_rates=false",
         "solver.t_end=3.0"]),
    "pd on the rotors, bang-bang input added, saturated, coarse output": (
        "experiments/paper/model4_pd.toml",
        ['controller.on="rotor"', 'input.type="bang-bang"', "input.amplitude=0.5",
         "input.duration=1.0", "controller.saturation=2.0", "solver.output_dt=0.0025"]),
    "computed torque with velocity terms, continuous, step input": (
        "experiments/paper/model4_computed_torque.toml",
        ["controller.velocity_terms=true", 'controller.sampling="continuous"',
         'input.type="step"', "input.amplitude=[0.1, -0.05]", "input.t0=0.75",
         "solver.t_end=2.0"]),
    "lqr tracking without deflection, continuous": (
        "experiments/paper/model4_lqr_tracking.toml",
        ["controller.deflection=false", 'controller.sampling="continuous"',
         "solver.t_end=3.0"]),
}


@pytest.mark.parametrize("name", list(VARIANTS))
def test_variant_compiled_equals_python(name):
    path, overrides = VARIANTS[name]
    fast, slow = _both(path, overrides)
    assert fast.ok and slow.ok
    worst, where = _worst(fast, slow)
    assert worst <= TOL, f"{where}: {worst:.3g} of its range"


def test_a_run_that_blows_up_stops_at_the_same_step():
    fast, slow = _both("experiments/paper/model4_pd.toml",
                       ["solver.dt=0.01", "solver.check_step=false", "solver.t_end=2.0"])
    assert not fast.ok and not slow.ok
    assert fast.info["n_steps"] == slow.info["n_steps"] < 200
    assert fast.error == slow.error and "non-finite" in fast.error
    np.testing.assert_array_equal(fast.time, slow.time)
    assert _worst(fast, slow)[0] <= TOL


def test_every_builtin_tracking_controller_compiles():
    kinds = {}
    for path in SHIPPED:
        cfg = load_config(REPO / path)
        model, ref = build_model(cfg), build_reference(cfg)
        law = build_controller(cfg, model, ref).compiled_law()
        assert law is not None, path
        kinds[Path(path).stem] = law.kind
    assert kinds["model4_pd"] == "pd"
    assert kinds["model4_lqr_tracking"] == "lqr"
    assert kinds["model4_composite"] == kinds["model4_paper_gains"] == "slow"
    assert kinds["model4_computed_torque"] == "slow"


class _ShiftedPD(PD):
    """A third-party PD that changes the law: must not run the built-in compiled law."""

    def feedback(self, t, x):
        return super().feedback(t, x) + 0.01


class _Damped(CompositeSP):
    """Overrides a helper of the composite law."""

    def fast_torque(self, t, x, e_bar=None, e_bar_dot=None):
        return 0.5 * super().fast_torque(t, x, e_bar, e_bar_dot)


def test_a_subclass_that_changes_the_law_runs_through_python(model4, quintic):
    assert PD(model4, quintic).compiled_law() is not None
    assert _ShiftedPD(model4, quintic).compiled_law() is None
    assert CompositeSP(model4, quintic).compiled_law() is not None
    assert _Damped(model4, quintic).compiled_law() is None


def test_adaptive_solvers_call_the_python_law():
    res = simulate(load_config(REPO / "experiments/paper/model4_pd.toml",
                               ['solver.method="RK45"', "solver.t_end=0.2"]))
    assert res.ok and res.info["closed_loop"] == "python"


def test_the_compiled_loop_samples_the_input_as_the_python_loop():
    """One-sided, no tolerance: the right limit at a knot for +1, the left one for -1."""
    from flexrun.models._jit import kernels
    from flexrun.simulation.closed_loop import kernels as loop
    from flexrun.simulation.inputs import bang_bang, step, table

    knots = [0.0, 0.3, 0.5, 0.7, 0.75, 1.0, 1.5, 750 * 0.001, 500 * 0.001]
    ts = np.concatenate([np.linspace(-0.1, 1.6, 1701), knots])
    for s in (bang_bang(2, 0.5, 1.0), step(2, [0.1, -0.05], 0.75),
              table([0.0, 0.3, 0.7, 1.0], [[0, 1], [2, 3], [1, 1], [0, 5]])):
        p = s.packed()
        sig = kernels.compact_input(p, p[0].shape[1])
        for side in (1, -1):
            got = np.array([[loop.signal_value(sig, j, t, side) for j in range(2)]
                            for t in ts])
            np.testing.assert_array_equal(got, s(ts, side=side))
