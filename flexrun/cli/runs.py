"""``flexrun runs ls | show | export``: query the result store."""

from __future__ import annotations

import math
import sys
import textwrap
from pathlib import Path

import click

from flexrun.cli.common import echo, handle_errors, main, printable
from flexrun.cli.common import store_option as _store_option
from flexrun.errors import ConfigError, StoreError
from flexrun.io.atomic import write_bytes
from flexrun.io.store import Store, constant_column
from flexrun.results.catalogue import METRICS
from flexrun.util.text import shorten

store_option = _store_option()
sweep_option = click.option("--sweep", "sweep_id", metavar="ID",
                            help="Only the points of this sweep (with pending ones).")
where_option = click.option("--where", metavar="EXPR",
                            help='Filter, e.g. \'status == "ok" and payload.mass > 0.1\' '
                                 "(comparisons with and/or/not; nothing is evaluated).")

_CONFIG_ROOTS = ("name", "model", "preset", "basis", "n_modes", "links", "joints", "payload",
                 "input", "reference", "controller", "solver", "initial", "sensor",
                 "disturbance", "shaper")
_KEY_METRICS = ("max_tip_deflection", "energy_residual", "rms_tracking_error")


def _is_config(col: str) -> bool:
    return col.split(".", 1)[0] in _CONFIG_ROOTS


def _warn_problems(store) -> None:
    for p in store.problems:
        echo(f"warning: skipped {p}", err=True)


#: Longest label or text value shown in a table cell (longer ones are shortened with ...).
_CELL = 28
#: The table's columns from the most to the least important (lower ranks stay in first
#: when the terminal is narrow); anything else ranks between the parameters and metrics.
_RANK = {"point": 0, "run_id": 1, "status": 2, "warn": 3, "label": 90, "wall_time_s": 91,
         "created_utc": 92}


def _terminal_width() -> int:
    import shutil

    return shutil.get_terminal_size((100, 24)).columns


#: Headline metrics of a run, by kind: a controlled run's tracking error and residual
#: vibration, an open-loop run's deflection and energy balance.
_HEADLINE = {"controlled": ("rms_tracking_error", "residual_tip_vibration",
                            "max_end_effector_error"),
             "open-loop": ("max_tip_deflection", "energy_residual")}


def _varies(column) -> bool:
    """Whether a column holds more than one value as text (``astype(str).nunique() > 1``),
    without making the text of a column whose values are all the same (most config
    columns of a sweep: the comparison of 10,000 equal values is quick)."""
    values = column.tolist()
    if not values:
        return False
    if constant_column(values):
        return False
    return column.astype(str).nunique() > 1


def _factor_columns(df, cols: list[str]) -> list[str]:
    """The config columns that vary, one per set of columns that split the runs the same
    way (``joints.0.G`` with ``preset``) or follow from a finer one (the joint type from
    the preset): the parameters that tell the runs apart, not their consequences."""
    varying = [c for c in cols if _varies(df[c])]
    parts = {}
    for c in varying:
        codes: dict[str, int] = {}
        parts[c] = tuple(codes.setdefault(v, len(codes)) for v in df[c].astype(str))
    keep = []
    for c in varying:
        mine = parts[c]
        n = len(set(mine))
        redundant = False
        for other in keep:
            theirs = parts[other]
            # c adds nothing when the runs' values of c follow from those of a kept column
            if len(set(zip(theirs, mine, strict=True))) == len(set(theirs)):
                redundant = True
                break
        if not redundant:
            # a kept coarser column that follows from c gives way to c
            keep = [k for k in keep if not (
                len(set(parts[k])) < n
                and len(set(zip(mine, parts[k], strict=True))) == n)]
            keep.append(c)
    return keep


def _default_columns(df, sweep_keys: list[str]) -> list[str]:
    """Point, swept keys, run id, status, label, the config fields that tell the runs
    apart (:func:`_factor_columns`; swept keys, ``preset`` and ``controller.name`` first),
    wall time, and the headline metrics of the runs' kinds (``error`` is printed under its
    row, ``warn`` is added by :func:`_table`)."""
    cols = [c for c in ("point", *sweep_keys, "run_id", "status", "label") if c in df.columns]
    first = [c for c in ("preset", "controller.name") if c in df.columns]
    config = [c for c in df.columns if _is_config(c) and c not in cols and c != "name"]
    config = first + [c for c in config if c not in first]
    cols += [c for c in _factor_columns(df, [*[k for k in sweep_keys if k in df.columns],
                                             *config]) if c not in cols]
    if not sweep_keys and "created_utc" in df.columns:
        cols.append("created_utc")
    # a controller designed on another model: its value next to the plant's
    cols = [d for c in cols for d in (c, f"controller.design.{c}")
            if d == c or (d in df.columns and d not in cols)]
    cols += [c for c in ("wall_time_s",) if c in df.columns]
    ctrl = (df["controller.name"].astype(str) if "controller.name" in df.columns
            else None)
    closed = [] if ctrl is None else [v not in ("open-loop", "None", "nan", "") for v in ctrl]
    kinds = (["controlled"] if any(closed) else []) + (
        ["open-loop"] if not all(closed) else [])
    for kind in kinds:
        for m in _HEADLINE[kind]:
            cols += [c for c in df.columns if (c == m or c.startswith(m + "."))
                     and c not in cols and df[c].notna().any()]
    return cols


