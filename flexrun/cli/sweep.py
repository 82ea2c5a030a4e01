"""``flexrun sweep``: run a config over a set of parameter values into the result store."""

from __future__ import annotations

import shlex
import sys
import time
from pathlib import Path

import click

from flexrun.cli.common import (
    EXIT_CONFIG,
    EXIT_FAILED,
    allow_large_option,
    handle_errors,
    main,
    store_option,
)
from flexrun.config import read_config_data
from flexrun.errors import ConfigError
from flexrun.io.store import Store
from flexrun.run.limits import check_sweep_points

EXIT_INTERRUPTED = 130


def _compact(indices) -> str:
    """``[3, 7, 8, 9]`` -> ``"3,7-9"``."""
    out, run = [], []
    for i in sorted(indices):
        if run and i == run[-1] + 1:
            run.append(i)
            continue
        if run:
            out.append(f"{run[0]}-{run[-1]}" if len(run) > 2 else ",".join(map(str, run)))
        run = [i]
    if run:
        out.append(f"{run[0]}-{run[-1]}" if len(run) > 2 else ",".join(map(str, run)))
    return ",".join(out)


def _command(config, params, overrides, store, jobs, executor, scheduler, sweep_id, timeout,
             points=None, allow_large=False, analyze=False, security=None) -> str:
    args = ["flexrun", "sweep", str(config)]
    for p in params:
        args += ["--param", p]
    for o in overrides:
        args += ["--set", o]
    if str(store) != "results":
        args += ["--store", str(store)]
    if jobs:
        args += ["-j", str(jobs)]
    if executor == "dask":
        args += ["--executor", "dask"] + (["--scheduler", scheduler] if scheduler else [])
        args += ["--security", str(security)] if security else []
    if sweep_id:
        args += ["--sweep-id", sweep_id]
    if timeout:
        args += ["--job-timeout", f"{timeout:g}"]
    if points:
        args += ["--points", points]
    if allow_large:
        args += ["--allow-large"]
    if analyze:
        args += ["--analyze"]
    return shlex.join(args)


def _reason(index: int, error: str | None) -> str:
    """``"  point 7: <reason>"``: the first line of a failure, whole, wrapped to the
    terminal (never cut)."""
    import shutil
    import textwrap

    first = (error or "failed").strip().splitlines()[0]
    width = max(60, shutil.get_terminal_size((100, 24)).columns - 1)
    return textwrap.fill(first, width=width, initial_indent=f"  point {index}: ",
                         subsequent_indent="    ", break_long_words=False,
                         break_on_hyphens=False)


def _table(rows: list[list[str]], header: list[str]) -> str:
    widths = [max(len(str(x)) for x in col) for col in zip(header, *rows, strict=True)]
    lines = ["  ".join(str(h).ljust(w) for h, w in zip(header, widths, strict=True)).rstrip()]
    for r in rows:
        lines.append("  ".join(str(x).ljust(w) for x, w in zip(r, widths, strict=True)).rstrip())
    return "\n".join(lines)


