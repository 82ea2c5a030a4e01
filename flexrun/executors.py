"""Running jobs: a local process pool and Dask distributed, driven by one loop.

A job is one resolved config; running it (:func:`run_job`, on a worker) writes one result
file ``<store>/<run_id>.h5`` and returns an :class:`Outcome`. :func:`execute` hands jobs to a
backend and collects outcomes; the same loop drives both backends:

- :class:`LocalPool`: worker processes on this machine, each with a pipe to the driver.
  The driver knows which job each worker runs, so a job over ``timeout`` is stopped by killing
  its worker, and a worker that dies (killed, out of memory) is noticed at once.
- :class:`DaskPool`: a ``distributed`` cluster (an existing scheduler, or a LocalCluster it
  starts). A worker lost while running a job surfaces as ``KilledWorker``.

Failure handling (both backends): an exception or a non-finite state inside a job is a
failed result with its traceback (written by the job); a job whose worker died is retried
once, then recorded as failed; a job over the timeout is recorded as failed. Ctrl-C (or
fail-fast) stops the workers; results already written stay, and no partial file is left
under a final name (writes are atomic; temporaries of stopped jobs are removed).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Job", "Outcome", "Execution", "run_job", "warm_up", "LocalPool", "DaskPool",
           "execute", "default_workers", "single_threaded_blas"]


def default_workers() -> int:
    """The number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