def _element(col: str) -> tuple[str, int | None]:
    """``"peak_torque.0"`` -> ``("peak_torque", 1)``: a metric's element, 1-based."""
    name, _, tail = col.rpartition(".")
    if name and tail.isdigit() and name.split(".", 1)[0] in METRICS and not _is_config(col):
        return name, int(tail) + 1
    return col, None


def _display(col: str) -> str:
    """A column as a person reads it: metric elements 1-based (``peak_torque[1]``: link or
    joint 1); config paths as the config writes them (``links.0.EI``, as ``--set``)."""
    name, k = _element(col)
    return f"{name}[{k}]" if k is not None else col


def _column_of(text: str, df) -> str:
    """The dataframe column of a name given on the command line: ``peak_torque[1]`` (as
    printed) or ``peak_torque.0`` (as stored)."""
    import re

    m = re.fullmatch(r"(.+)\[(\d+)\]", text)
    if m and int(m.group(2)) >= 1:
        text = f"{m.group(1)}.{int(m.group(2)) - 1}"
    return text


def _header(col: str) -> str:
    """A metric column's name with its unit from the catalogue (``peak_torque[1] [N m]``,
    the element 1-based)."""
    info = METRICS.get(col.split(".", 1)[0])
    shown = _display(col)
    return f"{shown} [{info.unit}]" if info is not None and info.unit else shown


def _shorten(text: str, n: int = _CELL) -> str:
    return shorten(text, n, "...")


def _cell(v, n: int | None = _CELL) -> str:
    import math

    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return f"{v:.4g}"
    return printable(v) if n is None else _shorten(printable(v), n)


def _cells(values: list, n: int | None = _CELL) -> list[str]:
    """:func:`_cell` of each value (a column of floats in one pass)."""
    if set(map(type, values)) <= {float}:
        return ["" if v != v else f"{v:.4g}" for v in values]
    return [_cell(v, n) for v in values]


#: The warning metrics a run may carry, by the word the ``warn`` column shows.
_WARNINGS = {"energy": "energy_warning", "validity": "validity_warning"}


def _warned(df) -> list[str]:
    """Per row, the warnings it carries, as the ``warn`` cell: ``energy`` (metric
    ``energy_warning``: energy balance above the bound), ``validity`` (``validity_warning``:
    the linear kinematics beyond its range, docs/model.md 16), both, or ``""``."""
    flags = [[bool(v == 1) for v in df[m].tolist()] if m in df.columns else [False] * len(df)
             for m in _WARNINGS.values()]
    return [",".join(w for w, on in zip(_WARNINGS, row, strict=True) if on)
            for row in zip(*flags, strict=True)] if flags else [""] * len(df)


