"""The Dask backend: jobs on a ``distributed`` cluster.

An existing scheduler (``--scheduler tcp://host:8786``, e.g. one started in a Slurm/PBS
allocation) or a LocalCluster this backend starts. A worker lost while running a job
surfaces as ``KilledWorker`` and is reported as :attr:`BackendEvent.DIED`. ``distributed``
is imported only when the backend starts (it takes a second to import).
"""

from __future__ import annotations

import contextlib
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

from flexrun.errors import ConfigError
from flexrun.sweeps.executors.base import BackendEvent, default_workers
from flexrun.sweeps.executors.jobs import Job, run_job, warm_up

__all__ = ["DaskPool", "load_security"]

_SECURITY_KEYS = {"tls_ca_file", "tls_client_cert", "tls_client_key", "require_encryption",
                  "tls_min_version"}


def load_security(path: str | Path):
    """A ``distributed.Security`` from a TOML file of TLS settings.

    The file holds ``tls_ca_file``, ``tls_client_cert``, ``tls_client_key`` (paths) and
    optionally ``require_encryption`` (true/false); nothing in it is evaluated.

    Raises
    ------
    ConfigError
        Unknown keys, values of the wrong type, or files that do not exist.
    """
    from distributed import Security  # heavy: only for a Dask run

    from flexrun.config import read_config_data

    source = f"--security {path}"
    data = read_config_data(path)
    for key, value in data.items():
        if key not in _SECURITY_KEYS:
            raise ConfigError(f"unknown key; expected one of {sorted(_SECURITY_KEYS)}",
                              source=source, field=key)
        want = bool if key == "require_encryption" else str
        if not isinstance(value, want):
            raise ConfigError(f"expected {'true or false' if want is bool else 'a path'}",
                              source=source, field=key)
        if key.endswith(("_file", "_cert", "_key")) and not Path(value).is_file():
            raise ConfigError(f"no such file {value!r}", source=source, field=key)
    try:
        return Security(**data)
    except (TypeError, ValueError, OSError) as exc:
        raise ConfigError(f"bad TLS settings: {exc}", source=source) from None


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
    security : distributed.Security, optional
        TLS settings for ``address`` (see :func:`load_security`); default: Dask's own
        configuration (``distributed.comm.tls.*``).

    Notes
    -----
    Jobs (configs) and outcomes travel between driver, scheduler and workers *pickled*:
    the scheduler and every worker must be trusted, as anything that can talk to the
    scheduler can run code on the driver and the workers. Use TLS (``tls://`` with
    ``security``) on a network that others share.

    A job pre-checked on a worker is submitted to that worker (loosely: the scheduler may
    move it), which holds its built model.

    Workers write result files straight into the store, so the store must be on a file
    system every worker sees (the usual shared home or scratch directory of a Slurm/PBS
    cluster). A job's timeout counts from when the scheduler is first seen running it
    (``Client.processing``, polled at most twice a second while a timeout is set).
    """

    def __init__(self, address: str | None = None, client=None, n_workers: int | None = None,
                 fn: Callable = run_job, warm_config=None, prefetch: int = 2, security=None):
        if address is not None and not address.strip():
            raise ConfigError("empty scheduler address (give tcp://HOST:PORT or tls://..., or "
                              "leave --scheduler out for a local cluster)", source="--scheduler")
        self.address, self.client, self.n_workers = address, client, n_workers
        self.security = security
        self.fn = fn
        #: The workers run the sweep's pre-check (:class:`~.jobs.CheckJob`).
        self.prechecks = fn is run_job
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
        from distributed import Client, LocalCluster  # heavy: only when this backend starts

        t0 = time.perf_counter()
        if self.client is None:
            if self.address:
                try:
                    kw = {"security": self.security} if self.security is not None else {}
                    self.client = Client(self.address, timeout="30s", **kw)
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

        where = getattr(job, "worker", "")   # the Dask worker that pre-checked it, if any
        placed = {"workers": [where], "allow_other_workers": True} if "://" in where else {}
        fut = self.client.submit(self.fn, job, pure=False, retries=0,
                                 key=f"flexrun-{job.run_id}-{job.attempt}-{uuid.uuid4().hex[:8]}",
                                 **placed)
        self._futures.add(fut)
        return fut

    def wait(self, handles, timeout: float) -> list[tuple[Any, BackendEvent, Any]]:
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
                events.append((fut, BackendEvent.DONE, fut.result()))
                continue
            if fut.status == "cancelled":
                events.append((fut, BackendEvent.DIED, "the job was cancelled on the cluster"))
                continue
            exc = fut.exception()
            if type(exc).__name__ == "KilledWorker":
                events.append((fut, BackendEvent.DIED, f"worker process died ({exc})"))
            else:
                text = "".join(traceback.format_exception(exc))
                events.append((fut, BackendEvent.ERROR, f"{type(exc).__name__}: {exc}\n{text}"))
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
