"""A sweep's whole run table kept in the index (``Store.runs(sweep=...)``): the same
DataFrame (values, dtypes, columns, order, the swept keys, the skipped files) as the one
made from the rows, used only while no result file, the manifest or the store's place
changed."""

from __future__ import annotations

import os
import shutil

import pandas as pd
import pytest

from flexrun.io.index import Index
from flexrun.io.store import Store
from tests.sweep_cases import run_tiny, tiny_sweep

DATA = tiny_sweep("kept", {"payload.mass": "0.0, 0.2, 0.1, 0.3"})


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    root = tmp_path_factory.mktemp("kept") / "st"
    run_tiny(root, DATA, "kept.toml", "kt")
    return root


@pytest.fixture
def store(made, tmp_path):
    root = tmp_path / "st"
    shutil.copytree(made, root)
    return root


def _counting(monkeypatch):
    """Count the reads of run rows from the index (a kept table reads none)."""
    calls = []
    real = Index.get
    monkeypatch.setattr(Index, "get", lambda self, *a, **k: calls.append(1) or real(
        self, *a, **k))
    return calls


def _same(a: pd.DataFrame, b: pd.DataFrame) -> None:
    pd.testing.assert_frame_equal(a, b, check_dtype=True, check_exact=True)
    assert list(a.columns) == list(b.columns) and a.attrs == b.attrs


def test_the_kept_table_is_the_table_made_from_the_rows(store, monkeypatch):
    first = Store(store).runs(sweep="kt")
    calls = _counting(monkeypatch)
    again = Store(store).runs(sweep="kt")
    assert calls == []                       # from the kept table: no row decoded
    _same(first, again)
    assert again.attrs["sweep_keys"] == ["payload.mass"] and len(again) == 4
    assert set(again["status"]) == {"ok"}
    filtered = Store(store).runs(sweep="kt", where="payload.mass > 0.15")
    assert sorted(filtered["payload.mass"]) == [0.2, 0.3]


def test_a_touched_removed_or_damaged_file_makes_the_table_again(store, monkeypatch):
    Store(store).runs(sweep="kt")
    files = sorted(store.glob("*.h5"))
    calls = _counting(monkeypatch)
    os.utime(files[0], ns=(1, 1))            # touched: read again, then kept again
    touched = Store(store).runs(sweep="kt")
    assert calls and set(touched["status"]) == {"ok"}
    calls.clear()
    _same(touched, Store(store).runs(sweep="kt"))
    assert calls == []
    files[1].unlink()                        # its point is pending now
    gone = Store(store).runs(sweep="kt")
    assert calls and sorted(gone["status"]) == ["ok", "ok", "ok", "pending"]
    files[2].write_bytes(b"not HDF5")        # a damaged file: skipped, said, both times
    st = Store(store)
    damaged = st.runs(sweep="kt")
    assert [p.path.name for p in st.problems] == [files[2].name]
    calls.clear()
    st = Store(store)
    _same(damaged, st.runs(sweep="kt"))
    assert calls == [] and [p.path.name for p in st.problems] == [files[2].name]


def test_a_rewritten_manifest_or_a_moved_store_makes_the_table_again(store, tmp_path,
                                                                   monkeypatch):
    Store(store).runs(sweep="kt")
    manifest = store / "sweeps" / "kt.json"
    calls = _counting(monkeypatch)
    manifest.write_text(manifest.read_text())     # another inode, the same text
    Store(store).runs(sweep="kt")
    assert calls
    moved = tmp_path / "moved"
    store.rename(moved)
    calls.clear()
    df = Store(moved).runs(sweep="kt")
    assert calls and all(str(f).startswith(str(moved.resolve())) for f in df["file"])


def test_a_table_is_not_kept_while_its_sweep_runs(store, monkeypatch):
    monkeypatch.setattr(Store, "sweep_running", lambda self, sid: True)
    Store(store).runs(sweep="kt")
    calls = _counting(monkeypatch)
    Store(store).runs(sweep="kt")
    assert calls                              # nothing was kept while it ran


def test_a_constant_column_has_one_type_and_one_text():
    from flexrun.io.store import constant_column

    nan = float("nan")
    assert constant_column([0.5, 0.5, 0.5]) and constant_column(["a"] * 3)
    assert constant_column([nan, float("nan")]) and constant_column([None, None])
    assert constant_column([0.0, 0.0]) and not constant_column([0.0, -0.0])
    assert not constant_column([1, 1.0]) and not constant_column([True, 1])
    assert not constant_column([0.5, nan]) and not constant_column([])
    assert not constant_column([[1], [1]]) and not constant_column([1, 2])


def test_a_rewritten_manifest_of_the_same_points_keeps_the_table(store, monkeypatch):
    """A re-run writes the manifest again with the same points (and their kept columns):
    the table of a sweep whose every point has its file still counts."""
    st = Store(store)
    first = st.runs(sweep="kt")
    m = st.load_manifest("kt")
    st.save_manifest(m)                       # a new manifest file, the same points
    calls = _counting(monkeypatch)
    _same(first, Store(store).runs(sweep="kt"))
    assert calls == []


def test_a_large_sweep_keeps_its_table_at_its_end(store, monkeypatch):
    from flexrun.io import store as store_module

    manifest = store / "sweeps" / "kt.json"
    manifest.write_text(manifest.read_text())     # the kept table no longer counts
    Store(store).keep_sweep_table("kt", 3)        # a small sweep: nothing made
    calls = _counting(monkeypatch)
    Store(store).runs(sweep="kt")
    assert calls
    manifest.write_text(manifest.read_text())
    monkeypatch.setattr(store_module, "KEEP_TABLE_POINTS", 3)
    Store(store).keep_sweep_table("kt", 3)
    calls.clear()
    Store(store).runs(sweep="kt")
    assert calls == []