def _table(df, cols: list[str], width: int | None = None, fit: bool = True) -> str:
    """The runs as a text table: one line per run within ``width`` characters (the
    terminal's by default; 0: no limit), the lowest-ranked columns left out first with a
    note saying how many, numbers right-aligned, metric headers with units; a failed run's
    whole error on the lines under it (wrapped, never cut); a ``warn`` column marks runs
    whose energy residual is above the documented bound (``energy``) or whose linear
    kinematics is beyond its range (``validity``)."""
    width = _terminal_width() if width is None else width
    cols = [c for c in cols if c != "error"]  # printed under its row, whole
    warned = _warned(df)
    if any(warned) and "warn" not in cols:
        at = cols.index("status") + 1 if "status" in cols else len(cols)
        cols = [*cols[:at], "warn", *cols[at:]]
    values = _columns(df, cols)
    cells = {c: warned if c == "warn" else _cells(values[c], None if c == "label" else _CELL)
             for c in cols}
    heads = {c: _header(c) for c in cols}
    widths = {c: max([len(heads[c]), *map(len, cells[c])]) for c in cols}
    if "label" in cols and width > 0:
        # labels take the room the terminal has (at least _CELL characters)
        others = sum(widths[c] + 2 for c in cols if c != "label")
        room = max(width - others, min(_CELL, widths["label"]), len(heads["label"]))
        if widths["label"] > room:
            widths["label"] = room
            cells["label"] = [_shorten(v, room) for v in cells["label"]]
    keep = list(cols)
    if fit and width > 0:
        order = sorted(cols, key=lambda c: (_RANK.get(c, 50 if _is_config(c) else 60),
                                            cols.index(c)))
        used, keep_set = -2, set()
        for c in order:
            if used + 2 + widths[c] <= width or c in ("run_id", "status"):
                keep_set.add(c)
                used += 2 + widths[c]
        keep = [c for c in cols if c in keep_set]
    numeric = {c: all(x == "" or _is_number(x) for x in cells[c]) for c in keep}

    def line(values: dict) -> str:
        return "  ".join(values[c].rjust(widths[c]) if numeric[c] else values[c].ljust(widths[c])
                         for c in keep).rstrip()

    out = [line(heads)]
    errors = df["error"].tolist() if "error" in df.columns else [None] * len(df)
    wrap = max(width - 6, 40) if width > 0 else 10**6
    for i in range(len(df)):
        out.append(line({c: cells[c][i] for c in keep}))
        err = errors[i]
        if isinstance(err, str) and err.strip():
            text = printable(err.strip().splitlines()[0])
            out += textwrap.wrap(f"error: {text}", wrap, initial_indent="    ",
                                 subsequent_indent="      ", break_on_hyphens=False)
    hidden = [c for c in cols if c not in keep]
    if hidden:
        names = ", ".join(map(_display, hidden[:4])) + (", ..." if len(hidden) > 4 else "")
        note = (f"{len(hidden)} more columns hidden ({names}): use --columns, or --width 0 "
                "for no width limit")
        out += textwrap.wrap(note, width) if width > 0 else [note]
    return "\n".join(out)


def _columns(df, cols: list[str]) -> dict[str, list]:
    """The values of these columns of ``df`` as lists (None for a column it lacks): a
    table of 10,000 runs prints a few columns of its 60, never every cell."""
    n = len(df)
    return {c: df[c].tolist() if c in df.columns else [None] * n for c in cols}


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


@main.group()
def runs() -> None:
    """List, show and export the runs of a result store."""


def _sorted(df, spec: str):
    """``df`` sorted by ``KEY[,-KEY]`` (``-``: descending; missing values last)."""
    keys, ascending = [], []
    for part in (p.strip() for p in spec.split(",")):
        if not part:
            continue
        desc = part.startswith("-")
        col = _column_of(part.lstrip("-+"), df)
        if col not in df.columns:
            raise ConfigError(f"unknown column {part.lstrip('-+')!r}", source="--sort")
        keys.append(col)
        ascending.append(not desc)
    if not keys:
        return df
    try:
        return df.sort_values(keys, ascending=ascending, na_position="last", kind="stable")
    except TypeError:          # mixed types in a column: compare as text
        return df.sort_values(keys, ascending=ascending, na_position="last", kind="stable",
                              key=lambda c: c.astype(str))


def _plain(v, exact: bool = False) -> str:
    """A value of an exported table: numbers to 4 significant digits (all of them for
    ``exact``), empty for missing."""
    import math

    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return repr(v) if exact else f"{v:.4g}"
    return printable(v)


_LATEX = {"&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{",
          "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}",
          "\\": r"\textbackslash{}"}


def _latex_escape(text: str) -> str:
    return "".join(_LATEX.get(ch, ch) for ch in text)


def _exported(df, cols: list[str], fmt: str) -> str:
    """The table as ``csv`` (every digit), ``markdown`` or ``latex`` (booktabs), headers
    with units and 1-based metric elements, nothing cut."""
    cols = [c for c in cols if c != "error"]
    heads = [_header(c) for c in cols]
    values = _columns(df, cols)
    records = [[values[c][i] for c in cols] for i in range(len(df))]
    if fmt == "csv":
        import csv
        import io

        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(heads)
        for r in records:
            w.writerow([_plain(v, exact=True) for v in r])
        return buf.getvalue().rstrip("\n")
    rows = [[_plain(v) for v in r] for r in records]
    numeric = [all(v == "" or _is_number(v) for v in (row[i] for row in rows))
               for i in range(len(cols))]
    if fmt == "markdown":
        def esc(t: str) -> str:
            return t.replace("|", "\\|")
        out = ["| " + " | ".join(esc(h) for h in heads) + " |",
               "|" + "|".join("---:" if n else ":---" for n in numeric) + "|"]
        out += ["| " + " | ".join(esc(v) for v in row) + " |" for row in rows]
        return "\n".join(out)
    spec = "".join("r" if n else "l" for n in numeric)
    out = [f"\\begin{{tabular}}{{{spec}}}", "\\toprule",
           " & ".join(_latex_escape(h) for h in heads) + r" \\", "\\midrule"]
    out += [" & ".join(_latex_escape(v) for v in row) + r" \\" for row in rows]
    out += ["\\bottomrule", "\\end{tabular}"]
    return "\n".join(out)


