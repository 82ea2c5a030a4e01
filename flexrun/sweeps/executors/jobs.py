"""Jobs: what runs on a worker, and what comes back.

A job is one resolved config; running it (:func:`run_job`, on a worker) writes one result
file ``<store>/<run_id>.h5`` and returns an :class:`Outcome`. A job never raises for a failed
simulation: an exception or a non-finite state inside the run is a failed result with its
traceback, written like any other result. :func:`record_failure` writes the failed result
on the driver's side when the worker could not (it died, or the job timed out).
"""

from __future__ import annotations

import os
import sys
import time
import traceback
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flexrun.config import parse_config
from flexrun.errors import FlexrunError, StoreError
from flexrun.io.store import Store
from flexrun.io.writer import fletcher32
from flexrun.results.record import failed_result
from flexrun.util.blas import single_threaded_blas
from flexrun.util.jsonsafe import json_safe

__all__ = ["Job", "JobGroup", "CheckJob", "CheckOutcome", "check_job", "Outcome", "batch_key",
           "group_jobs", "members", "run_job", "run_group", "record_failure", "warm_up",
           "single_threaded_blas"]


def _runner(name: str):
    """``simulate`` or ``simulate_batch`` of :mod:`flexrun.run`, imported on first use: they
    bring the simulation, controller and analysis modules (a second at load 4), and a
    sweep's first line comes before that (the driver imports this module at once). Module
    attributes, as if imported at the top (tests replace them)."""
    fn = globals().get(name)
    if fn is None:
        from flexrun.run.batch import simulate_batch
        from flexrun.run.simulate import simulate

        globals().setdefault("simulate", simulate)
        globals().setdefault("simulate_batch", simulate_batch)
        fn = globals()[name]
    return fn


