"""A sweep as one dataset: :func:`open_sweep` and :meth:`SweepResults.to_xarray`.

The dimensions of the dataset are the sweep's grid axes, named by their keys
(``payload.mass``, ``links.0.EI``), with their values as coordinates; a zip, random or
LHS sweep (or a grid with zip groups) has one ``point`` dimension instead, with the swept
values as coordinates along it. Every metric is a variable over those dimensions (and
``link`` or ``joint`` for per-link or per-joint metrics), with its units and long name;
requested time series add ``time`` and their own ``link``/``joint``/``mode``/``xy``
dimensions. A point without a good result (failed, pending, missing) is NaN, and the
variable ``status`` says which.

Metrics come from the store's index (:mod:`flexrun.io.index`: no result file is opened
when the index knows the files unchanged); the time series are dask arrays, one chunk per
point, read from its file only when computed, so a sweep of 10,000 points opens in
seconds. Example::

    import flexrun
    ds = flexrun.open_sweep("model3_payload", store="results").to_xarray(
        signals=["outputs/tip_deflection"])
    ds["max_tip_deflection"].sel(link=2).plot()          # over payload.mass
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flexrun.errors import StoreError
from flexrun.io.manifest import Manifest
from flexrun.io.store import RunState, Store
from flexrun.results.layout import DIMENSIONS, coordinate_values, metric_variable, variable_info

__all__ = ["SweepResults", "open_sweep", "signal_name"]


def signal_name(path: str) -> str:
    """The dataset variable of a signal path: ``outputs/tip_deflection`` ->
    ``outputs.tip_deflection`` (netCDF names hold no ``/``)."""
    return path.strip("/").replace("/", ".")


@dataclass
class SweepResults:
    """The results of one sweep in a store (see the module docstring).

    Attributes
    ----------
    sweep_id : str
    store : Store
    manifest : Manifest
    states : dict of str to RunState
        What the store holds for each run id of the sweep.
    """

    sweep_id: str
    store: Store
    manifest: Manifest
    states: dict[str, RunState]

    @property
    def keys(self) -> list[str]:
        """The swept keys, in definition order."""
        return list(self.manifest.identity.get("definition", {}).get("params", {}))

    def grid_axes(self) -> dict[str, list] | None:
        """The axes of a full grid (key -> values), or None when the points are not one."""
        d = self.manifest.identity.get("definition", {})
        if d.get("method", "grid") != "grid" or d.get("zip"):
            return None
        axes = d.get("params", {})
        if not axes or any(not isinstance(v, list) for v in axes.values()):
            return None
        if int(np.prod([len(v) for v in axes.values()])) != len(self.manifest.points):
            return None
        return {k: list(v) for k, v in axes.items()}

    def _layout(self) -> tuple[list[str], dict[str, np.ndarray], list[tuple[int, ...]]]:
        """Dimension names, their coordinates, and each manifest point's position."""
        points = self.manifest.points
        axes = self.grid_axes()
        if axes is not None:
            where = {k: {_hashable(v): i for i, v in enumerate(vals)}
                     for k, vals in axes.items()}
            try:
                pos = [tuple(where[k][_hashable(p["params"][k])] for k in axes)
                       for p in points]
            except KeyError:
                pos = None
            if pos is not None and len(set(pos)) == len(pos):
                return list(axes), {k: _coord(v) for k, v in axes.items()}, pos
        coords = {"point": np.array([p["index"] for p in points])}
        return ["point"], coords, [(i,) for i in range(len(points))]

    def to_xarray(self, signals: Sequence[str] | None = None):
        """The sweep as an ``xarray.Dataset`` (see the module docstring).

        Parameters
        ----------
        signals : sequence of str, optional
            Time series to include, by path (``"states/theta"``,
            ``"outputs/energy/kinetic"``); each becomes the variable ``signal_name(path)``
            over the sweep's dimensions, ``time`` and its own axes, read lazily.

        Returns
        -------
        xarray.Dataset

        Raises
        ------
        StoreError
            A signal not in the sweep's results, or results with different time axes.
        """
        import xarray as xr

        dims, coords, pos = self._layout()
        shape = tuple(len(coords[d]) for d in dims)
        points = self.manifest.points
        states = [self.states.get(p["run_id"], RunState("missing")) for p in points]
        status = np.full(shape, "pending", dtype=object)
        for at, p, st in zip(pos, points, states, strict=True):
            status[at] = _status(p, st)
        data: dict[str, Any] = {"status": (dims, status, {
            "long_name": "result of the point: ok, failed, pending (not run) or missing "
                         "(its file is gone)"})}
        extra_coords: dict[str, Any] = {}
        if dims == ["point"]:
            for k in self.keys:
                extra_coords[k] = ("point", _coord([p["params"].get(k) for p in points]))
        extra_coords["run_id"] = (dims, _grid([p["run_id"] for p in points], pos, shape,
                                              object, ""))
        n_links = self._n_links(states)
        data.update(self._metrics(dims, shape, pos, states, n_links))
        if signals:
            signal_vars, signal_coords = self._signals(list(signals), dims, shape, pos, states)
            data.update(signal_vars)
            extra_coords.update(signal_coords)
        if n_links:
            for d in ("link", "joint"):
                extra_coords.setdefault(d, (d, coordinate_values(d, n_links, 1), {
                    "long_name": DIMENSIONS[d][0], "units": DIMENSIONS[d][1]}))
        ds = xr.Dataset(data, coords={**{d: (d, coords[d]) for d in dims}, **extra_coords})
        for k in self.keys:
            if k in ds.coords:
                ds[k].attrs["long_name"] = k
        ds.attrs.update(sweep_id=self.sweep_id, store=str(self.store.root),
                        method=self.manifest.identity.get("definition", {}).get("method",
                                                                                "grid"),
                        source=str(self.manifest.source or ""))
        return ds

    # ------------------------------------------------------------------ pieces
    @staticmethod
    def _n_links(states: list[RunState]) -> int:
        for st in states:
            for v in st.metrics.values():
                if isinstance(v, list):
                    return len(v)
        return 0

    def _metrics(self, dims, shape, pos, states, n_links) -> dict[str, Any]:
        """Every metric of the ok points as a variable (NaN elsewhere)."""
        names: dict[str, Any] = {}
        for st in states:
            if st.ok:
                for k, v in st.metrics.items():
                    if k not in names and _numeric(v):
                        names[k] = v
        out: dict[str, Any] = {}
        cells = tuple(np.array(pos, dtype=np.intp).reshape(len(pos), len(shape)).T)
        for name, example in names.items():
            info = metric_variable(name, np.asarray(example, float))
            extra = info.dims[:1] if np.ndim(example) == 1 else ()
            width = (len(example),) if extra else ()
            if extra and width[0] != n_links:
                extra = (f"{name}_index",)
            # one array per metric (a 10,000-point sweep: no per-point numpy call)
            values = [st.metrics.get(name) if st.ok else None for st in states]
            good = [i for i, v in enumerate(values) if _fits(v, width)]
            flat = np.full((len(states),) + width, np.nan)
            if good:
                flat[good] = np.asarray([values[i] for i in good], dtype=float)
            arr = np.full(shape + width, np.nan)
            arr[cells] = flat
            out[name] = (tuple(dims) + tuple(extra), arr,
                         {"units": info.units, "long_name": info.long_name})
        return out

    def _signals(self, signals, dims, shape, pos, states):
        """Lazy time series of the ok points (dask arrays, one chunk per point)."""
        import dask.array as da
        import h5py

        ok = [i for i, st in enumerate(states) if st.ok]
        if not ok:
            raise StoreError(f"sweep {self.sweep_id!r} has no good result to read signals "
                             "from")
        first = self.store.path(self.manifest.points[ok[0]]["run_id"])
        with h5py.File(first, "r") as f:
            time = f["time"][()]
            found = {}
            for s in signals:
                key = s.strip("/")
                if key not in f or not isinstance(f[key], h5py.Dataset):
                    raise StoreError(f"{first}: no signal {s!r} (e.g. states/theta, "
                                     "outputs/tip_deflection)")
                ds = f[key]
                found[key] = (ds.shape, ds.dtype, ds.attrs.get("units", ""))
        n_links = next((shape_[1] for shape_, _, _ in found.values() if len(shape_) > 1), 0)
        n_modes = 0
        variables, coords = {}, {"time": ("time", time, {"units": "s", "long_name": "time"})}
        paths = np.array([str(self.store.path(p["run_id"])) if st.ok else ""
                          for p, st in zip(self.manifest.points, states, strict=True)],
                         dtype=object)
        cell = np.full(shape, -1, dtype=np.int64)   # grid cell -> manifest point
        for i, at in enumerate(pos):
            cell[at] = i
        index = da.from_array(cell, chunks=_chunks(shape))
        for key, (one_shape, _dtype, units) in found.items():
            info = variable_info(key, one_shape, n_links, one_shape[-1] if len(one_shape) == 3
                                 else n_modes)
            if len(one_shape) == 3:
                n_modes = one_shape[2]
            k = len(shape)
            arr = da.map_blocks(_read_block, index, paths=paths, key=key,
                                shape=tuple(one_shape), time=time, dtype=float,
                                new_axis=list(range(k, k + len(one_shape))),
                                chunks=index.chunks + tuple((s,) for s in one_shape))
            units = units.decode() if isinstance(units, bytes) else str(units)
            variables[signal_name(key)] = (tuple(dims) + info.dims, arr,
                                           {"units": units, "long_name": info.long_name,
                                            "path": key})
            for d, size in zip(info.dims, one_shape, strict=True):
                values = coordinate_values(d, n_links, n_modes or size)
                if d != "time" and values is not None and d not in coords:
                    coords[d] = (d, values, {"long_name": DIMENSIONS[d][0],
                                             "units": DIMENSIONS[d][1]})
        return variables, coords


