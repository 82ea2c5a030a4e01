"""Sweep manifests (flexrun.io.manifest): reading, writing, versions, result paths."""

from __future__ import annotations

import json
import math

import pytest

from flexrun.errors import StoreError
from flexrun.io.manifest import MANIFEST_VERSION, Manifest


def _manifest() -> Manifest:
    m = Manifest("demo", "demo.toml", {"definition": {"method": "grid"},
                                       "base": {"payload.mass": 0.1, "solver.dt": 1e-3}})
    m.points = [{"index": 0, "params": {"payload.mass": 0.2}, "run_id": "a" * 16,
                 "delta": {"payload.mass": 0.2, "solver.dt": None}, "status": "ok",
                 "metrics": {"peak": math.nan}},
                {"index": 1, "params": {"payload.mass": 0.3}, "run_id": "b" * 16,
                 "delta": {"payload.mass": 0.3}, "status": "failed"}]
    return m


def test_write_then_read_gives_the_manifest_and_its_result_paths(tmp_path):
    m = _manifest()
    m.updated_utc = "earlier"
    path = m.write(tmp_path / "sweeps" / "demo.json")
    assert m.updated_utc != "earlier"
    data = json.loads(path.read_text())  # strict JSON: NaN became null
    assert data["points"][0]["metrics"]["peak"] is None
    assert data["manifest_version"] == MANIFEST_VERSION
    back, files = Manifest.read(path)
    assert back.points[1] == m.points[1] and back.identity == m.identity
    assert files == [tmp_path / f"{'a' * 16}.h5", tmp_path / f"{'b' * 16}.h5"]
    assert back.counts() == {"ok": 1, "failed": 1}
    assert back.point_flat(back.points[0]) == {"payload.mass": 0.2}


def test_missing_foreign_and_other_version_manifests(tmp_path):
    missing = tmp_path / "sweeps" / "none.json"
    assert Manifest.load(missing, missing_ok=True) is None
    with pytest.raises(StoreError, match="none.json"):
        Manifest.load(missing)
    other = tmp_path / "other.json"
    other.write_text(json.dumps({**json.loads(_manifest().to_json()),
                                 "manifest_version": MANIFEST_VERSION + 1}))
    with pytest.raises(StoreError, match="not a readable sweep manifest .*manifest version"):
        Manifest.load(other)
    other.write_text('["a list"]')
    with pytest.raises(StoreError, match="not a readable sweep manifest"):
        Manifest.read(other)


def test_write_into_an_unwritable_place_is_a_store_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(StoreError, match="cannot write"):
        _manifest().write(blocker / "sweeps" / "demo.json")
