"""Jobs: what runs on a worker, and what comes back.

A job is one resolved config; running it (:func:`run_job`, on a worker) writes one result
file ``<store>/<run_id>.h5`` and returns an :class:`Outcome`. A job never raises for a failed
simulation: an exception or a non-finite state inside the run is a failed result with its
traceback, written like any other result. :func:`record_failure` writes the failed result
on the driver's side when the worker could not (it died, or the job timed out).
"""

from __future__ import annotations

import os
import time
import traceback
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Job", "Outcome", "run_job", "record_failure", "warm_up", "single_threaded_blas"]


@dataclass(frozen=True, kw_only=True)
class Job:
    """One run to do.

    Attributes
    ----------
    index : int
        The sweep point (for messages).
    run_id : str
    config : flexrun.config.Config
    store : str
        Absolute path of the store directory (workers write there).
    force : bool
        Recompute even if a good result exists.
    attempt : int
        0 for the first try, 1 for the retry after a worker died.
    analyze : bool
        Also write the linear analysis to the result's ``/analysis`` (docs/analysis.md).
    """

    index: int
    run_id: str
    config: Any
    store: str
    force: bool = False
    attempt: int = 0
    analyze: bool = False


@dataclass(kw_only=True)
class Outcome:
    """What came of a job.

    Attributes
    ----------
    index : int
    run_id : str
    status : str
        ``"ok"`` or ``"failed"``.
    error : str or None
        First line: what went wrong; then the traceback where there is one.
    metrics : dict
        JSON-safe metrics of the run.
    sim_time_s : float
        Time spent in :func:`flexrun.runner.simulate` [s].
    job_time_s : float
        Time of the whole job on the worker (lock, store check, simulate, write) [s].
    computed : bool
        False when the result was found already done (by another sweep) and not recomputed.
    worker : str
        Host and process id of the worker.
    attempts : int
    cpu_time_s : float
        CPU time of the job's thread on the worker [s] (against ``job_time_s``: how much of
        the job the worker actually had a core for).
    """

    index: int
    run_id: str
    status: str
    error: str | None = None
    metrics: dict = field(default_factory=dict)
    sim_time_s: float = 0.0
    job_time_s: float = 0.0
    computed: bool = True
    worker: str = ""
    attempts: int = 1
    cpu_time_s: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def _worker_name() -> str:
    import socket

    return f"{socket.gethostname()}:{os.getpid()}"


def _simulate_safely(config, analyze: bool = False):
    """:func:`flexrun.runner.simulate`, turning any exception into a failed result."""
    import numpy as np

    from flexrun.io.store import failed_result
    from flexrun.runner import simulate

    start = time.perf_counter()
    try:
        # the planner checked the limits
        result = simulate(config, allow_large=True, analyze=analyze)
    except Exception as exc:  # a job never raises: the failure is the result
        first = f"{type(exc).__name__}: {exc}".splitlines()[0]
        return failed_result(config, f"{first}\n{traceback.format_exc()}",
                             time.perf_counter() - start)
    if result.ok:
        for key, arr in result.data.items():
            a = np.asarray(arr)
            if a.dtype.kind in "fc" and not np.all(np.isfinite(a)):
                result.status = "failed"
                result.error = f"non-finite values (NaN or Inf) in {key}"
                break
    return result


def run_job(job: Job) -> Outcome:
    """Run one job on a worker: simulate ``job.config`` and write its result file.

    Holds the run's file lock while computing, so two sweeps sharing a point compute it once:
    the second finds the result done (``computed=False``) unless ``job.force``.
    """
    from flexrun.io.store import Store
    from flexrun.util.jsonsafe import json_safe

    store = Store(job.store)
    t0, c0 = time.perf_counter(), time.thread_time()
    with store.run_lock(job.run_id):
        if not job.force:
            state = store.status(job.run_id)
            if state.ok:
                return Outcome(index=job.index, run_id=job.run_id, status="ok",
                               metrics=state.metrics, job_time_s=time.perf_counter() - t0,
                               computed=False, worker=_worker_name(), attempts=job.attempt + 1,
                               cpu_time_s=time.thread_time() - c0)
        result = _simulate_safely(job.config, job.analyze)
        store.write(result)
    return Outcome(index=job.index, run_id=job.run_id, status=result.status, error=result.error,
                   metrics=json_safe(result.metrics),
                   sim_time_s=float(result.info.get("wall_time_s", 0.0)),
                   job_time_s=time.perf_counter() - t0, computed=True, worker=_worker_name(),
                   attempts=job.attempt + 1, cpu_time_s=time.thread_time() - c0)


def warm_up(config=None) -> None:
    """Load the compiled kernels (numba's disk cache) with a two-step run of ``config``.

    Used as the pool initializer so that the first real job does not pay for it.
    """
    from flexrun.config import parse_config
    from flexrun.runner import simulate

    try:
        if config is None:
            config = parse_config({"preset": "IV"})
        dt = config.solver.dt
        solver = config.solver.model_copy(update={"t_end": 2 * dt, "output_dt": None})
        simulate(config.model_copy(update={"solver": solver}))
    except Exception as exc:  # a warm-up is only an optimisation...
        cause = exc
        while cause is not None:  # ...but a Ctrl-C that numba wrapped in an error is not
            if isinstance(cause, KeyboardInterrupt | SystemExit):
                raise cause from None
            cause = cause.__cause__ or cause.__context__


def single_threaded_blas() -> None:
    """Limit the BLAS/OpenMP libraries loaded so far to one thread (threadpoolctl).

    One worker per core is the parallelism; a BLAS pool per worker on top of it (OpenBLAS
    spins its threads between calls) made two workers on two cores as slow as one.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - a declared dependency
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
        return
    threadpool_limits(1)


def record_failure(job: Job, message: str) -> Outcome:
    """Write ``job`` as a failed result (driver side: the worker could not)."""
    from filelock import Timeout

    from flexrun.errors import StoreError
    from flexrun.io.store import Store

    store = Store(job.store)
    store.clean_tmp([job.run_id])
    try:
        with store.run_lock(job.run_id, timeout=5):
            store.write_failed(job.config, message)
    except (Timeout, StoreError, OSError) as exc:
        message += f"\n(the failure could not be recorded in the store: {exc})"
    return Outcome(index=job.index, run_id=job.run_id, status="failed", error=message,
                   attempts=job.attempt + 1)
