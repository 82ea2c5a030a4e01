"""The store index: entries made from what was written equal those read from the file,
an entry counts only while its file is unchanged, and a damaged index is rebuilt."""

from __future__ import annotations

import json
import os
import tomllib
from dataclasses import asdict

import h5py

from flexrun.config import parse_config
from flexrun.io.hdf5 import _result_attrs
from flexrun.io.index import INDEX_NAME, Index, entry_for_result, entry_from_verdict, stamp_of
from flexrun.io.store import Store
from flexrun.io.validity import inspect_result
from flexrun.run.simulate import simulate

SHORT = {"solver": {"t_end": 0.02}}


def _results():
    ok = simulate(parse_config({"preset": "III", "payload": {"mass": 0.2}, **SHORT}))
    pd = simulate(parse_config({"preset": "IV", "controller": {"name": "pd"},
                                "reference": {"theta0": [0, 0], "thetaf": [0.5, 0.2],
                                              "t_d": 0.01}, **SHORT}))
    bad = parse_config({"preset": "III", "payload": {"mass": 0.3}, **SHORT})
    return ok, pd, bad


def test_entry_of_a_written_file_equals_the_one_read_from_it(tmp_path):
    ok, pd, bad = _results()
    store = Store(tmp_path)
    written = [store.write(r, with_entry=True) for r in (ok, pd)]
    path = store.write_failed(bad, "it broke\ntraceback")
    for p, entry in written + [(path, None)]:
        read = entry_from_verdict(p, stamp_of(p), inspect_result(p))
        if entry is not None:
            assert entry == read
        assert read.row["run_id"] == p.stem
    assert read.state == "failed" and read.reason.startswith("it broke")
    assert "peak_torque" in written[1][1].metrics and written[1][1].row["controller.name"] == "pd"


def test_entry_with_the_writers_parsed_config_is_the_entry_parsing_it(tmp_path):
    """The writer's parsed config (``dumps_parsed``) makes the very entry that parsing the
    stored TOML makes, in the same order too (the run table's columns follow the row)."""
    ok, pd, _ = _results()
    shaped = simulate(parse_config({"preset": "I", "input": {"type": "bang-bang"},
                                    "shaper": {"type": "ZV"}, **SHORT}))
    for r in (ok, pd, shaped):
        attrs, parsed = _result_attrs(r)
        path = tmp_path / f"{r.run_id}.h5"
        path.write_bytes(b"")
        given = entry_for_result(path, attrs, r.metrics, config=parsed)
        made = entry_for_result(path, attrs, r.metrics)
        assert json.dumps(asdict(given)) == json.dumps(asdict(made))
        assert given.config == tomllib.loads(attrs["config_toml"])


def test_statuses_use_the_index_only_while_the_file_is_unchanged(tmp_path, monkeypatch):
    ok, pd, _ = _results()
    store = Store(tmp_path)
    p, entry = store.write(ok, with_entry=True)
    store.index.put([entry])
    import flexrun.io.store as store_module

    reads = []
    real = store_module.inspect_result
    monkeypatch.setattr(store_module, "inspect_result",
                        lambda *a, **k: reads.append(a[0]) or real(*a, **k))
    assert store.status(ok.run_id).ok and reads == []          # from the index
    with h5py.File(p, "a") as f:                                # changed behind its back
        f.attrs["status"] = "bogus"
    assert store.status(ok.run_id).state == "unreadable" and reads == [p]
    assert Store(tmp_path).status(ok.run_id).state == "unreadable"   # the new verdict kept
    assert len(reads) == 1
    os.utime(p, ns=(1, 1))                                      # touched: read again
    assert store.status(ok.run_id).state == "unreadable" and len(reads) == 2
    p.unlink()
    assert store.status(ok.run_id).state == "missing"


