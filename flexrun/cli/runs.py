"""``flexrun runs ls | show | export``: query the result store."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from flexrun.cli.common import echo, handle_errors, main, printable

store_option = click.option("--store", type=click.Path(file_okay=False, path_type=Path),
                            default=Path("results"), show_default=True,
                            help="Result store directory.")
sweep_option = click.option("--sweep", "sweep_id", metavar="ID",
                            help="Only the points of this sweep (with pending ones).")
where_option = click.option("--where", metavar="EXPR",
                            help='Filter, e.g. \'status == "ok" and payload.mass > 0.1\' '
                                 "(comparisons with and/or/not; nothing is evaluated).")

_CONFIG_ROOTS = ("name", "model", "preset", "basis", "n_modes", "links", "joints", "payload",
                 "input", "reference", "controller", "solver", "initial")
_META = ("point", "run_id", "status", "error", "label", "created_utc", "wall_time_s", "file")
_KEY_METRICS = ("max_tip_deflection", "energy_residual", "rms_tracking_error")


def _is_config(col: str) -> bool:
    return col.split(".", 1)[0] in _CONFIG_ROOTS


def _warn_problems(store) -> None:
    for p in store.problems:
        echo(f"warning: skipped {p}", err=True)


def _default_columns(df, sweep_keys: list[str]) -> list[str]:
    cols = [c for c in ("point", *sweep_keys, "run_id", "status") if c in df.columns]
    if not sweep_keys:
        cols += [c for c in ("label", "created_utc") if c in df.columns]
        varying = [c for c in df.columns if _is_config(c) and c not in cols
                   and df[c].astype(str).nunique() > 1]
        cols += varying[:6]
    cols += [c for c in ("wall_time_s",) if c in df.columns]
    for m in _KEY_METRICS:
        cols += [c for c in df.columns if (c == m or c.startswith(m + ".")) and c not in cols]
    if "error" in df.columns and df["error"].notna().any():
        cols.append("error")
    return cols


def _header(col: str) -> str:
    """A metric column's name with its unit from the catalogue (``peak_torque.0 [N m]``)."""
    from flexrun.catalogue import METRICS

    info = METRICS.get(col.split(".", 1)[0])
    return f"{col} [{info.unit}]" if info is not None and info.unit else col


def _format(df) -> str:
    import pandas as pd

    out = df.rename(columns=_header)
    for c in out.columns:
        if pd.api.types.is_float_dtype(out[c]):
            out[c] = out[c].map(lambda v: "" if pd.isna(v) else f"{v:.4g}")
        elif c == "error":
            out[c] = out[c].map(lambda v: "" if v is None or v != v else str(v)[:60])
        else:
            out[c] = out[c].map(lambda v: "" if v is None or (isinstance(v, float) and v != v)
                                else v)
    return out.to_string(index=False)


@main.group()
def runs() -> None:
    """List, show and export the runs of a result store."""


@runs.command("ls")
@store_option
@sweep_option
@where_option
@click.option("--columns", metavar="A,B,...", help="Columns to show (see `runs export`).")
@handle_errors
def ls(store: Path, sweep_id, where, columns) -> None:
    """One line per run (or per point of a sweep)."""
    from flexrun.io.store import Store

    st = Store(store)
    df = st.runs(sweep=sweep_id, where=where)
    _warn_problems(st)
    if df.empty:
        echo(f"no runs in {store}" + (" match" if where else ""))
        return
    if columns:
        cols = [c.strip() for c in columns.split(",") if c.strip()]
        missing = [c for c in cols if c not in df.columns]
        if missing:
            from flexrun.errors import ConfigError

            raise ConfigError(f"unknown column {missing[0]!r}", source="--columns")
    else:
        keys = []
        if sweep_id:
            m = st.load_manifest(sweep_id)
            keys = list(m.identity.get("definition", {}).get("params", {})) if m else []
        cols = _default_columns(df, keys)
    echo(_format(df[cols]))


def _show_sweep(st, m) -> None:
    from flexrun.sweeps.grammar import format_value

    echo(f"sweep {m.sweep_id}  ({st.manifest_path(m.sweep_id)})")
    echo(f"  source        {m.source}")
    state = m.state
    if state == "running" and not st.sweep_running(m.sweep_id):
        state = "running when its runner stopped (killed?); run its command again to resume"
    echo(f"  state         {state}")
    echo(f"  created       {m.created_utc}   updated {m.updated_utc}")
    d = m.identity.get("definition", {})
    echo(f"  method        {d.get('method')}" + (
        f" ({d.get('samples')} samples, seed {d.get('seed')})" if "samples" in d else ""))
    for k, v in d.get("params", {}).items():
        vals = (", ".join(format_value(x) for x in v[:8]) + (" ..." if len(v) > 8 else "")
                if isinstance(v, list) else str(v))
        n = f"[{len(v)}]" if isinstance(v, list) else ""
        echo(f"  param         {k}{n}: {vals}")
    counts = ", ".join(f"{n} {s}" for s, n in sorted(m.counts().items()))
    echo(f"  points        {len(m.points)}: {counts}")
    echo(f"  command       {m.command}")
    df = st.runs(sweep=m.sweep_id)
    _warn_problems(st)
    echo("")
    echo(_format(df[_default_columns(df, list(d.get("params", {})))]))