class _Progress:
    """A tqdm bar on a terminal, one log line per job otherwise, nothing with --quiet.

    The ETA is measured work: the remaining points times the mean time a finished point
    took on its worker (``job_time_s``), over the workers (``parallel``); before any point
    finished, none is shown.
    """

    def __init__(self, total: int, quiet: bool, desc: str, parallel: int = 1):
        self.total, self.quiet, self.done, self.failed = total, quiet, 0, 0
        #: Points computed now whose linear kinematics ran beyond its range.
        self.warned = 0
        self.parallel = max(1, parallel)
        self.work, self.timed = 0.0, 0
        self.t0 = time.monotonic()
        self.bar = None
        if not quiet and sys.stderr.isatty() and total:
            import tqdm

            tqdm.tqdm.monitor_interval = 0  # no monitor thread (workers are forked)
            self.bar = tqdm.tqdm(total=total, unit="run", desc=desc, file=sys.stderr,
                                 dynamic_ncols=True, smoothing=0.1)

    def message(self, text: str) -> None:
        if self.bar is not None:
            self.bar.write(text, file=sys.stderr)
        else:
            click.echo(text, err=True)

    def finished(self, point, outcome) -> None:
        # deferred: the sweeps package loads only for sweep commands (cold start)
        from flexrun.sweeps.build import describe_point

        self.done += 1
        if outcome.job_time_s > 0:
            self.work += outcome.job_time_s
            self.timed += 1
        if not outcome.ok:
            self.failed += 1
            first = (outcome.error or "failed").strip().splitlines()[0]
            self.message(f"FAILED {describe_point(point)} run {outcome.run_id}: {first}")
        warned = outcome.ok and (outcome.metrics or {}).get("validity_warning") == 1
        self.warned += bool(warned and outcome.computed)
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(failed=self.failed, refresh=False)
        elif not self.quiet and outcome.ok:
            eta = self.eta()
            note = "" if outcome.computed else " (done by another process)"
            status = "ok, validity warning," if warned else "ok"
            click.echo(f"[{self.done}/{self.total}] {status} {describe_point(point)} "
                       f"{outcome.run_id} {outcome.sim_time_s:.2f} s{note}; eta {eta:.0f} s")

    def eta(self) -> float:
        """Seconds left, from the measured work of the finished points [s]."""
        left = self.total - self.done
        if self.timed:
            return left * self.work / self.timed / self.parallel
        elapsed = time.monotonic() - self.t0
        return elapsed / self.done * left if self.done else 0.0

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _print_plan(report, store) -> None:
    # deferred: the sweeps package loads only for sweep commands (cold start)
    from flexrun.sweeps.grammar import format_value
    from flexrun.sweeps.planner import Action, format_diff

    sweep = report.sweep
    n_cached = report.count(Action.CACHED)
    n_run = report.count(Action.RUN)
    click.echo(f"sweep {sweep.id} ({sweep.spec.describe()}), store {store}: "
               f"{len(sweep.points)} points, {n_cached} in store, {n_run} to run")
    if report.changed:
        click.echo("the definition differs from the manifest in the store (needs --update):")
        for line in format_diff(report.changed, limit=10):
            click.echo(f"  {line}")
    keys = list(sweep.spec.params)
    rows = []
    for e in report.plan:
        state = {Action.CACHED: "in store", Action.RUN: "will run",
                 Action.DUPLICATE: "duplicate", Action.SKIP: "not selected"}[e.action]
        why = "" if e.action == Action.CACHED else e.reason
        rows.append([e.point.index, *(format_value(e.point.params[k]) for k in keys),
                     e.point.run_id, state, why])
    click.echo(_table(rows, ["point", *keys, "run id", "state", "why"]))


def _print_summary(report, progress, rerun: str, quiet: bool) -> int:
    # deferred: the sweeps package loads only for sweep commands (cold start)
    from flexrun.sweeps.grammar import format_value
    from flexrun.sweeps.planner import Action

    ex = report.execution
    n = len(report.sweep.points)
    computed = sum(o.computed for o in {o.run_id: o for o in report.outcomes.values()}.values())
    counts = report.manifest.counts()
    wall = f" in {ex.wall_time_s:.1f} s" if ex else ""
    if not quiet:
        click.echo(f"sweep {report.sweep.id}: {n} points: {counts.get('ok', 0)} ok, "
                   f"{counts.get('failed', 0)} failed, {counts.get('pending', 0)} not run; "
                   f"{computed} computed now, {report.count(Action.CACHED)} were in store{wall}")
    if progress is not None and progress.warned:
        k = progress.warned
        click.echo(f"warning: {k} point{'s' if k != 1 else ''} computed now ran the linear "
                   "kinematics beyond its range (validity_warning = 1, the warn column of "
                   f"`flexrun runs ls --sweep {report.sweep.id}`); use kinematics = \"exact\" "
                   "(large deflection) or \"second\"", err=True)
    failed = report.failed
    if failed:
        keys = list(report.sweep.spec.params)
        rows = [[p.index, *(format_value(p.params[k]) for k in keys), o.run_id]
                for p, o in failed]
        click.echo(f"{len(failed)} failed point{'s' if len(failed) != 1 else ''}:", err=True)
        click.echo(_table(rows, ["point", *keys, "run id"]), err=True)
        click.echo("why (the whole reason; `flexrun runs show RUN_ID` for the rest):", err=True)
        for p, o in failed:
            click.echo(_reason(p.index, o.error), err=True)
        if not report.store_error:  # else every pending point needs the rerun
            click.echo("rerun just those with:", err=True)
            click.echo(f"  {rerun}{_compact(p.index for p, _ in failed)}", err=True)
    if report.store_error:
        click.echo(f"error: {report.store_error}", err=True)
        click.echo("the points not written stay pending: free space (or make the store "
                   "writable) and run the same command to finish", err=True)
        return EXIT_CONFIG
    if ex and ex.interrupted:
        click.echo(f"interrupted: {len(report.outcomes)} of {n} points finished "
                   "in this run; run the same command to resume", err=True)
        return EXIT_INTERRUPTED
    if ex and ex.stopped:
        click.echo(f"stopped at the first failure (--fail-fast); {len(ex.not_run)} jobs not "
                   "run", err=True)
    return EXIT_FAILED if failed or (ex and ex.stopped) else 0


#: A dry run lists the points of a sweep up to this size and only summarises a larger one.
DRY_RUN_LIST = 10_000