def _chunks(shape: tuple[int, ...], points: int = 64) -> tuple[int, ...]:
    """Chunks of about ``points`` grid cells: the last axes whole, the first split."""
    out, left = [], points
    for size in reversed(shape):
        take = max(1, min(size, left))
        out.append(take)
        left = max(1, left // take)
    return tuple(reversed(out))


def _read_block(cells: np.ndarray, paths: np.ndarray, key: str, shape: tuple,
                time: np.ndarray) -> np.ndarray:
    """The signal ``key`` of each point in a block of grid cells (-1: no point)."""
    out = np.full(cells.shape + shape, np.nan)
    for at in np.ndindex(*cells.shape):
        i = cells[at]
        if i >= 0 and paths[i]:
            out[at] = _read_signal(paths[i], key, shape, time)
    return out


def _read_signal(path: str, key: str, shape: tuple, time: np.ndarray) -> np.ndarray:
    """One point's signal (NaN where the file does not have it with this time axis)."""
    import h5py

    out = np.full(shape, np.nan)
    try:
        with h5py.File(path, "r") as f:
            t = f["time"][()]
            arr = f[key][()]
    except (OSError, KeyError):
        return out
    n = min(len(t), shape[0])
    if arr.shape[1:] != tuple(shape[1:]) or not np.array_equal(t[:n], time[:n]):
        return out
    out[:min(n, arr.shape[0])] = arr[:n]
    return out


def _fits(v: Any, width: tuple[int, ...]) -> bool:
    """Whether ``v`` is a metric value of this shape: a number for ``()``, a list of
    ``width[0]`` numbers (booleans are numbers; in a list, not)."""
    if not width:
        return isinstance(v, int | float)
    return (isinstance(v, list) and len(v) == width[0]
            and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v))


