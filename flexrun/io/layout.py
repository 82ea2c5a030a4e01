"""The result file layout (schema 1) as data: every dataset's dimensions, unit and long name.

One table describes the layout for the writer (:mod:`flexrun.io.hdf5`), the in-memory
xarray conversion (:mod:`flexrun.results`) and the series export, so that a netCDF tool,
``xarray.open_datatree(path, engine="h5netcdf")`` and flexrun's own readers all see the
same named axes::

    /time   (time,)  s          dimension scale, coordinate variable
    /link   (link,)  1..n       dimension scale, coordinate variable
    /joint  (joint,) 1..n
    /mode   (mode,)  1..n_m
    /xy     (xy,)    "x", "y"
    /states/q  (time, link, mode) m        ... every other dataset: see :data:`VARIABLES`

netCDF-4 conventions followed (what netCDF-C and h5netcdf read): a dimension is an HDF5
dimension scale whose ``NAME`` is the dimension name, with an ``_Netcdf4Dimid`` attribute
(int32) giving its order; a variable names its dimensions by attaching the scales to each
axis (``DIMENSION_LIST``); every axis of every dataset has a scale (a mix of labelled and
unlabelled axes is what netCDF readers refuse). Dimension scales live in the root group,
so every group sees them (netCDF dimension scoping looks up the parent groups).

:func:`create_variable` is the one place where datasets of a result file are created.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from flexrun.catalogue import metric_info as _catalogue

__all__ = ["DIMENSIONS", "Variable", "VARIABLES", "variable_info", "metric_info",
           "coordinate_values", "is_dimension_path", "create_variable", "write_datasets",
           "set_attr"]

#: The named axes of a result: name -> (long name, unit of its coordinate values).
DIMENSIONS: dict[str, tuple[str, str]] = {
    "time": ("time", "s"),
    "link": ("link number, 1..n from the base", "-"),
    "joint": ("joint number, 1..n from the base (joint i drives link i)", "-"),
    "mode": ("assumed-mode number, 1..n_m per link", "-"),
    "xy": ("Cartesian component in the base frame", ""),
}
#: NAME of a netCDF dimension without coordinate values (netCDF-C's own marker text).
_NOT_A_VARIABLE = "This is a netCDF dimension but not a netCDF variable."


@dataclass(frozen=True)
class Variable:
    """One dataset of the layout.

    Attributes
    ----------
    dims : tuple of str
        Dimension names of its axes, in order.
    units : str
        ``"-"`` for a dimensionless quantity.
    long_name : str
    """

    dims: tuple[str, ...]
    units: str
    long_name: str


def _v(dims: str, units: str, long_name: str) -> Variable:
    return Variable(tuple(dims.split()), units, long_name)


#: Every dataset of the layout by path (spec: paths, shapes and units are the contract).
#: Long names are short (axis labels); the meaning of each quantity: docs/model.md.
VARIABLES: dict[str, Variable] = {
    "time": _v("time", "s", "time"),
    "inputs/torque": _v("time joint", "N m", "joint torque"),
    "states/theta": _v("time link", "rad", "link angle"),
    "states/theta_dot": _v("time link", "rad/s", "link angle rate"),
    "states/alpha": _v("time joint", "rad", "rotor angle"),
    "states/alpha_dot": _v("time joint", "rad/s", "rotor angle rate"),
    "states/q": _v("time link mode", "m", "modal coordinate"),
    "states/q_dot": _v("time link mode", "m/s", "modal coordinate rate"),
    "outputs/tip_deflection": _v("time link", "m", "tip deflection"),
    "outputs/joint_deflection": _v("time joint", "rad", "joint deflection"),
    "outputs/end_effector": _v("time xy", "m", "end-effector position"),
    "outputs/energy/kinetic": _v("time", "J", "kinetic energy"),
    "outputs/energy/potential": _v("time", "J", "potential energy"),
    "outputs/energy/input_work": _v("time", "J", "input work"),
    "outputs/energy/dissipated": _v("time", "J", "dissipated work"),
    "reference/theta_d": _v("time link", "rad", "reference link angle"),
    "reference/theta_dot_d": _v("time link", "rad/s", "reference link angle rate"),
    "reference/theta_plan": _v("time link", "rad", "planned link angle"),
    "reference/theta_dot_plan": _v("time link", "rad/s", "planned link angle rate"),
    "reference/end_effector_d": _v("time xy", "m", "reference end-effector position"),
    "modes/beta": _v("link mode", "1/m", "mode wavenumber"),
    "modes/omega": _v("link mode", "rad/s", "natural frequency"),
    "modes/phi_tip": _v("link mode", "-", "mode shape at the tip"),
    "modes/phi_tip_slope": _v("link mode", "1/m", "mode slope at the tip"),
}


def variable_info(path: str, shape: tuple[int, ...] | None = None, n: int | None = None,
                  n_modes: int | None = None) -> Variable:
    """The layout entry of ``path``; for a dataset the layout does not list, a fallback.

    The fallback (a plugin's extra series, or a listed path of another rank) takes its
    dimensions from the shape: ``time`` first under ``inputs/``, ``states/``, ``outputs/``
    and ``reference/``, then ``link`` for an axis of length ``n``, ``mode`` for length
    ``n_modes``, ``xy`` for a last axis of length 2, else ``dim<k>`` (a dimension of
    length k without coordinates). Its unit is ``""`` (unknown).
    """
    info = VARIABLES.get(path.strip("/"))
    if info is not None and (shape is None or len(info.dims) == len(shape)):
        return info
    dims: list[str] = []
    timed = path.strip("/").split("/", 1)[0] in ("inputs", "states", "outputs", "reference")
    shape = tuple(shape or ())
    for axis, size in enumerate(shape):
        if axis == 0 and timed:
            name = "time"
        elif size == n and "link" not in dims:
            name = "link"
        elif size == n_modes and "mode" not in dims:
            name = "mode"
        elif size == 2 and axis == len(shape) - 1 and "xy" not in dims:
            name = "xy"
        else:
            name = f"dim{size}"
        dims.append(name)
    long_name = info.long_name if info else path.rsplit("/", 1)[-1].replace("_", " ")
    return Variable(tuple(dims), info.units if info else "", long_name)


def metric_info(name: str, value: Any) -> Variable:
    """Dimensions, unit and long name of metric ``name`` holding ``value``.

    Units and the link/joint axis come from the metric catalogue
    (:func:`flexrun.catalogue.metric_info`); a vector metric it does not list is per link.
    """
    info = _catalogue(name, value)
    if isinstance(value, str | bytes) or np.ndim(value) == 0:
        dims: tuple[str, ...] = ()
    else:
        dims = (info.per if info.per in ("link", "joint") else "link",)
        dims += tuple(f"dim{s}" for s in np.shape(value)[1:])
    return Variable(dims, info.unit, info.description)


def coordinate_values(name: str, n: int, n_modes: int) -> np.ndarray | None:
    """Coordinate values of dimension ``name`` (``None`` for time and ``dim<k>``)."""
    if name in ("link", "joint"):
        return np.arange(1, n + 1, dtype=np.int32)
    if name == "mode":
        return np.arange(1, n_modes + 1, dtype=np.int32)
    if name == "xy":
        return np.array(["x", "y"], dtype=object)
    return None


def is_dimension_path(path: str) -> bool:
    """Whether ``path`` is a coordinate dataset other than ``/time``.

    These are ``/link``, ``/joint``, ``/mode``, ``/xy`` and each group's own copies
    (``/states/time``, ``/states/link``, ...), and ``dim<k>`` dimensions.
    """
    path = path.strip("/")
    name = path.rsplit("/", 1)[-1]
    return path != "time" and (name in DIMENSIONS or re.fullmatch(r"dim\d+", name) is not None)


# ---------------------------------------------------------------------------- writing
# Result files are written through h5py's low-level API (h5d, h5a, h5ds): the same file as
# the high-level calls make (same types, attributes and dimension scales), at about half
# the cost; a sweep writes hundreds of them.
class _VstrTypes:
    """The file type (variable-length UTF-8) and memory type (Python objects) of a string
    attribute, made on first use (h5py is imported lazily)."""

    def __iter__(self):
        import h5py

        if not hasattr(self, "pair"):
            self.pair = (h5py.h5t.py_create(h5py.string_dtype(), logical=True),
                         h5py.h5t.py_create(h5py.string_dtype()))
        return iter(self.pair)


_VSTR = _VstrTypes()


def set_attr(obj, name: str, value) -> None:
    """``obj.attrs[name] = value`` for a new attribute, through the low-level API.

    ``str`` becomes a variable-length UTF-8 scalar and numbers or arrays of numbers keep
    numpy's type, as h5py's own ``attrs`` would write them; anything else goes through
    ``attrs``.
    """
    import h5py

    oid = obj.id if hasattr(obj, "id") else obj
    if isinstance(value, str):
        arr = np.array(value, dtype=h5py.string_dtype())
        tid, mtid = _VSTR
    else:
        arr = np.asarray(value)
        if arr.dtype.kind not in "fiub" or not arr.flags.c_contiguous:
            h5py.AttributeManager(h5py.Group(oid) if isinstance(oid, h5py.h5g.GroupID)
                                  else h5py.Dataset(oid))[name] = value
            return
        tid = mtid = h5py.h5t.py_create(arr.dtype, logical=True)
    attr = h5py.h5a.create(oid, name.encode(), tid, h5py.h5s.create_simple(arr.shape))
    attr.write(arr, mtype=mtid)


def _dcpl(arr: np.ndarray, options: dict):
    """Dataset creation properties: chunked (h5py's chunk guess) with the requested filters
    (``fletcher32``, ``compression="gzip"``, ``compression_opts``, ``shuffle``)."""
    import h5py
    from h5py._hl.filters import guess_chunk

    dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
    dcpl.set_obj_track_times(False)          # as h5py: no timestamps, reproducible bytes
    dcpl.set_fill_time(h5py.h5d.FILL_TIME_NEVER)   # every dataset is written whole at once
    if not options or arr.ndim == 0 or arr.size == 0:
        return dcpl
    dcpl.set_chunk(guess_chunk(arr.shape, None, arr.dtype.itemsize))
    if options.get("shuffle"):
        dcpl.set_shuffle()
    if options.get("compression") == "gzip":
        dcpl.set_deflate(int(options.get("compression_opts", 4)))
    if options.get("fletcher32"):
        dcpl.set_fletcher32()
    unknown = set(options) - {"shuffle", "compression", "compression_opts", "fletcher32"}
    if unknown:
        raise ValueError(f"unsupported dataset options {sorted(unknown)}")
    return dcpl


def create_variable(parent, path: str, data, *, units: str | None = None,
                    long_name: str | None = None, **options):
    """Create dataset ``path`` under ``parent`` (an open h5py file or group).

    The one place where the datasets of a result file are made: creation options
    (``fletcher32``, ``compression="gzip"``, ``compression_opts``, ``shuffle``) apply to
    arrays of numbers. Strings are stored as variable-length UTF-8, booleans as int8
    (netCDF has no boolean type).

    Returns
    -------
    h5py.Dataset
    """
    import h5py

    arr = np.asarray(data)
    if arr.dtype.kind in "OUS":
        ds = parent.create_dataset(path, data=np.asarray(arr, dtype=h5py.string_dtype()))
    else:
        if arr.dtype.kind == "b":
            arr = arr.astype(np.int8)
        arr = arr if arr.flags.c_contiguous else arr.copy(order="C")   # (keeps 0-d)
        *groups, name = path.split("/")
        loc = parent.require_group("/".join(groups)) if groups else parent
        tid = h5py.h5t.py_create(arr.dtype, logical=True)
        space = (h5py.h5s.create(h5py.h5s.SCALAR) if arr.ndim == 0
                 else h5py.h5s.create_simple(arr.shape))
        dsid = h5py.h5d.create(loc.id, name.encode(), tid, space, dcpl=_dcpl(arr, options))
        if arr.size:
            dsid.write(h5py.h5s.ALL, h5py.h5s.ALL, arr, mtype=tid)
        ds = h5py.Dataset(dsid)
    if units is not None:
        set_attr(ds, "units", units)
    if long_name is not None:
        set_attr(ds, "long_name", long_name)
    return ds


def write_datasets(f, time, series: Mapping[str, Any], static: Mapping[str, Any],
                   metrics: Mapping[str, Any], n: int, n_modes: int,
                   units: Mapping[str, str] | None = None, **options) -> None:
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
    **options
        Creation options of the numeric datasets (see :func:`create_variable`).
    """
    from h5py import h5ds

    items: list[tuple[str, np.ndarray, Variable]] = []
    for key, arr in series.items():
        arr = np.asarray(arr)
        items.append((key, arr, variable_info(key, arr.shape, n, n_modes)))
    for key, arr in static.items():
        arr = np.asarray(arr)
        items.append((key, arr, variable_info(key, arr.shape, n, n_modes)))
    for key, value in metrics.items():
        value = value if isinstance(value, str) else np.asarray(value)
        items.append((f"metrics/{key}", value, metric_info(key, value)))
    time = np.asarray(time, float)
    ids = iter(range(1 << 30))
    root = _write_scales(f, f, list(DIMENSIONS), time, n, n_modes, ids, options)
    groups: dict[str, list[str]] = {}
    for key, _, var in items:
        parent = key.rsplit("/", 1)[0] if "/" in key else ""
        used = groups.setdefault(parent, [])
        used += [d for d in var.dims if d not in used]
    local = {"": root}
    for parent, dims in groups.items():
        if parent:
            g = f.require_group(parent)
            local[parent] = _write_scales(f, g, dims, time, n, n_modes, ids, options)
    for key, arr, var in items:
        scales = local[key.rsplit("/", 1)[0] if "/" in key else ""]
        unit = var.units if units is None or key.startswith("metrics/") else units.get(
            key, "")
        ds = create_variable(f, key, arr, units=unit, long_name=var.long_name, **options)
        for axis, name in enumerate(var.dims):
            if name == "time":  # the layout's promise: /time is attached to every time axis
                h5ds.attach_scale(ds.id, root["time"].id, axis)
            if scales.get(name) is not root.get(name):
                h5ds.attach_scale(ds.id, scales[name].id, axis)
            h5ds.set_label(ds.id, axis, name.encode())


def _write_scales(f, group, dims, time: np.ndarray, n: int, n_modes: int, ids,
                  options: dict) -> dict[str, Any]:
    """Dimension scales ``dims`` in ``group``, by name, numbered by ``_Netcdf4Dimid``.

    Each group that holds variables gets its own coordinate variables (``/states/time``,
    ``/states/link``, ...), so ``xarray.open_dataset(path, group=G)`` has coordinates; a
    variable's axis carries the root scale first and its group's scale last (netCDF
    readers use the last one).
    """
    from h5py import h5ds

    scales: dict[str, Any] = {}
    for name in dims:
        if name.startswith("dim"):
            size = int(name[3:])
            ds = create_variable(group, name, np.zeros(size, np.float32), **options)
            h5ds.set_scale(ds.id, f"{_NOT_A_VARIABLE}{size:10d}".encode())
        else:
            long_name, unit = DIMENSIONS[name]
            values = time if name == "time" else coordinate_values(name, n, n_modes)
            ds = create_variable(group, name, values, units=unit or None,
                                 long_name=long_name, **options)
            h5ds.set_scale(ds.id, name.encode())
        set_attr(ds, "_Netcdf4Dimid", np.int32(next(ids)))
        scales[name] = ds
    return scales
