"""Golden baselines: exact down-sampled, compressed copies of a result (flexrun.io.baseline)."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from flexrun.compare import compare_results
from flexrun.io.baseline import downsample_index, write_baseline
from flexrun.io.hdf5 import read_result


@pytest.fixture(scope="module")
def model1(simulate_case):
    """Model I bang-bang, 1 s (RK4 1 ms)."""
    return simulate_case("model1_bangbang", "solver.t_end=1.0")


def test_downsampled_baseline_matches_its_source_exactly(model1, tmp_path):
    path = write_baseline(model1, tmp_path / "base.h5", step=0.01,
                          extra_attrs={"baseline_case": "test"})
    base = read_result(path)
    src = read_result(model1)
    assert len(base.time) == 101 and base.time[-1] == src.time[-1]
    assert base.attrs["baseline_downsample"] == 10 and base.attrs["baseline_case"] == "test"
    assert base.attrs["baseline_source_samples"] == len(src.time)
    assert base.attrs["run_id"] == src.attrs["run_id"]
    assert base.units == src.units and base.metrics.keys() == src.metrics.keys()
    with h5py.File(path) as f:
        assert f["states/q"].compression == "gzip"
        assert f["states/q"].dims[0][0].name == "/time"
    rc = compare_results(path, model1, rtol=0.0, atol=0.0)
    assert rc.status == "pass", rc.format()
    assert all(r.max_abs == 0.0 for r in rc.rows)


def test_baseline_of_a_baseline_is_the_same_file_content(model1, tmp_path):
    first = write_baseline(read_result(model1), tmp_path / "a.h5", every=5)
    second = write_baseline(first, tmp_path / "b.h5", every=1)
    a, b = read_result(first), read_result(second)
    assert a.data.keys() == b.data.keys() and a.units == b.units
    for k in a.data:
        np.testing.assert_array_equal(a.data[k], b.data[k])


@pytest.mark.parametrize("n, every, step, want, want_every", [
    (10, 3, None, [0, 3, 6, 9], 3),
    (11, 3, None, [0, 3, 6, 9, 10], 3),
    (11, None, 0.2, [0, 2, 4, 6, 8, 10], 2),
    (11, None, 0.31, [0, 3, 6, 9, 10], 3),
    (11, None, 0.01, list(range(11)), 1),
    (11, None, None, list(range(11)), 1),
    (1, None, 0.5, [0], 1),
    (0, 4, None, [], 4),
])
def test_downsample_keeps_every_nth_and_the_last(n, every, step, want, want_every):
    keep, used = downsample_index(np.linspace(0.0, 0.1 * max(n - 1, 0), n), every, step)
    assert keep.tolist() == want and used == want_every
