"""Files filled from a structure's template: the same file to readers as one made object by
object (names, types, shapes, chunks, checksums, data, attributes, dimension scales), and a
template only for the structure it was made for."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from flexrun.config import parse_config
from flexrun.io import writer
from flexrun.io.hdf5 import write_result
from flexrun.io.validity import inspect_result
from flexrun.run.simulate import simulate

#: Differ between two writes of one result (when it was written).
_VOLATILE = {"created_utc"}


def _results(t_end=0.03, masses=(0.0, 0.1, 0.2)):
    out = []
    for m in masses:
        out.append(simulate(parse_config({
            "preset": "IV", "controller": {"name": "pd"},
            "payload": {"mass": m},
            "reference": {"theta0": [0, 0], "thetaf": [0.5, 0.2], "t_d": 0.02},
            "solver": {"t_end": t_end}})))
    return out


def _fresh():
    writer._SEEN.clear()
    writer._TEMPLATES.clear()


def _attrs(obj) -> dict:
    out = {}
    for k in obj.attrs:
        aid = obj.attrs.get_id(k)
        value = obj.attrs[k]
        if k in ("DIMENSION_LIST", "REFERENCE_LIST"):   # references: compared by name below
            value = len(value)
        out[k] = (aid.get_type().get_class(), aid.shape, repr(np.asarray(value).tolist()))
    return out


def _objects(f) -> dict:
    found = {}
    f.visititems(lambda k, o: found.__setitem__(k, o))
    return found


def _same_file(a, b) -> None:
    with h5py.File(a) as fa, h5py.File(b) as fb:
        ra = {k: v for k, v in _attrs(fa).items() if k not in _VOLATILE}
        rb = {k: v for k, v in _attrs(fb).items() if k not in _VOLATILE}
        assert ra == rb
        oa, ob = _objects(fa), _objects(fb)
        assert sorted(oa) == sorted(ob)
        for name, x in oa.items():
            y = ob[name]
            assert type(x) is type(y), name
            assert _attrs(x) == _attrs(y), name
            if not isinstance(x, h5py.Dataset):
                continue
            assert (x.dtype, x.shape, x.chunks, x.fletcher32) == (
                y.dtype, y.shape, y.chunks, y.fletcher32), name
            if x.dtype.kind in "fiu":
                np.testing.assert_array_equal(x[()], y[()], err_msg=name)
            else:
                assert x[()].tolist() == y[()].tolist(), name
            assert [d.label for d in x.dims] == [d.label for d in y.dims], name
            assert ([[s.name for s in d.values()] for d in x.dims]
                    == [[s.name for s in d.values()] for d in y.dims]), name


def test_filled_file_is_the_file_made_object_by_object(tmp_path):
    results = _results()
    _fresh()
    for i, r in enumerate(results):   # the first makes every object, the rest fill
        write_result(r, tmp_path / f"t{i}.h5")
    assert len(writer._TEMPLATES) == 1
    for i, r in enumerate(results):
        _fresh()
        write_result(r, tmp_path / f"n{i}.h5")    # each one made object by object
        assert not writer._TEMPLATES
        _same_file(tmp_path / f"n{i}.h5", tmp_path / f"t{i}.h5")
        v = inspect_result(tmp_path / f"t{i}.h5", r.run_id)
        assert v.ok and v.checksummed, v.reason


def test_filled_file_reads_in_xarray(tmp_path):
    xr = pytest.importorskip("xarray")
    results = _results()
    _fresh()
    for i, r in enumerate(results):
        write_result(r, tmp_path / f"t{i}.h5")
    ds = xr.open_dataset(tmp_path / "t2.h5", engine="h5netcdf", group="states")
    np.testing.assert_array_equal(ds["theta"].values, results[2].data["states/theta"])
    np.testing.assert_array_equal(ds["time"].values, results[2].time)
    assert ds["theta"].attrs["units"] == "rad"


def test_another_structure_gets_its_own_template(tmp_path):
    _fresh()
    two, three = _results(0.03, (0.0, 0.1)), _results(0.04, (0.0, 0.1))
    for i, r in enumerate(two + three + two[:1]):
        write_result(r, tmp_path / f"{i}.h5")
    assert len(writer._TEMPLATES) == 2
    for i, r in enumerate(two + three):
        with h5py.File(tmp_path / f"{i}.h5") as f:
            assert f["time"].shape == r.time.shape
            np.testing.assert_array_equal(f["states/q"][()], r.data["states/q"])
            assert f.attrs["run_id"] == r.run_id


def test_failed_result_with_fewer_samples_is_not_filled_into_a_whole_one(tmp_path):
    results = _results()
    _fresh()
    for i, r in enumerate(results[:2]):
        write_result(r, tmp_path / f"{i}.h5")
    cut = results[2]
    cut.status, cut.error = "failed", "stopped early"
    keep = 10
    cut.time = cut.time[:keep]
    cut.data = {k: v[:keep] for k, v in cut.data.items()}
    write_result(cut, tmp_path / "cut.h5")
    with h5py.File(tmp_path / "cut.h5") as f:
        assert f["time"].shape == (keep,)
        assert f["states/theta"].shape[0] == keep
    assert inspect_result(tmp_path / "cut.h5", cut.run_id).state == "failed"


def test_templates_are_made_the_second_time_and_a_huge_one_never(monkeypatch):
    """A structure seen once is written the ordinary way; the second time its template is
    made and kept; a template over a quarter of the templates' memory budget is used once
    and never made again (its files are written the ordinary way)."""
    monkeypatch.setattr(writer, "_TEMPLATE_BYTES", 4000)
    _fresh()
    made = []

    def build(size):
        def make():
            made.append(size)
            return b"x" * size, ()
        return make

    assert writer.template_for(("small",), build(10)) is None
    assert writer.template_for(("small",), build(10))[:2] == (b"x" * 10, ())
    assert writer.template_for(("small",), build(10)) is not None and made == [10]
    assert writer.template_for(("huge",), build(2000)) is None
    assert writer.template_for(("huge",), build(2000)) is not None
    assert writer.template_for(("huge",), build(2000)) is None
    assert made == [10, 2000] and ("huge",) not in writer._TEMPLATES
    for k in range(6):          # the budget: the oldest templates go first
        writer.template_for((k,), build(900))
        writer.template_for((k,), build(900))
    assert sum(len(v[0]) for v in writer._TEMPLATES.values()) <= 4000
    assert (5,) in writer._TEMPLATES and ("small",) not in writer._TEMPLATES
    _fresh()
