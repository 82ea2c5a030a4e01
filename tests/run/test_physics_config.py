"""The v2 physics through the config and a run (docs/model.md, sections 14-16): the
``gravity`` and ``kinematics`` keys, their refusals, the new outputs, the validity
indicators and warning, and the "exact" failure that names the link."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
from config_cases import message_lines, run

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "experiments" / "paper"
PHYSICS = ROOT / "experiments" / "physics"


@pytest.mark.parametrize("override, field, words", [
    ("gravity=[0.0, -9.81, 0.0]", "gravity", "2 values"),
    ('kinematics="exakt"', "kinematics", "did you mean 'exact'?"),
    ('kinematics="nonlinear"', "kinematics", "linear, second or exact"),
])
def test_bad_physics_keys_exit_2_naming_the_field(tmp_path, override, field, words):
    r = run("simulate", PAPER / "model1_bangbang.toml", "--store", tmp_path / "st",
            "--set", override)
    assert r.exit_code == 2, r.output
    assert field in r.output and words in r.output
    assert len(message_lines(r.output)) == 1
    assert not (tmp_path / "st").exists() or not list((tmp_path / "st").glob("*.h5"))


def test_exact_run_writes_tip_axial_and_gravity_energy(tmp_path):
    r = run("simulate", PAPER / "model1_bangbang.toml", "--store", tmp_path, "-q",
            "--set", 'kinematics="exact"', "--set", "gravity=[0.0, -9.81]",
            "--set", "solver.t_end=0.5")
    assert r.exit_code == 0, r.output
    path = Path(r.output.strip().splitlines()[-1])
    with h5py.File(path) as f:
        u = f["outputs/tip_axial"][...]
        ug = f["outputs/energy/gravity"][...]
        assert u.shape == (501, 1) and u.min() < 0.0
        assert ug[0] == 0.0 and np.abs(ug).max() > 0.1
        m = f["metrics"].attrs
        assert m["validity_warning"] == 0          # "exact" never warns
        assert m["max_tip_slope"][0] > 0.0
        assert m["energy_residual"] < 1e-6


def test_linear_beyond_its_range_warns_once(tmp_path):
    r = run("simulate", PAPER / "model1_bangbang.toml", "--store", tmp_path,
            "--set", "solver.t_end=1.0")
    assert r.exit_code == 0, r.output
    lines = [ln for ln in r.output.splitlines() if "kinematics" in ln]
    assert len(lines) == 1 and "link 1" in lines[0] and '"exact"' in lines[0]
    r2 = run("simulate", PAPER / "model1_bangbang.toml", "--store", tmp_path / "b",
             "--set", "solver.t_end=1.0", "--set", "metrics.deflection_limit=0.2")
    assert not [ln for ln in r2.output.splitlines() if "kinematics" in ln], r2.output


def test_exact_slope_beyond_one_fails_naming_the_link(tmp_path):
    r = run("simulate", PAPER / "model1_bangbang.toml", "--store", tmp_path,
            "--set", 'kinematics="exact"', "--set", "input.amplitude=40.0",
            "--set", "solver.t_end=1.0")
    assert r.exit_code == 1, r.output
    assert "link 1" in r.output and "|v'|" in r.output
    assert "nan" not in r.output.lower()


def test_example_configs_validate():
    for path in sorted(PHYSICS.glob("*.toml")):
        r = run("validate", path)
        assert r.exit_code == 0, (path, r.output)
