"""flexrun.compare.matching: which runs are compared with which (files, directories)."""

from __future__ import annotations

import numpy as np
import pytest

from flexrun.compare import compare_paths, run_files


def _cfg(preset: str, method: str) -> str:
    return f'preset = "{preset}"\nname = "x"\n[solver]\nmethod = "{method}"\n'


def test_directories_match_runs_and_report_missing_and_extra(synthetic, tmp_path):
    t = np.linspace(0, 1, 11)
    s = {"states/theta": np.sin(t)[:, None]}
    synthetic(tmp_path / "base/a.h5", t, s, run_id="a" * 16, config_toml=_cfg("I", "rk4"))
    synthetic(tmp_path / "base/b.h5", t, s, run_id="b" * 16, config_toml=_cfg("II", "rk4"))
    synthetic(tmp_path / "base/c.h5", t, s, run_id="c" * 16, config_toml=_cfg("III", "rk4"))
    # a: same run id under another file name; c: other solver (matched by parameters);
    # b: missing; d: extra
    synthetic(tmp_path / "new/renamed.h5", t, s, run_id="a" * 16, config_toml=_cfg("I", "rk4"))
    synthetic(tmp_path / "new/sub/c2.h5", t, s, run_id="e" * 16,
              config_toml=_cfg("III", "DOP853"))
    synthetic(tmp_path / "new/d.h5", t, s, run_id="d" * 16, config_toml=_cfg("IV", "rk4"))
    cmp = compare_paths(tmp_path / "base", tmp_path / "new")
    by_id = {r.run_id: r for r in cmp.runs}
    assert by_id["a" * 16].status == "pass" and by_id["a" * 16].matched_by == "run_id"
    assert by_id["c" * 16].status == "pass" and by_id["c" * 16].matched_by == "parameters"
    assert by_id["b" * 16].status == "missing" and by_id["b" * 16].new is None
    assert [p.name for p in cmp.extra] == ["d.h5"]
    assert cmp.status == "regression" and cmp.exit_code == 1
    d = cmp.to_dict()
    assert d["n_missing"] == 1 and d["exit_code"] == 1


def test_directory_against_file_is_an_error(model1, tmp_path):
    from flexrun.errors import StoreError

    with pytest.raises(StoreError, match="cannot compare a set of runs"):
        compare_paths(model1.parent, model1)
    with pytest.raises(StoreError, match="no such file"):
        compare_paths(tmp_path / "nope.h5", model1)


def test_config_hash_then_unique_keys_only(synthetic, edited, tmp_path):
    t = np.linspace(0, 1, 11)
    s = {"states/theta": np.sin(t)[:, None]}
    # the same config hash under another run id (another model version)
    synthetic(tmp_path / "base/a.h5", t, s, run_id="a" * 16, config_toml=_cfg("I", "rk4"))
    other = synthetic(tmp_path / "other.h5", t, s, run_id="f" * 16, config_toml=_cfg("II", "rk4"))
    edited(other, tmp_path / "new/a.h5", attrs={"config_hash": "a" * 64})
    # two baseline runs with the same parameters: not unique, so neither matches by them
    synthetic(tmp_path / "base/b1.h5", t, s, run_id="b" * 16, config_toml=_cfg("III", "rk4"))
    synthetic(tmp_path / "base/b2.h5", t, s, run_id="c" * 16, config_toml=_cfg("III", "rk4"))
    synthetic(tmp_path / "new/b.h5", t, s, run_id="d" * 16, config_toml=_cfg("III", "RK45"))
    (tmp_path / "new/.hidden").mkdir()
    synthetic(tmp_path / "new/.hidden/x.h5", t, s, run_id="a" * 16)
    cmp = compare_paths(tmp_path / "base", tmp_path / "new")
    by_id = {r.run_id: r for r in cmp.runs}
    assert by_id["a" * 16].matched_by == "config_hash"
    assert by_id["b" * 16].status == by_id["c" * 16].status == "missing"
    assert [p.name for p in cmp.extra] == ["b.h5"]


def test_run_files_of_a_file_a_directory_and_a_manifest(synthetic, tmp_path):
    from flexrun.io.manifest import Manifest

    t = np.linspace(0, 1, 3)
    a = synthetic(tmp_path / "store/" / f"{'a' * 16}.h5", t, {"x": t}, run_id="a" * 16)
    assert run_files(a) is None
    assert run_files(tmp_path / "store") == [a]
    points = [{"index": i, "params": {}, "run_id": rid, "delta": {}, "status": "ok"}
              for i, rid in enumerate(("a" * 16, "b" * 16))]
    path = Manifest("s", "s.toml", {}, points=points).write(tmp_path / "store/sweeps/s.json")
    assert run_files(path) == [a]          # only the points that have a result


def test_sweeps_compare_from_their_indexes_unless_a_file_changed(tmp_path, monkeypatch):
    """Stores whose index knows a file unchanged give its attributes (matching) and let it
    be read without the whole-file check again; a changed file is checked whole, and the
    verdict is the same either way."""
    import h5py

    import flexrun.compare.core as core
    import flexrun.compare.matching as matching
    from flexrun.config import parse_config
    from flexrun.io.store import Store
    from flexrun.run.simulate import simulate

    results = [simulate(parse_config({"preset": "III", "payload": {"mass": m},
                                      "solver": {"t_end": 0.02}})) for m in (0.0, 0.1)]
    for side in ("base", "new"):
        store = Store(tmp_path / side)
        store.index.put([store.write(r, with_entry=True)[1] for r in results])
    attrs_read, whole = [], []
    real_attrs, real_read = matching.read_attrs, core.read_result
    monkeypatch.setattr(matching, "read_attrs",
                        lambda p, **k: attrs_read.append(p) or real_attrs(p, **k))
    monkeypatch.setattr(core, "read_result",
                        lambda p, **k: whole.append(p) or real_read(p, **k))
    cmp = compare_paths(tmp_path / "base", tmp_path / "new")
    assert cmp.status == "pass" and len(cmp.runs) == 2
    assert attrs_read == [] and all(not isinstance(p, str) and hasattr(p, "data")
                                    for p in whole)
    changed = tmp_path / "new" / f"{results[1].run_id}.h5"
    with h5py.File(changed, "a") as f:                   # its identity changes
        f["states/theta"][3, 0] += 1.0
    attrs_read.clear()
    whole.clear()
    cmp = compare_paths(tmp_path / "base", tmp_path / "new")
    assert attrs_read == [changed] and changed in whole
    assert {r.run_id: r.status for r in cmp.runs}[results[1].run_id] == "regression"
