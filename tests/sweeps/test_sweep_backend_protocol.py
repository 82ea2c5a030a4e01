"""The backend protocol: the driver's rules checked with an in-process backend."""

from __future__ import annotations

import os
import signal

import pytest

from flexrun.sweeps.executors import (
    Backend,
    BackendEvent,
    DaskPool,
    Job,
    JobEvent,
    LocalPool,
    Outcome,
    execute,
)


class InlineBackend:
    """Runs each job at submit time, in this process; ``script`` says what to report."""

    def __init__(self, script=None, slots=2, on_wait=None):
        self.script = dict(script or {})   # (index, attempt) -> BackendEvent
        self.slots = slots
        self.start_time_s = 0.0
        self.warm_config = None
        self.on_wait = on_wait
        self.queue: list[tuple[int, BackendEvent, object]] = []
        self.submitted: list[tuple[int, int]] = []
        self.closed = 0
        self._next = 0

    def describe(self) -> str:
        return "inline"

    def start(self) -> None:
        pass

    def submit(self, job: Job):
        self._next += 1
        self.submitted.append((job.index, job.attempt))
        kind = self.script.get((job.index, job.attempt), BackendEvent.DONE)
        payload = {BackendEvent.DONE: Outcome(index=job.index, run_id=job.run_id, status="ok",
                                              attempts=job.attempt + 1),
                   BackendEvent.DIED: "worker process died (test)",
                   BackendEvent.REQUEUE: None,
                   BackendEvent.ERROR: "Traceback: test"}[kind]
        self.queue.append((self._next, kind, payload))
        if kind == BackendEvent.REQUEUE:  # once only: the next submit runs it
            self.script.pop((job.index, job.attempt))
        return self._next

    def wait(self, handles, timeout):
        if self.on_wait is not None:
            self.on_wait(self)
        events, self.queue = self.queue, []
        return events

    def started(self, handle, submitted):
        return None

    def kill(self, handle):
        return []

    def close(self) -> None:
        self.closed += 1


def jobs(tmp_path, n):
    return [Job(index=i, run_id=f"{i:016x}", config=None, store=str(tmp_path))
            for i in range(n)]


def test_both_backends_and_a_plain_class_satisfy_the_protocol():
    assert isinstance(LocalPool(1, warm=False), Backend)
    assert isinstance(DaskPool(), Backend)
    assert isinstance(InlineBackend(), Backend)
    assert not isinstance(object(), Backend)


def test_the_driver_retries_a_death_resubmits_a_requeue_and_keeps_order_of_events(tmp_path):
    backend = InlineBackend({(1, 0): BackendEvent.DIED, (2, 0): BackendEvent.REQUEUE})
    events = []
    ex = execute(jobs(tmp_path, 4), backend,
                 on_event=lambda kind, job, payload: events.append((kind, job.index)))
    assert sorted(o.index for o in ex.outcomes) == [0, 1, 2, 3]
    assert all(o.ok for o in ex.outcomes) and not ex.interrupted and not ex.not_run
    assert (JobEvent.RETRY, 1) in events and events.count((JobEvent.RETRY, 1)) == 1
    assert (1, 1) in backend.submitted            # the retry is attempt 1
    assert (2, 1) not in backend.submitted        # a requeue is not an attempt
    assert backend.submitted.count((2, 0)) == 2
    assert backend.closed == 1


def test_a_job_function_that_raised_is_recorded_as_failed(tmp_path):
    from flexrun.config import parse_config, run_id

    cfg = parse_config({"preset": "III", "solver": {"t_end": 0.01}})
    job = Job(index=0, run_id=run_id(cfg), config=cfg, store=str(tmp_path))
    ex = execute([job], InlineBackend({(0, 0): BackendEvent.ERROR}))
    (out,) = ex.outcomes
    assert not out.ok and "job raised on the worker: Traceback: test" in out.error
    from flexrun.io.store import Store

    assert Store(tmp_path).status(job.run_id).state == "failed"


@pytest.fixture
def python_sigint():
    """Python's own SIGINT handler for the test (as in a program started from a terminal),
    whatever the test runner's worker set; restored after."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


def test_ctrl_c_is_a_request_not_an_exception_raised_anywhere(tmp_path, python_sigint):
    reached = []

    def ctrl_c_once(backend):
        if not reached:
            os.kill(os.getpid(), signal.SIGINT)
            reached.append("after the signal")  # a KeyboardInterrupt would skip this

    backend = InlineBackend(slots=1, on_wait=ctrl_c_once)
    ex = execute(jobs(tmp_path, 5), backend, poll=0.01)
    assert reached == ["after the signal"]
    assert ex.interrupted and len(ex.outcomes) == 1 and len(ex.not_run) == 4
    assert backend.closed == 1
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
