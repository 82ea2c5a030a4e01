"""Run ids of written-out defaults: the fields of the physics beyond the paper written with the
value that means the paper's model hash as if they were left out; any other value changes
the id."""

import pytest

from flexrun.config import config_hash, load_config, run_id

PAPER = "experiments/paper/model1_bangbang.toml"


@pytest.mark.parametrize("overrides", [
    ["gravity=[0, 0]"],
    ["gravity=[0.0, -0.0]"],
    ['kinematics="linear"'],
    ["metrics.deflection_limit=0.05", "metrics.rate_limit=0.5"],
    ["gravity=[0, 0]", 'kinematics="linear"'],
])
def test_written_out_defaults_are_the_same_run(overrides):
    plain, written = load_config(PAPER), load_config(PAPER, overrides)
    assert written.resolved() != plain.resolved()  # the field is stored as written
    assert config_hash(written) == config_hash(plain)
    assert run_id(written) == run_id(plain)


@pytest.mark.parametrize("overrides", [
    ["gravity=[0, -9.81]"],
    ["gravity=[1e-9, 0]"],
    ['kinematics="second"'],
    ['kinematics="exact"'],
    ["metrics.deflection_limit=0.06"],
    ["metrics.rate_limit=0.4"],
])
def test_other_values_are_other_runs(overrides):
    assert run_id(load_config(PAPER, overrides)) != run_id(load_config(PAPER))


def test_a_metrics_table_with_more_than_the_limits_keeps_its_id():
    band = load_config(PAPER, ["metrics.settle_band=0.002"])
    both = load_config(PAPER, ["metrics.settle_band=0.002", "metrics.rate_limit=0.5"])
    assert run_id(both) == run_id(band) != run_id(load_config(PAPER))
