"""The validity warning of a linear run (docs/model.md, section 16): one line that names
every limit exceeded and the remedy that fits (flexrun/run/simulate.py ``_validity``)."""

from pathlib import Path

import pytest
from config_cases import run

MODEL1 = Path(__file__).resolve().parents[2] / "experiments" / "paper" / "model1_bangbang.toml"


@pytest.mark.parametrize("settings, words, absent", [
    # Model I bang-bang reaches max |w|/l = 0.078 in 1 s (the deflection limit 0.05)
    ([], ["max |w|/l = 0.0", 'use kinematics = "exact"'], ["rate reaches"]),
    (["metrics.deflection_limit=0.5", "metrics.rate_limit=1e-6"],
     ["rate reaches", '"second" or "exact"'], ["max |w|/l"]),
    (["metrics.rate_limit=1e-6"], ["max |w|/l = 0.0", "rate reaches",
                                   '"second" for the stiffening alone'], []),
])
def test_the_warning_names_each_limit_exceeded(tmp_path, settings, words, absent):
    args = [a for s in ["solver.t_end=1.0", *settings] for a in ("--set", s)]
    res = run("simulate", MODEL1, "--store", tmp_path, *args)
    assert res.exit_code == 0, res.output
    lines = [ln for ln in res.output.splitlines() if "kinematics" in ln]
    assert len(lines) == 1 and lines[0].startswith("warning: link 1: "), res.output
    assert all(w in lines[0] for w in words) and not any(w in lines[0] for w in absent)
