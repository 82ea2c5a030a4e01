"""Compare result files as time series: the engine under ``flexrun compare`` and CI baselines.

- :mod:`flexrun.compare.tolerance`: tolerance specs (``|new - base| <= atol + rtol * scale``
  per component), per-dataset patterns, the ``--tol`` and ``--window`` parsers;
- :mod:`flexrun.compare.core`: comparing two results (time-grid alignment, range-relative
  max and RMS norms, the verdict of each dataset and metric);
- :mod:`flexrun.compare.matching`: which results are compared with which (two files, or two
  directories or sweep manifests matched run by run);
- :mod:`flexrun.compare.outcome`: what a comparison says (rows, per-run and per-set
  verdicts, exit codes, text and JSON).

Outcomes (and ``flexrun compare`` exit codes): ``pass`` (0), ``regression`` (1: a dataset
beyond tolerance, a run that failed, a run missing from a directory), ``incomparable`` (2:
another schema or model, other shapes, a dataset missing, time spans that do not overlap).

Example::

    from flexrun.compare import compare_paths
    cmp = compare_paths("tests/baselines/model4_bangbang.h5", "results/410dfca3e46495fc.h5",
                        rtol=1e-6, tolerances={"states/q*": (1e-5, 0.0)})
    print(cmp.format())
    cmp.exit_code        # 0, 1 or 2

Golden baselines are written by :func:`flexrun.io.baseline.write_baseline`.
"""

from flexrun.compare.core import compare_results
from flexrun.compare.matching import compare_paths, manifest_files, result_files, run_files
from flexrun.compare.outcome import EXIT_CODES, Comparison, Row, RunComparison
from flexrun.compare.tolerance import (
    BUILTIN_TOLERANCES,
    DEFAULT_ATOL,
    DEFAULT_RTOL,
    Tolerance,
    ToleranceTable,
    as_tolerance,
    parse_tolerance,
    parse_window,
)

__all__ = ["Tolerance", "ToleranceTable", "Row", "RunComparison", "Comparison",
           "DEFAULT_RTOL", "DEFAULT_ATOL", "BUILTIN_TOLERANCES", "EXIT_CODES",
           "compare_results", "compare_paths", "parse_window", "parse_tolerance",
           "as_tolerance", "result_files", "run_files", "manifest_files"]
