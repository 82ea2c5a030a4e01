"""The low-level writer of result files: datasets, attributes and dimension scales through
h5py's low-level API (h5d, h5a, h5ds), in the layout of :mod:`flexrun.results.layout`.

:func:`create_variable` is the one place where datasets of a result file are created.
"""

from __future__ import annotations

import hashlib
import struct
import threading
from collections.abc import Mapping
from typing import Any

import numpy as np

from flexrun.results.layout import (
    DIMENSIONS,
    NOT_A_VARIABLE,
    Variable,
    coordinate_values,
    metric_variable,
    variable_info,
)

__all__ = ["create_variable", "write_datasets", "set_attr"]


# ---------------------------------------------------------------------------- writing
# Result files are written through h5py's low-level API (h5d, h5a, h5ds): the same file as
# the high-level calls make (same types, attributes and dimension scales), at about half
# the cost; a sweep writes hundreds of them.
class _Types:
    """HDF5 types and property lists the writer reuses, made on first use (h5py is
    imported lazily): the file and memory types of a string attribute (variable-length
    UTF-8; Python objects), the scalar dataspace, numeric types by numpy dtype and dataset
    creation properties by shape, item size and options."""

    def __init__(self):
        self.ready = False

    def setup(self) -> _Types:
        if not self.ready:
            import h5py

            self.h5py = h5py
            self.vstr = (h5py.h5t.py_create(h5py.string_dtype(), logical=True),
                         h5py.h5t.py_create(h5py.string_dtype()))
            self.str_dtype = h5py.string_dtype()
            self.scalar = h5py.h5s.create(h5py.h5s.SCALAR)
            self.numeric: dict[np.dtype, Any] = {}
            self.dcpl: dict[tuple, Any] = {}
            self.ready = True
        return self

    def number(self, dtype: np.dtype):
        tid = self.numeric.get(dtype)
        if tid is None:
            tid = self.numeric[dtype] = self.h5py.h5t.py_create(dtype, logical=True)
        return tid


_T = _Types()


def _oid(obj):
    """The low-level id of an h5py object (or the id itself)."""
    return obj if isinstance(obj, _T.setup().h5py._objects.ObjectID) else obj.id


def set_attr(obj, name: str, value) -> None:
    """``obj.attrs[name] = value`` for a new attribute, through the low-level API.

    ``str`` becomes a variable-length UTF-8 scalar and numbers or arrays of numbers keep
    numpy's type, as h5py's own ``attrs`` would write them; anything else goes through
    ``attrs``. ``obj`` is an h5py object or its low-level id.
    """
    t = _T.setup()
    h5py = t.h5py
    oid = _oid(obj)
    if isinstance(value, str):
        attr = h5py.h5a.create(oid, name.encode(), t.vstr[0], t.scalar)
        attr.write(np.array(value, dtype=t.str_dtype), mtype=t.vstr[1])
        return
    arr = np.asarray(value)
    if arr.dtype.kind not in "fiub" or not arr.flags.c_contiguous:
        h5py.AttributeManager(h5py.Group(oid) if isinstance(oid, h5py.h5g.GroupID)
                              else h5py.Dataset(oid))[name] = value
        return
    tid = t.number(arr.dtype)
    space = t.scalar if arr.ndim == 0 else h5py.h5s.create_simple(arr.shape)
    h5py.h5a.create(oid, name.encode(), tid, space).write(arr, mtype=tid)


_OPTIONS = ("shuffle", "compression", "compression_opts", "fletcher32")


def _dcpl(arr: np.ndarray, options: dict):
    """Dataset creation properties: chunked (h5py's chunk guess) with the requested filters
    (``fletcher32``, ``compression="gzip"``, ``compression_opts``, ``shuffle``); one
    property list per shape, item size and options, reused."""
    t = _T.setup()
    plain = not options or arr.ndim == 0 or arr.size == 0
    key = (() if plain else arr.shape, arr.dtype.itemsize,
           tuple(sorted(options.items())) if not plain else ())
    dcpl = t.dcpl.get(key)
    if dcpl is not None:
        return dcpl
    h5py = t.h5py
    from h5py._hl.filters import guess_chunk

    unknown = set(options) - set(_OPTIONS)
    if unknown:
        raise ValueError(f"unsupported dataset options {sorted(unknown)}")
    dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
    dcpl.set_obj_track_times(False)          # as h5py: no timestamps, reproducible bytes
    dcpl.set_fill_time(h5py.h5d.FILL_TIME_NEVER)   # every dataset is written whole at once
    if not plain:
        dcpl.set_chunk(guess_chunk(arr.shape, None, arr.dtype.itemsize))
        if options.get("shuffle"):
            dcpl.set_shuffle()
        if options.get("compression") == "gzip":
            dcpl.set_deflate(int(options.get("compression_opts", 4)))
        if options.get("fletcher32"):
            dcpl.set_fletcher32()
    if len(t.dcpl) < 256:
        t.dcpl[key] = dcpl
    return dcpl


def _group_id(parent, path: str, groups: dict | None):
    """The low-level id of group ``path`` under ``parent``, made if missing (cached in
    ``groups`` by path when given)."""
    if not path:
        return _oid(parent)
    if groups is not None and path in groups:
        return groups[path]
    gid = _oid(parent.require_group(path))
    if groups is not None:
        groups[path] = gid
    return gid


