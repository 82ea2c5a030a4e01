"""Is a result file whole? The one check the sweep planner, ``info``, ``report``, ``compare``,
``runs ls`` and ``runs verify`` share, so that they never disagree about a file.

A result is *whole* when

- it opens as HDF5 and its root attributes have the types of the layout (``schema`` 1,
  ``run_id``, ``status`` ``"ok"`` or ``"failed"``, ``error``, ``config_toml`` text);
- its stored config is a valid config, and every dataset of the layout is present with the
  shape that config implies: ``N`` output samples, ``n`` links, ``m`` modes
  (a failed run may stop early: its series have at most ``N`` samples; a golden baseline,
  marked by ``baseline_downsample``, keeps a subset of the samples);
- its time axis is finite and strictly increasing;
- every dataset reads back (HDF5's fletcher32 checksum, where the file has one, catches
  flipped bytes) and the metrics are numbers, arrays of numbers or text.

Shapes are checked from the file's metadata before any data is read, so a crafted file
that declares a huge dataset is refused without allocating it: nothing larger than the
config implies is ever read; a file declaring more than :data:`MAX_DATA_BYTES` of data
(the result-size limit :data:`flexrun.results.layout.MAX_BYTES`), or over
:data:`MAX_RATIO` times its size on disk, is refused; and a check that keeps nothing reads
each dataset in slices of at most :data:`SLICE_ELEMENTS` elements. Only regular files are
opened (a FIFO named like a result never blocks). Given the run id it must hold (its name
in a store), the check also recomputes the run id from the stored config: a forged config
or ``run_id`` is not whole.
"""

from __future__ import annotations

import os
import re
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flexrun.config import legacy_run_id, parse_config
from flexrun.config import run_id as config_run_id
from flexrun.errors import InvalidResult
from flexrun.results.layout import MAX_BYTES, REQUIRED, shape_symbols
from flexrun.results.layout import REFERENCE as REFERENCE_PATHS

__all__ = ["Verdict", "inspect_result", "expected_shapes", "decode_attr", "LAYOUT"]

#: Shape of every dataset every result has (:data:`flexrun.results.layout.REQUIRED`):
#: ``N`` samples, ``n`` links, ``m`` modes per link.
LAYOUT: dict[str, tuple[str | int, ...]] = {p: shape_symbols(p) for p in REQUIRED}
#: Present when the config has a reference.
REFERENCE = {p: shape_symbols(p) for p in REFERENCE_PATHS}
_STATUSES = ("ok", "failed")


@dataclass
class Verdict:
    """What :func:`inspect_result` found.

    Attributes
    ----------
    state : str
        ``"ok"`` (whole, run ok), ``"failed"`` (whole, a recorded failure), ``"invalid"``
        (damaged, foreign or crafted: recompute it) or ``"missing"``.
    reason : str or None
        Why a file is invalid (one line), or the stored error of a failed run.
    attrs, metrics : dict
        Root and ``/metrics`` attributes, decoded (text with replacement characters).
    data : dict of str to ndarray
        Every dataset, when ``load=True`` and the file is whole.
    checksummed : bool
        Every non-empty dataset carries a fletcher32 checksum.
    """

    state: str
    reason: str | None = None
    attrs: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    data: dict = field(default_factory=dict)
    checksummed: bool = False

    @property
    def ok(self) -> bool:
        return self.state == "ok"

    @property
    def whole(self) -> bool:
        return self.state in _STATUSES


def decode_attr(v: Any) -> Any:
    """An HDF5 attribute as plain Python: text decoded with replacement, numbers as numbers."""
    if isinstance(v, bytes):
        return v.decode("utf-8", errors="replace")
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray) and v.dtype.kind in "SO":
        return [decode_attr(x) for x in v.ravel().tolist()]
    return v


