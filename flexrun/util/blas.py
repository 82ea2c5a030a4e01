"""One BLAS thread: flexrun's matrices are small (a few dozen rows at most), so a BLAS
thread pool never speeds it up, and OpenBLAS keeps its threads spinning after each call,
taking a core from whatever else runs: the other sweep worker, or other flexrun processes
(docs/performance.md)."""

from __future__ import annotations

import os

__all__ = ["single_threaded_blas"]


def single_threaded_blas() -> None:
    """Limit the BLAS/OpenMP libraries loaded so far to one thread (threadpoolctl).

    One worker per core is a sweep's parallelism; a BLAS pool per worker on top of it made
    two workers on two cores as slow as one.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - a declared dependency
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
        return
    threadpool_limits(1)
