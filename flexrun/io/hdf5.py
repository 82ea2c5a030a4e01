"""HDF5 result files, layout schema 1: the only module that knows the file layout.

One file per run::

    /            attrs: schema = 1, flexrun_version, run_id, config_hash, config_toml (the
                 resolved config as TOML text), model, label, controller, status ("ok" or
                 "failed"), error, created_utc, wall_time_s (the run), compile_time_s (numba
                 compiling kernels during it), solver, solver_nfev /
                 solver_n_steps / solver_message, and the provenance of
                 :func:`flexrun.io.provenance.provenance` (git_commit, git_dirty, config_file,
                 config_git_commit, config_git_dirty, platform, python, numpy, scipy, numba,
                 h5py); with ``[controller.design]`` also design_toml (the design's
                 whole config as TOML text) and design_run_id (its run id); with
                 ``[shaper]`` shaper_times [s] and shaper_amplitudes [-] (its impulses)
    /time        (N,) s, an HDF5 dimension scale attached to the first axis of every series
    /link, /joint, /mode, /xy   coordinates (1..n, 1..n, 1..n_m, "x"/"y"), dimension scales
    /inputs, /states, /outputs, /reference   time series (N, ...), each with ``units`` and
                 ``long_name``, every axis on a named dimension (:mod:`flexrun.results.layout`)
    /modes       beta, omega, phi_tip, phi_tip_slope (link, mode), no time axis
    /metrics     attrs: scalar or per-link summaries (arrays as float, booleans as 0/1);
                 the same values as datasets with ``units`` (scalars, or on link/joint)

Each group also holds its own copies of the coordinates it uses (``/states/time``, ...), so
that netCDF readers (``xarray.open_dataset(path, engine="h5netcdf", group="states")``) see
coordinate values; see :mod:`flexrun.results.layout`.

Everything that reads or writes these files goes through here: :func:`write_file` (the one
writer: results through :func:`write_result`, golden baselines through
:func:`flexrun.io.baseline.write_baseline`), :func:`read_attrs` (root and metric attributes
only, for the store index and run matching) and :func:`read_result` (the whole file).

Writes are atomic and durable: the file is built in memory (HDF5's core driver), then
written with ordinary file I/O under a temporary name in the same directory, fsync'ed and
renamed into place, so an interrupted run never leaves a partial file under the final name
and a full disk or a read-only store is an :class:`~flexrun.errors.StoreError`, not a
crash inside the HDF5 library. Every non-empty numeric dataset carries a fletcher32
checksum, so flipped bytes fail on read; :func:`read_result` reads a file only after
:func:`flexrun.io.validity.inspect_result` found it whole.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from flexrun.config import run_id, to_toml
from flexrun.errors import StoreError
from flexrun.io.atomic import fsync_path, stage_bytes, sync_staged, write_bytes
from flexrun.io.index import Entry, entry_for_result, stored_metric
from flexrun.io.provenance import provenance
from flexrun.io.validity import decode_attr, inspect_result
from flexrun.io.views import to_dataframe, to_xarray
from flexrun.io.writer import (
    fill_template,
    set_attr,
    structure_key,
    template_for,
    write_datasets,
)
from flexrun.results.layout import UNITS, is_dimension_path, variable_info
from flexrun.util.timestamps import utc_timestamp
from flexrun.util.tomlvalues import dumps_parsed, parse_stored_config
from flexrun.version import SCHEMA

__all__ = ["write_result", "write_file", "file_image", "result_attrs", "read_result",
           "read_attrs", "ResultFile", "StagedResult", "stage_result", "sync_results",
           "sync_directory"]



def _number(v: Any) -> Any:
    """A count or measure as a numpy number (ints stay ints), never as text."""
    return np.int64(v) if isinstance(v, int | np.integer) else np.float64(v)


_attr_value = stored_metric  # a metric as stored (arrays as float, ...)


def result_attrs(result) -> dict[str, Any]:
    """The root attributes of the result file of a :class:`flexrun.run.simulate.RunResult`."""
    return _result_attrs(result)[0]


def _result_attrs(result) -> tuple[dict[str, Any], dict]:
    """:func:`result_attrs`, and the stored config as reading ``config_toml`` gives it
    (:func:`flexrun.util.tomlvalues.dumps_parsed`: the text is not parsed back)."""
    toml, parsed = dumps_parsed(result.config.resolved())
    a: dict[str, Any] = {
        "schema": SCHEMA,
        "run_id": result.run_id,
        "config_hash": result.config_hash,
        "config_toml": toml,
        "model": result.config.preset or result.config.model,
        "label": result.config.label,
        "controller": result.config.controller.name,
        "status": result.status,
        "error": result.error or "",
        "created_utc": utc_timestamp(),
        "wall_time_s": float(result.info.get("wall_time_s", 0.0)),
        "compile_time_s": float(result.info.get("compile_time_s", 0.0)),
        "solver": result.config.solver.method,
    }
    for k in ("nfev", "n_steps", "message", "substeps", "internal_dt"):
        if k in result.info:
            v = result.info[k]
            a[f"solver_{k}"] = v if isinstance(v, str) else _number(v)
    design = result.config.design_config()    # [controller.design]: what the controller knew
    if design is not None:
        a["design_toml"] = to_toml(design)
        a["design_run_id"] = run_id(design)
    shaper = result.info.get("shaper")      # [shaper]: its impulses
    if shaper is not None:
        a["shaper_times"] = np.asarray(shaper.t, float)
        a["shaper_amplitudes"] = np.asarray(shaper.A, float)
    a.update(provenance(result.config.source))
    return a, parsed


def write_result(result, path: str | Path, with_entry: bool = False
                 ) -> Path | tuple[Path, Entry | None]:
    """Write a run's result file atomically, in the layout of docs/model.md section 10.

    With its ``/analysis`` datasets when it has them (their pair list as the
    ``analysis_pairs`` attribute, their units from ``result.analysis_units``).

    Parameters
    ----------
    result : RunResult
    path : str or Path
        The file to write (replaced atomically).
    with_entry : bool
        Also return the file's store-index entry, made from what was written
        (:func:`flexrun.io.index.entry_for_result`).

    Returns
    -------
    Path or (Path, Entry)
        ``path``, or ``(path, entry)`` with ``with_entry``.
    """
    attrs, image, parsed = _result_image(result)
    try:
        write_bytes(path, image, ".h5.tmp")
    except OSError as exc:
        raise StoreError.cannot_write(Path(path).parent, exc) from None
    if with_entry:
        return Path(path), entry_for_result(path, attrs, result.metrics, config=parsed)
    return Path(path)


class StagedResult:
    """A result file written under its temporary name, not yet in place
    (:func:`stage_result`; :mod:`flexrun.io.atomic` says how a group of them is made
    durable at once).

    Attributes
    ----------
    path : Path
        Where it goes.
    """

    def __init__(self, staged, attrs: Mapping[str, Any], metrics: Mapping[str, Any],
                 config: dict | None = None):
        self._staged, self._attrs, self._metrics = staged, attrs, metrics
        self._config = config
        self.path = staged.path

    def commit(self) -> tuple[Path, Entry | None]:
        """Rename it into place: ``(path, its store-index entry)``.

        Raises
        ------
        StoreError
            The rename failed (the temporary is removed).
        """
        try:
            self._staged.commit()
        except OSError as exc:
            raise StoreError.cannot_write(self.path.parent, exc) from None
        return self.path, entry_for_result(self.path, self._attrs, self._metrics,
                                           config=self._config)

    def drop(self) -> None:
        """Remove the temporary: the file is not wanted (another writer's is in place)."""
        self._staged.drop()


def stage_result(result, path: str | Path) -> StagedResult:
    """:func:`write_result` up to the rename: the file written under a held temporary
    beside ``path``, not synced (:func:`flexrun.io.atomic.sync_staged`), not in place
    (:meth:`StagedResult.commit`).

    Raises
    ------
    StoreError
        The directory or the temporary cannot be written (nothing is left behind).
    """
    attrs, image, parsed = _result_image(result)
    path = Path(path)
    try:
        return StagedResult(stage_bytes(path, image, ".h5.tmp"), attrs, result.metrics,
                            parsed)
    except OSError as exc:
        raise StoreError.cannot_write(path.parent, exc) from None


def sync_results(staged: list[StagedResult]) -> None:
    """Make staged result files durable before they are committed (one flush of the file
    system for a group, :func:`flexrun.io.atomic.sync_staged`).

    Raises
    ------
    StoreError
    """
    if not staged:
        return
    try:
        sync_staged([s._staged for s in staged])
    except OSError as exc:
        raise StoreError.cannot_write(staged[0].path.parent, exc) from None


def sync_directory(path: str | Path) -> None:
    """Make the renames of committed files in directory ``path`` durable.

    Raises
    ------
    StoreError
    """
    try:
        fsync_path(path)
    except OSError as exc:
        raise StoreError.cannot_write(Path(path), exc) from None


def _result_image(result) -> tuple[dict[str, Any], bytes, dict]:
    """The root attributes, the file image of a run's result and its stored config parsed."""
    attrs, parsed = _result_attrs(result)
    static = {f"modes/{k}": np.asarray(v, float) for k, v in result.modes.items()}
    analysis = dict(getattr(result, "analysis", None) or {})
    units = None
    sizes = (len(result.config.links), int(result.config.n_modes))
    if analysis:
        attrs["analysis_pairs"] = str(analysis.pop("analysis/pairs", ""))
        static.update(analysis)
        units = {k: variable_info(k, np.shape(v), *sizes).units
                 for k, v in {**result.data, **static}.items()}
        units.update(getattr(result, "analysis_units", {}))
    image = file_image(attrs, result.time, result.data, static, result.metrics, units,
                       sizes=sizes)
    return attrs, image, parsed


#: Dataset options of a compact file (:func:`write_file` with ``compact=True``).
_COMPACT = {"compression": "gzip", "compression_opts": 9, "shuffle": True}


def write_file(path: str | Path, attrs: Mapping[str, Any], time: np.ndarray,
               series: Mapping[str, np.ndarray], static: Mapping[str, np.ndarray] | None = None,
               metrics: Mapping[str, Any] | None = None,
               units: Mapping[str, str] | None = None, compact: bool = False) -> Path:
    """Write a result file of layout schema 1 atomically: the one writer of the layout.

    Parameters
    ----------
    path : path
        Written under a temporary name in its directory, then renamed into place.
    attrs : mapping
        Root attributes (``schema``, ``run_id``, ``config_toml``, ...), written as given.
    time : array, shape (N,)
        The time axis [s]; written as ``/time``, an HDF5 dimension scale.
    series : mapping of str to array, shape (N, ...)
        Time series by dataset path; the scale ``/time`` is attached to their first axis.
    static : mapping of str to array, optional
        Datasets without a time axis (``modes/omega``, ...).
    metrics : mapping, optional
        Attributes of ``/metrics`` (arrays stored as float, booleans as 0/1, None as
        ``"none"``), and the same as datasets ``/metrics/<name>`` with units (strings and
        None only as attributes).
    units : mapping of str to str, optional
        The ``units`` attribute of each dataset (default :data:`UNITS`; ``""`` for a
        dataset it does not name).
    compact : bool
        gzip-compress (level 9, shuffled) every non-scalar dataset, for files kept in a
        repository (golden baselines).

    Every axis gets a named dimension (:func:`flexrun.results.layout.write_datasets`); the
    numbers of links and modes (the coordinates) come from ``attrs["config_toml"]``.

    Returns
    -------
    Path

    Raises
    ------
    StoreError
        The directory cannot be created.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StoreError.cannot_write(path.parent, exc) from None
    image = file_image(attrs, time, series, static, metrics, units, compact)
    try:
        write_bytes(path, image, ".h5.tmp")
    except OSError as exc:
        raise StoreError.cannot_write(path.parent, exc) from None
    return path


def file_image(attrs: Mapping[str, Any], time: np.ndarray, series: Mapping[str, np.ndarray],
               static: Mapping[str, np.ndarray] | None = None,
               metrics: Mapping[str, Any] | None = None,
               units: Mapping[str, str] | None = None, compact: bool = False,
               sizes: tuple[int, int] | None = None) -> bytes:
    """The bytes of the result file :func:`write_file` writes (same parameters).

    Parameters
    ----------
    sizes : (int, int), optional
        Links and modes per link, when the caller knows them (else read from
        ``attrs["config_toml"]``).

    Returns
    -------
    bytes

    Notes
    -----
    From the second file of one structure on (same datasets, shapes, types, units, time
    axis) a process fills a template of that structure instead of making every object
    again (:func:`flexrun.io.writer.template_for`); the file is the same to readers.
    """
    units = UNITS if units is None else units
    opts = _COMPACT if compact else {}
    static = static or {}
    n, n_modes = sizes if sizes is not None else _sizes(attrs, static, series)
    numeric = {k: v for k, v in (metrics or {}).items()
               if v is not None and not isinstance(v, str | bytes)}
    metric_attrs = {k: _attr_value(v) for k, v in (metrics or {}).items()}
    args = (time, series, static, numeric, n, n_modes, units, opts)
    items = {**series, **static, **{f"metrics/{k}": v for k, v in numeric.items()}}
    key = None if compact else structure_key(time, items, n, n_modes, units, opts)
    template = None if key is None else template_for(key, lambda: _template(*args))
    if template is None:
        return _image(attrs, metric_attrs, *args, compact=compact)
    return fill_template(template, items, attrs, metric_attrs)


def _image(attrs: Mapping[str, Any], metric_attrs: Mapping[str, Any], time, series, static,
           numeric, n: int, n_modes: int, units, opts, compact: bool = False) -> bytes:
    """The image of a result file, every object made (HDF5's core driver, in memory: no
    HDF5 call touches the disk, so a write error is an ordinary OSError later)."""
    import h5py

    file_opts = {"libver": ("v108", "latest")} if compact else {}
    with h5py.File("result.image", "w", driver="core", backing_store=False,
                   **file_opts) as f:
        for k, v in attrs.items():
            set_attr(f, k, v)
        write_datasets(f, time, series, static, numeric, n, n_modes, units, **opts,
                       fletcher32=True)
        g = f.require_group("metrics")
        for k, v in metric_attrs.items():
            set_attr(g, k, v)
        f.flush()
        return f.id.get_file_image()


def _template(*args) -> tuple[bytes, tuple[str, ...]]:
    """The template of a structure (:func:`flexrun.io.writer.template_for`): the file
    without data, root or ``/metrics`` attributes, and the paths of its datasets."""
    time, series, static, numeric = args[:4]
    paths = (*series, *static, *(f"metrics/{k}" for k in numeric))
    return _image({}, {}, *args), tuple(paths)


def _sizes(attrs: Mapping[str, Any], static: Mapping[str, Any], series: Mapping[str, Any],
           ) -> tuple[int, int]:
    """Links and modes per link: from the stored config, else from the mode data."""
    try:
        cfg = parse_stored_config(attrs.get("config_toml", ""), where="attrs")
        return len(cfg["links"]), int(cfg["n_modes"])
    except (StoreError, KeyError, TypeError, ValueError):
        pass
    for key in ("modes/omega",):
        if key in static:
            n, m = np.shape(static[key])
            return int(n), int(m)
    if "states/q" in series:
        _, n, m = np.shape(series["states/q"])
        return int(n), int(m)
    return 0, 0


def read_attrs(path: str | Path, validate: bool = True) -> tuple[dict, dict]:
    """Root attributes and ``/metrics`` attributes of a result file, reading no dataset.

    Values are plain Python (text decoded, numpy scalars converted); arrays stay arrays.

    Parameters
    ----------
    path : path
    validate : bool
        Require a flexrun result of a supported schema (``schema`` = 1 and ``run_id``).

    Raises
    ------
    StoreError
        The file is not readable HDF5 or (``validate``) not a supported flexrun result.
    """
    import h5py

    try:
        with h5py.File(path, "r") as f:
            attrs, metrics = _attrs(f)
    except (OSError, KeyError, ValueError) as exc:
        raise StoreError(f"{path}: unreadable HDF5 ({type(exc).__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
    if validate:
        if "schema" not in attrs or "run_id" not in attrs:
            raise StoreError(f"{path}: not a flexrun result (no schema or run_id attribute)")
        if attrs["schema"] != SCHEMA:
            raise StoreError(f"{path}: result schema {attrs['schema']!r} is not supported")
    return attrs, metrics


def _attrs(f) -> tuple[dict, dict]:
    """Root and ``/metrics`` attributes of an open file, as plain values."""
    attrs = {k: _plain(v) for k, v in f.attrs.items()}
    metrics = {k: _plain(v) for k, v in f["metrics"].attrs.items()} if "metrics" in f else {}
    return attrs, metrics


class ResultFile:
    """A result file read into memory.

    Attributes
    ----------
    path : Path
    attrs : dict
        Root attributes.
    time : ndarray, shape (N,)
    data : dict of str to ndarray
        Every dataset of the layout by path (``"time"``, ``"states/theta"``,
        ``"modes/omega"``, ...), without the coordinates and the metric datasets.
    units : dict of str to str
        The ``units`` attribute of every dataset in ``data`` (read on first use).
    coords : dict of str to ndarray
        The root coordinates (``link``, ``joint``, ``mode``, ``xy``); empty for a file of
        the first layout, which has none.
    metrics : dict
        Attributes of ``/metrics`` (and any metric stored only as a dataset).
    """

    def __init__(self, path: str | Path, layout: bool = True):
        self.path = Path(path)
        verdict = inspect_result(self.path, load=True, layout=layout)
        if not verdict.whole:
            raise StoreError(f"{self.path}: not a readable flexrun result ({verdict.reason})")
        self.attrs, self.metrics = verdict.attrs, verdict.metrics
        self.data: dict[str, np.ndarray] = {}
        self.coords: dict[str, np.ndarray] = {}
        for name, arr in verdict.data.items():
            if is_dimension_path(name):
                if "/" not in name:
                    self.coords[name] = _plain_array(arr)
            elif name.startswith("metrics/"):
                self.metrics.setdefault(name.split("/", 1)[1], _plain(_plain_array(arr)))
            else:
                self.data[name] = arr
        self.time = self.data.get("time", np.empty(0))

    @classmethod
    def from_entry(cls, path: str | Path, entry: Entry, lazy: bool = False) -> ResultFile:
        """A result file the store's index found whole, unchanged since (``entry`` is
        fresh: :meth:`flexrun.io.index.Index.fresh` with ``attrs=True``): the root and
        metric attributes from the entry, the datasets read without the whole-file check
        again (HDF5's checksums still catch flipped bytes on the read); with ``lazy``, read
        when :attr:`data`, :attr:`coords` or :attr:`time` is first used (a report of
        thousands of runs draws the time series of a few).

        Raises
        ------
        StoreError
            The entry holds no attributes, or a dataset cannot be read (with ``lazy``: on
            first use).
        """
        if entry.attrs is None or entry.state not in ("ok", "failed"):
            raise StoreError(f"{path}: no whole-file record in the store's index")
        kind = _LazyResultFile if lazy else cls
        self = kind.__new__(kind)
        self.path = Path(path)
        self.attrs = {k: _from_json(v) for k, v in entry.attrs.items()}
        self.metrics = {k: _from_json(v) for k, v in entry.metrics.items()}
        if not lazy:
            self._read_datasets()
        return self

    def _read_datasets(self) -> None:
        """Read every dataset into :attr:`data` and :attr:`coords` (:meth:`from_entry`)."""
        import h5py

        data: dict[str, np.ndarray] = {}
        coords: dict[str, np.ndarray] = {}
        names: list[bytes] = []
        try:
            with h5py.File(self.path, "r") as f:
                fid = f.id

                def dataset(name, info):
                    if info.type == h5py.h5o.TYPE_DATASET:
                        names.append(name)

                h5py.h5o.visit(fid, dataset, info=True)
                for raw in names:
                    ds = h5py.h5d.open(fid, raw)
                    arr = np.empty(ds.shape, dtype=ds.dtype)
                    if arr.size:
                        ds.read(h5py.h5s.ALL, h5py.h5s.ALL, arr)
                    name = raw.decode()
                    if is_dimension_path(name):
                        if "/" not in name:
                            coords[name] = _plain_array(arr)
                    elif name.startswith("metrics/"):
                        self.metrics.setdefault(name.split("/", 1)[1],
                                                _plain(_plain_array(arr)))
                    else:
                        data[name] = arr
        except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
            raise StoreError(f"{self.path}: not a readable flexrun result ({exc})") from None
        self.__dict__.update(data=data, coords=coords, time=data.get("time", np.empty(0)))

    @functools.cached_property
    def units(self) -> dict[str, str]:
        """The ``units`` attribute of every dataset in :attr:`data` (``""`` when it has none).

        Read from the file on first use, not with the data: h5py's attribute reads cost
        about as much as the datasets themselves (8 ms against 12 ms for a two-link,
        three-mode result), and only baselines, exports and xarray views need the units.
        """
        import h5py

        try:
            with h5py.File(self.path, "r") as f:
                return {k: _plain(f[k].attrs.get("units", "")) for k in self.data}
        except (OSError, KeyError) as exc:
            raise StoreError(f"{self.path}: not a readable flexrun result ({exc})") from None

    def __getitem__(self, key: str) -> np.ndarray:
        return self.data[key.lstrip("/")]

    def __contains__(self, key: str) -> bool:
        return key.lstrip("/") in self.data

    @property
    def run_id(self) -> str:
        rid = self.attrs.get("run_id")
        return self.path.stem if rid is None else rid

    @property
    def label(self) -> str:
        return self.attrs.get("label") or self.attrs.get("model", self.path.stem)

    @property
    def status(self) -> str:
        return self.attrs.get("status", "?")

    @property
    def n_links(self) -> int:
        return int(self.data["modes/omega"].shape[0])

    def config_data(self) -> dict:
        """The resolved config stored in the file, as a dict."""
        return parse_stored_config(self.attrs.get("config_toml", ""), where=str(self.path))

    def to_xarray(self, flat: bool = False):
        """The result as an xarray DataTree (or one Dataset with ``flat``); see
        :func:`flexrun.io.views.to_xarray`."""
        return to_xarray(self, flat=flat)

    def to_dataframe(self, signals=None, form: str = "long"):
        """The time series as a pandas DataFrame, ``long`` (time, signal, index, value) or
        ``wide``; see :func:`flexrun.io.views.to_dataframe`."""
        return to_dataframe(self, signals=signals, form=form)

    def series_keys(self) -> list[str]:
        """Paths of all time series (datasets whose first axis is time)."""
        n = len(self.time)
        return sorted(k for k, v in self.data.items()
                      if k != "time" and not k.startswith("modes/") and v.ndim >= 1
                      and v.shape[0] == n)


class _LazyResultFile(ResultFile):
    """:meth:`ResultFile.from_entry` with ``lazy``: the datasets are read on first use."""

    def __getattr__(self, name: str):   # only for attributes not set yet
        if name in ("data", "coords", "time"):
            self._read_datasets()
            return self.__dict__[name]
        raise AttributeError(name)

    @property
    def loaded(self) -> bool:
        """Whether the datasets have been read."""
        return "data" in self.__dict__


def _plain_array(v):
    """A string dataset's values as ``str`` (decoded with replacement)."""
    if isinstance(v, np.ndarray) and v.dtype.kind in "OS":
        return np.array([x.decode("utf-8", errors="replace") if isinstance(x, bytes) else x
                         for x in v.ravel()], dtype=object).reshape(v.shape)
    return v


_plain = decode_attr  # text decoded with replacement: a crafted attribute never raises


def _from_json(v: Any) -> Any:
    """An attribute as the index keeps it (JSON: NaN as null, arrays as lists) as reading
    it from the file gives it (NaN, float arrays; lists of text stay lists)."""
    if v is None:
        return float("nan")
    if isinstance(v, list) and all(x is None or isinstance(x, int | float) and not
                                   isinstance(x, bool) for x in v):
        return np.array([np.nan if x is None else x for x in v], dtype=float)
    return v


def read_result(path: str | Path | ResultFile, layout: bool = True) -> ResultFile:
    """Read a result file that :func:`~flexrun.io.validity.inspect_result` finds whole.

    Parameters
    ----------
    path : str, Path or ResultFile
        A :class:`ResultFile` is returned as it is, so callers accept either.
    layout : bool
        False skips the layout checks against the stored config (see ``inspect_result``).

    Returns
    -------
    ResultFile

    Raises
    ------
    StoreError
        A damaged, cut, foreign or crafted file, with the reason.
    """
    if isinstance(path, ResultFile):
        return path
    return ResultFile(path, layout)