def create_variable(parent, path: str, data, *, units: str | None = None,
                    long_name: str | None = None, groups: dict | None = None, **options):
    """Create dataset ``path`` under ``parent`` (an open h5py file or group).

    The one place where the datasets of a result file are made: creation options
    (``fletcher32``, ``compression="gzip"``, ``compression_opts``, ``shuffle``) apply to
    arrays of numbers. Strings are stored as variable-length UTF-8, booleans as int8
    (netCDF has no boolean type). ``groups`` caches the ids of the groups made (by path).

    Returns
    -------
    h5py.h5d.DatasetID
        The low-level id (``h5py.Dataset(id)`` for the high-level object).
    """
    t = _T.setup()
    h5py = t.h5py
    arr = np.asarray(data)
    if arr.dtype.kind in "OUS":
        dsid = parent.create_dataset(path, data=np.asarray(arr, dtype=t.str_dtype)).id
    else:
        if arr.dtype.kind == "b":
            arr = arr.astype(np.int8)
        arr = arr if arr.flags.c_contiguous else arr.copy(order="C")   # (keeps 0-d)
        where, _, name = path.rpartition("/")
        loc = _group_id(parent, where, groups)
        tid = t.number(arr.dtype)
        space = t.scalar if arr.ndim == 0 else h5py.h5s.create_simple(arr.shape)
        dsid = h5py.h5d.create(loc, name.encode(), tid, space, dcpl=_dcpl(arr, options))
        if arr.size:
            dsid.write(h5py.h5s.ALL, h5py.h5s.ALL, arr, mtype=tid)
    if units is not None:
        set_attr(dsid, "units", units)
    if long_name is not None:
        set_attr(dsid, "long_name", long_name)
    return dsid


def write_datasets(f, time, series: Mapping[str, Any], static: Mapping[str, Any],
                   metrics: Mapping[str, Any], n: int, n_modes: int,
                   units: Mapping[str, str] | None = None, group_coords: bool = True,
                   **options) -> None:
    """Write the datasets of a result, every axis on a named dimension scale.

    Parameters
    ----------
    f : h5py.File
        Open for writing, empty of datasets.
    time : array_like, shape (N,)
        Output times [s].
    series : dict
        Time series by path (``"states/theta"`` -> (N, n), ...).
    static : dict
        Datasets without a time axis by path (``"modes/omega"`` -> (n, n_m), ...).
    metrics : dict
        Numbers and arrays, written as datasets ``/metrics/<name>`` (scalars or
        per-link/per-joint vectors); the caller writes them as attributes of ``/metrics``.
    n, n_modes : int
        Links and modes per link (the coordinate values of ``link``, ``joint``, ``mode``).
    units : dict, optional
        The ``units`` of the series and static datasets by path (``""`` for a path it
        does not name); default: the layout table's. Metrics take theirs from the metric
        catalogue.
    group_coords : bool
        Give each group its own copies of the coordinates it uses (``/states/time``, ...),
        so that ``xarray.open_dataset(path, group=G)`` has coordinate values; without
        them only ``xarray.open_datatree`` (which inherits the root's) has them.
    **options
        Creation options of the numeric datasets (see :func:`create_variable`).

    Notes
    -----
    Each attribute is written once: a variable's ``DIMENSION_LIST`` and
    ``DIMENSION_LABELS`` in one write each, and each scale's ``REFERENCE_LIST`` once at
    the end, as HDF5's dimension-scale API (``H5DSattach_scale``, which rewrites the
    scale's ``REFERENCE_LIST`` and the variable's ``DIMENSION_LIST`` at every attachment)
    would leave them.
    """
    items: list[tuple[str, np.ndarray, Variable]] = []
    for key, arr in series.items():
        arr = np.asarray(arr)
        items.append((key, arr, variable_info(key, arr.shape, n, n_modes)))
    for key, arr in static.items():
        arr = np.asarray(arr)
        items.append((key, arr, variable_info(key, arr.shape, n, n_modes)))
    for key, value in metrics.items():
        value = value if isinstance(value, str) else np.asarray(value)
        items.append((f"metrics/{key}", value, metric_variable(key, value)))
    time = np.asarray(time, float)
    groups: dict[str, list[str]] = {}
    for key, _, var in items:
        parent = key.rsplit("/", 1)[0] if "/" in key else ""
        used = groups.setdefault(parent, [])
        used += [d for d in var.dims if d not in used]
    scales = _Scales(f, time, n, n_modes, options)
    made: dict[str, Any] = {}
    root_dims = list(DIMENSIONS)
    if not group_coords:   # dim<k> dimensions live in the root then
        root_dims += sorted({d for dims in groups.values() for d in dims} - set(DIMENSIONS))
    root = scales.make(f, "", root_dims)
    local = {"": root}
    for parent, dims in groups.items():
        if parent:
            g = f.require_group(parent)
            made[parent] = g.id
            local[parent] = scales.make(g, parent, dims) if group_coords else root
    for key, arr, var in items:
        here = local[key.rsplit("/", 1)[0] if "/" in key else ""]
        unit = var.units if units is None or key.startswith("metrics/") else units.get(
            key, "")
        ds = create_variable(f, key, arr, units=unit, long_name=var.long_name, groups=made,
                             **options)
        attached = []
        for name in var.dims:
            axis = [root["time"]] if name == "time" else []   # the layout's promise: /time
            if here.get(name) is not root.get(name) or name != "time":
                axis.append(here[name])                       # netCDF reads the last one
            attached.append(axis)
        scales.attach(ds, attached, var.dims)
    scales.finish()