def expected_shapes(config_data: dict) -> tuple[dict[str, tuple[int, ...]], int]:
    """Shapes of the layout's datasets for a stored (resolved) config, and ``N``.

    Raises
    ------
    ValueError
        The stored config lacks what the shapes need (pydantic's ``ValidationError`` is one).
    """
    from flexrun.config.schema import SolverConfig

    # only what the shapes need is validated: a full parse_config would cost more than
    # reading the file (the planner checks every point of a sweep)
    links, n_modes = config_data.get("links"), config_data.get("n_modes")
    if not isinstance(links, list) or not links or isinstance(n_modes, bool) or not isinstance(
            n_modes, int) or not 1 <= n_modes <= 12:
        raise ValueError("links or n_modes missing or malformed")
    solver = SolverConfig.model_validate(config_data.get("solver", {}))
    sizes = {"N": solver.n_outputs(), "n": len(links), "m": n_modes}
    layout = dict(LAYOUT)
    if config_data.get("reference") is not None:
        layout.update(REFERENCE)
    shapes = {k: tuple(sizes[d] if isinstance(d, str) else d for d in v)
              for k, v in layout.items()}
    return shapes, sizes["N"]


def _text(attrs: dict, key: str, required: bool = True) -> str:
    v = attrs.get(key)
    if v is None and not required:
        return ""
    if not isinstance(v, str):
        raise InvalidResult(f"attribute {key!r} is {type(v).__name__}, not text")
    return v


def _check_attrs(attrs: dict, run_id: str | None, layout: bool) -> None:
    if layout and ("schema" not in attrs or "run_id" not in attrs):
        raise InvalidResult("not a flexrun result (no schema or run_id attribute)")
    schema = attrs.get("schema", 1)
    if isinstance(schema, bool) or not isinstance(schema, int) or (layout and schema != 1):
        raise InvalidResult(f"attribute 'schema' is {schema!r}, not 1")
    rid = _text(attrs, "run_id", required=layout)
    if run_id is not None and rid != run_id:
        raise InvalidResult(f"holds run {rid!r}, not {run_id}")
    status = _text(attrs, "status", required=layout) or "ok"
    if status not in _STATUSES:
        raise InvalidResult(f"attribute 'status' is {status[:40]!r}, not 'ok' or 'failed'")
    for key in ("error", "label", "model", "controller", "created_utc"):
        _text(attrs, key, required=False)
    _text(attrs, "config_toml", required=layout)


def _check_metrics(metrics: dict) -> None:
    for k, v in metrics.items():
        if isinstance(v, str | bool | int | float):
            continue
        if isinstance(v, np.ndarray) and v.dtype.kind in "fiub" and v.ndim <= 1:
            continue
        raise InvalidResult(f"metric {k!r} is of type {type(v).__name__}"
                            + (f" {v.dtype} {v.ndim}-D" if isinstance(v, np.ndarray) else ""))


#: Most elements of one dataset read from a file whose layout is not checked (2 GB of floats).
MAX_ELEMENTS = 2**28
#: Most bytes of data a result file may declare: the result-size limit of a run.
MAX_DATA_BYTES = MAX_BYTES
#: Most declared data per byte on disk, for files declaring more than :data:`_RATIO_FLOOR`
#: (flexrun writes uncompressed, golden baselines gzip'ed: a few times at most).
MAX_RATIO = 1000
_RATIO_FLOOR = 64 * 2**20
#: Elements read at once by a check that keeps nothing (8 MB of floats).
SLICE_ELEMENTS = 2**20


