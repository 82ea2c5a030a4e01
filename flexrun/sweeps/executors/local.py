"""The local backend: worker processes on this machine, each with a pipe to the driver.

The driver knows which job each worker runs (a worker announces a job when it starts it), so
a job over its timeout is stopped by killing its worker, and a worker that dies (killed, out
of memory) is noticed at once. Workers ignore Ctrl-C (the driver's business) and exit at
once on SIGTERM (:meth:`LocalPool.close`), and exit by themselves when the driver is gone.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import sys
import threading
import time
import traceback
from collections.abc import Callable
from typing import Any

from flexrun.errors import FlexrunError
from flexrun.sweeps.executors.base import BackendEvent, default_workers
from flexrun.sweeps.executors.jobs import Job, run_job, single_threaded_blas, warm_up

__all__ = ["LocalPool"]

#: The worker's message that it starts a ticket (private to the pipe protocol).
_START = "start"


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


def _exit_on_sigterm(signum, frame):
    """The driver asked this worker to stop: exit at once, without raising.

    A Python signal handler runs between any two bytecodes of the main thread, also inside a
    weakref callback, a finalizer or numba's dispatcher. An exception raised there
    (``SystemExit``) is printed as "Exception ignored in ..." with a traceback and swallowed,
    and the worker carries on. ``os._exit`` cannot be swallowed. Nothing is lost: the job's
    result file is written atomically (at most a temporary is left, which the driver removes
    once the worker is gone), and its file lock is released by the operating system.
    """
    os._exit(128 + signum)


def _worker_main(conn, fn, warm, warm_config) -> None:
    """Loop of a local worker process: receive ``(ticket, job)``, say it starts, run it, send
    the outcome. A second job may wait in the pipe meanwhile (the pool's prefetch)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's business
    signal.signal(signal.SIGTERM, _exit_on_sigterm)  # a stop request, from the driver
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
            conn.send((_START, ticket, None))
            try:
                reply = (BackendEvent.DONE, ticket, fn(job))
            except Exception:
                reply = (BackendEvent.ERROR, ticket, traceback.format_exc())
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

    A job that names the worker that pre-checked it (``job.worker``) goes to that worker
    when it has room (the worker's model cache holds what the check built).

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
    handed back untouched (``BackendEvent.REQUEUE``).
    """

    def __init__(self, n_workers: int | None = None, fn: Callable = run_job,
                 start_method: str | None = None, warm: bool = True, warm_config=None,
                 prefetch: int = 2):
        import multiprocessing as mp

        self.n_workers = n_workers or default_workers()
        #: The workers run the sweep's pre-check (:class:`~.jobs.CheckJob`).
        self.prechecks = fn is run_job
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
            self.ctx.set_forkserver_preload(["flexrun.sweeps.executors.local",
                                             "flexrun.run.simulate", "flexrun.io.hdf5",
                                             "flexrun.io.store"])
        self.start_method = start_method
        self.warm, self.warm_config = warm, warm_config
        self.workers: list[_Worker] = []
        self._host = socket.gethostname()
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

    def next_worker(self) -> str | None:
        """The worker that should take the next job (the least loaded with room), as jobs
        name it (:attr:`Job.worker`, ``host:pid``), or None when none has room."""
        free = [w for w in self.workers if len(w.tickets) < self.prefetch and not w.broken]
        if not free:
            return None
        w = min(free, key=lambda w: len(w.tickets))
        return f"{self._host}:{w.process.pid}"

    def submit(self, job: Job) -> int | None:
        """Send ``job`` to the least loaded worker; returns its ticket, or ``None`` when no
        worker can take it right now (one just died: :meth:`wait` reports it)."""
        order = sorted(range(len(self.workers)), key=lambda k: len(self.workers[k].tickets))
        wanted = getattr(job, "worker", "")   # the worker that pre-checked it, first
        if wanted:
            order.sort(key=lambda k: not wanted.endswith(f":{self.workers[k].process.pid}"))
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

    def wait(self, handles, timeout: float) -> list[tuple[Any, BackendEvent, Any]]:
        """Events for finished tickets: ``DONE``, ``ERROR``, ``DIED`` and ``REQUEUE``."""
        from multiprocessing.connection import wait

        busy = [w for w in self.workers if w.busy]
        objs = [w.conn for w in busy] + [w.process.sentinel for w in busy]
        ready = set(wait(objs, timeout)) if objs else set()
        events: list[tuple[Any, BackendEvent, Any]] = []
        for w in busy:
            if w.conn not in ready and w.process.sentinel not in ready:
                continue
            alive = True
            try:
                while w.conn.poll():
                    kind, ticket, payload = w.conn.recv()
                    if kind == _START:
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
            events.append((t, BackendEvent.DIED, why) if t in w.started
                          else (t, BackendEvent.REQUEUE, None))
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
        return [t for t, kind, _ in self._lost(w, "killed", spare=handle)
                if kind == BackendEvent.REQUEUE]

    def close(self, grace: float = 2.0) -> None:
        """Stop every worker: ``grace`` seconds to finish cleanly, then SIGKILL."""
        for w in self.workers:
            w.ask_to_stop()
        deadline = time.monotonic() + grace
        for w in self.workers:
            w.finish(deadline)
        self.workers = []
