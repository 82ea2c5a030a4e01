"""Run a sweep against a store: plan what is cached, keep the manifest, execute the rest.

:func:`plan_sweep` says for every point whether its result is already in the store and, if it
will run, why (no result, an earlier failure, ``--force``, or which part of its key differs
from the earlier run of the same point). :func:`run_sweep` refuses a sweep whose definition
changed since its manifest was written (unless ``update``), holds the sweep's lock, writes the
manifest, runs the jobs through :func:`flexrun.executors.execute` and records every outcome.

Python API::

    from flexrun.sweep import load_sweep
    from flexrun.sweep_runner import run_sweep
    report = run_sweep(load_sweep("experiments/sweeps/model3_payload.toml"), "results")
    report.failed                      # [(Point, Outcome), ...]
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from flexrun.errors import ConfigError, StoreError, SweepChanged
from flexrun.io.store import Manifest, RunState, Store
from flexrun.sweep import (
    Point,
    Sweep,
    definition_diff,
    diff_flat,
    format_diff,
)
from flexrun.util.jsonsafe import json_safe

__all__ = ["PlanEntry", "SweepReport", "SweepChanged", "plan_sweep", "run_sweep",
           "parse_points"]


@dataclass
class PlanEntry:
    """What will happen to one point.

    Attributes
    ----------
    point : Point
    action : str
        ``"cached"`` (a good result is in the store), ``"run"``, ``"duplicate"`` (same run
        id as an earlier point, run once) or ``"skip"`` (not among the selected points).
    reason : str
        Why it runs, or where its result is.
    state : RunState
        What the store holds for its run id.
    """

    point: Point
    action: str
    reason: str
    state: RunState


@dataclass
class SweepReport:
    """The result of :func:`run_sweep`.

    Attributes
    ----------
    sweep : Sweep
    plan : list of PlanEntry
    manifest : Manifest
    execution : flexrun.executors.Execution or None
        ``None`` for a dry run or when nothing had to run.
    changed : dict
        Definition differences against the earlier manifest (``{key: (old, new)}``).
    outcomes : dict of int to Outcome
        By point index (duplicates share their outcome).
    """

    sweep: Sweep
    plan: list[PlanEntry]
    manifest: Manifest
    execution: Any = None
    changed: dict = field(default_factory=dict)
    outcomes: dict = field(default_factory=dict)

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


def parse_points(text: str, n: int) -> set[int]:
    """``"3,7,10-12"`` to a set of point indices below ``n``."""
    out: set[int] = set()
    for part in filter(None, (p.strip() for p in text.split(","))):
        try:
            lo, _, hi = part.partition("-")
            a, b = int(lo), int(hi) if hi else int(lo)
        except ValueError:
            raise ConfigError(f"bad point list {text!r} (expected e.g. 3,7,10-12)",
                              source="--points") from None
        if a < 0 or b >= n or a > b:
            raise ConfigError(f"point range {part!r} outside 0..{n - 1}", source="--points")
        out.update(range(a, b + 1))
    return out


def _first_line(text: str | None) -> str:
    return (text or "").strip().splitlines()[0] if (text or "").strip() else ""


def _distance(old: dict, new: dict) -> tuple[int, float]:
    """How far apart two points' swept values are: (keys that differ, relative gap)."""
    n, gap = 0, 0.0
    for k, v in new.items():
        w = old.get(k)
        if w == v:
            continue
        n += 1
        if isinstance(v, int | float) and isinstance(w, int | float):
            gap += abs(v - w) / (abs(v) + abs(w))
        else:
            gap += 1.0
    return n, gap


def _why_missing(point: Point, sweep: Sweep, previous: Manifest | None) -> str:
    """Why a point without a result runs: what differs from the nearest earlier point."""
    if previous is None or not previous.points:
        return "not in store"
    now_flat = sweep.base_flat()
    for k, v in point.delta.items():
        if v is None:
            now_flat.pop(k, None)
        else:
            now_flat[k] = v
    nearest = min(previous.points, key=lambda p: _distance(p["params"], point.params))
    old_mv = previous.identity.get("model_version")
    new_mv = sweep.identity()["model_version"]
    extra = [f"model version {old_mv} -> {new_mv}"] if old_mv != new_mv else []
    diff = format_diff(diff_flat(previous.point_flat(nearest), now_flat), limit=3)
    if _distance(nearest["params"], point.params)[0] == 0:
        if nearest["run_id"] == point.run_id:
            return ("result file missing (the manifest had it "
                    f"{nearest.get('status', 'pending')})")
        return f"key differs from earlier run {nearest['run_id']}: " + "; ".join(extra + diff)
    return f"new point; nearest earlier run {nearest['run_id']} differs in " + "; ".join(
        extra + diff)


