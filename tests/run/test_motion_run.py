"""Runs with ``[motion]`` from config to result file (docs/model.md, section 17): the
Kane-Ryan-Banerjee spin-up of experiments/physics under each kinematics, the driving torque
stored as the joint's torque, the result file checked, batches and sweeps."""

from pathlib import Path

import numpy as np
import pytest
from config_cases import run
from kinematics_cases import spin_up_profile, spin_up_tip

from flexrun.config import load_config
from flexrun.io.hdf5 import read_result
from flexrun.io.validity import inspect_result
from flexrun.run.batch import simulate_batch
from flexrun.run.simulate import run_to_store, simulate

ROOT = Path(__file__).resolve().parents[2]
PHYSICS = ROOT / "experiments" / "physics"


def _spin_up(omega: int, kinematics: str):
    cfg = load_config(PHYSICS / f"spin_up_{omega}.toml", [f"kinematics='{kinematics}'"])
    return simulate(cfg)


@pytest.mark.parametrize("omega, lowest", [(4, -0.400), (10, -0.858)])
def test_spin_up_bounded_where_linear_diverges(omega, lowest):
    lin = _spin_up(omega, "linear")
    assert lin.status == "ok"
    assert np.abs(lin.data["outputs/tip_deflection"]).max() > 10.0     # diverged
    assert lin.metrics["validity_warning"] == 1
    for kin in ("second", "exact"):
        r = _spin_up(omega, kin)
        assert r.status == "ok", r.error
        w = r.data["outputs/tip_deflection"][:, 0]
        assert w.min() == pytest.approx(lowest, abs=0.005)
        for at in (15.0, 20.0):         # a few millimetres once the rate is constant
            assert abs(w[np.argmin(abs(r.time - at))]) < 0.01
        assert r.metrics["energy_residual"] < 1e-6
        # the same motion as the test helpers' path kernel (both RK4 at 2 ms)
        t, w_path = spin_up_tip(kin, float(omega))
        np.testing.assert_allclose(w, np.interp(r.time, t, w_path), rtol=0, atol=1e-12)


def test_the_hub_follows_the_profile_and_its_torque_is_stored(tmp_path):
    cfg = load_config(PHYSICS / "spin_up_4.toml", ["solver.t_end=16.0"])
    result, path = run_to_store(cfg, tmp_path)
    assert result.status == "ok"
    th, thd, thdd = spin_up_profile(4.0, 15.0, result.time)
    np.testing.assert_array_equal(result.data["states/theta"][:, 0], th)
    np.testing.assert_array_equal(result.data["states/theta_dot"][:, 0], thd)
    tau = result.data["inputs/torque"][:, 0]
    # mostly the rigid beam's inertia rho l^3 / 3 times the acceleration
    J = 1.2 * 10.0**3 / 3
    assert np.abs(tau - J * thdd).max() < 0.05 * np.abs(J * thdd).max()
    assert np.abs(tau[result.time > 15.5]).max() < 0.05 * np.abs(tau).max()
    stored = read_result(path)
    np.testing.assert_array_equal(stored.data["inputs/torque"][:, 0], tau)
    assert inspect_result(path, result.run_id).state == "ok"


def test_batch_runs_each_motion_as_simulate_does():
    cfgs = [load_config(PHYSICS / "spin_up_10.toml", ["solver.t_end=2.0", f"motion.Omega={om}"])
            for om in (4.0, 10.0)]
    batch = simulate_batch(cfgs)
    for cfg, got in zip(cfgs, batch, strict=True):
        want = simulate(cfg)
        for key in ("inputs/torque", "outputs/tip_deflection", "states/theta"):
            np.testing.assert_array_equal(got.data[key], want.data[key])


def test_sweep_over_omega(tmp_path):
    res = run("sweep", PHYSICS / "spin_up_sweep.toml", "--store", tmp_path, "-j", "1",
              "--param", "kinematics=second", "--param", "motion.Omega=4.0,10.0",
              "--set", "solver.t_end=1.0")
    assert res.exit_code == 0, res.output
    assert "2 ok, 0 failed" in res.output


def test_exact_fails_naming_the_link_when_the_slope_reaches_one():
    """Spun up to 10 rad/s in 1 s, the beam bends past 90 degrees: the run fails with the
    link named, no NaN stored."""
    cfg = load_config(PHYSICS / "spin_up_10.toml", ["kinematics='exact'", "motion.T=1.0",
                                                   "solver.t_end=3.0"])
    r = simulate(cfg)
    assert r.status == "failed" and r.error.startswith("link 1: the slope")
    assert np.all(np.isfinite(r.data["inputs/torque"]))
    assert np.all(np.isfinite(r.data["outputs/tip_deflection"]))


def test_an_adaptive_run_failing_at_its_first_step_is_a_failed_result(tmp_path):
    """A table the solver cannot follow (0.1 rad in 1e-10 s) fails the run with the solver's
    message; no traceback (scipy returns an empty solution then)."""
    cfg = tmp_path / "m.toml"
    cfg.write_text('preset = "I"\n[motion]\njoint = 1\ntype = "table"\nt = [0.0, 1e-10]\n'
                   'theta = [0.0, 0.1]\n[solver]\nmethod = "RK45"\nt_end = 0.1\n')
    r = simulate(load_config(cfg))
    assert r.status == "failed" and "RK45 failed" in r.error
    res = run("simulate", cfg, "--store", tmp_path / "s")
    assert res.exit_code == 1 and "Traceback" not in res.output
    assert "run failed: RK45 failed" in res.output.strip().splitlines()[-1]