class _DimensionTypes:
    """The HDF5 types of the dimension-scale attributes, as ``H5DS`` makes them (copied
    from a scale attached in a scratch in-memory file, made on first use)."""

    def __init__(self):
        self.types = None

    def get(self):
        if self.types is None:
            import h5py
            from h5py import h5ds

            with h5py.File("dimension-types.image", "w", driver="core",
                           backing_store=False) as f:
                s = f.create_dataset("s", data=np.zeros(1))
                h5ds.set_scale(s.id, b"s")
                d = f.create_dataset("d", data=np.zeros(1))
                h5ds.attach_scale(d.id, s.id, 0)
                h5ds.set_label(d.id, 0, b"s")
                self.types = {name: h5py.h5a.open(o.id, name.encode()).get_type().copy()
                              for o, name in ((s, "REFERENCE_LIST"), (d, "DIMENSION_LIST"),
                                              (d, "DIMENSION_LABELS"))}
                self.types["memory"] = {
                    "REFERENCE_LIST": h5py.h5t.py_create(np.dtype(
                        [("dataset", h5py.ref_dtype), ("dimension", "<u4")])),
                    "DIMENSION_LIST": h5py.h5t.py_create(h5py.vlen_dtype(h5py.ref_dtype)),
                    "DIMENSION_LABELS": h5py.h5t.py_create(h5py.string_dtype("ascii")),
                }
        return self.types


_DIM_TYPES = _DimensionTypes()


class _Scales:
    """The dimension scales of one file: made per group, attached to variables, and their
    ``REFERENCE_LIST`` attributes written once at the end (:meth:`finish`)."""

    def __init__(self, f, time: np.ndarray, n: int, n_modes: int, options: dict):
        self.f, self.time, self.n, self.n_modes, self.options = f, time, n, n_modes, options
        self.ids = iter(range(1 << 30))
        self.refs: dict[Any, list[tuple[Any, int]]] = {}   # scale -> [(variable ref, axis)]
        self.ref_of: dict[Any, Any] = {}

    def make(self, group, path: str, dims) -> dict[str, Any]:
        """Dimension scales ``dims`` in ``group``, by name, numbered by ``_Netcdf4Dimid``.

        Each group that holds variables may get its own coordinate variables
        (``/states/time``, ``/states/link``, ...); a variable's axis carries the root scale
        first and its group's scale last (netCDF readers use the last one).
        """
        from h5py import h5ds

        out: dict[str, Any] = {}
        for name in dims:
            if name.startswith("dim"):
                size = int(name[3:])
                ds = create_variable(group, name, np.zeros(size, np.float32), **self.options)
                h5ds.set_scale(ds, f"{NOT_A_VARIABLE}{size:10d}".encode())
            else:
                long_name, unit = DIMENSIONS[name]
                values = (self.time if name == "time"
                          else coordinate_values(name, self.n, self.n_modes))
                ds = create_variable(group, name, values, units=unit or None,
                                     long_name=long_name, **self.options)
                h5ds.set_scale(ds, name.encode())
            set_attr(ds, "_Netcdf4Dimid", np.int32(next(self.ids)))
            out[name] = ds
            self.refs[ds] = []
            self.ref_of[ds] = _ref(ds)
        return out

    def attach(self, ds, scales: list[list[Any]], labels) -> None:
        """Attach ``scales[axis]`` (a list per axis) to ``ds`` and label its axes: one
        ``DIMENSION_LIST`` and one ``DIMENSION_LABELS`` write."""
        import h5py

        if not scales:
            return
        types = _DIM_TYPES.get()
        mem = types["memory"]
        ref = _ref(ds)
        lists = np.empty(len(scales), dtype=object)
        for axis, axis_scales in enumerate(scales):
            lists[axis] = np.array([self.ref_of[s] for s in axis_scales],
                                   dtype=h5py.ref_dtype)
            for s in axis_scales:
                self.refs[s].append((ref, axis))
        space = h5py.h5s.create_simple((len(scales),))
        a = h5py.h5a.create(ds, b"DIMENSION_LIST", types["DIMENSION_LIST"], space)
        a.write(lists, mtype=mem["DIMENSION_LIST"])
        text = np.array([str(x).encode() for x in labels], dtype=h5py.string_dtype("ascii"))
        a = h5py.h5a.create(ds, b"DIMENSION_LABELS", types["DIMENSION_LABELS"], space)
        a.write(text, mtype=mem["DIMENSION_LABELS"])

    def finish(self) -> None:
        """Write each scale's ``REFERENCE_LIST`` (the variables attached to it)."""
        import h5py

        types = _DIM_TYPES.get()
        mtype = types["memory"]["REFERENCE_LIST"]
        dtype = np.dtype([("dataset", h5py.ref_dtype), ("dimension", "<u4")])
        for scale, refs in self.refs.items():
            if not refs:
                continue
            arr = np.empty(len(refs), dtype=dtype)
            for k, (ref, axis) in enumerate(refs):
                arr[k] = (ref, axis)
            a = h5py.h5a.create(scale, b"REFERENCE_LIST", types["REFERENCE_LIST"],
                                h5py.h5s.create_simple((len(refs),)))
            a.write(arr, mtype=mtype)


def _ref(dsid):
    """An object reference to dataset ``dsid`` (``h5py.Reference``)."""
    import h5py

    return h5py.h5r.create(dsid, b".", h5py.h5r.OBJECT)


