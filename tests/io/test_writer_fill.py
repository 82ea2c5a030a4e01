"""Files filled byte by byte from a template (:func:`flexrun.io.writer.fill_template`):
every stored chunk, checksum included, is the one HDF5 writes; the checksum is HDF5's
fletcher32 for any length."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from flexrun.config import parse_config
from flexrun.io import writer
from flexrun.io.hdf5 import write_result
from flexrun.io.validity import inspect_result
from flexrun.run.simulate import simulate


def _stored(path) -> dict:
    """Every chunk of every chunked dataset as stored: ``{(dataset, chunk offset): bytes}``."""
    out = {}
    with h5py.File(path) as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and obj.chunks:
                for i in range(obj.id.get_num_chunks()):
                    info = obj.id.get_chunk_info(i)
                    out[name, info.chunk_offset] = obj.id.read_direct_chunk(
                        info.chunk_offset)
        f.visititems(visit)
    return out


@pytest.mark.parametrize("nbytes", [1, 2, 3, 719, 720, 721, 1441, 10008, 50001])
def test_fletcher32_is_hdf5s(tmp_path, nbytes):
    rng = np.random.default_rng(nbytes)
    data = rng.integers(-128, 128, nbytes, dtype=np.int8)
    data[:8] = 127          # large words: the 32-bit sums wrap
    with h5py.File(tmp_path / "c.h5", "w") as f:
        f.create_dataset("x", data=data, chunks=(nbytes,), fletcher32=True)
    with h5py.File(tmp_path / "c.h5") as f:
        mask, raw = f["x"].id.read_direct_chunk((0,))
    rows = np.frombuffer(raw[:-4], np.uint8)[None, :]
    assert writer.fletcher32(rows)[0] == int.from_bytes(raw[-4:], "little")
    assert writer.fletcher32(np.stack([rows[0], rows[0][::-1]]))[0] == int.from_bytes(
        raw[-4:], "little")


def _results(masses=(0.0, 0.1, 0.2, 0.3), t_end=0.4):
    return [simulate(parse_config({
        "preset": "III", "input": {"type": "bang-bang", "amplitude": 0.2},
        "payload": {"mass": m}, "solver": {"t_end": t_end}})) for m in masses]


@pytest.mark.parametrize("t_end", [0.4, 5.0])   # 5 s: chunks that cut the trailing axes
def test_filled_chunks_are_the_chunks_hdf5_writes(tmp_path, t_end):
    results = _results(t_end=t_end)
    writer._SEEN.clear()
    writer._TEMPLATES.clear()
    for i, r in enumerate(results):
        write_result(r, tmp_path / f"t{i}.h5")
    (_, paths, places), = writer._TEMPLATES.values()
    assert set(places) == {p for p in paths if np.asarray(r.data.get(p, 1)).size}
    if t_end == 5.0:   # both ways of putting the data are used
        assert {p.runs is None for p in places.values()} == {True, False}
    for i, r in enumerate(results[2:], start=2):   # filled from the template
        writer._SEEN.clear()
        writer._TEMPLATES.clear()
        write_result(r, tmp_path / f"n{i}.h5")     # made object by object
        filled, made = _stored(tmp_path / f"t{i}.h5"), _stored(tmp_path / f"n{i}.h5")
        assert filled.keys() == made.keys() and len(filled) > 40
        for key, (mask, raw) in made.items():
            assert filled[key] == (mask, raw), key
        assert inspect_result(tmp_path / f"t{i}.h5", r.run_id).ok


def test_a_flipped_byte_in_a_filled_file_fails_its_checksum(tmp_path):
    results = _results(masses=(0.0, 0.1, 0.2))
    writer._SEEN.clear()
    writer._TEMPLATES.clear()
    for i, r in enumerate(results):
        write_result(r, tmp_path / f"t{i}.h5")
    path = tmp_path / "t2.h5"
    with h5py.File(path) as f:
        info = f["states/theta"].id.get_chunk_info(0)
    raw = bytearray(path.read_bytes())
    raw[info.byte_offset + 3] ^= 0x10
    path.write_bytes(bytes(raw))
    with h5py.File(path) as f, pytest.raises(OSError):
        f["states/theta"][()]


def test_without_numba_files_are_filled_through_hdf5(monkeypatch, tmp_path):
    monkeypatch.setattr(writer, "_CHECKSUMMER", [None])
    results = _results(masses=(0.0, 0.1, 0.2))
    writer._SEEN.clear()
    writer._TEMPLATES.clear()
    for i, r in enumerate(results):
        write_result(r, tmp_path / f"t{i}.h5")
    (_, _, places), = writer._TEMPLATES.values()
    assert places == {}
    assert inspect_result(tmp_path / "t2.h5", results[2].run_id).ok
