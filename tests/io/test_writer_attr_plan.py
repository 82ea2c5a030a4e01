"""Attribute values put straight into a template's image (:class:`flexrun.io.writer._AttrPlan`):
the file is the very bytes HDF5 writes for those attributes, a plan is learnt only for
attributes of the same names, types and sizes, and one that does not reproduce HDF5 is
never used."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from flexrun.config import parse_config
from flexrun.io import writer
from flexrun.io.hdf5 import file_image, result_attrs
from flexrun.io.validity import inspect_result
from flexrun.run.simulate import simulate


def _fresh():
    writer._SEEN.clear()
    writer._TEMPLATES.clear()
    writer._PLANS.clear()
    writer._PLAN_SEEN.clear()


def _results(masses):
    return [simulate(parse_config({
        "preset": "III", "input": {"type": "bang-bang", "amplitude": 0.2},
        "payload": {"mass": float(m)}, "solver": {"t_end": 0.04}})) for m in masses]


def _image(r, attrs=None):
    static = {f"modes/{k}": np.asarray(v, float) for k, v in r.modes.items()}
    return file_image(result_attrs(r) if attrs is None else attrs, r.time, r.data, static,
                      r.metrics, sizes=(2, 2))


@pytest.fixture(scope="module")
def results():
    # masses whose reprs have three lengths: the stored configs have three lengths
    return _results([0.1, 0.2, 0.3, 0.4, 0.123, 0.456, 0.789, 0.321, 0.13, 0.17, 0.5])


def test_planned_files_are_the_bytes_hdf5_writes(results, monkeypatch, tmp_path):
    _fresh()
    planned = []
    for r in results + results:
        attrs = result_attrs(r)
        planned.append((r, attrs, _image(r, attrs)))
    assert writer._PLANS and all(p is not None for p in writer._PLANS.values())
    monkeypatch.setattr(writer, "_attr_plan", lambda *a: None)   # HDF5 writes every one
    used = 0
    for k, (r, attrs, image) in enumerate(planned):
        if k == 0:
            continue    # the first of the structure: made object by object
        assert _image(r, attrs) == image, k
        used += 1
    assert used == 2 * len(results) - 1
    path = tmp_path / f"{results[-1].run_id}.h5"
    path.write_bytes(planned[-1][2])
    v = inspect_result(path, results[-1].run_id)
    assert v.ok and v.checksummed, v.reason
    with h5py.File(path) as f:
        assert f.attrs["config_toml"] == planned[-1][1]["config_toml"]
        assert f.attrs["run_id"] == results[-1].run_id
        np.testing.assert_array_equal(f["metrics"].attrs["final_theta"],
                                      results[-1].metrics["final_theta"])
        np.testing.assert_array_equal(f["states/theta"][()],
                                      results[-1].data["states/theta"])


def test_a_plan_is_used_from_the_third_file_of_one_key(results, monkeypatch):
    _fresh()
    calls = []
    real = writer._hdf5_fill
    monkeypatch.setattr(writer, "_hdf5_fill", lambda *a: calls.append(1) or real(*a))
    r = results[0]
    attrs = result_attrs(r)
    _image(r, attrs)                       # object by object (no template yet)
    _image(r, attrs)                       # the template made; HDF5 fills; key noted
    assert len(calls) == 1 and not writer._PLANS
    _image(r, attrs)                       # HDF5 fills, and once more to learn the plan
    assert len(calls) == 3 and len(writer._PLANS) == 1
    for _ in range(3):
        _image(r, attrs)                   # from the plan: no HDF5
    assert len(calls) == 3
    longer = {**attrs, "label": attrs["label"] + "x"}   # another size: another key
    _image(r, longer)
    assert len(calls) == 4


def test_read_back_values_are_the_given_ones(results, tmp_path):
    _fresh()
    r = results[1]
    base = result_attrs(r)
    for k in range(5):
        attrs = {**base, "wall_time_s": 0.5 + k, "error": "", "label": f"L{k}",
                 "created_utc": f"2026-12-18T17:0{k}:00+00:00"}
        path = tmp_path / f"{k}.h5"
        path.write_bytes(_image(r, attrs))
        with h5py.File(path) as f:
            got = dict(f.attrs)
            assert got["wall_time_s"] == 0.5 + k and got["label"] == f"L{k}"
            assert got["created_utc"] == attrs["created_utc"]
            assert set(got) == set(attrs)
            assert f["metrics"].attrs["validity_warning"] == r.metrics["validity_warning"]
    assert any(p is not None for p in writer._PLANS.values())


def test_a_plan_that_does_not_reproduce_hdf5_is_never_used(results, monkeypatch):
    """If HDF5 laid out the second learning file otherwise (here: a byte changed outside
    every value), no plan is kept for that key and HDF5 goes on writing its files."""
    _fresh()
    r = results[2]
    attrs = result_attrs(r)
    _image(r, attrs)
    _image(r, attrs)
    real = writer._hdf5_fill
    seen = []

    def moved(*a):   # the file itself as HDF5 fills it, the learning one changed
        out = bytearray(real(*a))
        seen.append(1)
        if len(seen) == 2:
            out[-1] ^= 0xFF
        return bytes(out)

    monkeypatch.setattr(writer, "_hdf5_fill", moved)
    _image(r, attrs)
    assert list(writer._PLANS.values()) == [None]
    monkeypatch.setattr(writer, "_hdf5_fill", real)
    calls = []
    monkeypatch.setattr(writer, "_hdf5_fill", lambda *a: calls.append(1) or real(*a))
    _image(r, attrs)
    assert calls == [1]


def test_other_values_differ_in_every_byte():
    rng = np.random.default_rng(0)
    key = ((0, "a", "s", 3), (0, "b", "<f8", ()), (1, "c", "|b1", (2,)), (0, "e", "s", 0))
    raw = [b"ABC", np.float64(1.5).tobytes(), np.array([True, False]).tobytes(), b""]
    other = writer._other_values(key, raw, rng)
    for a, b in zip(raw, other, strict=True):
        assert len(a) == len(b)
        assert all(x != y for x, y in zip(a, b, strict=True))
    root, metrics = writer._decoded_values(key, other)
    assert set(root) == {"a", "b", "e"} and metrics["c"].tolist() == [False, True]
