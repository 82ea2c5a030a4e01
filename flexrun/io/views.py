"""A result as data for notebooks: :func:`open_result`, xarray and pandas views.

::

    import flexrun
    r = flexrun.open_result("3f2a", store="results")     # a run id (or prefix) or a path
    tree = r.to_xarray()                # DataTree: /states, /outputs, ... named dimensions
    tree["states"]["theta"].sel(link=2).plot()
    ds = r.to_xarray(flat=True)         # one Dataset, variables named by path
    df = r.to_dataframe()               # long: time, signal, index, value
    wide = r.to_dataframe(form="wide", signals=["outputs/*"])

The views are built in memory from the file's datasets and the layout table
(:mod:`flexrun.results.layout`), so they work for files of the first layout too (which netCDF
readers cannot open: only ``/time`` was a dimension scale there). xarray is an optional
dependency (``pip install flexrun[xarray]``); pandas is a core one.
"""

from __future__ import annotations

import fnmatch
from typing import Any

import numpy as np

from flexrun.errors import ConfigError, StoreError
from flexrun.results.layout import DIMENSIONS, coordinate_values, metric_variable, variable_info

__all__ = ["to_xarray", "to_dataframe", "select_signals", "element_labels"]


def _shape_numbers(result) -> tuple[int, int]:
    """Links and modes per link of a result (from its config; else from its mode data)."""
    cfg = result.config_data()
    if cfg.get("links") and cfg.get("n_modes"):
        return len(cfg["links"]), int(cfg["n_modes"])
    if "modes/omega" in result.data:
        n, m = result.data["modes/omega"].shape
        return int(n), int(m)
    return 0, 0


def _coords(result, dims) -> dict[str, Any]:
    n, m = _shape_numbers(result)
    out: dict[str, Any] = {}
    for d in sorted(dims, key=lambda d: (list(DIMENSIONS).index(d) if d in DIMENSIONS
                                         else len(DIMENSIONS), d)):
        if d == "time":
            out[d] = ("time", np.asarray(result.time, float), {"units": "s",
                                                                "long_name": "time"})
        else:
            values = result.coords.get(d)
            if values is None:
                values = coordinate_values(d, n, m)
            if values is not None:
                out[d] = (d, np.asarray(values) if d != "xy" else np.asarray(values, str))
    return out


def _variable(result, key: str, arr: np.ndarray, n: int, m: int):
    var = variable_info(key, arr.shape, n, m)
    units = result.units.get(key) or var.units
    return var.dims, arr, {"units": units, "long_name": var.long_name}


def _groups(result) -> dict[str, dict[str, tuple]]:
    """Variables by group path ('' is the root), as (dims, values, attrs)."""
    n, m = _shape_numbers(result)
    groups: dict[str, dict[str, tuple]] = {}
    for key, arr in sorted(result.data.items()):
        if key == "time":
            continue
        group, name = key.rsplit("/", 1) if "/" in key else ("", key)
        groups.setdefault(group, {})[name] = _variable(result, key, np.asarray(arr), n, m)
    metrics: dict[str, tuple] = {}
    for k, v in result.metrics.items():
        if isinstance(v, str):
            continue
        info = metric_variable(k, v)
        metrics[k] = (info.dims, np.asarray(v), {"units": info.units,
                                                  "long_name": info.long_name})
    if metrics:
        groups["metrics"] = metrics
    return groups


def _attrs(result) -> dict[str, Any]:
    attrs = dict(result.attrs)
    attrs["config"] = result.config_data()
    return attrs


def to_xarray(result, flat: bool = False):
    """The result as an :class:`xarray.DataTree` (default) or one :class:`xarray.Dataset`.

    Parameters
    ----------
    result : flexrun.io.hdf5.ResultFile
    flat : bool
        False: a DataTree with the file's groups (``/inputs``, ``/states``, ``/outputs``,
        ``/outputs/energy``, ``/reference``, ``/modes``, ``/metrics``); the coordinates
        ``time`` [s], ``link``, ``joint``, ``mode`` (1-based) and ``xy`` (``"x"``, ``"y"``)
        at the root; the root attributes plus ``config`` (the resolved config as a dict);
        the metrics also as attributes of ``/metrics``. True: one Dataset of every time
        series, named by path (``"states/theta"``), with attributes ``config``,
        ``metrics`` and ``modes`` (dicts) beside the root attributes.

    Every variable has ``units`` and ``long_name`` attributes.
    """
    try:
        import xarray as xr  # optional dependency, imported on use
    except ImportError:
        raise StoreError("to_xarray needs xarray: pip install 'flexrun[xarray]'") from None
    try:
        return _xarray(xr, result, flat)
    except ValueError as exc:  # sizes that disagree: the file is not a flexrun result
        raise StoreError(f"{result.path}: cannot be viewed as xarray "
                         f"({str(exc).splitlines()[0][:160]})") from None


