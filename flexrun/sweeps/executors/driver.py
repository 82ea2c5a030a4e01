"""The driver: one loop that runs jobs on any backend and handles their failures.

:func:`execute` keeps the backend's slots full, collects outcomes and handles failures the
same way for every backend (:mod:`~flexrun.sweeps.executors.base`): an exception or a
non-finite state inside a job is a failed result with its traceback (written by the job); a
job whose worker died is retried once, then recorded as failed; a job over the timeout is
stopped and recorded as failed. Ctrl-C (or fail-fast) stops the workers; results already
written stay, and no partial file is left under a final name (writes are atomic; the
temporaries of stopped jobs are removed).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from flexrun.io.store import Store
from flexrun.sweeps.executors.base import Backend, BackendEvent
from flexrun.sweeps.executors.jobs import (
    CheckJob,
    Job,
    JobGroup,
    Outcome,
    check_job,
    members,
    record_failure,
)

__all__ = ["execute", "Execution", "JobEvent"]


@dataclass(kw_only=True)
class Execution:
    """Result of :func:`execute`.

    Attributes
    ----------
    outcomes : list of Outcome
        In the order they finished.
    not_run : list of Job
        Jobs that did not finish (interrupted, or stopped by fail-fast).
    interrupted : bool
        Ctrl-C.
    stopped : bool
        Fail-fast stopped at a failure.
    start_time_s, wall_time_s : float
        Backend start-up and total time [s].
    refused : list of (int, str, str or None, str or None)
        What the pre-check on the workers refused: ``(point index, message, source,
        field)``; nothing ran then.
    check_time_s : float
        Wall time of the pre-check on the workers [s].
    """

    outcomes: list[Outcome]
    not_run: list[Job]
    interrupted: bool = False
    stopped: bool = False
    start_time_s: float = 0.0
    wall_time_s: float = 0.0
    refused: list = dataclasses.field(default_factory=list)
    check_time_s: float = 0.0


class JobEvent(StrEnum):
    """What :func:`execute` reports to its ``on_event`` callback."""

    #: A job finished (ok or failed); the payload is its :class:`~.jobs.Outcome`.
    DONE = "done"
    #: A job's worker died and the job runs again; the payload says why.
    RETRY = "retry"


def execute(jobs: list[Job | JobGroup], backend: Backend, *, timeout: float | None = None,
            fail_fast: bool = False, retries: int = 1, on_event: Callable | None = None,
            poll: float = 0.2, precheck: bool = False, on_stage: Callable | None = None,
            on_checked: Callable | None = None) -> Execution:
    """Run ``jobs`` on ``backend`` (a :class:`~.base.Backend`: local pool, Dask).

    Parameters
    ----------
    jobs : list of Job or JobGroup
        A :class:`~.jobs.JobGroup` runs on one worker and counts as its members: one
        outcome (and one ``on_event``) each; ``not_run`` lists members.
    backend : Backend
        Started here and closed at the end.
    timeout : float, optional
        Per-job limit [s]; a job over it is stopped and recorded as failed.
    fail_fast : bool
        Stop at the first failed job (running jobs are stopped, the rest not started).
    retries : int
        How often a job whose worker died is run again before it is recorded as failed.
    on_event : callable, optional
        ``on_event(kind, job, outcome_or_message)`` with a :class:`JobEvent` kind; called in
        the driver as things happen.
    poll : float
        How often the loop looks at timeouts and Ctrl-C [s].
    precheck : bool
        First run :func:`~flexrun.run.simulate.preflight` for every job on the workers
        (:class:`~.jobs.CheckJob`, one per job or group), in parallel; each job is then
        sent to the worker that checked it where it can (its built model and RK4 step
        check are in that worker's cache). If any point is refused nothing runs
        (:attr:`Execution.refused`).
    on_stage : callable, optional
        ``on_stage(text)``: what the run is doing now (starting workers, pre-check), for
        the user's first feedback.
    on_checked : callable, optional
        Called once the pre-check has passed (or at once without one), before any job runs.

    Returns
    -------
    Execution

    Notes
    -----
    Ctrl-C (SIGINT) while the jobs run does not raise ``KeyboardInterrupt`` at an arbitrary
    point: in the main thread, the loop takes it as a request (within ``poll`` seconds)
    and stops the backend; a second Ctrl-C while it stops is ignored, so stopping is never
    cut short. Ctrl-C while the backend starts raises as usual and ends the same way.
    """
    def emit(kind, job, payload):
        if on_event is not None:
            on_event(kind, job, payload)

    pending = _Pending(jobs)
    running: dict[Any, tuple[Job, float]] = {}
    outcomes: list[Outcome] = []
    interrupted = stopped = False
    t0 = time.perf_counter()
    start_time = 0.0
    ctrl_c = _InterruptFlag()
    refused: list = []
    check_time = 0.0
    try:
        if on_stage is not None:
            on_stage(f"starting {backend.describe()}")
        backend.start()
        start_time = backend.start_time_s
        ctrl_c.install()
        if precheck and pending:
            refused, pending, check_time = _precheck(pending, backend, poll, ctrl_c, on_stage)
            interrupted = ctrl_c.hit and not refused
        if on_checked is not None and not refused and not interrupted:
            on_checked()
        if on_stage is not None and pending:
            on_stage("running")
        next_worker = getattr(backend, "next_worker", None)
        while (pending and not stopped) or running:
            if ctrl_c.hit:
                interrupted = True
                break
            while pending and not stopped and len(running) < backend.slots:
                job = pending.pop(next_worker() if next_worker is not None else None)
                handle = backend.submit(job)
                if handle is None:  # no worker can take it until wait() has seen a death
                    pending.appendleft(job)
                    break
                running[handle] = (job, time.monotonic())
            for handle, kind, payload in backend.wait(list(running), poll):
                job, _ = running.pop(handle)
                if kind == BackendEvent.REQUEUE:  # was waiting on a worker that died: not its fault
                    pending.appendleft(job)
                    continue
                if kind == BackendEvent.DIED and job.attempt < retries:
                    # a group runs again as single jobs: a member that kills its worker
                    # then fails alone
                    for j in reversed(members(job)):
                        emit(JobEvent.RETRY, j, f"{payload}; retrying")
                        pending.appendleft(dataclasses.replace(j, attempt=j.attempt + 1))
                    continue
                for j, outcome in zip(members(job), _outcomes(job, kind, payload),
                                      strict=True):
                    outcomes.append(outcome)
                    emit(JobEvent.DONE, j, outcome)
                    if (fail_fast and not outcome.ok) or outcome.store_error:
                        stopped = True  # a store that cannot be written fails every job
            if timeout:
                for j, outcome in _stop_timed_out(running, pending, backend, timeout):
                    outcomes.append(outcome)
                    emit(JobEvent.DONE, j, outcome)
                    stopped = stopped or fail_fast
            if stopped:
                break
    except KeyboardInterrupt:
        interrupted = True
    finally:
        ctrl_c.install()  # also while stopping: a second Ctrl-C must not cut it short
        left = [j for job, _ in running.values() for j in members(job)]
        try:
            backend.close()
        except KeyboardInterrupt:
            interrupted = True
        if left:  # the stopped jobs' temporaries, now that their workers are gone
            with contextlib.suppress(Exception):
                Store(left[0].store).clean_tmp([j.run_id for j in left])
        ctrl_c.restore()
        interrupted = interrupted or ctrl_c.hit
    not_run = left + [j for job in pending for j in members(job)]
    return Execution(outcomes=outcomes, not_run=not_run, interrupted=interrupted,
                     stopped=stopped, start_time_s=start_time,
                     wall_time_s=time.perf_counter() - t0, refused=refused,
                     check_time_s=check_time)


def _outcomes(job: Job | JobGroup, kind: BackendEvent, payload) -> list[Outcome]:
    """The outcomes of the members of a job the backend reported ``DONE``, ``DIED`` (no
    retry left) or ``ERROR``; the driver records the failures of the last two."""
    if kind == BackendEvent.DONE:
        return payload if isinstance(job, JobGroup) else [payload]
    if kind == BackendEvent.DIED:
        return [record_failure(j, f"{payload} (tried {j.attempt + 1} times)")
                for j in members(job)]
    return [record_failure(j, f"job raised on the worker: {payload}") for j in members(job)]


def _stop_timed_out(running: dict, pending: _Pending, backend: Backend, timeout: float
                    ) -> list[tuple[Job, Outcome]]:
    """Kill the jobs running longer than ``timeout`` (their waiting neighbours go back to
    ``pending``) and record them as failed: ``(member, outcome)`` of each."""
    now = time.monotonic()
    out = []
    for handle, (job, submitted) in list(running.items()):
        started = backend.started(handle, submitted)
        if started is not None and now - started > timeout:
            for other in backend.kill(handle):
                pending.appendleft(running.pop(other)[0])
            running.pop(handle)
            out += [(j, record_failure(j, f"timed out after {timeout:g} s (job stopped)"))
                    for j in members(job)]
    return out


def _precheck(pending: _Pending, backend: Backend, poll: float, ctrl_c, on_stage
              ) -> tuple[list, _Pending, float]:
    """The pre-check of every pending job on the workers (:func:`_run_checks`): what it
    refused, the jobs to run (each in the queue of the worker that checked it, which
    holds its model; none when a point was refused or Ctrl-C came) and its wall time
    [s]."""
    if on_stage is not None:
        n = sum(len(members(j)) for j in pending)
        on_stage(f"pre-check of {n} points on the workers (each model built, its "
                 "controller made and its RK4 step checked)")
    t0 = time.perf_counter()
    refused, where = _run_checks(list(pending), backend, poll, ctrl_c)
    check_time = time.perf_counter() - t0
    if refused or ctrl_c.hit:
        return refused, _Pending(), check_time
    return refused, _Pending([_placed(j, where) for j in pending]), check_time


def _run_checks(work: list[Job | JobGroup], backend: Backend, poll: float, ctrl_c
                ) -> tuple[list, dict[int, str]]:
    """The pre-check of ``work`` on the backend's workers: the points refused (sorted by
    index) and the worker that checked each job or group (by its first point index).

    A check whose worker died or raised is run here instead (the same check)."""
    holder = f"{os.getpid()}-{time.time_ns()}"   # this run's holds on the workers
    todo = deque(CheckJob(jobs=members(j), holder=holder) for j in work)
    running: dict[Any, CheckJob] = {}
    refused: list = []
    where: dict[int, str] = {}
    while (todo or running) and not ctrl_c.hit:
        while todo and len(running) < backend.slots:
            check = todo.popleft()
            handle = backend.submit(check)
            if handle is None:
                todo.appendleft(check)
                break
            running[handle] = check
        for handle, kind, payload in backend.wait(list(running), poll):
            check = running.pop(handle)
            if kind == BackendEvent.REQUEUE:
                todo.appendleft(check)
                continue
            # a check whose worker died or raised: here, holding nothing (nothing runs here)
            result = (payload if kind == BackendEvent.DONE else
                      check_job(dataclasses.replace(check, holder="")))
            refused += result.errors
            if kind == BackendEvent.DONE:
                where[check.index] = result.worker
    return sorted(refused, key=lambda e: e[0]), where


def _placed(job: Job | JobGroup, where: dict[int, str]) -> Job | JobGroup:
    """``job`` with the worker that checked it as the one it should run on."""
    worker = where.get(job.index)
    return dataclasses.replace(job, worker=worker) if worker else job


class _Pending:
    """The jobs not yet submitted, in order: each in the queue of the worker it should run
    on (:attr:`Job.worker`: the one that pre-checked it and holds its model), the rest
    (and the jobs handed back) in a common queue.

    :meth:`pop` for a worker gives its own next job, else a common one, else the last job
    of the longest other queue (the one that worker would run last: the load is balanced
    at the end, and only the points taken build their model again)."""

    def __init__(self, jobs=()):
        self.common: deque = deque()
        self.queues: dict[str, deque] = {}
        for job in jobs:
            worker = getattr(job, "worker", "")
            (self.queues.setdefault(worker, deque()) if worker else self.common).append(job)

    def __len__(self) -> int:
        return len(self.common) + sum(len(q) for q in self.queues.values())

    def __iter__(self):
        yield from self.common
        for q in self.queues.values():
            yield from q

    def appendleft(self, job) -> None:
        """Hand a job back (not submitted, or its worker lost): it goes first, anywhere."""
        self.common.appendleft(job)

    def pop(self, worker: str | None = None):
        """The next job for ``worker`` (any worker: ``None``)."""
        own = self.queues.get(worker) if worker else None
        if own:
            return own.popleft()
        if self.common:
            return self.common.popleft()
        longest = max(self.queues.values(), key=len, default=None)
        if not longest:
            raise IndexError("no job pending")
        return longest.pop() if worker else longest.popleft()


class _InterruptFlag:
    """SIGINT as a flag instead of a ``KeyboardInterrupt`` raised between any two bytecodes.

    A ``KeyboardInterrupt`` raised inside a weakref callback or a finalizer is printed
    ("Exception ignored in ...") and swallowed. Installed only in the main thread, and only
    over Python's default handler (a handler of the embedding program is left alone).
    """

    def __init__(self):
        self.hit = False
        self._old = None

    def _handler(self, signum, frame):
        self.hit = True

    def install(self) -> None:
        if self._old is not None or threading.current_thread() is not threading.main_thread():
            return
        if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
            return
        self._old = signal.signal(signal.SIGINT, self._handler)

    def restore(self) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
            self._old = None