def _summarise_large(config, params, overrides, allow_large) -> bool:
    """For ``--dry-run``: summarise a sweep too large to list, counted from its axes.

    Returns False (nothing printed) for a sweep small enough to list point by point.
    Raises the :class:`~flexrun.errors.LimitError` a real run would give.
    """
    # deferred: the sweeps package loads only for sweep commands (cold start)
    from flexrun.sweeps.build import sweep_size

    _, spec, n = sweep_size(read_config_data(config), str(config), list(params),
                            list(overrides))
    if n <= DRY_RUN_LIST:
        return False
    check_sweep_points(n, str(config), allow_large)
    click.echo(f"sweep of {config} ({spec.describe()}): {n:,} points, too many to list "
               f"(more than {DRY_RUN_LIST:,}); the points are not built in a dry run")
    return True


def _announce(config, params, overrides, sweep_id, t_start: float) -> None:
    """``[  0.0 s] building the N points of FILE``: the sweep's first line, as soon as the
    config is read and the sweep's size known, before its points are built (about 1.5 ms
    each) and the workers start (bad input still gives its one line alone)."""
    # deferred: the sweeps package loads only for sweep commands (cold start)
    from flexrun.io.store import check_sweep_id
    from flexrun.sweeps.build import sweep_size

    if sweep_id is not None:
        check_sweep_id(sweep_id)
    _, _, n_points = sweep_size(read_config_data(config), str(config), list(params),
                                list(overrides))
    click.echo(f"[{time.monotonic() - t_start:5.1f} s] building the {n_points} point"
               f"{'s' if n_points != 1 else ''} of {config} (each config validated)")


@main.command()
@click.argument("config", type=click.Path(path_type=Path))
@click.option("--param", "params", multiple=True, metavar="KEY=VALUES",
              help="Sweep a key: 1,2,3 | range(a,b,step) | linspace(a,b,n) | logspace(a,b,n) "
                   "| geomspace(a,b,n) | interval(a,b). Repeatable; replaces the [sweep] "
                   "entry of the same key.")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="Override a field of the base config (also sweep.method, sweep.samples, "
                   "sweep.seed). Repeatable.")
@click.option("-j", "--jobs", type=click.IntRange(min=1), default=None,
              help="Worker processes (default: all cores).")
@click.option("--executor", type=click.Choice(["local", "dask"]), default=None,
              help="local process pool (default) or a Dask cluster.")
@click.option("--scheduler", metavar="ADDRESS",
              help="Dask scheduler, e.g. tcp://host:8786 (implies --executor dask; without "
                   "it, dask starts a LocalCluster of -j workers).")
@click.option("--security", "security_file", type=click.Path(path_type=Path), metavar="FILE",
              help="TLS settings for the Dask scheduler: a TOML file with tls_ca_file, "
                   "tls_client_cert, tls_client_key (the scheduler must be trusted: jobs and "
                   "results travel pickled).")
@store_option()
@click.option("--sweep-id", metavar="ID", help="Manifest name (default: [sweep] name or the "
                                               "config file's stem).")
@click.option("--points", "points_text", metavar="LIST",
              help="Run only these points, e.g. 3,7,10-12.")
@click.option("--force", is_flag=True, help="Rerun points that have a good result.")
@click.option("--update", is_flag=True,
              help="Accept a definition that changed since the sweep's manifest.")
@click.option("--dry-run", is_flag=True,
              help="List the points, which are in the store, and why the others run.")
@click.option("--fail-fast", is_flag=True, help="Stop at the first failed point.")
@click.option("--job-timeout", type=click.FloatRange(min=0, min_open=True), metavar="S",
              help="Stop a job after S seconds and record it as failed.")
@click.option("--no-batch", is_flag=True,
              help="Run every point on its own (default: points of one structure and "
                   "controller kind share batched integrations on a worker).")
@click.option("-q", "--quiet", is_flag=True, help="No progress; only failures.")
@click.option("--analyze", is_flag=True,
              help="Also write each point's linear analysis (frequencies, zeros, margins) to "
                   "its result's /analysis; flexrun report draws it against the parameters "
                   "(docs/analysis.md). Points already in the store are kept unless --force.")