# ---------------------------------------------------------------------------- jobs
@dataclass(frozen=True)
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
    """

    index: int
    run_id: str
    config: Any
    store: str
    force: bool = False
    attempt: int = 0


@dataclass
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


def _simulate_safely(config):
    """:func:`flexrun.runner.simulate`, turning any exception into a failed result."""
    import numpy as np

    from flexrun.io.store import failed_result
    from flexrun.runner import simulate

    start = time.perf_counter()
    try:
        result = simulate(config, allow_large=True)  # the planner checked the limits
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
                return Outcome(job.index, job.run_id, "ok", None, state.metrics, 0.0,
                               time.perf_counter() - t0, False, _worker_name(), job.attempt + 1,
                               time.thread_time() - c0)
        result = _simulate_safely(job.config)
        if _terminating:  # stopped, not failed: numba may have turned SystemExit into an error
            raise SystemExit(143)
        store.write(result)
    return Outcome(job.index, job.run_id, result.status, result.error, json_safe(result.metrics),
                   float(result.info.get("wall_time_s", 0.0)), time.perf_counter() - t0, True,
                   _worker_name(), job.attempt + 1, time.thread_time() - c0)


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


# ---------------------------------------------------------------------------- local pool
def _watch_parent() -> None:
    """Exit this worker as soon as its parent is gone (the driver killed with SIGKILL, say).

    The parent is the driver (fork, spawn) or the fork server, which exits with the driver.
    """
    ppid = os.getppid()

    def loop():
        while True:
            time.sleep(0.25)
            if os.getppid() != ppid:
                os._exit(3)

    threading.Thread(target=loop, name="flexrun-parent-watch", daemon=True).start()


#: Set in a local worker when the driver asked it to stop (SIGTERM).
_terminating = False


def _stop_on_sigterm(signum, frame):
    global _terminating
    _terminating = True
    raise SystemExit(128 + signum)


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


def _worker_main(conn, fn, warm, warm_config) -> None:
    """Loop of a local worker process: receive ``(ticket, job)``, say it starts, run it, send
    the outcome. A second job may wait in the pipe meanwhile (the pool's prefetch)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's business
    signal.signal(signal.SIGTERM, _stop_on_sigterm)  # so temporaries are cleaned up
    _watch_parent()
    if warm:
        warm_up(warm_config)
    single_threaded_blas()
    jobs_done = 0
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        ticket, job = msg
        try:
            conn.send(("start", ticket, None))
            try:
                reply = ("done", ticket, fn(job))
            except Exception:
                if _terminating:
                    return
                reply = ("error", ticket, traceback.format_exc())
            jobs_done += 1
            if jobs_done == 1:  # the first job may have loaded more libraries
                single_threaded_blas()
            conn.send(reply)
        except (OSError, ValueError):
            return


def _exit_text(code: int | None) -> str:
    if code is None:
        return "worker process died"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"worker process died (killed by {name})"
    return f"worker process died (exit code {code})"


class _Worker:
    """One worker process, its pipe, and the tickets sent to it (first = running or next)."""

    def __init__(self, ctx, fn, warm, warm_config):
        parent, child = ctx.Pipe(duplex=True)
        self.conn = parent
        self.process = ctx.Process(target=_worker_main, name="flexrun-worker",
                                   args=(child, fn, warm, warm_config), daemon=True)
        self.process.start()
        child.close()
        self.tickets: list[int] = []
        self.started: dict[int, float] = {}
        self.broken = False  # its pipe failed: it is dying

    @property
    def busy(self) -> bool:
        return bool(self.tickets)

    def ask_to_stop(self) -> None:
        """Busy: SIGTERM (the job removes its temporary file and exits). Idle: a stop message."""
        if not self.process.is_alive():
            return
        if self.busy:
            self.process.terminate()
        else:
            with contextlib.suppress(OSError, ValueError):
                self.conn.send(None)

    def finish(self, deadline: float) -> None:
        """Wait for the process until ``deadline`` (monotonic), then SIGKILL it."""
        self.process.join(max(0.0, deadline - time.monotonic()))
        if self.process.is_alive():  # e.g. inside a compiled loop that ignores SIGTERM
            self.process.kill()
            self.process.join(2)
        with contextlib.suppress(OSError):
            self.conn.close()


class LocalPool:
    """Worker processes on this machine.

    Parameters
    ----------
    n_workers : int, optional
        Default: all cores (:func:`default_workers`).
    fn : callable
        The job function (default :func:`run_job`; tests pass others).
    start_method : str, optional
        ``"fork"`` (the default on Linux while the driver has a single thread: workers start
        in milliseconds with the kernels already loaded by the driver), else
        ``"forkserver"`` (a clean server process forks the workers) or ``"spawn"``.
    warm : bool
        Load the compiled kernels before the first job.
    warm_config : Config, optional
        The config to warm up with (the first job's, typically).
    prefetch : int
        Jobs sent to a worker at a time (2: the next job waits in the worker's pipe, so the
        worker never idles while the driver handles an outcome).

    Notes
    -----
    Each job is a ticket. A worker announces a ticket when it starts it, so the driver knows
    which job a worker is running: that job's timeout counts from then, and if the worker
    dies it is that job that is blamed (retried), while the ticket still waiting behind it is
    handed back untouched (``"requeue"``).
    """

    def __init__(self, n_workers: int | None = None, fn: Callable = run_job,
                 start_method: str | None = None, warm: bool = True, warm_config=None,
                 prefetch: int = 2):
        import multiprocessing as mp

        self.n_workers = n_workers or default_workers()
        self.prefetch = max(1, prefetch)
        self.slots = self.n_workers * self.prefetch
        self.fn = fn
        if start_method is None:
            single = threading.active_count() == 1
            start_method = ("fork" if single and sys.platform.startswith("linux") else
                            "forkserver" if "forkserver" in mp.get_all_start_methods() else
                            "spawn")
        self.ctx = mp.get_context(start_method)
        if start_method == "forkserver":
            self.ctx.set_forkserver_preload(["flexrun.executors", "flexrun.runner",
                                             "flexrun.io.hdf5", "flexrun.io.store"])
        self.start_method = start_method
        self.warm, self.warm_config = warm, warm_config
        self.workers: list[_Worker] = []
        self._next_ticket = 0
        self._where: dict[int, _Worker] = {}
        #: Seconds spent starting the workers (and warming up in the driver for fork).
        self.start_time_s = 0.0

    def describe(self) -> str:
        return f"{self.n_workers} local worker process{'es' if self.n_workers != 1 else ''}"

    def start(self) -> None:
        t0 = time.perf_counter()
        if self.start_method == "fork" and self.warm:
            warm_up(self.warm_config)  # once here; the forked workers inherit the kernels
        self.workers = [self._new() for _ in range(self.n_workers)]
        self.start_time_s = time.perf_counter() - t0

    def _new(self) -> _Worker:
        warm_here = self.warm and self.start_method != "fork"
        return _Worker(self.ctx, self.fn, warm_here, self.warm_config)

    def submit(self, job: Job) -> int | None:
        """Send ``job`` to the least loaded worker; returns its ticket, or ``None`` when no
        worker can take it right now (one just died: :meth:`wait` reports it)."""
        from flexrun.errors import FlexrunError

        order = sorted(range(len(self.workers)), key=lambda k: len(self.workers[k].tickets))
        for i in order:
            w = self.workers[i]
            if len(w.tickets) >= self.prefetch or w.broken:
                continue
            for attempt in range(2):
                try:
                    w.conn.send((self._next_ticket, job))
                except (OSError, ValueError):
                    if w.busy:  # it died with jobs: wait() reports them
                        w.broken = True
                        break
                    if attempt:
                        raise FlexrunError("local worker processes die before taking a job "
                                           f"({_exit_text(w.process.exitcode)})") from None
                    self._replace(i)  # it died while idle: a fresh one, once
                    w = self.workers[i]
                    continue
                ticket = self._next_ticket
                self._next_ticket += 1
                w.tickets.append(ticket)
                self._where[ticket] = w
                return ticket
        return None

    def wait(self, handles, timeout: float) -> list[tuple[Any, str, Any]]:
        """Events for finished tickets: ``done``, ``error``, ``died`` and ``requeue``."""
        from multiprocessing.connection import wait

        busy = [w for w in self.workers if w.busy]
        objs = [w.conn for w in busy] + [w.process.sentinel for w in busy]
        ready = set(wait(objs, timeout)) if objs else set()
        events: list[tuple[Any, str, Any]] = []
        for w in busy:
            if w.conn not in ready and w.process.sentinel not in ready:
                continue
            alive = True
            try:
                while w.conn.poll():
                    kind, ticket, payload = w.conn.recv()
                    if kind == "start":
                        w.started[ticket] = time.monotonic()
                    else:
                        w.tickets.remove(ticket)
                        w.started.pop(ticket, None)
                        self._where.pop(ticket, None)
                        events.append((ticket, kind, payload))
            except (EOFError, OSError):
                alive = False
            if not alive or (w.process.sentinel in ready and not w.process.is_alive()):
                w.process.join(1)
                events += self._lost(w, _exit_text(w.process.exitcode))
        return events

    def _lost(self, w: _Worker, why: str, spare: int | None = None) -> list:
        """Events for the tickets of a dead worker: the running one died, the rest requeue."""
        events = []
        for t in w.tickets:
            self._where.pop(t, None)
            if t == spare:
                continue
            events.append((t, "died", why) if t in w.started else (t, "requeue", None))
        w.tickets = []
        self._replace(self.workers.index(w))
        return events

    def _replace(self, i: int) -> None:
        old = self.workers[i]
        with contextlib.suppress(OSError):
            old.conn.close()
        self.workers[i] = self._new()

    def started(self, handle: int, submitted: float) -> float | None:
        """When the worker started ticket ``handle`` (monotonic), or None if it has not."""
        w = self._where.get(handle)
        return None if w is None else w.started.get(handle)

    def kill(self, handle: int) -> list:
        """Stop ticket ``handle`` at once (SIGKILL its worker, start a fresh one).

        Returns the tickets that were waiting behind it, to be submitted again.
        """
        w = self._where.get(handle)
        if w is None:
            return []
        w.process.kill()
        w.process.join(5)
        return [t for t, kind, _ in self._lost(w, "killed", spare=handle) if kind == "requeue"]

    def close(self, grace: float = 2.0) -> None:
        """Stop every worker: ``grace`` seconds to finish cleanly, then SIGKILL."""
        for w in self.workers:
            w.ask_to_stop()
        deadline = time.monotonic() + grace
        for w in self.workers:
            w.finish(deadline)
        self.workers = []


# ---------------------------------------------------------------------------- dask
class DaskPool:
    """Jobs on a Dask ``distributed`` cluster.

    Parameters
    ----------
    address : str, optional
        Scheduler address (``tcp://host:8786``). Without it and without ``client``, a
        ``LocalCluster`` of ``n_workers`` single-threaded worker processes is started.
    client : distributed.Client, optional
        An existing client (its cluster is left running).
    n_workers : int, optional
        For the LocalCluster this pool starts.
    fn : callable
        The job function (default :func:`run_job`).
    prefetch : int
        Jobs in flight per cluster thread (2: a worker finds its next job waiting at the
        scheduler instead of idling for a round trip to the driver).

    Notes
    -----
    Workers write result files straight into the store, so the store must be on a file
    system every worker sees (the usual shared home or scratch directory of a Slurm/PBS
    cluster). A job's timeout counts from when the scheduler is first seen running it
    (``Client.processing``, polled at most twice a second while a timeout is set).
    """

    def __init__(self, address: str | None = None, client=None, n_workers: int | None = None,
                 fn: Callable = run_job, warm_config=None, prefetch: int = 2):
        self.address, self.client, self.n_workers = address, client, n_workers
        self.fn = fn
        self.warm_config = warm_config
        self.prefetch = max(1, prefetch)
        self._started: dict[str, float] = {}
        self._processing_at = 0.0
        self._futures: set = set()
        self._own_client = self._own_cluster = False
        self._cluster = None
        self._slots, self._slots_at = 1, 0.0
        self.start_time_s = 0.0

    def describe(self) -> str:
        if self.client is not None:
            threads = self.slots // self.prefetch
            return f"Dask cluster {self.client.scheduler.address} ({threads} threads)"
        if self.address:
            return f"Dask cluster {self.address}"
        return f"a Dask LocalCluster of {self.n_workers or default_workers()} worker processes"

    def start(self) -> None:
        from distributed import Client, LocalCluster

        from flexrun.errors import ConfigError

        t0 = time.perf_counter()
        if self.client is None:
            if self.address:
                try:
                    self.client = Client(self.address, timeout="30s")
                except (OSError, ValueError, TypeError) as exc:
                    raise ConfigError(f"cannot connect to the Dask scheduler: {exc}",
                                      source=f"--scheduler {self.address}") from None
            else:
                self._cluster = LocalCluster(n_workers=self.n_workers or default_workers(),
                                             threads_per_worker=1, processes=True,
                                             host="127.0.0.1", dashboard_address=None)
                self._own_cluster = True
                self.client = Client(self._cluster)
            self._own_client = True
        with contextlib.suppress(Exception):
            self.client.run(warm_up, self.warm_config)
        self._refresh_slots(force=True)
        self.start_time_s = time.perf_counter() - t0

    def _refresh_slots(self, force: bool = False) -> None:
        now = time.monotonic()
        if force or now - self._slots_at > 2.0:
            with contextlib.suppress(Exception):
                self._slots = self.prefetch * max(1, sum(self.client.nthreads().values()))
            self._slots_at = now

    @property
    def slots(self) -> int:
        if self.client is not None:
            self._refresh_slots()
        return self._slots

    def submit(self, job: Job):
        import uuid

        fut = self.client.submit(self.fn, job, pure=False, retries=0,
                                 key=f"flexrun-{job.run_id}-{job.attempt}-{uuid.uuid4().hex[:8]}")
        self._futures.add(fut)
        return fut

    def wait(self, handles, timeout: float) -> list[tuple[Any, str, Any]]:
        from distributed import wait

        try:
            done, _ = wait(list(handles), timeout=timeout, return_when="FIRST_COMPLETED")
        except TimeoutError:
            return []
        except Exception as exc:  # noqa: BLE001 - distributed's own TimeoutError class
            if "timeout" in type(exc).__name__.lower():
                return []
            raise
        events = []
        for fut in done:
            self._futures.discard(fut)
            if fut.status == "finished":
                events.append((fut, "done", fut.result()))
                continue
            if fut.status == "cancelled":
                events.append((fut, "died", "the job was cancelled on the cluster"))
                continue
            exc = fut.exception()
            if type(exc).__name__ == "KilledWorker":
                events.append((fut, "died", f"worker process died ({exc})"))
            else:
                text = "".join(traceback.format_exception(exc))
                events.append((fut, "error", f"{type(exc).__name__}: {exc}\n{text}"))
        return events

    def started(self, handle, submitted: float) -> float | None:
        """When the scheduler was first seen running ``handle`` (monotonic), or None."""
        key = handle.key
        if key not in self._started and time.monotonic() - self._processing_at > 0.5:
            self._processing_at = time.monotonic()
            with contextlib.suppress(Exception):
                for keys in self.client.processing().values():
                    for k in keys:
                        self._started.setdefault(k, self._processing_at)
        return self._started.get(key)

    def kill(self, handle) -> list:
        """Cancel a job; restart the worker running it (tasks cannot be interrupted).

        Returns ``[]``: the scheduler itself reschedules other tasks of that worker.
        """
        self._futures.discard(handle)
        with contextlib.suppress(Exception):
            processing = self.client.processing()
            addrs = [a for a, keys in processing.items() if handle.key in keys]
            handle.cancel()
            if addrs:
                self.client.restart_workers(addrs, timeout=30, raise_for_error=False)
        return []

    def close(self) -> None:
        if self.client is None:
            return
        with contextlib.suppress(Exception):  # jobs not finished (Ctrl-C, fail-fast)
            self.client.cancel(list(self._futures))
        self._futures.clear()
        if self._own_client:
            with contextlib.suppress(Exception):
                self.client.close()
            if self._cluster is not None:
                with contextlib.suppress(Exception):
                    self._cluster.close()
            self.client = None


# ---------------------------------------------------------------------------- driver
@dataclass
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
    """

    outcomes: list[Outcome]
    not_run: list[Job]
    interrupted: bool = False
    stopped: bool = False
    start_time_s: float = 0.0
    wall_time_s: float = 0.0


def _record_failure(job: Job, message: str) -> Outcome:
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
    return Outcome(job.index, job.run_id, "failed", message, {}, 0.0, 0.0, True, "",
                   job.attempt + 1)


def execute(jobs: list[Job], backend, *, timeout: float | None = None, fail_fast: bool = False,
            retries: int = 1, on_event: Callable | None = None, poll: float = 0.2
            ) -> Execution:
    """Run ``jobs`` on ``backend`` (:class:`LocalPool` or :class:`DaskPool`).

    Parameters
    ----------
    jobs : list of Job
    backend : LocalPool or DaskPool
        Started here and closed at the end.
    timeout : float, optional
        Per-job limit [s]; a job over it is stopped and recorded as failed.
    fail_fast : bool
        Stop at the first failed job (running jobs are stopped, the rest not started).
    retries : int
        How often a job whose worker died is run again before it is recorded as failed.
    on_event : callable, optional
        ``on_event(kind, job, outcome_or_message)`` with kind ``"done"`` (an Outcome) or
        ``"retry"`` (why); called in the driver as things happen.

    Returns
    -------
    Execution
    """
    def emit(kind, job, payload):
        if on_event is not None:
            on_event(kind, job, payload)

    pending = deque(jobs)
    running: dict[Any, tuple[Job, float]] = {}
    outcomes: list[Outcome] = []
    interrupted = stopped = False
    t0 = time.perf_counter()
    start_time = 0.0
    try:
        backend.start()
        start_time = backend.start_time_s
        while (pending and not stopped) or running:
            while pending and not stopped and len(running) < backend.slots:
                job = pending.popleft()
                handle = backend.submit(job)
                if handle is None:  # no worker can take it until wait() has seen a death
                    pending.appendleft(job)
                    break
                running[handle] = (job, time.monotonic())
            for handle, kind, payload in backend.wait(list(running), poll):
                job, _ = running.pop(handle)
                if kind == "requeue":  # was waiting on a worker that died: not its fault
                    pending.appendleft(job)
                    continue
                if kind == "done":
                    outcome = payload
                elif kind == "died" and job.attempt < retries:
                    emit("retry", job, f"{payload}; retrying")
                    pending.appendleft(dataclasses.replace(job, attempt=job.attempt + 1))
                    continue
                elif kind == "died":
                    outcome = _record_failure(
                        job, f"{payload} (tried {job.attempt + 1} times)")
                else:
                    outcome = _record_failure(job, f"job raised on the worker: {payload}")
                outcomes.append(outcome)
                emit("done", job, outcome)
                if fail_fast and not outcome.ok:
                    stopped = True
            if timeout:
                now = time.monotonic()
                for handle, (job, submitted) in list(running.items()):
                    started = backend.started(handle, submitted)
                    if started is not None and now - started > timeout:
                        for other in backend.kill(handle):
                            pending.appendleft(running.pop(other)[0])
                        running.pop(handle)
                        outcome = _record_failure(
                            job, f"timed out after {timeout:g} s (job stopped)")
                        outcomes.append(outcome)
                        emit("done", job, outcome)
                        if fail_fast:
                            stopped = True
            if stopped:
                break
    except KeyboardInterrupt:
        interrupted = True
    finally:
        left = [job for job, _ in running.values()]
        try:
            backend.close()
        except KeyboardInterrupt:
            interrupted = True
        if left:
            from flexrun.io.store import Store

            with contextlib.suppress(Exception):
                Store(left[0].store).clean_tmp([j.run_id for j in left])
    return Execution(outcomes, left + list(pending), interrupted, stopped, start_time,
                     time.perf_counter() - t0)