def _show_run(path: Path) -> None:
    from flexrun.errors import StoreError
    from flexrun.io.validity import inspect_result

    v = inspect_result(path, path.stem)  # the planner's check: what it recomputes is bad
    if not v.whole:
        raise StoreError(f"{path}: not a readable flexrun result ({v.reason})")
    attrs, metrics = v.attrs, v.metrics
    echo(f"run {attrs.get('run_id')}  ({path})")
    for k in ("label", "status", "model", "controller", "solver", "created_utc", "wall_time_s",
              "config_hash", "flexrun_version", "git_commit", "git_dirty", "config_file",
              "config_git_commit", "config_git_dirty", "platform", "python", "numpy", "scipy",
              "numba", "h5py"):
        if k in attrs:
            echo(f"  {k:<18}{attrs[k]}")
    if attrs.get("error"):
        echo("  error:")
        for line in str(attrs["error"]).rstrip().splitlines():
            echo(f"    {line}")
    if metrics:
        from flexrun.catalogue import metric_info

        echo("  metrics:")
        for k, v in sorted(metrics.items()):
            if hasattr(v, "tolist"):
                v = v.tolist()
            txt = (", ".join(f"{x:.6g}" for x in v) if isinstance(v, list)
                   else f"{v:.6g}" if isinstance(v, float) else str(v))
            unit = metric_info(k, v).unit
            echo(f"    {k:<26}{txt}" + (f" {unit}" if unit and unit != "-" else ""))
    echo("  config:")
    for line in str(attrs.get("config_toml", "")).rstrip().splitlines():
        echo(f"    {line}")


@runs.command("show")
@click.argument("ident", metavar="ID")
@store_option
@handle_errors
def show(ident: str, store: Path) -> None:
    """Details of a run (run id or a unique prefix) or of a sweep (sweep id)."""
    from flexrun.io.store import Store

    st = Store(store)
    m = st.load_manifest(ident) if ident in st.sweep_ids() else None
    if m is not None:
        _show_sweep(st, m)
    else:
        _show_run(st.find(ident))


@runs.command("verify")
@store_option
@click.option("--repair", is_flag=True,
              help="Move bad files to STORE/.damaged/ so that the next sweep recomputes them.")
@handle_errors
def verify(store: Path, repair: bool) -> None:
    """Check every result file of the store (layout, time axis, checksums).

    Exit code 0 when every file is whole (or, with --repair, the bad ones were moved aside),
    1 when a bad file is left in the store.
    """
    from flexrun.io.store import Store

    st = Store(store)
    checked = st.verify()
    bad = [(p, v) for p, v in checked if not v.whole]
    unchecked = sum(1 for _, v in checked if v.whole and not v.checksummed)
    for p, v in bad:
        echo(f"BAD  {p.name}: {v.reason}")
    echo(f"{len(checked)} result files in {store}: {len(checked) - len(bad)} whole, "
         f"{len(bad)} bad" + (f" ({unchecked} whole ones have no checksums: written before "
                              "checksums were added)" if unchecked else ""))
    if bad and repair:
        dest = st.quarantine([p for p, _ in bad])
        echo(f"moved {len(bad)} bad files to {dest}; the next sweep recomputes their points")
    elif bad:
        sys.exit(1)


@runs.command("export")
@click.option("--format", "fmt", type=click.Choice(["csv", "parquet", "mat"]), default="csv",
              show_default=True, help="mat (MATLAB, one struct per run) needs --series.")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path),
              help="Output file (default: standard output; required for mat).")
@click.option("--series", is_flag=True,
              help="The time series of the selected runs instead of the runs table.")
@click.option("--signals", metavar="A,B,...",
              help="With --series: only these series (paths, globs or groups, e.g. "
                   "'states/theta,outputs/*').")
@click.option("--wide", is_flag=True,
              help="With --series (csv, parquet): one column per signal element instead of "
                   "the long form run_id, time, signal, index, value.")