@allow_large_option
@handle_errors
def sweep(config: Path, params, overrides, jobs, executor, scheduler, security_file,
          store: Path, sweep_id, points_text, force, update, dry_run, fail_fast, job_timeout,
          no_batch, quiet, analyze, allow_large) -> None:
    """Run CONFIG over the points of its [sweep] table and --param values.

    Points with a good result in the store are not run again; an interrupted sweep resumes
    where it stopped. Exit code 0 when every point is ok, 1 when any failed, 2 for a bad
    config or point (nothing is run then), 130 when interrupted.
    """
    t_start = time.monotonic()
    # deferred: the sweeps package loads only for sweep commands (cold start)
    from flexrun.sweeps import Action, SweepEvent, load_sweep, parse_points, run_sweep

    if scheduler is not None and not scheduler.strip():
        raise ConfigError("empty scheduler address (give tcp://HOST:PORT or tls://..., or "
                          "leave --scheduler out for a local cluster)", source="--scheduler")
    executor = executor or ("dask" if scheduler is not None or security_file else "local")
    if scheduler and executor != "dask":
        raise click.UsageError("--scheduler needs --executor dask")
    if dry_run and _summarise_large(config, params, overrides, allow_large):
        sys.exit(0)
    if not quiet and not dry_run:
        _announce(config, params, overrides, sweep_id, t_start)
    sw = load_sweep(config, list(params), list(overrides), sweep_id, allow_large=allow_large,
                    store=Store(store))
    selected = parse_points(points_text, len(sw.points)) if points_text else None
    command = _command(config, params, overrides, store, jobs, executor, scheduler, sweep_id,
                       job_timeout, points_text, allow_large, analyze, security_file)
    rerun = _command(config, params, overrides, store, jobs, executor, scheduler, sweep_id,
                     job_timeout, allow_large=allow_large, analyze=analyze,
                     security=security_file) + " --points "

    backend = None
    if not dry_run:
        # deferred: the sweeps package loads only for sweep commands (cold start)
        from flexrun.sweeps.executors import DaskPool, LocalPool

        if executor == "dask":
            try:
                import distributed  # noqa: F401
            except ImportError:
                raise click.UsageError("--executor dask needs dask[distributed] "
                                       "(pip install 'flexrun[dask]')") from None
            from flexrun.sweeps.executors.dask import load_security

            security = load_security(security_file) if security_file else None
            backend = DaskPool(address=scheduler, n_workers=jobs, security=security)
        else:
            backend = LocalPool(jobs)

    state: dict = {}

    def stage(text: str) -> None:
        if not quiet and not dry_run:
            click.echo(f"[{time.monotonic() - t_start:5.1f} s] {text}")

    def on_event(kind, payload):
        if kind == SweepEvent.STAGE:
            stage(payload)
        elif kind == SweepEvent.PLAN:
            if dry_run:
                _print_plan(payload, store)
                return
            n_run = payload.count(Action.RUN)
            if not quiet:
                click.echo(f"sweep {payload.sweep.id} ({payload.sweep.spec.describe()}): "
                           f"{len(payload.sweep.points)} points, {payload.count(Action.CACHED)} in "
                           f"store, {n_run} to run"
                           + (f" on {backend.describe()}" if n_run and backend else ""))
            workers = getattr(backend, "n_workers", None) or max(
                1, getattr(backend, "slots", 2) // 2)
            state["progress"] = _Progress(n_run, quiet, payload.sweep.id, workers)
        elif kind == SweepEvent.RETRY:
            point, msg = payload
            state["progress"].message(f"retrying point {point.index} ({msg})")
        elif kind == SweepEvent.DONE:
            state["progress"].finished(*payload)

    try:
        report = run_sweep(sw, Store(store), backend, force=force, update=update,
                           points=selected, fail_fast=fail_fast, timeout=job_timeout,
                           dry_run=dry_run, on_event=on_event, command=command,
                           analyze=analyze, batch=not no_batch)
    finally:
        if "progress" in state:
            state["progress"].close()
    if dry_run:
        sys.exit(0)
    code = _print_summary(report, state.get("progress"), rerun, quiet)
    if analyze:
        _note_stored_without_analysis(report, Store(store), command)
    sys.exit(code)


def _note_stored_without_analysis(report, st: Store, command: str) -> None:
    """``--analyze`` writes /analysis for the points it computes; say so for points that
    were already stored without one, and what adds it."""
    import h5py

    from flexrun.sweeps import Action

    bare = []
    for e in report.plan:
        if e.action != Action.CACHED:
            continue
        path = st.path(e.point.run_id)
        try:
            with h5py.File(path, "r") as f:
                if "analysis" not in f:
                    bare.append(e.point.index)
        except OSError:
            continue
    if bare:
        click.echo(f"note: {len(bare)} point{'s were' if len(bare) != 1 else ' was'} already "
                   "in the store without /analysis (--analyze adds it to the points it "
                   "computes, and keeps stored results as they are). The analysis needs no "
                   "new simulation: `flexrun analyze CONFIG --sweep-at KEY=VALUES` prints "
                   f"it; `{command} --force` recomputes the points with it, so that "
                   "`flexrun report` draws it.", err=True)


__all__ = ["sweep", "EXIT_CONFIG"]