# ---------------------------------------------------------------------------- templates
# A sweep writes thousands of files of one structure: the same datasets (paths, shapes,
# types), the same units, long names, coordinates and dimension scales; only the data and
# the root and /metrics attributes differ. Creating 50 datasets and 270 attributes costs
# HDF5 several times what writing the data costs, so from the second file of a structure
# on, a process copies the image of that structure (every dataset, attribute and scale made
# once, no data, no root or /metrics attributes) and writes into it the data and the
# attributes of the run. The file is the same to every reader: same objects, names, types,
# attributes and attachments (``tests/io/test_writer_template.py`` compares them object by
# object with a file made the ordinary way).
#: Structures seen once in this process (the second one of a structure builds its template).
_SEEN: dict[tuple, int] = {}
#: Templates of this process by structure (oldest first): ``(image, dataset paths, where
#: their data lies in the image)``.
_TEMPLATES: dict[tuple, tuple[bytes, tuple[str, ...], dict]] = {}
_TEMPLATES_MAX = 8
#: At most this many bytes of templates in a process (a template is a whole file's image).
_TEMPLATE_BYTES = 256 * 2**20


def _plain_array(value) -> np.ndarray:
    """A dataset's data as :func:`create_variable` stores it (booleans as int8, C order)."""
    arr = np.asarray(value)
    if arr.dtype.kind == "b":
        arr = arr.astype(np.int8)
    return arr if arr.flags.c_contiguous else arr.copy(order="C")


def structure_key(time, items: Mapping[str, Any], n: int, n_modes: int,
                  units: Mapping[str, str] | None, options: Mapping[str, Any]) -> tuple | None:
    """What two files must share to be written from one template: the time axis, the
    numbers of links and modes, and per dataset its path, shape, type and unit; ``None``
    for data a template cannot hold (text datasets).

    Parameters
    ----------
    time : ndarray, shape (N,)
    items : dict
        Every dataset (series, static, numeric metrics as ``metrics/<name>``) by path.
    n, n_modes : int
    units : dict or None
        As :func:`write_datasets`.
    options : dict
        Dataset creation options.
    """
    parts = []
    for key, value in items.items():
        arr = np.asarray(value)
        if arr.dtype.kind not in "fiub":
            return None
        unit = None if units is None or key.startswith("metrics/") else units.get(key, "")
        parts.append((key, arr.shape, arr.dtype.str if arr.dtype.kind != "b" else "i1", unit))
    t = np.ascontiguousarray(time, float)
    # the time axis by its digest: a key stays small whatever the number of samples
    return (t.shape, hashlib.sha256(t.tobytes()).digest(), n, n_modes, tuple(parts),
            tuple(sorted(options.items())))


def template_for(key: tuple, build) -> tuple[bytes, tuple[str, ...], dict] | None:
    """The template of structure ``key``: ``None`` the first time a process sees it (the
    file is written the ordinary way), built by ``build()`` (``-> (image, paths)``, the
    image with the data of the file that builds it) the second time, then kept (at most
    :data:`_TEMPLATES_MAX` structures) with where each dataset's data lies in it."""
    hit = _TEMPLATES.get(key)
    if hit is not None:
        return hit
    if _SEEN.get(key) != 1:   # first seen, or too large for a template (2)
        while key not in _SEEN and len(_SEEN) >= 64:
            _SEEN.pop(next(iter(_SEEN)))
        _SEEN.setdefault(key, 1)
        return None
    image, paths = build()
    hit = (image, paths, _places(image, paths))
    if len(image) > _TEMPLATE_BYTES // 4:   # a long run: not worth the memory
        _SEEN[key] = 2
        return hit
    while _TEMPLATES and (len(_TEMPLATES) >= _TEMPLATES_MAX or sum(
            len(v[0]) for v in _TEMPLATES.values()) + len(hit[0]) > _TEMPLATE_BYTES):
        _TEMPLATES.pop(next(iter(_TEMPLATES)))
    _TEMPLATES[key] = hit
    return hit


def fletcher32(chunks: np.ndarray) -> np.ndarray:
    """HDF5's fletcher32 checksum (``H5_checksum_fletcher32``) of each row of bytes: the
    data as big-endian 16-bit words (an odd last byte as the high byte of one), summed in
    blocks of 360 words with the sums folded to 16 bits after each block, in 32-bit
    unsigned arithmetic. Compiled when numba is there, else the same loop in Python.

    Parameters
    ----------
    chunks : ndarray of uint8, shape (k, nbytes)

    Returns
    -------
    ndarray of int64, shape (k,)
        The checksums (what the filter stores after a chunk, little-endian 32 bits).
    """
    rows = np.ascontiguousarray(chunks, dtype=np.uint8)
    k, n = rows.shape
    compiled = _checksummer()
    buf = np.zeros((k, n + 4), np.uint8 if compiled is not None else np.int64)
    buf[:, :n] = rows     # (in Python the sums need wider integers than uint8)
    (compiled or _fletcher32_into_loop)(buf.reshape(-1), np.arange(k, dtype=np.int64) * (
        n + 4), np.full(k, n, np.int64))
    return buf[:, n:].astype(np.uint8).copy().view("<u4").ravel().astype(np.int64)