@runs.command("ls")
@store_option
@sweep_option
@where_option
@click.option("--columns", metavar="A,B,...",
              help="Columns to show (see `runs export`; metric elements as printed, "
                   "peak_torque[1], or as stored, peak_torque.0).")
@click.option("--sort", "sort", metavar="KEY[,-KEY]",
              help="Sort by these columns, '-' for descending (missing values last).")
@click.option("--format", "fmt", type=click.Choice(["text", "csv", "markdown", "latex"]),
              default="text", show_default=True,
              help="A terminal table, or the table for a paper or a spreadsheet (nothing "
                   "cut, no width limit).")
@click.option("--width", type=click.IntRange(min=0), default=None, metavar="N",
              help="Line width [default: the terminal's]; 0: no limit.")
@handle_errors
def ls(store: Path, sweep_id, where, columns, sort, fmt, width) -> None:
    """One line per run (or per point of a sweep): the parameters that tell the runs apart,
    the headline metrics of their kind with units (tracking error and residual vibration
    of controlled runs, deflection and energy balance of open-loop ones), a failed run's
    error under it. Elements of per-link and per-joint metrics are 1-based:
    peak_torque[1] is joint 1. Columns that do not fit the terminal are left out and
    counted ("N more columns hidden"); --format csv|markdown|latex writes them all."""
    st = Store(store)
    df = st.runs(sweep=sweep_id, where=where)
    _warn_problems(st)
    if df.empty:
        echo(f"no runs in {store}" + (" match" if where else ""))
        return
    if columns:
        cols = [_column_of(c.strip(), df) for c in columns.split(",") if c.strip()]
        missing = [c for c in cols if c not in df.columns]
        if missing:
            raise ConfigError(f"unknown column {missing[0]!r}", source="--columns")
    else:
        keys = list(df.attrs.get("sweep_keys", [])) if sweep_id else []
        cols = _default_columns(df, keys)
    if sort:
        df = _sorted(df, sort)
    if fmt != "text":
        echo(_exported(df, cols, fmt))
        return
    echo(_table(df, cols, width, fit=not columns))


def _show_sweep(st, m) -> None:
    # deferred: the sweeps package loads only where a sweep is shown (cold start)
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
    echo(_table(df, _default_columns(df, list(d.get("params", {})))))


def _show_run(path: Path, verbose: bool = False) -> None:
    # deferred: the file check (HDF5, the config schema) loads only where a file is read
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
        lines = str(attrs["error"]).strip().splitlines()
        width = _terminal_width() - 4
        shown = lines if verbose else lines[:1]
        echo("  error:")
        for line in shown:
            for part in textwrap.wrap(printable(line), width) or [""]:
                echo(f"    {part}")
        if len(lines) > len(shown):
            echo(f"    ({len(lines) - 1} more lines: use --verbose)")
    if metrics:
        from flexrun.results.catalogue import metric_info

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
@click.option("-v", "--verbose", is_flag=True,
              help="The whole stored error text (a crash's traceback), not its first line.")
@handle_errors
def show(ident: str, store: Path, verbose: bool) -> None:
    """Details of a run (run id or a unique prefix, or a result file) or of a sweep (sweep
    id or manifest)."""
    st = Store(store)
    path = st.resolve(ident)
    if path.is_dir():
        raise StoreError(f"{ident}: a directory; runs show takes one run or one sweep")
    if path.suffix.lower() == ".json":
        from flexrun.io.manifest import Manifest

        _show_sweep(Store(path.parent.parent), Manifest.load(path))
    else:
        _show_run(path, verbose)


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
    st = Store(store)
    if not st.root.is_dir():
        raise StoreError(f"{store}: no such store directory")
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


