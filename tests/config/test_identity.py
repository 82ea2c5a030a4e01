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


def test_a_file_stored_under_the_legacy_id_stays_whole(tmp_path):
    """A result written before the change carries the run id of the hash with the default
    written out: it still passes the whole-file check under that id (the store computes the
    config anew under its new id); any other id still fails."""
    import h5py

    from flexrun.config import legacy_run_id
    from flexrun.io.validity import inspect_result
    from flexrun.run.simulate import run_to_store

    cfg = load_config(PAPER, ['kinematics="linear"', "solver.t_end=0.05"])
    old, new = legacy_run_id(cfg), run_id(cfg)
    assert old != new and legacy_run_id(load_config(PAPER)) == run_id(load_config(PAPER))
    _, path = run_to_store(cfg, tmp_path)
    assert inspect_result(path, new).ok
    with h5py.File(path, "r+") as f:
        f.attrs["run_id"] = old
    assert inspect_result(path, old).ok
    with h5py.File(path, "r+") as f:
        f.attrs["run_id"] = "0123456789abcdef"
    assert "hashes to run id" in inspect_result(path, "0123456789abcdef").reason