def _numeric(v: Any) -> bool:
    if isinstance(v, bool):
        return True
    if isinstance(v, int | float):
        return True
    return isinstance(v, list) and bool(v) and all(
        isinstance(x, int | float) and not isinstance(x, bool) for x in v)


def _status(point: dict, state: RunState) -> str:
    if state.state in ("ok", "failed"):
        return state.state
    if point.get("status") in ("ok", "failed"):   # recorded, but the file is gone or bad
        return "missing"
    return "pending"


def _hashable(v: Any) -> Any:
    return tuple(v) if isinstance(v, list) else v


def _coord(values: list) -> np.ndarray:
    """Coordinate values: numbers as a numeric array, anything else as text."""
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return np.asarray(values, dtype=float if any(isinstance(v, float) for v in values)
                          else int)
    return np.array([str(v) for v in values], dtype=object)


def _grid(values: list, pos: list[tuple[int, ...]], shape: tuple, dtype, fill) -> np.ndarray:
    out = np.full(shape, fill, dtype=dtype)
    for at, v in zip(pos, values, strict=True):
        out[at] = v
    return out


def open_sweep(sweep_id: str, store: str | Path | Store = "results") -> SweepResults:
    """The results of sweep ``sweep_id`` in ``store`` (``.to_xarray(signals=None)``).

    Parameters
    ----------
    sweep_id : str
        A sweep of the store (its manifest ``sweeps/<sweep_id>.json``).
    store : path or Store
        The result store.

    Returns
    -------
    SweepResults
        The manifest and what the store holds for each point (from the store's index);
        no result file is opened until signals are computed.

    Raises
    ------
    StoreError
        No such sweep in the store, or its manifest cannot be read.
    """
    st = store if isinstance(store, Store) else Store(store)
    manifest = st.load_manifest(sweep_id)
    if manifest is None:
        known = ", ".join(st.sweep_ids()) or "none"
        raise StoreError(f"no sweep {sweep_id!r} in {st.root} (sweeps: {known})")
    states = st.statuses(p["run_id"] for p in manifest.points)
    return SweepResults(sweep_id=sweep_id, store=st, manifest=manifest, states=states)