def _xarray(xr, result, flat: bool):
    groups = _groups(result)
    if flat:
        series = set(result.series_keys())
        variables = {f"{g}/{k}": v for g, vs in groups.items() for k, v in vs.items()
                     if f"{g}/{k}" in series}
        dims = {d for v in variables.values() for d in v[0]}
        attrs = _attrs(result)
        attrs["metrics"] = dict(result.metrics)
        attrs["modes"] = {k.split("/", 1)[1]: v for k, v in result.data.items()
                          if k.startswith("modes/")}
        return xr.Dataset(variables, coords=_coords(result, dims | {"time"}), attrs=attrs)
    all_dims = {d for vs in groups.values() for v in vs.values() for d in v[0]}
    nodes = {"/": xr.Dataset(coords=_coords(result, all_dims | {"time"}),
                             attrs=_attrs(result))}
    for g, vs in groups.items():
        attrs = {k: v for k, v in result.metrics.items()} if g == "metrics" else {}
        nodes[f"/{g}"] = xr.Dataset(vs, attrs=attrs)
    return xr.DataTree.from_dict(nodes)


# ---------------------------------------------------------------------------- tables
def select_signals(keys, patterns=None, source: str = "--signals", strict: bool = True,
                   ) -> list[str]:
    """The time-series paths of ``keys`` that ``patterns`` select, in pattern order (all
    of ``keys`` without patterns).

    A pattern is a path (``states/theta``), a glob (``states/*``, ``*deflection``) or a
    group (``outputs`` selects everything under it).

    Raises
    ------
    ConfigError
        With ``strict``, a pattern that selects nothing.
    """
    keys = list(keys)
    if not patterns:
        return keys
    chosen: list[str] = []
    for pat in patterns:
        pat = pat.strip().strip("/")
        hits = [k for k in keys if fnmatch.fnmatchcase(k, pat) or k.startswith(pat + "/")]
        if not hits and strict:
            raise ConfigError(f"{pat!r} matches no time series (there are: "
                              f"{', '.join(keys)})", source=source)
        chosen += [k for k in hits if k not in chosen]
    return chosen


def element_labels(result, key: str, shape: tuple[int, ...]) -> list[str]:
    """Labels of the elements of one sample of ``key``: ``"1"``, ``"x"``, ``"2,1"``...

    One label per element of ``shape[1:]`` in C order, made of the coordinate values of
    its axes (link/joint/mode numbers, x/y); ``""`` for a scalar series.
    """
    n, m = _shape_numbers(result)
    dims = variable_info(key, shape, n, m).dims[1:]
    axes = []
    for d, size in zip(dims, shape[1:], strict=True):
        values = result.coords.get(d)
        if values is None:
            values = coordinate_values(d, n, m)
        if values is None or len(values) != size:
            values = np.arange(1, size + 1)
        axes.append([str(v) for v in values])
    if not axes:
        return [""]
    grids = np.meshgrid(*[np.asarray(a, dtype=object) for a in axes], indexing="ij")
    return [",".join(parts) for parts in zip(*[g.ravel() for g in grids], strict=True)]


def to_dataframe(result, signals=None, form: str = "long"):
    """The time series of a result as a pandas DataFrame.

    Parameters
    ----------
    result : flexrun.io.hdf5.ResultFile
    signals : list of str, optional
        Paths, globs or groups (see :func:`select_signals`); default every series.
    form : {"long", "wide"}
        ``long``: columns ``time`` [s], ``signal`` (the path), ``index`` (the element
        label, see :func:`element_labels`), ``value``; one row per sample and element.
        ``wide``: one row per sample, ``time`` then a column per element named
        ``signal[index]`` (``signal`` alone for a scalar series).

    Raises
    ------
    ConfigError
        An unknown ``form`` or a pattern that selects nothing.
    """
    import pandas as pd

    if form not in ("long", "wide"):
        raise ConfigError(f"form must be 'long' or 'wide', got {form!r}", source="to_dataframe")
    t = np.asarray(result.time, float)
    N = len(t)
    keys = select_signals(result.series_keys(), signals)
    if form == "wide":
        cols: dict[str, np.ndarray] = {"time": t}
        for key in keys:
            arr = np.asarray(result.data[key], float).reshape(N, -1)
            for j, label in enumerate(element_labels(result, key, result.data[key].shape)):
                cols[f"{key}[{label}]" if label else key] = arr[:, j]
        return pd.DataFrame(cols)
    parts = []
    for key in keys:
        arr = np.asarray(result.data[key], float).reshape(N, -1)
        labels = element_labels(result, key, result.data[key].shape)
        k = arr.shape[1]
        parts.append(pd.DataFrame({
            "time": np.repeat(t, k), "signal": key,
            "index": np.tile(np.asarray(labels, dtype=object), N), "value": arr.ravel()}))
    if not parts:
        return pd.DataFrame({"time": np.empty(0), "signal": np.empty(0, object),
                             "index": np.empty(0, object), "value": np.empty(0)})
    return pd.concat(parts, ignore_index=True)
