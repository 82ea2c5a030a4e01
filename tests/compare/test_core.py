"""flexrun.compare.core: alignment, range-relative errors, norms, verdicts of one run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexrun.compare import compare_results
from flexrun.io.hdf5 import read_result

SPEC_SERIES = ["inputs/torque", "states/theta", "states/theta_dot", "states/alpha",
               "states/alpha_dot", "states/q", "states/q_dot", "outputs/tip_deflection",
               "outputs/joint_deflection", "outputs/end_effector",
               "outputs/energy/kinetic", "outputs/energy/potential",
               "outputs/energy/input_work", "outputs/energy/dissipated"]


def test_identical_files_pass_and_cover_every_dataset_and_metric(model1):
    rc = compare_results(model1, model1, rtol=0.0, atol=0.0)
    assert rc.status == "pass" and rc.exit_code == 0
    names = {r.name for r in rc.rows}
    assert set(SPEC_SERIES) <= names
    assert {"modes/beta", "modes/omega", "modes/phi_tip", "modes/phi_tip_slope"} <= names
    metrics = read_result(model1).metrics
    assert {f"metrics/{k}" for k in metrics} <= names
    assert all(r.max_abs == 0.0 for r in rc.rows)


def test_perturbed_dataset_is_a_regression_located_in_time_and_component(model1, edited,
                                                                         tmp_path):
    res = read_result(model1)
    q = res["states/q"][:, 0, 1]
    bump = 1e-3 * (q.max() - q.min())
    t = res.time

    def perturb(a):
        a = a.copy()
        a[(t >= 0.4) & (t <= 0.5), 0, 1] += bump
        return a

    new = edited(model1, tmp_path / "new.h5", {"states/q": perturb})
    rc = compare_results(model1, new, rtol=1e-4, atol=0.0)
    assert rc.status == "regression" and rc.exit_code == 1
    row = rc.row("states/q")
    assert not row.passed
    assert row.index == (0, 1)
    assert 0.4 <= row.t_worst <= 0.5
    assert row.max_abs == pytest.approx(bump, rel=1e-9)
    assert row.max_rel == pytest.approx(1e-3, rel=1e-9)
    assert [r.name for r in rc.failures] == ["states/q"]
    # the same bump is within a tolerance above it
    assert compare_results(model1, new, rtol=2e-3, atol=0.0).status == "pass"


def test_phase_shift_at_zero_crossing_is_judged_against_the_range(synthetic, tmp_path):
    f, delay = 1.0, 1e-4                      # Hz, s
    t = np.linspace(0.0, 2.0, 2001)
    base = np.sin(2 * np.pi * f * t)
    shifted = np.sin(2 * np.pi * f * (t - delay))
    a = synthetic(tmp_path / "a.h5", t, {"states/theta": base[:, None]})
    b = synthetic(tmp_path / "b.h5", t, {"states/theta": shifted[:, None]})
    # pointwise relative errors explode at the zero crossings ...
    with np.errstate(divide="ignore"):
        assert np.max(np.abs(shifted - base) / np.abs(base)) > 1.0
    # ... while against the range 2 the error is pi f delay
    expected = np.pi * f * delay
    row = compare_results(a, b, rtol=1.1 * expected, atol=0.0).row("states/theta")
    assert row.passed
    assert row.max_rel == pytest.approx(expected, rel=1e-3)
    assert row.scale == pytest.approx(2.0, rel=1e-6)
    # the worst point is a zero crossing (t = k/2 + delay/2)
    assert abs(math.remainder(row.t_worst - delay / 2, 0.5)) <= 1e-3
    assert not compare_results(a, b, rtol=0.9 * expected, atol=0.0).row("states/theta").passed


def test_different_grids_are_interpolated(synthetic, tmp_path):
    rng = np.random.default_rng(3)
    t_fine = np.linspace(0.0, 1.0, 1001)
    t_coarse = np.sort(np.concatenate([[0.0, 1.0], rng.uniform(0.0, 1.0, 300)]))

    def y(t):
        return np.sin(2 * np.pi * t)[:, None]

    fine = synthetic(tmp_path / "fine.h5", t_fine, {"states/theta": y(t_fine)})
    coarse = synthetic(tmp_path / "coarse.h5", t_coarse, {"states/theta": y(t_coarse)})
    # linear interpolation of the fine series: error <= h^2/8 max|y''| = 4.9e-6, range 2
    bound = (1e-3) ** 2 / 8 * (2 * np.pi) ** 2 / 2
    for a, b in ((fine, coarse), (coarse, fine)):
        rc = compare_results(a, b, rtol=1e-5, atol=0.0)
        assert rc.status == "pass", rc.reasons
        row = rc.row("states/theta")
        assert 0 < row.max_rel <= bound * 1.01
        assert any("time grids differ" in n for n in rc.notes)
    # a real perturbation is still found through the interpolation
    def moved(t):
        return y(t) + 1e-3 * (t > 0.5)[:, None]

    moved_file = synthetic(tmp_path / "m.h5", t_coarse, {"states/theta": moved(t_coarse)})
    assert compare_results(fine, moved_file, rtol=1e-4, atol=0.0).status == "regression"


@pytest.mark.parametrize("change, reason", [
    ({"attrs": {"model": "II"}}, "model differs"),
    ({"attrs": {"schema": 2}}, "schema differs"),
    ({"delete": ("states/q_dot",)}, "missing in new: states/q_dot"),
    ({"delete": ("modes/omega",)}, "missing in new: modes/omega"),
    ({"attrs": {"status": "failed"}, "base": True}, "baseline run has status"),
])
def test_incomparable_files_exit_2(model1, edited, tmp_path, change, reason):
    other = edited(model1, tmp_path / "other.h5", attrs=change.get("attrs"),
                   delete=change.get("delete", ()))
    a, b = (other, model1) if change.get("base") else (model1, other)
    rc = compare_results(a, b)
    assert rc.status == "incomparable" and rc.exit_code == 2
    assert any(reason in r for r in rc.reasons), rc.reasons


def test_shape_mismatch_and_short_time_span_are_incomparable(synthetic, tmp_path):
    t = np.linspace(0, 1, 11)
    a = synthetic(tmp_path / "a.h5", t, {"states/q": np.zeros((11, 1, 2))})
    b = synthetic(tmp_path / "b.h5", t, {"states/q": np.zeros((11, 1, 3))})
    rc = compare_results(a, b)
    assert rc.status == "incomparable" and "shape" in rc.reasons[0]
    short = synthetic(tmp_path / "s.h5", t[:6], {"states/q": np.zeros((6, 1, 2))})
    rc = compare_results(a, short)
    assert rc.status == "incomparable" and "covers" in rc.reasons[0]
    # inside a window the short run covers, the files compare
    assert compare_results(a, short, window=(0.0, 0.4)).status == "pass"


def test_failed_new_run_and_nan_are_regressions(model1, edited, tmp_path):
    failed = edited(model1, tmp_path / "f.h5", attrs={"status": "failed",
                                                      "error": "SimulationError: NaN"})
    rc = compare_results(model1, failed)
    assert rc.status == "regression" and "NaN" in rc.reasons[0]

    def nan_at_end(a):
        a = a.copy()
        a[-1] = np.nan
        return a

    nan = edited(model1, tmp_path / "n.h5", {"outputs/tip_deflection": nan_at_end})
    row = compare_results(model1, nan, rtol=1.0).row("outputs/tip_deflection")
    assert not row.passed and math.isinf(row.max_abs)


def test_window_restricts_the_comparison(model1, edited, tmp_path):
    t = read_result(model1).time

    def late_change(a):
        a = a.copy()
        a[t > 0.8] += 1.0
        return a

    new = edited(model1, tmp_path / "w.h5", {"states/theta": late_change})
    assert compare_results(model1, new, window=(0.0, 0.7)).status == "pass"
    rc = compare_results(model1, new, window=(0.5, 1.0))
    assert rc.status == "regression" and rc.row("states/theta").t_worst > 0.8


def test_norms_max_and_rms(synthetic, tmp_path):
    t = np.linspace(0, 1, 1001)
    y = np.sin(2 * np.pi * t)[:, None]
    spike = y.copy()
    spike[500] += 0.02                   # 1 % of the range at one sample
    a = synthetic(tmp_path / "a.h5", t, {"states/theta": y})
    b = synthetic(tmp_path / "b.h5", t, {"states/theta": spike})
    row = compare_results(a, b, rtol=1e-3, atol=0).row("states/theta")
    assert not row.passed
    assert row.max_rel == pytest.approx(0.01)
    assert row.rms_rel == pytest.approx(0.01 / np.sqrt(1001))
    assert compare_results(a, b, rtol=1e-3, atol=0, norm="rms").status == "pass"


def test_metrics_are_compared(model1, edited, tmp_path):
    res = read_result(model1)
    peak = res.metrics["max_tip_deflection"]
    new = edited(model1, tmp_path / "m.h5",
                 attrs={"metrics/max_tip_deflection": np.asarray(peak) * 1.01})
    rc = compare_results(model1, new, rtol=1e-3)
    assert [r.name for r in rc.failures] == ["metrics/max_tip_deflection"]
    # a snapshot metric is judged against its series' range, not its own (tiny) value
    final = np.asarray(res.metrics["final_tip_deflection"])
    w = res["outputs/tip_deflection"]
    shift = 1e-4 * (w.max() - w.min())
    new = edited(model1, tmp_path / "f.h5", attrs={"metrics/final_tip_deflection": final
                                                   + shift})
    assert compare_results(model1, new, rtol=1e-3).row("metrics/final_tip_deflection").passed
