"""The backend protocol: what :func:`~flexrun.sweeps.executors.execute` needs of a backend.

A backend runs :class:`~flexrun.sweeps.executors.jobs.Job` objects somewhere (worker
processes on this machine: :class:`~flexrun.sweeps.executors.local.LocalPool`; a Dask
cluster: :class:`~flexrun.sweeps.executors.dask.DaskPool`) and reports what became of them.
One driver loop (:func:`~flexrun.sweeps.executors.driver.execute`) drives every backend; the
failure handling (retry once after a worker death, record a timeout or a crash as a failed
result, stop at Ctrl-C) lives in the driver, not in the backends.
"""

from __future__ import annotations

import os
from enum import StrEnum
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

if TYPE_CHECKING:
    from flexrun.config import Config
    from flexrun.sweeps.executors.jobs import Job

__all__ = ["Backend", "BackendEvent", "Handle", "default_workers"]

#: What a backend hands out for a submitted job (a ticket number, a Dask future, ...).
Handle = Any


class BackendEvent(StrEnum):
    """What a backend reports about a job in :meth:`Backend.wait`."""

    #: The job function returned; the payload is its :class:`~.jobs.Outcome`.
    DONE = "done"
    #: The job function raised on the worker; the payload is the traceback text.
    ERROR = "error"
    #: The worker died while running the job; the payload says how. The driver retries.
    DIED = "died"
    #: The job was waiting on a worker that died and never started: submit it again
    #: (not the job's fault, not counted as an attempt). The payload is ``None``.
    REQUEUE = "requeue"


@runtime_checkable
class Backend(Protocol):
    """A place to run jobs, as :func:`~flexrun.sweeps.executors.execute` drives it.

    Rules an implementation follows:

    1. :meth:`start` is called once, before anything else; it may take long (it starts
       workers, connects to a cluster) and sets :attr:`start_time_s`. It raises
       :class:`~flexrun.errors.ConfigError` for a bad address or setting.
    2. :attr:`slots` is how many jobs may be in flight (submitted, not yet reported) at a
       time; the driver never submits more. It may change while running (a cluster grows).
    3. :meth:`submit` never blocks on the job: it returns a hashable handle at once, or
       ``None`` when no worker can take the job right now (the driver submits it again
       after the next :meth:`wait`).
    4. :meth:`wait` returns within about ``timeout`` seconds with the events since the last
       call, as ``(handle, BackendEvent, payload)``; every submitted handle is reported
       exactly once (``DONE``, ``ERROR``, ``DIED`` or ``REQUEUE``), unless it was killed.
       A job function's own failures are outcomes (``DONE``): ``ERROR`` is for a job
       function that raised.
    5. :meth:`started` says when (``time.monotonic()``) the job of a handle started to run
       on a worker, or ``None`` if not yet (or unknown); a job's timeout counts from then.
    6. :meth:`kill` stops the job of a handle at once; that handle is not reported again.
       It returns the handles that were waiting behind it and must be submitted again.
    7. :meth:`close` stops everything still running and releases the workers; it is called
       once, also after an error or a Ctrl-C, and must not raise (except
       ``KeyboardInterrupt``). Results already written stay.
    8. Jobs run in other processes and write their result files themselves; the backend
       never touches the store, and a job that is stopped leaves at most a temporary file,
       which the driver removes.
    9. :attr:`warm_config` is the config the workers warm up with (loading the compiled
       kernels before the first job); ``None`` lets the caller set it before :meth:`start`.
    10. A backend that places jobs on workers (the local pool) may have a method
        ``next_worker() -> str | None``: the worker (as :attr:`~.jobs.Job.worker` names
        it) that should take the next job. The driver then submits that worker's own
        next job (the pre-check held its model there), else another.
    """

    start_time_s: float
    warm_config: Config | None

    @property
    def slots(self) -> int: ...

    def describe(self) -> str:
        """One line for the user: what runs the jobs (``2 local worker processes``)."""
        ...

    def start(self) -> None: ...

    def submit(self, job: Job) -> Handle | None: ...

    def wait(self, handles: list[Handle], timeout: float
             ) -> list[tuple[Handle, BackendEvent, Any]]: ...

    def started(self, handle: Handle, submitted: float) -> float | None: ...

    def kill(self, handle: Handle) -> list[Handle]: ...

    def close(self) -> None: ...


def default_workers() -> int:
    """The number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)