def _export_sweep_netcdf(store: Path, sweep_id: str | None, output: Path | None,
                         signals: str | None, series: bool, where: str | None,
                         wide: bool) -> None:
    """``runs export --sweep ID --format netcdf -o cube.nc [--signals A,B]``."""
    if sweep_id is None or output is None:
        raise click.UsageError("--format netcdf writes one sweep: use --sweep ID and -o FILE")
    if where or wide or series:
        raise click.UsageError("--format netcdf takes no --where, --wide or --series (it "
                               "holds every point; --signals adds time series)")
    # deferred: xarray and dask load only for this export (cold start)
    from flexrun.io.sweep import open_sweep

    names = [x.strip() for x in signals.split(",") if x.strip()] if signals else None
    ds = open_sweep(sweep_id, Store(store)).to_xarray(signals=names)
    for name in ("status", "run_id"):   # text as netCDF strings
        ds[name] = ds[name].astype(str)
    data = bytes(ds.to_netcdf(engine="h5netcdf"))   # in memory, then written atomically
    try:
        write_bytes(output, data)
    except OSError as exc:
        raise StoreError(f"cannot write {output}: {exc.strerror or exc}") from None
    n = math.prod(ds.sizes[d] for d in ds["status"].dims)
    echo(f"sweep {sweep_id}: {n} points, {len(ds.data_vars)} variables -> {output}", err=True)


@runs.command("export")
@click.option("--format", "fmt", type=click.Choice(["csv", "parquet", "mat", "netcdf"]),
              default="csv", show_default=True,
              help="mat (MATLAB, one struct per run) needs --series; netcdf (the sweep as one "
                   "dataset over its grid, flexrun.open_sweep) needs --sweep and -o.")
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


    if fmt == "netcdf":
        _export_sweep_netcdf(store, sweep_id, output, signals, series, where, wide)
        return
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
            # deferred: the series export (pandas, scipy.io) loads only with --series (cold start)
            from flexrun.io.export import series_mat

            series_mat(paths, output, patterns)
            echo(f"{len(paths)} runs -> {output}", err=True)
            return
        # deferred: the series export (pandas, scipy.io) loads only with --series (cold start)
        from flexrun.io.export import series_table, write_series_csv

        if fmt == "csv":  # streamed run by run: the table is never whole in memory
            _stream_csv(paths, output, patterns, "wide" if wide else "long", write_series_csv)
            return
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
        raise StoreError.cannot_write(output, exc) from None
    echo(f"{what} -> {output}", err=True)


def _stream_csv(paths, output: Path | None, patterns, form: str, writer) -> None:
    """``runs export --series`` as CSV, written run by run (W22): to standard output, or
    to ``output`` atomically (nothing left of it when a write fails)."""
    from flexrun.io.atomic import atomic_path

    if output is None:
        n, rows = writer(paths, sys.stdout.buffer, patterns, form)
        sys.stdout.flush()
        return
    try:
        with atomic_path(output, ".csv.tmp") as tmp, open(tmp, "wb") as fh:
            n, rows = writer(paths, fh, patterns, form)
    except OSError as exc:
        if isinstance(exc, StoreError):
            raise
        raise StoreError.cannot_write(output, exc) from None
    echo(f"{n} runs, {rows} rows -> {output}", err=True)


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
    st = Store(store)
    chosen = st.select(ids, sweep=sweep_id, where=where)
    _warn_problems(st)
    drop = sweep_id if sweep_id and not where and not ids else None
    out = st.remove(chosen, dry_run=dry_run, drop_manifest=drop)
    _list_paths("result files", out.files, st.root, dry_run)
    _list_paths("manifests", out.manifests_removed, st.root, dry_run)
    _list_manifests(out.manifests_updated, "points of removed runs", dry_run)


def _list_manifests(paths, which: str, dry_run: bool) -> None:
    """``updated N manifests (<which> back to pending): a, b``, when there are any."""
    if paths:
        click.echo(f"{'would update' if dry_run else 'updated'} {len(paths)} manifests "
                   f"({which} back to pending): " + ", ".join(printable(p.stem) for p in paths))


@runs.command("gc")
@store_option
@click.option("--dry-run", is_flag=True, help="List what would be cleaned; change nothing.")
@handle_errors
def gc(store: Path, dry_run: bool) -> None:
    """Clean the store: stale temporary files, orphaned lock files, and manifest points
    recorded as done whose result file is gone (back to pending)."""
    st = Store(store)
    if not st.root.is_dir():
        raise StoreError(f"{store}: no such store directory")
    out = st.gc(dry_run=dry_run)
    _list_paths("temporary files", out.tmp, st.root, dry_run)
    _list_paths("lock files", out.locks, st.root, dry_run)
    _list_manifests(out.manifests_updated, "points whose result file is missing", dry_run)
    if not (out.tmp or out.locks or out.manifests_updated):
        click.echo(f"{store}: nothing to clean")
