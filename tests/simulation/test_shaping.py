"""``[shaper]``: ZV, ZVD and EI input shapers, multi-mode by convolution."""

import math
from pathlib import Path

import h5py
import numpy as np
import pytest
from config_cases import message_lines

from flexrun.analysis.frequencies import pinned_modes
from flexrun.config import load_config
from flexrun.io.hdf5 import write_result
from flexrun.results.metrics import ENERGY_RESIDUAL_BOUND
from flexrun.run.build import build_model
from flexrun.run.simulate import simulate
from flexrun.simulation.inputs import bang_bang
from flexrun.simulation.shaping import (
    Impulses,
    convolve,
    mode_impulses,
    residual_vibration,
    shape_signal,
)
from tests.config_cases import run

REPO = Path(__file__).resolve().parents[2]
MODEL1 = REPO / "experiments" / "paper" / "model1_bangbang.toml"


def _oscillator_residual(imp: Impulses, omega: float, t_cmd: float) -> float:
    """Residual amplitude of x'' + omega^2 x = omega^2 u(t) after the shaped command, u a
    unit pulse of length t_cmd, in closed form: each step of height a at time s leaves
    a (1 - cos(omega (t - s))); after the last step the motion is sum a_k cos(omega (t -
    s_k)) about the final value 0."""
    steps = [(a, ti) for a, ti in zip(imp.A, imp.t, strict=True)]
    steps += [(-a, ti + t_cmd) for a, ti in zip(imp.A, imp.t, strict=True)]
    c = sum(a * math.cos(omega * s) for a, s in steps)
    s_ = sum(a * math.sin(omega * s) for a, s in steps)
    return math.hypot(c, s_)


@pytest.mark.parametrize("kind", ["ZV", "ZVD", "EI"])
def test_a_shaper_sums_to_one_and_leaves_no_vibration_undamped(kind):
    omega = 7.3
    imp = mode_impulses(kind, omega, 0.0)
    assert abs(imp.A.sum() - 1.0) < 1e-15
    residual = _oscillator_residual(imp, omega, 0.37)
    unshaped = _oscillator_residual(Impulses(np.ones(1), np.zeros(1)), omega, 0.37)
    assert unshaped > 0.1
    if kind == "EI":       # EI leaves its tolerance V = 0.05 at the design frequency
        assert abs(residual_vibration(imp, omega) - 0.05) < 1e-12
    else:
        assert residual <= 1e-14 and residual_vibration(imp, omega) <= 1e-15


def test_damped_zv_and_zvd_leave_no_vibration():
    for kind in ("ZV", "ZVD"):
        imp = mode_impulses(kind, 5.0, 0.1)
        assert residual_vibration(imp, 5.0, 0.1) <= 1e-15


def test_a_two_mode_shaper_cancels_both_modes():
    imp = convolve(mode_impulses("ZV", 4.0), mode_impulses("ZV", 25.0))
    assert len(imp.t) == 4 and abs(imp.A.sum() - 1) < 1e-15
    assert residual_vibration(imp, 4.0) <= 1e-15 and residual_vibration(imp, 25.0) <= 1e-15
    np.testing.assert_allclose(imp.duration, math.pi / 4.0 + math.pi / 25.0)


def test_a_shaped_signal_is_the_convolution():
    sig = bang_bang(1, 2.0, 0.5)
    imp = convolve(mode_impulses("ZV", 9.0), mode_impulses("ZVD", 31.0))
    shaped = shape_signal(sig, imp)
    t = np.linspace(-0.1, 1.5, 3001)
    want = sum(a * sig(t - ti)[:, 0] for a, ti in zip(imp.A, imp.t, strict=True))
    np.testing.assert_allclose(shaped(t)[:, 0], want, atol=1e-15)


def _residual_after_input(res, t_after: float) -> float:
    w = res.data["outputs/tip_deflection"][:, 0]
    return float(np.max(np.abs(w[res.time >= t_after])))


def test_model1_bang_bang_two_mode_zv_cuts_the_residual_vibration_50x(tmp_path):
    plain = simulate(load_config(MODEL1))
    cfg = load_config(MODEL1, ['shaper.type="ZV"', "shaper.modes=[1, 2]"])
    shaped = simulate(cfg)
    imp = shaped.info["shaper"]
    end = 0.5 + imp.duration                     # the shaped input's end
    ratio = _residual_after_input(plain, end) / _residual_after_input(shaped, end)
    assert ratio > 50, ratio
    assert shaped.metrics["energy_residual"] <= ENERGY_RESIDUAL_BOUND
    # the half damped periods of pinned modes 1 and 2, rounded to the 1 ms step
    modes = pinned_modes(build_model(cfg), None)
    exact = sum(math.pi / (w * math.sqrt(1 - z * z))
                for w, z in zip(modes.omega[:2], modes.zeta[:2], strict=True))
    assert abs(imp.duration - exact) <= 0.5e-3 + 1e-12
    np.testing.assert_allclose(imp.t / 1e-3, np.round(imp.t / 1e-3), atol=1e-9)
    assert shaped.metrics["shaper_duration"] == imp.duration
    path = write_result(shaped, tmp_path / "r.h5")
    with h5py.File(path) as f:
        np.testing.assert_array_equal(f.attrs["shaper_times"], imp.t)
        np.testing.assert_array_equal(f.attrs["shaper_amplitudes"], imp.A)


def test_frequency_and_zeta_override_the_modes():
    cfg = load_config(MODEL1, ['shaper.type="ZVD"', "shaper.frequency=[2.0]",
                               "shaper.zeta=[0.0]", "solver.t_end=1.0"])
    imp = simulate(cfg).info["shaper"]
    np.testing.assert_allclose(imp.t, [0.0, 0.25, 0.5])
    np.testing.assert_allclose(imp.A, [0.25, 0.5, 0.25])


def test_a_shaped_reference_is_tracked():
    cfg = load_config(REPO / "experiments" / "paper" / "model4_computed_torque.toml",
                      ['shaper.type="ZV"', "shaper.modes=[1]", "solver.t_end=3.0"])
    res = simulate(cfg)
    imp = res.info["shaper"]
    # the stored reference is the shaped quintic: it ends later, at the same angles
    th = res.data["reference/theta_d"]
    assert res.metrics["residual_window_start"] == pytest.approx(2.0 + imp.duration + 0.5)
    np.testing.assert_allclose(th[-1], [math.pi / 2, math.pi / 6])
    assert res.metrics["final_tracking_error"].max() < 0.01


@pytest.mark.parametrize("setting,field", [
    ("shaper.modes=[7]", "shaper.modes"),
    ('shaper.type="ZVDD"', "shaper.type"),
    ("shaper.frequency=[1.0, 2.0]", "shaper.frequency"),
    ("shaper.zeta=[-0.1]", "shaper.zeta"),
])
def test_bad_shaper_exits_2_naming_the_field(tmp_path, setting, field):
    store = tmp_path / "store"
    res = run("simulate", MODEL1, "--set", 'shaper.type="ZV"', "--set", setting,
              "--store", store)
    assert res.exit_code == 2, res.output
    lines = message_lines(res.output)
    assert len(lines) == 1 and field in lines[0], res.output
    assert not store.exists() or not any(store.rglob("*.h5"))