def test_records_come_from_the_index_and_a_damaged_index_is_rebuilt(tmp_path):
    ok, pd, _ = _results()
    store = Store(tmp_path)
    store.write(ok)
    store.write(pd)
    first = sorted(store.records(), key=lambda r: r["run_id"])
    assert len(first) == 2 and (tmp_path / INDEX_NAME).exists()
    again = sorted(Store(tmp_path).records(), key=lambda r: r["run_id"])
    assert again == first
    (tmp_path / INDEX_NAME).write_bytes(b"not a database at all" * 100)
    for suffix in ("-wal", "-shm"):
        (tmp_path / f"{INDEX_NAME}{suffix}").unlink(missing_ok=True)
    rebuilt = sorted(Store(tmp_path).records(), key=lambda r: r["run_id"])
    assert rebuilt == first
    store.path(ok.run_id).unlink()
    assert [r["run_id"] for r in Store(tmp_path).records()] == [pd.run_id]
    assert set(Index(tmp_path).get([f"{ok.run_id}.h5", f"{pd.run_id}.h5"])) == {
        f"{pd.run_id}.h5"}


def test_a_store_that_cannot_hold_an_index_still_answers(tmp_path):
    ok, _, _ = _results()
    store = Store(tmp_path / "ro")
    store.write(ok)
    os.chmod(store.root, 0o555)
    try:
        if os.access(store.root, os.W_OK):   # running as a user the mode does not stop
            (store.root / INDEX_NAME).mkdir()   # an index path that is no database
        fresh = Store(store.root)
        assert fresh.status(ok.run_id).ok
        assert [r["run_id"] for r in fresh.records()] == [ok.run_id]
    finally:
        os.chmod(store.root, 0o755)


def test_a_fifo_in_place_of_the_index_blocks_no_reader(tmp_path):
    ok, _, _ = _results()
    store = Store(tmp_path)
    store.write(ok)
    os.mkfifo(tmp_path / INDEX_NAME)
    fresh = Store(tmp_path)   # opening the FIFO would block: it is never opened
    assert fresh.status(ok.run_id).ok
    assert [r["run_id"] for r in fresh.records()] == [ok.run_id]


def test_a_result_read_from_its_index_entry_is_the_result_read_whole(tmp_path):
    """``ResultFile.from_entry``: attributes and metrics from the index, the datasets read
    without the whole-file check again; the same as ``read_result`` for every reader."""
    import numpy as np

    from flexrun.io.hdf5 import ResultFile, read_result

    ok, pd, _ = _results()
    store = Store(tmp_path)
    for r in (ok, pd):
        p, entry = store.write(r, with_entry=True)
        store.index.put([entry])
        held, _ = Index(tmp_path).fresh([p], attrs=True)
        fast, whole = ResultFile.from_entry(p, held[p.name]), read_result(p)
        assert fast.attrs.keys() == whole.attrs.keys()
        for k, v in whole.attrs.items():
            np.testing.assert_array_equal(fast.attrs[k], v, err_msg=k)
        assert fast.metrics.keys() == whole.metrics.keys()
        for k, v in whole.metrics.items():
            np.testing.assert_array_equal(np.asarray(fast.metrics[k]), np.asarray(v),
                                          err_msg=k)
        assert fast.data.keys() == whole.data.keys() and fast.coords.keys() == whole.coords.keys()
        for k, v in whole.data.items():
            np.testing.assert_array_equal(fast.data[k], v, err_msg=k)
        assert fast.label == whole.label and fast.config_data() == whole.config_data()
    # an entry without attributes (another flexrun's index) is no record to read from
    held, _ = Index(tmp_path).fresh([p], attrs=False)
    import pytest

    from flexrun.errors import StoreError

    with pytest.raises(StoreError):
        ResultFile.from_entry(p, held[p.name])


def test_report_runs_of_a_sweep_come_from_the_index_unless_a_file_changed(tmp_path,
                                                                          monkeypatch):
    import flexrun.report.runs as runs_module
    from flexrun.report.runs import read_runs

    ok, pd, _ = _results()
    store = Store(tmp_path)
    paths = []
    for r in (ok, pd):
        p, entry = store.write(r, with_entry=True)
        store.index.put([entry])
        paths.append(p)
    whole = []
    real = runs_module.read_result
    monkeypatch.setattr(runs_module, "read_result", lambda p: whole.append(p) or real(p))
    runs = read_runs([tmp_path], store=tmp_path)
    assert len(runs) == 2 and whole == []
    with h5py.File(paths[0], "a") as f:            # changed: its entry no longer counts
        f.attrs["label"] = "changed"
    runs = read_runs([tmp_path], store=tmp_path)
    assert whole == [paths[0]] and "changed" in {r.base_label for r in runs}