def _read(ds, load: bool):
    """A dataset's values (``load``), or None after reading it slice by slice."""
    if load or ds.ndim == 0 or ds.size <= SLICE_ELEMENTS:
        return ds[()]
    row = max(1, int(np.prod(ds.shape[1:], dtype=np.int64)))
    step = max(1, SLICE_ELEMENTS // row)
    for i in range(0, ds.shape[0], step):
        ds[i:i + step]
    return None


def _check_time(ds, arr) -> None:
    if arr is not None:
        chunks = [np.asarray(arr, float)]
    else:
        step = SLICE_ELEMENTS
        chunks = (np.asarray(ds[i:i + step + 1], float) for i in range(0, ds.shape[0], step))
    for t in chunks:
        if not np.all(np.isfinite(t)):
            raise InvalidResult("time axis has non-finite values")
        if np.any(np.diff(t) <= 0):
            raise InvalidResult("time axis is not strictly increasing")


def _kind(path: Path) -> str:
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return "missing"
    if stat.S_ISREG(mode):
        return "file"
    return ("directory" if stat.S_ISDIR(mode) else "FIFO" if stat.S_ISFIFO(mode)
            else "socket" if stat.S_ISSOCK(mode) else "device")


def _check_metric_sizes(metrics: dict, found: dict, n: int) -> None:
    arrays = [(f"metrics/{k}", v) for k, v in metrics.items() if isinstance(v, np.ndarray)]
    arrays += [(k, ds) for k, ds in found.items() if k.startswith("metrics/")
               and not re.fullmatch(r"(.*/)?(dim\d+|link|joint|mode|xy|time)", k)]
    for k, v in arrays:
        if v.ndim > 1 or (v.ndim == 1 and v.shape[0] not in (n, 1)):
            raise InvalidResult(f"metric {k.split('/', 1)[1]!r} has shape {v.shape}, not "
                                f"({n},): one value per link")


def _check_identity(stored: dict, run_id: str) -> None:
    """The run id is the hash of the resolved config: recomputed, it must be ``run_id``."""
    try:
        config = parse_config(stored, source="stored config")
    except Exception as exc:  # noqa: BLE001 - any failure of a stored config makes it bad
        raise InvalidResult(f"stored config is not valid ({str(exc)[:120]})") from None
    rid = config_run_id(config)
    # a file stored before written-out defaults hashed as left out keeps its id
    if rid != run_id and legacy_run_id(config) != run_id:
        raise InvalidResult(f"its stored config hashes to run id {rid}, not {run_id} "
                            "(a forged config or run id, or another flexrun version's file)")


def inspect_result(path: str | Path, run_id: str | None = None, *, load: bool = False,
                   layout: bool = True) -> Verdict:
    """Check that a result file is whole (see the module docstring).

    Parameters
    ----------
    path : path
    run_id : str, optional
        The run id the file must hold (its name in a store).
    load : bool
        Keep every dataset in :attr:`Verdict.data` (they are read anyway, to verify them).
    layout : bool
        Check the layout against the stored config (required attributes and datasets,
        shapes). Without it (``compare``, which reports missing datasets and shape
        differences itself, and files made by hand) the rest is checked: attribute types,
        the time axis, checksums, and no dataset over :data:`MAX_ELEMENTS` elements.

    Returns
    -------
    Verdict
        Never raises for a bad file: a damaged one is ``state == "invalid"``.
    """
    import h5py


    path = Path(path)
    try:
        kind = _kind(path)
    except OSError as exc:  # a name over 255 bytes, a loop of links
        return Verdict("invalid", f"cannot be opened ({exc.strerror or exc})")
    if kind == "missing":
        return Verdict("missing", "no such file")
    if kind != "file":  # only regular files are opened: a FIFO would block the reader
        return Verdict("invalid", f"not a regular file (a {kind})")
    attrs: dict = {}
    metrics: dict = {}
    try:
        with h5py.File(path, "r") as f:
            attrs = {k: decode_attr(f.attrs[k]) for k in f.attrs}
            _check_attrs(attrs, run_id, layout)
            metrics = ({k: decode_attr(f["metrics"].attrs[k]) for k in f["metrics"].attrs}
                       if "metrics" in f else {})
            _check_metrics(metrics)
            status = attrs.get("status") or "ok"
            shapes, n_samples = _expected_shapes(attrs, path, run_id, layout)
            found = _datasets(f)
            if "baseline_downsample" in attrs and "time" in found and found["time"].ndim == 1:
                shapes, n_samples = _baseline_shapes(shapes, n_samples, found["time"].shape[0])
            _check_shapes(shapes, found, status)
            _check_datasets(found, shapes, n_samples, layout)
            if layout:  # a vector metric is per link (or joint): n values
                _check_metric_sizes(metrics, found, shapes["modes/omega"][0])
            _check_declared_size(found, path)
            checksummed = all(ds.fletcher32 for name, ds in found.items()
                              if ds.ndim and ds.size and ds.dtype.kind in "fiu"
                              and not re.fullmatch(r"(.*/)?dim\d+", name))
            data = _read_all(found, load)
    except InvalidResult as exc:
        return Verdict("invalid", str(exc), attrs, metrics)
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
        # h5py raises these for truncated, zeroed or foreign files; StoreError (an OSError)
        # for a stored config that is not TOML
        first = str(exc).splitlines()[0] if str(exc) else ""
        return Verdict("invalid", f"unreadable HDF5 ({type(exc).__name__}: {first[:120]})",
                       attrs, metrics)
    reason = (attrs.get("error") or "failed") if status == "failed" else None
    return Verdict(status, reason, attrs, metrics, data, checksummed)


def _expected_shapes(attrs: dict, path: Path, run_id: str | None,
                     layout: bool) -> tuple[dict[str, tuple], int]:
    """The dataset shapes and the number of samples the stored config implies (none to
    check without ``layout``); the run id checked against the stored config."""
    from flexrun.util.tomlvalues import parse_stored_config

    if not layout:
        return {}, MAX_ELEMENTS
    stored = parse_stored_config(attrs["config_toml"], where=str(path))
    try:
        shapes, n_samples = expected_shapes(stored)
    except Exception as exc:  # any failure of a stored config makes the file bad
        raise InvalidResult(f"stored config is not valid ({str(exc)[:120]})") from None
    if run_id is not None:
        _check_identity(stored, run_id)
    return shapes, n_samples


def _datasets(f) -> dict[str, Any]:
    """Every dataset of the open file ``f`` by its path."""
    import h5py

    found: dict[str, Any] = {}

    def collect(name, obj):  # returns None: visititems stops at any other value
        if isinstance(obj, h5py.Dataset):
            found[name] = obj

    f.visititems(collect)
    return found


def _baseline_shapes(shapes: dict[str, tuple], n_samples: int,
                     kept: int) -> tuple[dict[str, tuple], int]:
    """The shapes of a golden baseline, which keeps ``kept`` of the samples (at most all)."""
    if kept > n_samples:
        raise InvalidResult(f"baseline has {kept} samples, the config implies at most "
                            f"{n_samples}")
    shapes = {k: (kept, *v[1:]) if LAYOUT.get(k, REFERENCE.get(k, ("",)))[0] == "N" else v
              for k, v in shapes.items()}
    return shapes, kept


def _check_shapes(shapes: dict[str, tuple], found: dict[str, Any], status: str) -> None:
    """Every dataset the layout implies is there with its shape (a failed run's series may
    stop early)."""
    for name, shape in shapes.items():
        ds = found.get(name)
        if ds is None:
            if status == "ok" or (name == "time" and found):
                raise InvalidResult(f"dataset {name!r} is missing")
            continue
        got = tuple(ds.shape)
        ok = got == shape or (status == "failed" and len(got) == len(shape)
                              and got[1:] == shape[1:] and got[:1] <= shape[:1])
        if not ok:
            raise InvalidResult(f"dataset {name!r} has shape {got}, the config implies {shape}")


def _check_datasets(found: dict[str, Any], shapes: dict[str, tuple], n_samples: int,
                    layout: bool) -> None:
    """Numbers where numbers belong, and no dataset larger than the run can have made."""
    for name, ds in found.items():
        if ds.dtype.kind not in "fiu" and (name in shapes or ds.dtype.kind not in "SOU"):
            raise InvalidResult(f"dataset {name!r} has type {ds.dtype}, not numbers")
        if not layout and ds.size > MAX_ELEMENTS:
            raise InvalidResult(f"dataset {name!r} declares {ds.size:.3g} elements")
        if layout and name not in shapes:  # coordinates, controller series, metrics
            bound = max(n_samples, 64)
            if ds.ndim and (ds.shape[0] > bound or ds.size > bound * 4096):
                raise InvalidResult(f"dataset {name!r} has shape {ds.shape}, more than "
                                    f"the {n_samples} samples of the config")


def _check_declared_size(found: dict[str, Any], path: Path) -> None:
    """The data the file declares fits the bound and the file's size on disk."""
    declared = sum(int(ds.size) * ds.dtype.itemsize for ds in found.values())
    on_disk = max(os.path.getsize(path), 1)
    if declared > MAX_DATA_BYTES or (declared > _RATIO_FLOOR and declared > MAX_RATIO * on_disk):
        raise InvalidResult(f"declares {declared / 2**20:.4g} MB of data in a file of "
                            f"{on_disk / 2**20:.3g} MB")


def _read_all(found: dict[str, Any], load: bool) -> dict[str, np.ndarray]:
    """Read every dataset (its checksum verified); the arrays kept with ``load``."""
    data: dict[str, np.ndarray] = {}
    for name in sorted(found):
        try:
            arr = _read(found[name], load)
            if name == "time":
                _check_time(found[name], arr)
        except InvalidResult:
            raise
        except (OSError, ValueError) as exc:
            raise InvalidResult(f"dataset {name!r} cannot be read (checksum or data "
                                f"damaged: {str(exc).splitlines()[0][:80]})") from None
        if load:
            data[name] = arr
    return data
