"""Golden baselines: small, exact, compressed copies of results for regression checks.

A baseline is itself a result file of the same layout (every dataset, attribute and metric),
so ``flexrun compare BASELINE NEW`` and :func:`flexrun.io.hdf5.read_result` read it like any
result. It keeps every ``every``-th sample of the time series (and the last), so the kept
samples are exact (nothing is resampled), and it records how it was made in root attributes
``baseline_downsample``, ``baseline_source_samples`` and ``baseline_created_utc``.

Example::

    from flexrun.io.baseline import write_baseline
    write_baseline("results/410dfca3e46495fc.h5", "tests/baselines/model4_bangbang.h5",
                   step=0.01, extra_attrs={"baseline_case": "model4_bangbang"})
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from flexrun.io.hdf5 import ResultFile, read_result, write_file
from flexrun.util.timestamps import utc_timestamp

__all__ = ["write_baseline", "downsample_index"]


def downsample_index(time: np.ndarray, every: int | None = None,
                     step: float | None = None) -> tuple[np.ndarray, int]:
    """The samples a baseline keeps: every ``every``-th one and the last.

    Parameters
    ----------
    time : array, shape (N,)
        The time axis [s].
    every : int, optional
        Keep every ``every``-th sample (default 1, or from ``step``).
    step : float, optional
        Alternatively the target spacing [s]; rounded to a whole number of samples of the
        median spacing.

    Returns
    -------
    keep : ndarray of int, shape (M,)
        Indices of the kept samples, increasing.
    every : int
        The stride used.
    """
    t = np.asarray(time, float)
    if every is None:
        every = 1
        if step is not None and len(t) > 1:
            every = max(1, int(round(step / float(np.median(np.diff(t))))))
    keep = np.arange(0, len(t), every)
    if len(t) and keep[-1] != len(t) - 1:
        keep = np.append(keep, len(t) - 1)
    return keep, int(every)


def write_baseline(source: str | Path | ResultFile, path: str | Path, every: int | None = None,
                   step: float | None = None, extra_attrs: Mapping[str, Any] | None = None,
                   ) -> Path:
    """Write a small golden copy of a result: down-sampled in time, gzip-compressed.

    Parameters
    ----------
    source : path or ResultFile
    path : path
        Written atomically.
    every : int, optional
        Keep every ``every``-th sample (and the last one).
    step : float, optional
        Alternatively the target spacing [s]; rounded to a whole number of samples.
    extra_attrs : mapping, optional
        More root attributes (e.g. the case name and the config file).

    Returns
    -------
    Path
        ``path``, now holding the baseline.

    Raises
    ------
    StoreError
        ``source`` is not a readable result, or ``path`` cannot be written.
    """
    res = read_result(source)
    t = np.asarray(res.time, float)
    keep, every = downsample_index(t, every, step)
    attrs = {**res.attrs, "baseline_downsample": every, "baseline_source_samples": len(t),
             "baseline_created_utc": utc_timestamp(),
             **(extra_attrs or {})}
    series_keys = set(res.series_keys())
    series = {k: v[keep] for k, v in sorted(res.data.items()) if k in series_keys}
    static = {k: v for k, v in sorted(res.data.items()) if k != "time" and k not in series_keys}
    return write_file(path, attrs, t[keep], series, static, res.metrics, units=res.units,
                      compact=True)

