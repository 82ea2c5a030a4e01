"""Two sweeps of one store that share their points: each run is the same file in both
sets, a pass without reading it, while the store's index knows the file unchanged; a
file changed since is compared the whole way."""

from __future__ import annotations

import os

import pytest

import flexrun.compare.matching as matching
from flexrun.compare.matching import SAME_FILE, compare_paths
from tests.sweep_cases import run_tiny, tiny_sweep

DATA = tiny_sweep("same", {"payload.mass": "0.0, 0.2, 0.1"})


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("same") / "st"
    for sid in ("one", "two"):            # the second finds every point in the store
        run_tiny(root, DATA, "same.toml", sid)
    return root


def test_runs_that_are_one_file_pass_unread(store, monkeypatch):
    def never(*a, **k):
        raise AssertionError("a file was read")
    monkeypatch.setattr(matching, "compare_results", never)
    c = compare_paths(store / "sweeps/one.json", store / "sweeps/two.json")
    assert c.status == "pass" and len(c.runs) == 3
    assert all(r.notes == [SAME_FILE] and r.matched_by == "run_id" and r.rows == []
               for r in c.runs)
    assert "3/3 runs pass" in c.format()


def test_a_file_changed_since_its_index_entry_is_compared_whole(store):
    victim = sorted(store.glob("*.h5"))[1]
    st = victim.stat()
    os.utime(victim, ns=(st.st_atime_ns, st.st_mtime_ns + 1000))   # not what was indexed
    c = compare_paths(store / "sweeps/one.json", store / "sweeps/two.json")
    assert c.status == "pass"
    read = [r for r in c.runs if r.baseline.name == victim.name]
    assert len(read) == 1 and read[0].rows and SAME_FILE not in read[0].notes
    assert sum(SAME_FILE in r.notes for r in c.runs) == 2