@store_option
@sweep_option
@where_option
@handle_errors
def export(fmt: str, output: Path | None, series: bool, signals: str | None, wide: bool,
           store: Path, sweep_id, where) -> None:
    """The selected runs as a table (one row per run, parameters and metrics as columns),
    or with --series their time series."""
    import io

    from flexrun.errors import StoreError
    from flexrun.io.atomic import write_bytes
    from flexrun.io.store import Store

    if not series and (fmt == "mat" or signals or wide):
        raise click.UsageError("--format mat, --signals and --wide need --series")
    if fmt == "mat" and output is None:
        raise click.UsageError("--format mat writes a file: use -o FILE")
    st = Store(store)
    df = st.runs(sweep=sweep_id, where=where)
    _warn_problems(st)
    if series:
        paths = [st.root / f for f in df["file"].dropna()] if "file" in df.columns else []
        patterns = [x.strip() for x in signals.split(",") if x.strip()] if signals else None
        if fmt == "mat":
            from flexrun.io.export import series_mat

            series_mat(paths, output, patterns)
            echo(f"{len(paths)} runs -> {output}", err=True)
            return
        from flexrun.io.export import series_table

        df = series_table(paths, patterns, form="wide" if wide else "long")
        what = f"{len(paths)} runs, {len(df)} rows"
    else:
        what = f"{len(df)} runs"
    if fmt == "csv":
        data = df.to_csv(index=False).encode()
    else:
        for c in df.columns:  # parquet needs one type per column
            if df[c].dtype == object:
                df[c] = df[c].map(lambda v: None if v is None else str(v))
        buf = io.BytesIO()
        try:
            df.to_parquet(buf, index=False)
        except ImportError as exc:
            raise StoreError(f"parquet export needs pyarrow ({exc})") from None
        data = buf.getvalue()
    if output is None:
        if fmt == "parquet" and sys.stdout.isatty():
            raise click.UsageError("refusing to write parquet to a terminal; use -o FILE")
        sys.stdout.buffer.write(data)
        sys.stdout.flush()
        return
    try:
        write_bytes(output, data)
    except OSError as exc:
        raise StoreError(f"cannot write {output}: {exc.strerror or exc}") from None
    echo(f"{what} -> {output}", err=True)


def _list_paths(title: str, paths, root: Path, dry_run: bool) -> None:
    if paths:
        click.echo(f"{'would remove' if dry_run else 'removed'} {len(paths)} {title}:")
        for p in paths:
            click.echo(f"  {printable(p.relative_to(root) if p.is_relative_to(root) else p)}")


@runs.command("rm")
@click.argument("ids", nargs=-1, metavar="[RUN_ID...]")
@store_option
@click.option("--sweep", "sweep_id", metavar="ID",
              help="The runs of this sweep (and, without --where, its manifest).")
@where_option
@click.option("--dry-run", is_flag=True, help="List what would be removed; remove nothing.")
@handle_errors
def rm(ids: tuple[str, ...], store: Path, sweep_id, where, dry_run: bool) -> None:
    """Delete runs: by run id or unique prefix, by --sweep, by --where (combined: the runs
    that match all). Manifests that listed them mark those points pending again."""
    from flexrun.io.store import Store

    st = Store(store)
    chosen = st.select(ids, sweep=sweep_id, where=where)
    _warn_problems(st)
    drop = sweep_id if sweep_id and not where and not ids else None
    out = st.remove(chosen, dry_run=dry_run, drop_manifest=drop)
    _list_paths("result files", out.files, st.root, dry_run)
    _list_paths("manifests", out.manifests_removed, st.root, dry_run)
    if out.manifests_updated:
        click.echo(f"{'would update' if dry_run else 'updated'} {len(out.manifests_updated)} "
                   "manifests (points of removed runs back to pending): "
                   + ", ".join(printable(p.stem) for p in out.manifests_updated))


@runs.command("gc")
@store_option
@click.option("--dry-run", is_flag=True, help="List what would be cleaned; change nothing.")
@handle_errors
def gc(store: Path, dry_run: bool) -> None:
    """Clean the store: stale temporary files, orphaned lock files, and manifest points
    recorded as done whose result file is gone (back to pending)."""
    from flexrun.io.store import Store

    st = Store(store)
    if not st.root.is_dir():
        from flexrun.errors import StoreError

        raise StoreError(f"{store}: no such store directory")
    out = st.gc(dry_run=dry_run)
    _list_paths("temporary files", out.tmp, st.root, dry_run)
    _list_paths("lock files", out.locks, st.root, dry_run)
    if out.manifests_updated:
        click.echo(f"{'would update' if dry_run else 'updated'} {len(out.manifests_updated)} "
                   "manifests (points whose result file is missing back to pending): "
                   + ", ".join(printable(p.stem) for p in out.manifests_updated))
    if not (out.tmp or out.locks or out.manifests_updated):
        click.echo(f"{store}: nothing to clean")
