"""``flexrun validate`` makes every check ``simulate`` makes before it integrates: the same
messages and exit codes, and the sub-steps the run will take."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner
from config_cases import message_lines

from flexrun.cli import main

PAPER = Path(__file__).resolve().parents[2] / "experiments" / "paper"


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.mark.parametrize("case, overrides, field", [
    # an RK4 step past the stability limit with check_step = "refuse"
    ("model4_bangbang", ["payload.mass=0.3", 'solver.check_step="refuse"'], "solver.dt"),
    # a misspelt controller option
    ("model4_computed_torque", ["controller.Kvz=2"], "controller.Kvz"),
    # composite-sp without a [reference] table
    ("model4_bangbang", ['controller.name="composite-sp"'], "reference"),
])
def test_validate_refuses_what_simulate_refuses(tmp_path, case, overrides, field):
    args = [f"--set={o}" for o in overrides]
    v = run("validate", PAPER / f"{case}.toml", *args)
    s = run("simulate", PAPER / f"{case}.toml", "--store", tmp_path / "st", *args)
    assert v.exit_code == 2 and s.exit_code == 2, v.output + s.output
    assert f": {field}:" in v.output
    assert v.output == s.output            # the same message, word for word
    assert not (tmp_path / "st").exists() or not list((tmp_path / "st").glob("*.h5"))


def test_validate_reports_the_substeps():
    r = run("validate", PAPER / "model4_bangbang.toml", "--set", "payload.mass=0.3")
    assert r.exit_code == 0, r.output
    assert "ok" in r.output and "2 sub-steps of 0.0005 s" in r.output


@pytest.mark.parametrize("override, suggestion", [
    ("payload.intertia=0.1", "did you mean 'inertia'?"),
    ("solvr.dt=0.001", "did you mean 'solver'?"),
    ('controller.name="composit-sp"', "did you mean 'composite-sp'?"),
    ('preset="IIII"', "did you mean 'III'"),
    ('solver.method="radau"', "did you mean 'Radau'?"),
    ('basis="clamped-fre"', "did you mean 'clamped-free'"),
    ('input.type="bangbang"', "did you mean 'bang-bang'?"),
])
def test_unknown_names_get_a_suggestion(override, suggestion):
    r = run("validate", PAPER / "model4_bangbang.toml", "--set", override)
    assert r.exit_code == 2 and suggestion in r.output, r.output
    assert len(message_lines(r.output)) == 1


def test_misspelt_controller_option_gets_a_suggestion():
    r = run("validate", PAPER / "model4_computed_torque.toml", "--set", "controller.Kp=1")
    assert r.exit_code == 2 and "did you mean 'Kps'?" in r.output
