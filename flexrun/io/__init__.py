"""Storage: result files, the result store, sweep manifests, queries and golden baselines.

- :mod:`flexrun.io.hdf5`: the result file layout, the one writer (:func:`write_file`) and
  readers (:func:`read_result`, :func:`read_attrs`); the only module that opens result files;
- :mod:`flexrun.results.layout`: every dataset's dimensions, unit and long name, and the one
  function that creates the datasets (named dimension scales netCDF tools read);
- :mod:`flexrun.io.views`: :func:`open_result`, a result as xarray and pandas;
- :mod:`flexrun.io.export`: time series of several runs as CSV, parquet or ``.mat``;
- :mod:`flexrun.io.store`: the result store (files, locks, run states, the run table);
- :mod:`flexrun.io.manifest`: sweep manifests (``STORE/sweeps/<sweep_id>.json``);
- :mod:`flexrun.io.query`: the ``--where`` filter language of the run table;
- :mod:`flexrun.io.baseline`: golden baselines (down-sampled compressed copies);
- :mod:`flexrun.io.atomic`: atomic file writes;
- :mod:`flexrun.io.index`: the store's index (what each file holds, by its identity).

The names below are imported from their modules on first use (PEP 562), so what reads
only the index and the manifests (``runs ls``) loads no HDF5, config or numba code.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from flexrun.util.lazy import lazy_attributes

#: Public name -> the module that defines it.
_LAZY = {
    "write_baseline": "flexrun.io.baseline",
    **dict.fromkeys(["ResultFile", "read_attrs", "read_result", "write_file", "write_result"],
                    "flexrun.io.hdf5"),
    "Manifest": "flexrun.io.manifest",
    **dict.fromkeys(["RunState", "Store", "load_runs", "open_result", "result_files"],
                    "flexrun.io.store"),
}

__all__ = ["ResultFile", "read_result", "read_attrs", "write_result", "write_file",
           "write_baseline", "Store", "Manifest", "RunState", "load_runs", "result_files",
           "open_result"]


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY, __all__)


if TYPE_CHECKING:  # for type checkers and IDEs: the same names, eagerly
    from flexrun.io.baseline import write_baseline
    from flexrun.io.hdf5 import ResultFile, read_attrs, read_result, write_file, write_result
    from flexrun.io.manifest import Manifest
    from flexrun.io.store import RunState, Store, load_runs, open_result, result_files
