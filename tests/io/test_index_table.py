"""The run table of a 10,000-run store from the index: its JSON decoded in one call (a
damaged entry is left out and its file read again), a sweep's point columns kept by the
manifest file's identity (a changed manifest is read again), and the same table whichever
way it is made."""

from __future__ import annotations

import os
import sqlite3

import pandas as pd
import pytest

from flexrun.io.index import INDEX_NAME, _decode_column
from flexrun.io.store import Store
from tests.sweep_cases import run_tiny, tiny_sweep

DATA = tiny_sweep("table", {"payload.mass": "0.0, 0.2, 0.1", "links.0.EI": "1.0, 1.5"})


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("table") / "st"
    run_tiny(root, DATA, "table.toml", "tab")
    return root


def test_a_column_is_decoded_in_one_call_and_a_damaged_text_only_loses_its_entry():
    assert _decode_column(['{"a": 1}', None, "[1, 2]", "NaN"])[:3] == [{"a": 1}, None, [1, 2]]
    out = _decode_column(['{"a": 1}', '{"b": ', "3"])         # the middle one is cut
    assert out[0] == {"a": 1} and out[2] == 3 and out[1] is not None and out[1] != {}
    assert _decode_column(['1, 2', "3"])[1] == 3                # a comma inside one text
    assert _decode_column([None, None]) == [None, None]


def _without_kept_columns(root) -> None:
    with sqlite3.connect(root / INDEX_NAME) as db:
        db.execute("DELETE FROM sweeps")
        db.execute("DELETE FROM tables")     # the whole table kept (test_store_sweep_table)


def test_the_sweep_table_is_the_same_from_the_kept_columns_and_from_the_manifest(store):
    kept = Store(store).runs(sweep="tab")
    assert Store(store).index.sweep_points("tab", _stamp(store / "sweeps/tab.json"))
    _without_kept_columns(store)
    read = Store(store).runs(sweep="tab")             # the manifest parsed, columns kept again
    pd.testing.assert_frame_equal(kept, read)
    assert list(kept.columns[:3]) == ["point", "run_id", "status"]   # as before the index
    assert {"payload.mass", "links.0.EI", "max_tip_deflection.0"} <= set(kept.columns)
    assert kept.attrs["sweep_keys"] == ["payload.mass", "links.0.EI"]
    assert len(kept) == 6 and set(kept["status"]) == {"ok"}


def _stamp(path):
    st = os.stat(path)
    return (st.st_size, st.st_mtime_ns, st.st_ino)


def test_kept_columns_count_only_for_the_manifest_file_they_were_made_for(store):
    _without_kept_columns(store)
    st = Store(store)
    path = store / "sweeps/tab.json"
    stamp = _stamp(path)
    st.runs(sweep="tab")
    assert st.index.sweep_points("tab", stamp) is not None
    moved = (stamp[0], stamp[1] + 1, stamp[2])
    assert st.index.sweep_points("tab", moved) is None       # touched: read again
    assert st.index.sweep_points("tab", None) is None
    # a manifest whose points were edited behind the index: the table follows the file
    text = path.read_text()
    m = st.load_manifest("tab")
    m.points = m.points[:4]
    m.write(path)
    try:
        assert len(Store(store).runs(sweep="tab")) == 4
    finally:
        path.write_text(text)
    assert len(Store(store).runs(sweep="tab")) == 6


def test_a_damaged_index_row_is_read_from_its_file_again(store):
    before = Store(store).runs(sweep="tab")
    victim = before["run_id"][2]
    with sqlite3.connect(store / INDEX_NAME) as db:
        db.execute("UPDATE files SET row = ? WHERE name = ?", ('{"run_id": ', f"{victim}.h5"))
        db.execute("DELETE FROM tables")   # else the table kept whole answers unchanged
    after = Store(store).runs(sweep="tab")
    pd.testing.assert_frame_equal(before, after)
    with sqlite3.connect(store / INDEX_NAME) as db:     # and its entry was made anew
        (row,) = db.execute("SELECT row FROM files WHERE name = ?", (f"{victim}.h5",)).fetchone()
    assert row.startswith('{"run_id"') and victim in row


def test_a_lazy_result_reads_the_same_datasets_on_first_use(store):
    import numpy as np

    from flexrun.io.hdf5 import ResultFile
    from flexrun.io.index import whole_entries

    path = sorted(store.glob("*.h5"))[0]
    entry = whole_entries([path], config=True)[path]
    assert entry.config is not None and entry.config["preset"] == "III"
    lazy = ResultFile.from_entry(path, entry, lazy=True)
    assert lazy.loaded is False and lazy.run_id == path.stem and lazy.status == "ok"
    eager = ResultFile.from_entry(path, entry)
    assert lazy.data.keys() == eager.data.keys() and lazy.loaded
    assert all(np.array_equal(lazy.data[k], eager.data[k]) for k in eager.data)
    assert np.array_equal(lazy.time, eager.time) and lazy.coords.keys() == eager.coords.keys()