def plan_sweep(sweep: Sweep, store: Store, *, force: bool = False,
               previous: Manifest | None = None, points: set[int] | None = None
               ) -> list[PlanEntry]:
    """Decide for each point whether it runs, and why (see :class:`PlanEntry`)."""
    first_of: dict[str, int] = {}
    plan = []
    for pt in sweep.points:
        state = store.status(pt.run_id)
        if pt.run_id in first_of:
            plan.append(PlanEntry(pt, "duplicate",
                                  f"same run as point {first_of[pt.run_id]}", state))
            continue
        first_of[pt.run_id] = pt.index
        if points is not None and pt.index not in points:
            plan.append(PlanEntry(pt, "skip", "not selected", state))
        elif state.ok and not force:
            plan.append(PlanEntry(pt, "cached", "in store", state))
        elif force:
            plan.append(PlanEntry(pt, "run", "--force" + (" (result in store)" if state.ok
                                                           else ""), state))
        elif state.state == "failed":
            plan.append(PlanEntry(pt, "run", "earlier result failed: "
                                  + _first_line(state.error), state))
        elif state.state == "unreadable":
            plan.append(PlanEntry(pt, "run", f"result file unreadable: {state.error}", state))
        else:
            plan.append(PlanEntry(pt, "run", _why_missing(pt, sweep, previous), state))
    return plan


def _new_manifest(sweep: Sweep, plan: list[PlanEntry], command: str) -> Manifest:
    points = []
    for e in plan:
        st = e.state
        status = {"ok": "ok", "failed": "failed"}.get(st.state, "pending")
        points.append({"index": e.point.index, "params": json_safe(e.point.params),
                       "run_id": e.point.run_id, "delta": json_safe(e.point.delta),
                       "status": status, "error": _first_line(st.error) or None,
                       "metrics": st.metrics, "wall_time_s": None, "computed": None})
    return Manifest(sweep.id, sweep.source, json_safe(sweep.identity()), command, points)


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


def run_sweep(sweep: Sweep, store: str | Path | Store = "results", backend=None, *,
              force: bool = False, update: bool = False, points: set[int] | None = None,
              fail_fast: bool = False, timeout: float | None = None, dry_run: bool = False,
              on_event: Callable | None = None, command: str = "",
              save_interval: float = 1.0) -> SweepReport:
    """Run the points of ``sweep`` that have no good result in ``store``.

    Parameters
    ----------
    sweep : Sweep
        From :func:`flexrun.sweep.load_sweep` (all points already validated).
    store : path or Store
    backend : LocalPool or DaskPool, optional
        Default: a :class:`~flexrun.executors.LocalPool` on all cores.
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
    dry_run : bool
        Plan only: nothing runs and nothing is written.
    on_event : callable, optional
        ``on_event(kind, payload)``: ``("plan", report)`` before running, then
        ``("done", (point, outcome))`` and ``("retry", (point, message))`` as they happen.
    command : str
        The command line, stored in the manifest.

    Raises
    ------
    SweepChanged
        The definition changed since the manifest was written and ``update`` is false.
    StoreError
        The store cannot be written, or the same sweep is running in another process.
    """
    from flexrun.executors import Job, LocalPool, execute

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
    report = SweepReport(sweep, plan, manifest, None, changed)

    def emit(kind, payload):
        if on_event is not None:
            on_event(kind, payload)

    emit("plan", report)
    if dry_run:
        return report
    to_run = [e.point for e in plan if e.action == "run"]
    by_run: dict[str, list[dict]] = {}
    for p in manifest.points:
        by_run.setdefault(p["run_id"], []).append(p)
    points_by_index = {p.index: p for p in sweep.points}
    root = str(Path(store.root).resolve())
    last_save = [0.0]

    def save(final: bool = False):
        if final or time.monotonic() - last_save[0] >= save_interval:
            store.save_manifest(manifest)
            last_save[0] = time.monotonic()

    def on_job(kind, job, payload):
        point = points_by_index[job.index]
        if kind == "retry":
            emit("retry", (point, payload))
            return
        outcome = payload
        for dup in by_run.get(job.run_id, []):
            dup.update(status=outcome.status, error=_first_line(outcome.error) or None,
                       metrics=json_safe(outcome.metrics), wall_time_s=outcome.sim_time_s,
                       computed=outcome.computed)
            report.outcomes[dup["index"]] = outcome
        emit("done", (point, outcome))
        save()

    with store.sweep_lock(sweep.id):
        store.clean_tmp([p.run_id for p in sweep.points])
        manifest.state = "running" if to_run else _final_state(manifest, None)
        save(final=True)
        if to_run:
            if backend is None:
                backend = LocalPool()
            if getattr(backend, "warm_config", "unset") is None:
                backend.warm_config = to_run[0].config
            jobs = [Job(p.index, p.run_id, p.config, root, force) for p in to_run]
            try:
                report.execution = execute(jobs, backend, timeout=timeout,
                                           fail_fast=fail_fast, on_event=on_job)
            finally:  # also when the backend cannot start
                manifest.state = _final_state(manifest, report.execution)
                save(final=True)
    return report


def describe_point(point: Point) -> str:
    """``point 3 (payload.mass=0.15)``."""
    return f"point {point.index} ({point.label()})"