class _Place:
    """Where a dataset's data lies in a template's image: ``dtype`` and shape as stored,
    and either the chunk shape and the byte offset of each chunk (``chunks``, in the C
    order of the chunk grid; every chunk stored whole, its fletcher32 checksum after it)
    or the byte ``offset`` of a contiguous dataset's data."""

    __slots__ = ("dtype", "shape", "chunk", "chunks", "offset", "runs", "nbytes")

    def __init__(self, dtype, shape, chunk=None, chunks=(), offset=None, runs=()):
        self.dtype, self.shape, self.chunk = dtype, shape, chunk
        self.chunks, self.offset = chunks, offset
        #: ``(source byte, image byte, length)``: the data's bytes (C order) in the image;
        #: None: put chunk by chunk (:func:`_chunk_rows`)
        self.runs = runs
        #: bytes of one chunk (0 for a contiguous dataset)
        self.nbytes = 0 if chunk is None else dtype.itemsize * int(np.prod(chunk))


def _places(image: bytes, paths: tuple[str, ...]) -> dict[str, _Place]:
    """Where the data of each dataset of ``paths`` lies in ``image`` (those whose bytes can
    be written straight into a copy of it: contiguous datasets, and chunked ones whose
    only filter is fletcher32 and whose stored checksums this module computes the same);
    the others are written through HDF5 (:func:`fill_template`)."""
    out: dict[str, _Place] = {}
    if not paths or _checksummer() is None:
        return out   # pure Python checksums: HDF5 is faster
    h5py = _T.setup().h5py
    fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    fapl.set_fapl_core(backing_store=False)
    fapl.set_file_image(image)
    fid = h5py.h5f.open(b"template.image", h5py.h5f.ACC_RDONLY, fapl=fapl)
    mem = np.frombuffer(image, np.uint8)
    try:
        for path in paths:
            ds = h5py.h5d.open(fid, path.encode())
            dtype = ds.dtype
            shape = ds.shape
            if dtype.kind not in "fiu" or not shape or 0 in shape:
                if dtype.kind in "fiu" and shape == () and ds.get_offset() is not None:
                    out[path] = _Place(dtype, shape, offset=ds.get_offset(), runs=(
                        (0, ds.get_offset(), dtype.itemsize),))
                continue
            dcpl = ds.get_create_plist()
            if dcpl.get_layout() == h5py.h5d.CONTIGUOUS:
                size = dtype.itemsize * int(np.prod(shape))
                if ds.get_offset() is not None and ds.get_storage_size() == size:
                    out[path] = _Place(dtype, shape, offset=ds.get_offset(),
                                       runs=((0, ds.get_offset(), size),))
                continue
            if dcpl.get_layout() != h5py.h5d.CHUNKED or dcpl.get_nfilters() != 1 or (
                    dcpl.get_filter(0)[0] != h5py.h5z.FILTER_FLETCHER32):
                continue
            chunk = dcpl.get_chunk()
            nbytes = dtype.itemsize * int(np.prod(chunk))
            grid = int(np.prod([-(-s // c) for s, c in zip(shape, chunk, strict=True)]))
            if ds.get_num_chunks() != grid:
                continue
            chunks = []
            for i in range(grid):
                info = ds.get_chunk_info(i)
                if info.filter_mask != 0 or info.size != nbytes + 4:
                    break
                chunks.append((info.chunk_offset, info.byte_offset))
            else:
                chunks.sort()     # the chunks in the order of their grid (C order)
                rows = np.stack([mem[a:a + nbytes] for _, a in chunks])
                stored = np.stack([mem[a + nbytes:a + nbytes + 4] for _, a in chunks])
                data = np.zeros(shape, dtype)
                ds.read(h5py.h5s.ALL, h5py.h5s.ALL, data)
                # the stored checksums are the ones computed here, and the chunks are the
                # data in chunk order, zero past the edges, as _chunk_rows makes them
                starts = tuple(a for _, a in chunks)
                runs = _runs(shape, dtype.itemsize, chunk, starts)
                if np.array_equal(fletcher32(rows), stored.view("<u4").ravel()) and (
                        np.array_equal(_chunk_rows(data, chunk), rows)) and (
                        runs is None or _runs_rebuild(mem, runs, data, starts, nbytes)):
                    out[path] = _Place(dtype, shape, chunk, starts, runs=runs)
    finally:
        fid.close()
    return out


def _chunk_rows(arr: np.ndarray, chunk: tuple[int, ...]) -> np.ndarray:
    """The chunks of ``arr`` as HDF5 stores them: one row of bytes each, in the C order of
    the chunk grid, each chunk whole in C order, zero past the array's edges."""
    grid = [-(-s // c) for s, c in zip(arr.shape, chunk, strict=True)]
    padded = np.zeros([g * c for g, c in zip(grid, chunk, strict=True)], arr.dtype)
    padded[tuple(slice(0, s) for s in arr.shape)] = arr
    split = padded.reshape([x for g, c in zip(grid, chunk, strict=True) for x in (g, c)])
    nd = arr.ndim
    order = [*range(0, 2 * nd, 2), *range(1, 2 * nd, 2)]
    return np.ascontiguousarray(split.transpose(order)).reshape(
        int(np.prod(grid)), -1).view(np.uint8)


def _runs(shape: tuple[int, ...], itemsize: int, chunk: tuple[int, ...],
          starts: tuple[int, ...]) -> tuple[tuple[int, int, int], ...] | None:
    """Where the bytes of an array of ``shape`` lie in an image whose chunks (``chunk``
    shape, in the C order of the chunk grid) start at ``starts``: maximal runs
    ``(source byte, image byte, length)`` of bytes contiguous in both (a chunk that spans
    the trailing axes is one run); None when there are more runs than twice the chunks
    (a chunk that cuts the trailing axes: the data is put chunk by chunk then,
    :func:`_chunk_rows`)."""
    idx = np.indices(shape).reshape(len(shape), -1)         # every element, C order
    grid = [-(-s // c) for s, c in zip(shape, chunk, strict=True)]
    which = np.ravel_multi_index(tuple(idx // np.array(chunk)[:, None]), grid)
    local = np.ravel_multi_index(tuple(idx % np.array(chunk)[:, None]), chunk)
    dst = np.asarray(starts, np.int64)[which] + local * itemsize
    cut = np.flatnonzero(np.diff(dst) != itemsize) + 1
    if len(cut) + 1 > 2 * max(len(starts), 1):
        return None
    first = np.concatenate([[0], cut])
    last = np.concatenate([cut, [dst.size]])
    return tuple((int(a) * itemsize, int(dst[a]), int(b - a) * itemsize)
                 for a, b in zip(first, last, strict=True))


def _runs_rebuild(mem: np.ndarray, runs, data: np.ndarray, starts, nbytes: int) -> bool:
    """Whether the chunks of ``mem`` at ``starts`` (``nbytes`` each) are exactly ``data``
    put at ``runs`` into zeroed chunks (the runs are where the template's data lies)."""
    copy = mem.copy()
    for a in starts:
        copy[a:a + nbytes] = 0
    raw = np.ascontiguousarray(data).reshape(-1).view(np.uint8)
    for src, dst, n in runs:
        copy[dst:dst + n] = raw[src:src + n]
    return all(np.array_equal(copy[a:a + nbytes], mem[a:a + nbytes]) for a in starts)


def _fletcher32_into_loop(mem, starts, nbytes):
    """Store after each chunk of ``mem`` (uint8; chunk ``r`` is ``nbytes[r]`` bytes from
    ``starts[r]``) its fletcher32 checksum, little-endian: HDF5's
    ``H5_checksum_fletcher32``, the C loop as written (compiled by :func:`_checksummer`)."""
    for r in range(starts.shape[0]):
        a = starts[r]
        size = nbytes[r]
        s1 = 0
        s2 = 0
        i = a
        left = size // 2
        while left > 0:
            n = 360 if left > 360 else left
            left -= n
            for _ in range(n):
                s1 = (s1 + ((mem[i] << 8) | mem[i + 1])) & 0xFFFFFFFF
                s2 = (s2 + s1) & 0xFFFFFFFF
                i += 2
            s1 = (s1 & 0xFFFF) + (s1 >> 16)
            s2 = (s2 & 0xFFFF) + (s2 >> 16)
        if size % 2:
            s1 = (s1 + (mem[a + size - 1] << 8)) & 0xFFFFFFFF
            s2 = (s2 + s1) & 0xFFFFFFFF
            s1 = (s1 & 0xFFFF) + (s1 >> 16)
            s2 = (s2 & 0xFFFF) + (s2 >> 16)
        s1 = (s1 & 0xFFFF) + (s1 >> 16)
        s2 = (s2 & 0xFFFF) + (s2 >> 16)
        v = (s2 << 16) | s1
        e = a + size
        mem[e] = v & 0xFF
        mem[e + 1] = (v >> 8) & 0xFF
        mem[e + 2] = (v >> 16) & 0xFF
        mem[e + 3] = (v >> 24) & 0xFF


_CHECKSUMMER: list = []


def _checksummer():
    """:func:`_fletcher32_into_loop` compiled (numba's disk cache, as the model kernels),
    or None without numba (``FLEXRUN_JIT=0``): templates then have no places
    (:func:`_places`) and files are filled through HDF5 alone."""
    if not _CHECKSUMMER:
        from flexrun.models._compile import numba_or_none

        numba = numba_or_none()
        _CHECKSUMMER.append(None if numba is None else
                            numba.njit(cache=True, nogil=True)(_fletcher32_into_loop))
    return _CHECKSUMMER[0]


def _fill_bytes(mem: np.ndarray, places: Mapping[str, _Place], items: Mapping[str, Any]
                ) -> list[str]:
    """Write the data of ``items`` into ``mem`` (a writable copy of a template's image) at
    their ``places`` (each place's byte runs: a copy per chunk), then every written
    chunk's checksum (one compiled call); returns the paths left to write through HDF5
    (no place, or data of another shape or type than the template's)."""
    rest = []
    starts: list[int] = []
    sizes: list[int] = []
    for path, value in items.items():
        place = places.get(path)
        arr = value if type(value) is np.ndarray else np.asarray(value)
        if arr.dtype.kind == "b" or not arr.flags.c_contiguous:
            arr = _plain_array(arr)
        if place is None or arr.shape != place.shape or arr.dtype != place.dtype:
            rest.append(path)
            continue
        if place.runs is not None:
            raw = arr.reshape(-1).view(np.uint8)
            for src, dst, n in place.runs:
                mem[dst:dst + n] = raw[src:src + n]
        else:
            rows = _chunk_rows(arr, place.chunk)
            for at, row in zip(place.chunks, rows, strict=True):
                mem[at:at + place.nbytes] = row
        if place.chunk is not None:
            starts.extend(place.chunks)
            sizes.extend([place.nbytes] * len(place.chunks))
    if starts:
        _checksummer()(mem, np.array(starts, np.int64), np.array(sizes, np.int64))
    return rest


def fill_template(template: tuple[bytes, tuple[str, ...], dict], items: Mapping[str, Any],
                  attrs: Mapping[str, Any], metric_attrs: Mapping[str, Any]) -> bytes:
    """The image of a file: ``template`` with the data of ``items`` (by dataset path, as
    :func:`structure_key` saw them) and the root and ``/metrics`` attributes written.

    The data goes straight into a copy of the template's image where the template says it
    lies (each chunk's bytes and its fletcher32 checksum, :func:`fletcher32`): HDF5 spends
    most of a write on its chunk and filter machinery (about 0.1 ms a chunk). HDF5 then
    writes the attributes (and any dataset without a place) into that copy. The bytes of
    every chunk are those HDF5 writes (``tests/io/test_writer_fill.py`` compares them).

    From the third file of one structure whose attributes have the same names, types and
    sizes (text of the same length in bytes), the attributes' values too are put straight
    into the image where HDF5 put them (:class:`_AttrPlan`): the file is then the very
    bytes HDF5 writes, without HDF5.

    Returns
    -------
    bytes
        The whole file.
    """
    image, paths, places = template
    data = {key: items[key] for key in paths}
    values = _attr_values(attrs, metric_attrs)
    plan = None if values is None else _attr_plan(template, values[0])
    if plan is not None:
        mem = plan.image.copy()
        rest = _fill_bytes(mem, places, data)
        if not any(np.asarray(data[k]).size for k in rest):
            plan.put(mem, values[1])
            return mem.tobytes()
    out = _hdf5_fill(template, data, attrs, metric_attrs)
    if values is not None and plan is None:
        _learn_plan(template, values, out, data, attrs, metric_attrs)
    return out


def _hdf5_fill(template, data: Mapping[str, Any], attrs: Mapping[str, Any],
               metric_attrs: Mapping[str, Any]) -> bytes:
    """:func:`fill_template` with the attributes written by HDF5."""
    t = _T.setup()
    h5py = t.h5py
    image, paths, places = template
    mem = np.frombuffer(image, np.uint8).copy()
    rest = _fill_bytes(mem, places, data)
    fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    fapl.set_fapl_core(backing_store=False)
    fapl.set_file_image(mem)
    fid = h5py.h5f.open(b"template.image", h5py.h5f.ACC_RDWR, fapl=fapl)
    try:
        for key in rest:
            arr = _plain_array(data[key])
            if not arr.size:
                continue
            ds = h5py.h5d.open(fid, key.encode())
            tid = t.number(arr.dtype)
            ds.write(h5py.h5s.ALL, h5py.h5s.ALL, arr, mtype=tid)
        for k, v in attrs.items():
            set_attr(fid, k, v)
        if metric_attrs:
            g = h5py.h5g.open(fid, b"metrics")
            for k, v in metric_attrs.items():
                set_attr(g, k, v)
            del g
        h5py.h5f.flush(fid)
        return fid.get_file_image()
    finally:
        fid.close()


# ---------------------------------------------------------------------------- attributes
# The root and /metrics attributes of a sweep's files differ in their values only: the
# same names in the same order, the same types and shapes, text of lengths that repeat
# (the run id, the config's TOML whose numbers have a few lengths). HDF5 lays a file out by
# sizes, never by values, so two files whose attributes have the same sizes are the same
# bytes but for the values: a number inline in its attribute message, a text in the
# global heap. A plan records where each value lies in a file HDF5 made, learnt from two
# files HDF5 filled with different values of the same sizes, and kept only when putting
# the second file's values into the first gives the second byte for byte.
class _AttrPlan:
    """Where the attribute values of one structure and one attribute key lie in a file
    image: ``image`` (a file HDF5 filled, as uint8), ``spans`` ``(offset, length)`` in the
    order of :func:`_attr_values` (empty values have none), ``base`` the template."""

    __slots__ = ("image", "spans", "base")

    def __init__(self, image: np.ndarray, spans: tuple, base: bytes):
        self.image, self.spans, self.base = image, spans, base

    def put(self, mem: np.ndarray, raw: list[bytes]) -> None:
        """Write the values ``raw`` (as :func:`_attr_values` encodes them) into ``mem``."""
        for (at, n), b in zip(self.spans, raw, strict=True):
            if n:
                mem[at:at + n] = np.frombuffer(b, np.uint8)


#: Attribute plans by (template id, attribute key), oldest first; a plan holds its template
#: (so the id is not another's while it lives).
_PLANS: dict[tuple, _AttrPlan | None] = {}
#: (template id, attribute key) seen once: the second file of that key learns the plan.
_PLAN_SEEN: dict[tuple, None] = {}
_PLANS_MAX = 64
#: At most this many bytes of plan images in a process.
_PLAN_BYTES = 64 * 2**20


_F8 = struct.Struct("<d")
_I8 = struct.Struct("<q")


def _attr_values(attrs: Mapping[str, Any], metric_attrs: Mapping[str, Any]
                 ) -> tuple[tuple, list[bytes]] | None:
    """The attribute key (names, kinds, types, shapes and sizes in bytes, in writing
    order) and the values' stored bytes, as :func:`set_attr` writes them: text as UTF-8,
    numbers and arrays of numbers in their numpy type. ``None`` for a value that
    :func:`set_attr` does not write that way (it goes through h5py)."""
    key = []
    raw = []
    for where, mapping in ((0, attrs), (1, metric_attrs)):
        for name, value in mapping.items():
            t = type(value)
            if t is float:    # as np.asarray(value) stores it, without the array
                raw.append(_F8.pack(value))
                key.append((where, name, "<f8", ()))
                continue
            if t is int and -2**63 <= value < 2**63:
                raw.append(_I8.pack(value))
                key.append((where, name, "<i8", ()))
                continue
            if isinstance(value, str):
                try:
                    b = value.encode("utf-8")
                except UnicodeEncodeError:
                    return None
                key.append((where, name, "s", len(b)))
            else:
                arr = np.asarray(value)
                if arr.dtype.kind not in "fiub":
                    return None
                b = arr.tobytes()   # C order (h5py writes a strided array so)
                key.append((where, name, arr.dtype.str, arr.shape))
            raw.append(b)
    return tuple(key), raw


def _attr_plan(template, key: tuple) -> _AttrPlan | None:
    """The plan of ``template`` for attribute key ``key``, if one was learnt."""
    plan = _PLANS.get((id(template[0]), key))
    return plan if plan is not None and plan.base is template[0] else None


def _other_values(key: tuple, raw: list[bytes], rng) -> list[bytes]:
    """Values of the sizes of ``raw`` that differ from them in every byte: text as ASCII
    letters and digits, booleans negated, other numbers as random bytes."""
    letters = np.frombuffer(b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789",
                            np.uint8)
    out = []
    for (_, _, kind, _), b in zip(key, raw, strict=True):
        old = np.frombuffer(b, np.uint8)
        if kind == "s":
            new = letters[rng.integers(0, len(letters), old.size)]
            clash = new == old
            new[clash] = np.where(old[clash] == letters[0], letters[1], letters[0])
        elif kind == "|b1":
            new = (old == 0).astype(np.uint8)
        else:
            new = (old ^ rng.integers(1, 256, old.size).astype(np.uint8)).astype(np.uint8)
        out.append(new.tobytes())
    return out


def _decoded_values(key: tuple, raw: list[bytes]) -> tuple[dict, dict]:
    """Root and ``/metrics`` attributes with the values ``raw`` (the inverse of
    :func:`_attr_values`)."""
    out: tuple[dict, dict] = ({}, {})
    for (where, name, kind, shape), b in zip(key, raw, strict=True):
        out[where][name] = b.decode("utf-8") if kind == "s" else np.frombuffer(
            b, np.dtype(kind)).reshape(shape).copy()
    return out


def _locate(first: bytes, second: bytes, raw: list[bytes], other: list[bytes]
            ) -> list[tuple[int, int]] | None:
    """Where each value lies: the bytes in which ``first`` and ``second`` differ form runs,
    each made of whole values next to each other (``raw`` in ``first``, ``other`` in
    ``second``: they differ in every byte); a run's values are matched from its start. None
    when a run or a value is not accounted for. Empty values have the span ``(0, 0)``."""
    diff = np.flatnonzero(np.frombuffer(first, np.uint8) != np.frombuffer(second, np.uint8))
    if not diff.size:
        return None
    cut = np.flatnonzero(np.diff(diff) != 1) + 1
    starts = diff[np.concatenate([[0], cut])].tolist()
    ends = (diff[np.concatenate([cut - 1, [diff.size - 1]])] + 1).tolist()
    left = {i for i, b in enumerate(raw) if b}
    spans: list[tuple[int, int]] = [(0, 0)] * len(raw)
    for at, end in zip(starts, ends, strict=True):
        while at < end:
            for i in left:
                n = len(raw[i])
                if at + n <= end and second[at:at + n] == other[i] and (
                        first[at:at + n] == raw[i]):
                    spans[i] = (at, n)
                    left.discard(i)
                    at += n
                    break
            else:
                return None
    return None if left else spans


def _learn_plan(template, values: tuple[tuple, list[bytes]], image: bytes,
                data: Mapping[str, Any], attrs: Mapping[str, Any],
                metric_attrs: Mapping[str, Any]) -> None:
    """Learn the plan of ``template`` for the attribute key of ``values``, from the file
    just filled by HDF5 (``image``) and a second one HDF5 fills with other values of the
    same sizes: each value is found at the one place where the first file holds it and
    the second holds its other value; the plan is kept (else ``None``, never tried again)
    only if the first file with the second's values put in is the second byte for byte.
    The second time a key is seen (the first is only noted). One thread at a time (a Dask
    worker may write from several)."""
    with _PLAN_LOCK:
        _learn_plan_locked(template, values, image, data, attrs, metric_attrs)


_PLAN_LOCK = threading.Lock()


def _learn_plan_locked(template, values, image, data, attrs, metric_attrs) -> None:
    key, raw = values
    slot = (id(template[0]), key)
    if slot in _PLANS:
        return
    if slot not in _PLAN_SEEN:
        while len(_PLAN_SEEN) >= 256:
            _PLAN_SEEN.pop(next(iter(_PLAN_SEEN)))
        _PLAN_SEEN[slot] = None
        return
    _PLAN_SEEN.pop(slot, None)
    rng = np.random.default_rng(len(image))
    other = _other_values(key, raw, rng)
    second = _hdf5_fill(template, data, *_decoded_values(key, other))
    plan = None
    if len(second) == len(image):
        x = np.frombuffer(image, np.uint8)
        spans = _locate(image, second, raw, other)
        if spans is not None:
            candidate = _AttrPlan(x.copy(), tuple(spans), template[0])
            check = candidate.image.copy()
            candidate.put(check, other)
            if check.tobytes() == second:
                plan = candidate
    while len(_PLANS) >= _PLANS_MAX or _PLANS and sum(
            p.image.nbytes for p in _PLANS.values() if p is not None) + len(
            image) > _PLAN_BYTES:
        _PLANS.pop(next(iter(_PLANS)))
    _PLANS[slot] = plan
