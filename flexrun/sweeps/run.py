"""Running a sweep: refuse a changed definition, keep the manifest, execute, record.

:func:`run_sweep` refuses a sweep whose definition changed since its manifest was written
(unless ``update``), holds the sweep's lock, writes the manifest, runs the jobs the plan
(:func:`~flexrun.sweeps.planner.plan_sweep`) says must run through
:func:`flexrun.sweeps.executors.execute` and records every outcome in the manifest.

Python API::

    from flexrun.sweeps import load_sweep, run_sweep
    report = run_sweep(load_sweep("experiments/sweeps/model3_payload.toml"), "results")
    report.failed                      # [(Point, Outcome), ...]
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any

from flexrun.errors import ConfigError, StoreError, SweepChanged
from flexrun.io.manifest import Manifest
from flexrun.io.store import Store
from flexrun.sweeps.build import Point, Sweep
from flexrun.sweeps.executors import Backend, Job, JobEvent, LocalPool, execute, group_jobs
from flexrun.sweeps.grammar import params_text
from flexrun.sweeps.planner import PlanEntry, definition_diff, format_diff, plan_sweep
from flexrun.sweeps.precheck import check_points
from flexrun.util.jsonsafe import json_safe
from flexrun.util.text import first_line

__all__ = ["SweepReport", "SweepEvent", "run_sweep"]


@dataclass(kw_only=True)
class SweepReport:
    """The result of :func:`run_sweep`.

    Attributes
    ----------
    sweep : Sweep
    plan : list of PlanEntry
    manifest : Manifest
    execution : flexrun.sweeps.executors.Execution or None
        ``None`` for a dry run or when nothing had to run.
    changed : dict
        Definition differences against the earlier manifest (``{key: (old, new)}``).
    precheck_s : float
        Wall time of the checks run on the points before any job [s]
        (:func:`flexrun.sweeps.precheck.check_points`).
    outcomes : dict of int to Outcome
        By point index (duplicates share their outcome).
    store_error : str or None
        Why the store could not be written (full disk, read-only): the sweep stopped, and
        the points not written stay ``pending``.
    """

    sweep: Sweep
    plan: list[PlanEntry]
    manifest: Manifest
    execution: Any = None
    changed: dict = field(default_factory=dict)
    precheck_s: float = 0.0
    outcomes: dict = field(default_factory=dict)
    store_error: str | None = None

    @property
    def failed(self) -> list[tuple[Point, Any]]:
        """Points whose job failed in this run, with their outcomes."""
        return [(e.point, self.outcomes[e.point.index]) for e in self.plan
                if e.point.index in self.outcomes and not self.outcomes[e.point.index].ok]

    @property
    def interrupted(self) -> bool:
        return bool(self.execution and self.execution.interrupted)

    def count(self, action: str) -> int:
        return sum(e.action == action for e in self.plan)


class SweepEvent(StrEnum):
    """What :func:`run_sweep` reports to its ``on_event(kind, payload)`` callback."""

    #: Before anything runs; the payload is the :class:`SweepReport` with its plan.
    PLAN = "plan"
    #: A point finished; the payload is ``(point, outcome)``.
    DONE = "done"
    #: A point's worker died and it runs again; the payload is ``(point, message)``.
    RETRY = "retry"
    #: What the sweep is doing now (pre-check, starting workers, running); the payload is
    #: one line of text.
    STAGE = "stage"


#: Sweeps with more points to run than this are pre-checked on the workers, in parallel
#: (each worker then runs the points it checked, its models already built); smaller ones
#: in this process, before the workers start (and, forked, inherit what it built).
PRECHECK_ON_WORKERS = 16


#: A running sweep's manifest is saved at most once in this many times its last save's
#: cost (about 3 % of the driver's time; the results are in the store meanwhile: a sweep
#: stopped between two saves finds them when it runs again).
SAVE_SPACING = 30


def _new_manifest(sweep: Sweep, plan: list[PlanEntry], command: str) -> Manifest:
    points = []
    for e in plan:
        st = e.state
        status = {"ok": "ok", "failed": "failed"}.get(st.state, "pending")
        points.append({"index": e.point.index, "params": json_safe(e.point.params),
                       "run_id": e.point.run_id, "delta": json_safe(e.point.delta),
                       "status": status, "error": first_line(st.error) or None,
                       "metrics": st.metrics, "wall_time_s": None, "computed": None})
    return Manifest(sweep_id=sweep.id, source=sweep.source, identity=json_safe(sweep.identity()),
                    command=command, points=points)


def _final_state(manifest: Manifest, execution) -> str:
    counts = manifest.counts()
    if execution is not None and execution.interrupted:
        return "interrupted"
    if execution is not None and execution.stopped:
        return "stopped"
    if counts.get("failed"):
        return "failed"
    if counts.get("pending"):
        return "incomplete"
    return "complete"


def run_sweep(sweep: Sweep, store: str | Path | Store = "results",
              backend: Backend | None = None, *,
              force: bool = False, update: bool = False, points: set[int] | None = None,
              fail_fast: bool = False, timeout: float | None = None, dry_run: bool = False,
              on_event: Callable | None = None, command: str = "",
              save_interval: float = 1.0, analyze: bool = False,
              batch: bool = True) -> SweepReport:
    """Run the points of ``sweep`` that have no good result in ``store``.

    Parameters
    ----------
    sweep : Sweep
        From :func:`~flexrun.sweeps.build.load_sweep` (all points already validated).
    store : path or Store
    backend : Backend, optional
        Where the jobs run (:mod:`flexrun.sweeps.executors`). Default: a
        :class:`~flexrun.sweeps.executors.LocalPool` on all cores.
    force : bool
        Rerun points that have a good result.
    update : bool
        Accept a definition that differs from the sweep's manifest (replacing it).
    points : set of int, optional
        Run only these point indices.
    fail_fast : bool
        Stop at the first failure.
    timeout : float, optional
        Per-job limit [s].
    analyze : bool
        Write the linear analysis of each point to its result's ``/analysis``
        (docs/analysis.md); points already done are kept as they are unless ``force``.
    dry_run : bool
        Plan only: nothing runs and nothing is written.
    on_event : callable, optional
        ``on_event(kind, payload)`` with a :class:`SweepEvent` kind: ``PLAN`` (the report)
        before running, then ``DONE`` ``(point, outcome)`` and ``RETRY`` ``(point, message)``
        as they happen.
    command : str
        The command line, stored in the manifest.
    batch : bool
        Run points that can share batched compiled integrations (same structure,
        controller kind and solver grid) in groups on one worker
        (:class:`~flexrun.sweeps.executors.jobs.JobGroup`); each point still writes its own
        result file, with the same caching, resume and failure isolation. Not with a
        ``timeout`` (which is per point).

    Raises
    ------
    SweepChanged
        The definition changed since the manifest was written and ``update`` is false.
    StoreError
        The store cannot be written, or the same sweep is running in another process.
    """
    store = store if isinstance(store, Store) else Store(store)
    try:
        previous = store.load_manifest(sweep.id)
    except StoreError:
        if not (update or dry_run):
            raise
        previous = None
    identity = json_safe(sweep.identity())
    changed = definition_diff(previous.identity, identity) if previous else {}
    if changed and not (update or dry_run):
        lines = "\n  ".join(format_diff(changed, limit=10))
        raise SweepChanged(
            f"sweep {sweep.id!r} in {store.root} was defined differently; it changed in:\n  "
            f"{lines}\nuse --update to redefine it (points already in the store are reused), "
            f"or --sweep-id NAME to start another sweep")
    plan = plan_sweep(sweep, store, force=force, previous=previous, points=points)
    manifest = _new_manifest(sweep, plan, command)
    report = SweepReport(sweep=sweep, plan=plan, manifest=manifest, changed=changed)

    def emit(kind, payload):
        if on_event is not None:
            on_event(kind, payload)

    to_run = [e.point for e in plan if e.action == "run"]
    for pt in to_run:   # configs built on first use (a known sweep): refused before any work
        pt.config  # noqa: B018
    if backend is None and to_run and not dry_run:
        backend = LocalPool()
    on_workers = (not dry_run and len(to_run) > PRECHECK_ON_WORKERS
                  and getattr(backend, "prechecks", False))
    if not dry_run and not on_workers and to_run:
        if len(to_run) > PRECHECK_ON_WORKERS:   # else quick: a refusal stays one line
            emit(SweepEvent.STAGE, f"pre-check of {len(to_run)} points (each model built, "
                                   "its controller made and its RK4 step checked)")
        # every check simulate makes, before anything runs or is written
        report.precheck_s = check_points(to_run)
    emit(SweepEvent.PLAN, report)
    if dry_run:
        return report
    with store.sweep_lock(sweep.id):
        store.clean_tmp([p.run_id for p in sweep.points])
        _execute(report, store, backend, to_run, emit, force=force, fail_fast=fail_fast,
                 timeout=timeout, analyze=analyze, batch=batch, on_workers=on_workers,
                 save_interval=save_interval)
    store.keep_sweep_table(sweep.id, len(to_run))   # runs ls after a large sweep: quick
    return report


class _Recorder:
    """Records the outcomes of a running sweep in its manifest and the store's index, and
    saves both at most every ``save_interval`` seconds (and at the end)."""

    def __init__(self, report: SweepReport, store: Store, emit, save_interval: float):
        self.report, self.store, self.emit = report, store, emit
        self.manifest = report.manifest
        self.save_interval = save_interval
        self.by_run: dict[str, list[dict]] = {}
        for p in self.manifest.points:
            self.by_run.setdefault(p["run_id"], []).append(p)
        self.points = {p.index: p for p in report.sweep.points}
        self.entries: list = []   # index entries of the files written, added in batches
        self.last_save = 0.0
        self.save_cost = 0.0
        self.started = False

    def save(self, final: bool = False) -> None:
        """Add the pending index entries and write the manifest, at most every
        ``save_interval`` seconds, or :data:`SAVE_SPACING` times as long as the last save
        took (a manifest of 10,000 points takes a while to write, and the driver shares
        the cores with the workers), unless ``final``."""
        now = time.monotonic()
        spacing = max(self.save_interval, SAVE_SPACING * self.save_cost)
        if final or now - self.last_save >= spacing:
            self.store.index.put(self.entries)
            self.entries.clear()
            try:
                self.store.save_manifest(self.manifest)
            except StoreError as exc:  # a full disk: the manifest on disk stays as it was
                if not self.started:
                    raise  # nothing has run yet: a plain error
                self.report.store_error = self.report.store_error or str(exc)
            self.last_save = time.monotonic()
            self.save_cost = self.last_save - now

    def on_job(self, kind, job, payload) -> None:
        point = self.points[job.index]
        if kind == JobEvent.RETRY:
            self.emit(SweepEvent.RETRY, (point, payload))
            return
        outcome, report = payload, self.report
        if outcome.store_error:  # nothing was written: the point stays pending
            report.store_error = report.store_error or outcome.error
            report.outcomes[job.index] = outcome
            self.emit(SweepEvent.DONE, (point, outcome))
            return
        if outcome.entry is not None:
            self.entries.append(outcome.entry)
        for dup in self.by_run.get(job.run_id, []):
            # the metrics are JSON-safe as the worker sent them (Outcome.computed_now);
            # the manifest's encoder makes them so if not
            dup.update(status=outcome.status, error=first_line(outcome.error) or None,
                       metrics=outcome.metrics, wall_time_s=outcome.sim_time_s,
                       computed=outcome.computed)
            report.outcomes[dup["index"]] = outcome
        self.emit(SweepEvent.DONE, (point, outcome))
        self.save()


def _execute(report: SweepReport, store: Store, backend: Backend | None, to_run: list[Point],
             emit, *, force: bool, fail_fast: bool, timeout: float | None, analyze: bool,
             batch: bool, on_workers: bool, save_interval: float) -> None:
    """Run the points ``to_run`` on ``backend`` and record them (under the sweep's lock)."""
    manifest = report.manifest
    recorder = _Recorder(report, store, emit, save_interval)
    manifest.state = "running" if to_run else _final_state(manifest, None)
    if not (to_run and on_workers):   # else once the workers' pre-check has passed
        recorder.save(final=True)
    if not to_run:
        return
    if backend.warm_config is None:
        backend.warm_config = to_run[0].config
    root = str(Path(store.root).resolve())
    jobs = [Job(index=p.index, run_id=p.run_id, config=p.config, store=root, force=force,
                analyze=analyze) for p in to_run]
    recorder.started = not on_workers
    if batch and timeout is None:   # a timeout is per point: points run alone then
        jobs = group_jobs(jobs, backend.slots)

    def checked():   # the workers' pre-check passed: the manifest is written now
        recorder.save(final=True)
        recorder.started = True

    try:
        report.execution = execute(jobs, backend, timeout=timeout, fail_fast=fail_fast,
                                   on_event=recorder.on_job, precheck=on_workers,
                                   on_stage=lambda text: emit(SweepEvent.STAGE, text),
                                   on_checked=checked)
    finally:  # also when the backend cannot start
        refused = report.execution is not None and report.execution.refused
        if not refused:
            manifest.state = _final_state(manifest, report.execution)
            recorder.save(final=True)
    report.precheck_s = report.execution.check_time_s or report.precheck_s
    if refused:
        raise _refusal(report.execution.refused[0], recorder.points)


def _refusal(refused: tuple, points: dict[int, Point]) -> ConfigError:
    """The error of the first point the pre-check refused, as :func:`check_points` says it."""
    index, message, source, field_ = refused
    p = points[index]
    where = f"point {p.index}" + (f" ({params_text(p.params)})" if p.params else "")
    return ConfigError(f"{where}: {message}", source=source, field=field_)