def __getattr__(name: str):
    if name in ("simulate", "simulate_batch"):
        return _runner(name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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
    worker : str
        The worker it should run on where it can (the one that pre-checked it and holds
        its built model); ``""`` for any.
    """

    index: int
    run_id: str
    config: Any
    store: str
    force: bool = False
    attempt: int = 0
    analyze: bool = False
    worker: str = ""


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
        Time spent in :func:`flexrun.run.simulate.simulate` [s].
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
    store_error : bool
        The store could not be written (full disk, read-only): ``error`` says why, nothing
        of the job was kept, and the driver stops scheduling.
    entry : flexrun.io.index.Entry or None
        The store-index entry of the result file the job wrote (the driver adds them to
        the index in batches); ``None`` when it wrote none.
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
    store_error: bool = False
    entry: Any = None

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    # the ways a job ends, one constructor each
    @classmethod
    def computed_now(cls, job: Job, result, *, entry=None, job_time_s: float,
                     cpu_time_s: float, worker: str) -> Outcome:
        """The job simulated ``result`` (a RunResult, ok or failed) and wrote its file."""
        return cls(index=job.index, run_id=job.run_id, status=result.status,
                   error=result.error, metrics=json_safe(result.metrics), entry=entry,
                   sim_time_s=float(result.info.get("wall_time_s", 0.0)),
                   job_time_s=job_time_s, computed=True, worker=worker,
                   attempts=job.attempt + 1, cpu_time_s=cpu_time_s)

    @classmethod
    def found_done(cls, job: Job, state, *, job_time_s: float, cpu_time_s: float,
                   worker: str) -> Outcome:
        """A good result of the job was already in the store (``state``): not recomputed."""
        return cls(index=job.index, run_id=job.run_id, status="ok", metrics=state.metrics,
                   job_time_s=job_time_s, computed=False, worker=worker,
                   attempts=job.attempt + 1, cpu_time_s=cpu_time_s)

    @classmethod
    def not_stored(cls, job: Job, exc: Exception, job_time_s: float) -> Outcome:
        """The job's result could not be written (full disk, read-only store): the driver
        stops scheduling."""
        return cls(index=job.index, run_id=job.run_id, status="failed", error=str(exc),
                   job_time_s=job_time_s, worker=_worker_name(), attempts=job.attempt + 1,
                   store_error=True)

    @classmethod
    def recorded_failure(cls, job: Job, message: str) -> Outcome:
        """The driver recorded the job as failed (its worker died, or it timed out)."""
        return cls(index=job.index, run_id=job.run_id, status="failed", error=message,
                   attempts=job.attempt + 1)


def _worker_name() -> str:
    import socket

    return f"{socket.gethostname()}:{os.getpid()}"


def _simulate_safely(config, analyze: bool = False):
    """:func:`flexrun.run.simulate.simulate`, turning any exception into a failed result."""
    start = time.perf_counter()
    try:
        # the planner checked the limits
        result = _runner("simulate")(config, allow_large=True, analyze=analyze)
    except Exception as exc:  # a job never raises: the failure is the result
        return _failed(config, exc, time.perf_counter() - start)
    return _checked(result)


def _failed(config, exc: BaseException, wall_time_s: float, tb: str | None = None):
    """The failed result of a run that raised ``exc``: a flexrun error (a config the model
    or controller refuses, a limit) as its message alone, anything else with its traceback
    (a real crash, for whoever debugs it)."""
    if isinstance(exc, FlexrunError):
        return failed_result(config, f"{type(exc).__name__}: {exc}", wall_time_s)
    first = f"{type(exc).__name__}: {exc}".splitlines()[0]
    if tb is None:
        tb = traceback.format_exc()
    return failed_result(config, f"{first}\n{tb}", wall_time_s)


def _checked(result):
    """A result that is ok but holds non-finite values is a failed one."""
    import numpy as np

    if result.ok:
        for key, arr in result.data.items():
            a = np.asarray(arr)
            if a.dtype.kind in "fc" and not np.all(np.isfinite(a)):
                result.status = "failed"
                result.error = f"non-finite values (NaN or Inf) in {key}"
                break
    return result


class _Jobs:
    """What a unit of several jobs answers for its first job (its place in the sweep)."""

    jobs: tuple[Job, ...]

    @property
    def index(self) -> int:
        return self.jobs[0].index

    @property
    def run_id(self) -> str:
        return self.jobs[0].run_id


@dataclass(frozen=True, kw_only=True)
class CheckJob(_Jobs):
    """The pre-check of some points, run on a worker before any job of the sweep runs:
    :func:`flexrun.run.simulate.preflight` for each (the model built, the controller
    options checked, the RK4 step checked). The worker holds what it built
    (:func:`flexrun.run.build.hold_model`) until the point's run there releases it, so
    the jobs it then runs build nothing again.

    Attributes
    ----------
    jobs : tuple of Job
    holder : str
        The sweep run that holds the models (a new one releases the holds of the last);
        ``""``: nothing is held (a check run in the driver).
    """

    jobs: tuple[Job, ...]
    attempt: int = 0
    holder: str = ""


@dataclass(kw_only=True)
class CheckOutcome:
    """What the pre-check of a :class:`CheckJob` found.

    Attributes
    ----------
    errors : list of (int, str, str or None, str or None)
        ``(point index, message, source, field)`` of each point refused.
    worker : str
        The worker that checked (and holds the built models): host and process id, or a
        Dask worker's address.
    wall_time_s : float
    """

    errors: list
    worker: str = ""
    wall_time_s: float = 0.0


def check_job(job: CheckJob) -> CheckOutcome:
    """Run the pre-check of ``job`` (:class:`CheckJob`) here."""
    from flexrun.errors import ConfigError
    from flexrun.run.build import hold_model
    from flexrun.run.simulate import preflight

    t0 = time.perf_counter()
    errors = []
    for j in job.jobs:
        try:   # the planner checked the limits
            preflight(j.config, allow_large=True)
        except ConfigError as exc:
            errors.append((j.index, exc.message, exc.source, exc.field))
        else:
            if job.holder:   # for its run here (released there)
                hold_model(j.config, job.holder)
    return CheckOutcome(errors=errors, worker=_checker_name(),
                        wall_time_s=time.perf_counter() - t0)


def _checker_name() -> str:
    """Where the checked points should run: inside a Dask worker its address (the Dask
    backend submits them there), else host and process id (:func:`_worker_name`)."""
    dist = sys.modules.get("distributed")   # loaded in a Dask worker only
    if dist is not None:
        try:
            return dist.get_worker().address
        except ValueError:   # not inside a Dask worker
            pass
    return _worker_name()


def run_job(job: Job | JobGroup | CheckJob) -> Outcome | list[Outcome] | CheckOutcome:
    """Run one job on a worker: simulate ``job.config`` and write its result file.

    Holds the run's file lock while computing, so two sweeps sharing a point compute it once:
    the second finds the result done (``computed=False``) unless ``job.force``. A
    :class:`JobGroup` runs through :func:`run_group` (a list of outcomes), a
    :class:`CheckJob` through :func:`check_job`.
    """
    if isinstance(job, CheckJob):
        return check_job(job)
    t0 = time.perf_counter()
    try:
        return run_group(job) if isinstance(job, JobGroup) else _run_job(job)
    except StoreError as exc:  # full disk, read-only store: nothing of the job was kept
        lost = [Outcome.not_stored(j, exc, time.perf_counter() - t0) for j in members(job)]
        return lost if isinstance(job, JobGroup) else lost[0]
    finally:   # the models its pre-check held here
        _release(job)


def _release(job: Job | JobGroup) -> None:
    """Release the models a pre-check held here for the points of ``job``
    (:func:`flexrun.run.build.release_model`)."""
    if "flexrun.run.build" in sys.modules:   # else nothing was built, nor held
        from flexrun.run.build import release_model

        for j in members(job):
            release_model(j.config)


def _run_job(job: Job) -> Outcome:

    store = Store(job.store)
    t0, c0 = time.perf_counter(), time.thread_time()
    with store.run_lock(job.run_id):
        if not job.force:
            state = store.status(job.run_id)
            if state.ok:
                return Outcome.found_done(job, state, job_time_s=time.perf_counter() - t0,
                                          cpu_time_s=time.thread_time() - c0,
                                          worker=_worker_name())
        result = _simulate_safely(job.config, job.analyze)
        _, entry = store.write(result, with_entry=True)
    return Outcome.computed_now(job, result, entry=entry, job_time_s=time.perf_counter() - t0,
                                cpu_time_s=time.thread_time() - c0, worker=_worker_name())


@dataclass(frozen=True, kw_only=True)
class JobGroup(_Jobs):
    """Jobs a worker runs together: their integrations share batched compiled calls
    (:func:`flexrun.run.batch.simulate_batch`), and each still writes its own result file.

    The driver treats a group as its members: one outcome each, and a group whose worker
    died is run again as single jobs (so a member that crashes its worker fails alone).

    Attributes
    ----------
    jobs : tuple of Job
        Distinct runs, in sweep order.
    worker : str
        As :attr:`Job.worker`.
    """

    jobs: tuple[Job, ...]
    worker: str = ""

    @property
    def store(self) -> str:
        return self.jobs[0].store

    @property
    def config(self):
        return self.jobs[0].config

    @property
    def attempt(self) -> int:
        return max(j.attempt for j in self.jobs)


def batch_key(config) -> tuple:
    """What two configs must share to be worth one :class:`JobGroup`: the chain's structure
    (model, links, modes, joint types), the controller and its sampling, the solver's method,
    step, horizon and output step. The worker regroups exactly
    (:func:`flexrun.run.batch.simulate_batch`); this is the driver's cheap guess."""
    s, c = config.solver, config.controller
    return (config.model, config.basis, config.n_modes, tuple(j.type for j in config.joints),
            len(config.links), c.name, c.sampling, s.method, s.dt, s.t_end, s.output_dt)


def group_jobs(jobs: list[Job], slots: int, max_size: int = 32) -> list[Job | JobGroup]:
    """Jobs with the same :func:`batch_key` in groups of up to ``max_size``, small enough
    that every slot gets about two (load balance, progress); a lone job stays a Job."""
    buckets: dict[tuple, list[Job]] = {}
    for j in jobs:
        buckets.setdefault(batch_key(j.config), []).append(j)
    out: list[Job | JobGroup] = []
    for bucket in buckets.values():
        size = max(1, min(max_size, -(-len(bucket) // max(2 * slots, 1))))
        for a in range(0, len(bucket), size):
            part = bucket[a:a + size]
            out.append(part[0] if len(part) == 1 else JobGroup(jobs=tuple(part)))
    return out


def members(job: Job | JobGroup) -> tuple[Job, ...]:
    """The jobs of a job or a group."""
    return job.jobs if isinstance(job, JobGroup) else (job,)


def run_group(group: JobGroup) -> list[Outcome]:
    """Run a group of jobs on a worker: :func:`run_job` for each, their integrations batched.

    Members with a good result (and no ``force``) are not recomputed. Each member's run
    lock is held while that member is checked again and written, not while the group
    computes: the members' run ids span many lock stripes (:data:`~flexrun.io.store
    .RUN_LOCK_PREFIX`), and holding them all for the whole group made two workers wait
    for each other's groups. So two sweeps that share a point and reach it at the same
    moment may both compute it; the later one finds the earlier's result at its write and
    keeps it (``computed=False``). A member that fails, in its build or its integration,
    fails alone: its failed result is written like any other. Each member's
    ``job_time_s`` and ``cpu_time_s`` are its share of the group's.
    """
    store = Store(group.store)
    t0, c0 = time.perf_counter(), time.thread_time()
    jobs = group.jobs
    found: dict[int, Any] = {}
    results: dict[int, Any] = {}
    entries: dict[int, Any] = {}
    todo = []
    for k, j in enumerate(jobs):
        state = None if j.force else store.status(j.run_id)
        if state is not None and state.ok:
            found[k] = state
        else:
            todo.append(k)
    start = time.perf_counter()
    try:
        out = _runner("simulate_batch")([jobs[k].config for k in todo], allow_large=True,
                             analyze=group.jobs[0].analyze)
    except Exception:  # noqa: BLE001 - not one member's fault: each on its own
        out = [None] * len(todo)
    for k, res in zip(todo, out, strict=True):
        if res is None:
            res = _simulate_safely(jobs[k].config, jobs[k].analyze)
        elif isinstance(res, BaseException):
            tb = "".join(traceback.format_exception(res))
            res = _failed(jobs[k].config, res, time.perf_counter() - start, tb)
        else:
            res = _checked(res)
        results[k] = res
    unwritten = _store_group(store, jobs, results, found, entries)
    share = (time.perf_counter() - t0) / len(jobs)
    cpu = (time.thread_time() - c0) / len(jobs)
    worker = _worker_name()
    outcomes = []
    for k, j in enumerate(jobs):
        if k in found:
            outcomes.append(Outcome.found_done(j, found[k], job_time_s=share, cpu_time_s=cpu,
                                               worker=worker))
        elif k not in entries:
            outcomes.append(Outcome.not_stored(j, unwritten, share))
        else:
            outcomes.append(Outcome.computed_now(j, results[k], entry=entries.get(k),
                                                 job_time_s=share, cpu_time_s=cpu,
                                                 worker=worker))
    return outcomes


def _store_group(store: Store, jobs: tuple[Job, ...], results: dict[int, Any],
                 found: dict[int, Any], entries: dict[int, Any]) -> StoreError | None:
    """Write the results of a group's members (by member position) into the store.

    Every file is written under its temporary name first, all are made durable together
    (one flush, :meth:`Store.sync`), then each is renamed into place under its run lock,
    unless another sweep wrote that run meanwhile (it goes to ``found``), and the renames
    are made durable once. ``entries`` gets the index entry of each file put in place.
    Returns the error that stopped the writes (a full disk: the members not in ``entries``
    or ``found`` are not kept), else None.
    """
    staged: dict[int, Any] = {}
    try:
        try:
            for k, res in results.items():
                staged[k] = store.stage(res)
            store.sync(list(staged.values()))
            for k, item in list(staged.items()):
                j = jobs[k]
                with store.run_lock(j.run_id):
                    state = None if j.force else store.status(j.run_id)
                    if state is not None and state.ok:   # another sweep wrote it meanwhile
                        found[k] = state
                        item.drop()
                    else:
                        entries[k] = item.commit()[1]
                del staged[k]
        finally:
            for item in staged.values():   # not put in place: no temporary left
                item.drop()
            if entries:
                store.sync_renames()
    except StoreError as exc:  # full disk: this member and the rest are not kept
        return exc
    return None


def warm_up(config=None) -> None:
    """Load the compiled kernels (numba's disk cache) with a two-step run of ``config``.

    Used as the pool initializer so that the first real job does not pay for it.
    """
    simulate = _runner("simulate")
    try:
        if config is None:
            config = parse_config({"preset": "IV"})
        dt = config.solver.dt
        solver = config.solver.model_copy(update={"t_end": 2 * dt, "output_dt": None})
        simulate(config.model_copy(update={"solver": solver}))
        fletcher32(np.zeros((1, 2), np.uint8))   # the writer's compiled checksum too
    except Exception as exc:  # a warm-up is only an optimisation...
        cause = exc
        while cause is not None:  # ...but a Ctrl-C that numba wrapped in an error is not
            if isinstance(cause, KeyboardInterrupt | SystemExit):
                raise cause from None
            cause = cause.__cause__ or cause.__context__


def record_failure(job: Job, message: str) -> Outcome:
    """Write ``job`` as a failed result (driver side: the worker could not)."""
    from filelock import Timeout

    store = Store(job.store)
    store.clean_tmp([job.run_id])
    try:
        with store.run_lock(job.run_id, timeout=5):
            store.write_failed(job.config, message)
    except (Timeout, StoreError, OSError) as exc:
        message += f"\n(the failure could not be recorded in the store: {exc})"
    return Outcome.recorded_failure(job, message)
