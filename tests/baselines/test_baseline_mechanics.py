"""The baseline check cannot pass by accident: run the regression test itself in a subprocess
against a scratch baseline directory (FLEXRUN_BASELINES) and look at what it does."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from baseline_cases import REPO, available_cases, selected_cases

TEST = "tests/baselines/test_regression.py::test_case_against_baseline"


def _pytest(baselines, *args):
    env = dict(os.environ, FLEXRUN_BASELINES=str(baselines), MPLBACKEND="Agg")
    # without hypothesis's plugin (no test here uses it; it imports hypothesis for its
    # summary, 1.7 s of the 6.7 s CPU of each of these sessions)
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           "-p", "no:hypothesispytest", TEST, "--baseline-case",
                           "model1_bangbang", *args],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=600)


def test_missing_baseline_fails_after_writing_it_and_regeneration_reports(tmp_path):
    first = _pytest(tmp_path)
    assert first.returncode == 1, first.stdout
    assert "no baseline for model1_bangbang" in first.stdout
    assert "wrote missing baseline" in first.stdout
    assert (tmp_path / "model1_bangbang.h5").exists()
    regen = _pytest(tmp_path, "--regen-baselines")
    assert regen.returncode == 0, regen.stdout
    assert "kept" in regen.stdout and "unchanged (identical values)" in regen.stdout
    # a baseline whose values differ is rewritten, and the change is named
    import h5py

    with h5py.File(tmp_path / "model1_bangbang.h5", "r+") as f:
        f["states/q"][5, 0, 0] += 1e-3
    changed = _pytest(tmp_path, "--regen-baselines")
    assert changed.returncode == 0, changed.stdout
    assert "regenerated" in changed.stdout and "states/q" in changed.stdout


def test_a_selection_matching_no_case_fails(tmp_path):
    out = _pytest(tmp_path, "--baseline-case", "no_such_case")
    assert out.returncode not in (0, 5)
    assert "matches no baseline case" in out.stdout + out.stderr


class _Config:
    def __init__(self, patterns):
        self.patterns = patterns

    def getoption(self, name):
        assert name == "--baseline-case"
        return self.patterns


def test_selection_by_name_and_pattern():
    cases = list(available_cases())
    assert {"model1_bangbang", "model2_bangbang", "model3_bangbang",
            "model4_bangbang"} <= set(cases)
    assert selected_cases(_Config([])) == cases
    assert selected_cases(_Config(["model[12]_*", "model1_bangbang"])) == [
        "model1_bangbang", "model2_bangbang"]
    with pytest.raises(pytest.UsageError, match="matches no baseline case"):
        selected_cases(_Config(["model9"]))
