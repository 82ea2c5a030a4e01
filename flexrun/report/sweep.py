"""Sweeps: every metric against every varied parameter, drawn as the sampling calls for.

For a set of runs whose configs differ (a sweep, a directory, or files given together)
the varied parameters are found from the configs stored in the results (co-varying ones
merged into one factor, see :func:`~flexrun.report.runs.varied_factors`). Each factor gets
a page (or several, 9 metrics a page) with one panel per metric against the factor:

- a grid (every combination of the levels): one line per value of the other factors,
  coloured by a sequential map with a colour bar when the other factor is one ordered
  number, by distinct colours with a legend otherwise;
- random or Latin-hypercube samples: a scatter plot of the metric against the factor,
  coloured by the other factor (no lines: neighbouring points differ in every parameter);
- a categorical factor (preset, controller, joint type): points at equally spaced
  positions labelled with its values, no lines.

- a grid over two numeric factors also gets heat maps: one filled contour per metric (and
  link) over the two parameters, the sampled points marked;
- a categorical factor with at most :data:`TABLE_LEVELS` values (controllers, presets):
  a table of numbers, one column per value, instead of panels of a few points.

Per-link and per-joint metrics draw one line style (grid) or marker (scatter) per link or
joint; names, units and titles come from :mod:`flexrun.results.catalogue`. A NaN value (a settling
time never reached) is drawn as a red cross on the bottom edge of its panel, with a note;
a metric whose positive values span more than two decades is drawn on a log axis.
Diagnostics of the run rather than its outcome (:data:`DIAGNOSTICS`: energy residual,
final energy, final angles, loop eigenvalues, the composite controller's scales) leave
the panels for a table page (minimum, median, maximum and the run of the maximum). Metrics
that are constant over the runs, or present in fewer than half of them, are listed in a
note under the panels instead of getting a panel. Angles below 0.1 rad are shown in mrad.
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence

import numpy as np

from flexrun.report.runs import Factor, Run, sweep_method, varied_factors
from flexrun.report.style import (
    LETTERS,
    PALETTE,
    STYLES,
    Overlay,
    ReportFigure,
    _sequential,
    axis_label,
    compact_ticks,
    label_metric_panel,
    metric_display,
    new_figure,
    parameter_unit,
)
from flexrun.results.catalogue import BOOKKEEPING, metric_info
from flexrun.util.text import shorten

__all__ = ["sweep_figures", "metric_table", "parameter_unit", "split_metrics", "DIAGNOSTICS",
           "TABLE_LEVELS", "table_figure"]

_PER_PAGE = 9
#: Metrics that describe how the run was computed or where it ended, not how well it did:
#: listed in a table page, not drawn.
DIAGNOSTICS = frozenset({
    "energy_residual", "energy_warning", "final_energy", "final_theta",
    "closed_loop_max_real_eig", "fast_loop_max_real_eig", "final_loop_max_real", "k_c", "mu",
    "path_iterations", "path_residual_energy", "path_end_time"})
#: A categorical factor with at most this many values is a table, not panels.
TABLE_LEVELS = 12
#: Ratio of the largest to the smallest positive value above which a metric is drawn on a
#: log axis (two decades).
_LOG_SPAN = 100.0
_MARKERS = ("o", "s", "^", "D", "v", "P")


def metric_table(runs: Sequence[Run]) -> dict[str, np.ndarray]:
    """Every numeric metric of the runs: name -> array (n_runs, k), NaN where missing."""
    names = list(dict.fromkeys(k for r in runs for k, v in r.result.metrics.items()
                               if not isinstance(v, str) and k not in BOOKKEEPING))
    out = {}
    for name in names:
        vals = []
        for r in runs:
            try:
                vals.append(np.atleast_1d(np.asarray(r.result.metrics.get(name, np.nan),
                                                     float)).ravel())
            except (TypeError, ValueError):
                vals.append(np.array([np.nan]))
        k = max(v.size for v in vals)
        table = np.full((len(runs), k), np.nan)
        for i, v in enumerate(vals):
            table[i, :v.size] = v
        if np.any(np.isfinite(table)):
            out[name] = table
    return out


def split_metrics(table: dict[str, np.ndarray]) -> tuple[list[str], list[str], list[str]]:
    """``(drawn, constant, minority)``: the metrics that get a panel, those constant over
    the runs, those present (finite) in fewer than half of the runs; the
    :data:`DIAGNOSTICS` are in none of them (they go to the table page)."""
    drawn, constant, minority = [], [], []
    for name, y in table.items():
        if name in DIAGNOSTICS:
            continue
        present = np.any(np.isfinite(y), axis=1)
        if present.sum() * 2 < len(y):
            minority.append(name)
            continue
        v = y[present]
        finite = v[np.isfinite(v)]
        scale = max(float(np.max(np.abs(finite))), 1e-300)
        if float(np.ptp(finite)) <= 1e-9 * scale:
            constant.append(name)
        else:
            drawn.append(name)
    return drawn, constant, minority


def _positions(factor: Factor) -> tuple[np.ndarray, list | None]:
    """x of each run and the tick labels for a categorical factor (None if numeric)."""
    if factor.numeric:
        return np.asarray(factor.values, float), None
    levels = factor.levels()
    index = {repr(v): i for i, v in enumerate(levels)}
    x = np.array([index[repr("none" if v is None else v)] for v in factor.values], float)
    return x, [shorten(str(v), 16) for v in levels]


def sweep_figures(runs: Sequence[Run], factors: Sequence[Factor] | None = None,
                  ) -> list[ReportFigure]:
    """Metric-against-parameter pages (tables for categorical factors, heat maps for a
    2-D grid, a diagnostics table); none when the runs do not differ in any parameter."""
    factors = list(varied_factors(runs) if factors is None else factors)
    if not factors:
        return []
    table = metric_table(runs)
    names, constant, minority = split_metrics(table)
    diagnostics = [n for n in table if n in DIAGNOSTICS]
    if not names and not diagnostics:
        return []
    method = sweep_method(runs, factors)
    note = _note(runs, table, constant, minority, method, factors)
    out = []
    for f in factors:
        if not f.numeric and len(f.levels()) <= TABLE_LEVELS:
            out.append(_level_table(runs, f, names + diagnostics, table, note))
            continue
        others = [g for g in factors if g is not f]
        pages = [names[i:i + _PER_PAGE] for i in range(0, len(names), _PER_PAGE)]
        for p, page in enumerate(pages):
            suffix = f" ({p + 1}/{len(pages)})" if len(pages) > 1 else ""
            out.append(_factor_page(runs, f, others, page, table, suffix, p, method, note))
    numeric = [f for f in factors if f.numeric]
    if method == "grid" and len(numeric) == 2 and len(factors) == 2 and names:
        out += _heat_maps(runs, numeric[0], numeric[1], names, table)
    if diagnostics and any(f.numeric or len(f.levels()) > TABLE_LEVELS for f in factors):
        out.append(_diagnostics_table(runs, diagnostics, table))
    return out


def _rows_of(names: Sequence[str], table: dict[str, np.ndarray]) -> list[tuple[str, str,
                                                                                  np.ndarray]]:
    """``(metric name with element, unit, values per run)`` for each element of each
    metric (``settling time, link 1``); small angles in mrad."""
    rows = []
    for name in names:
        y, unit = metric_display(name, table[name])
        info = metric_info(name)
        for c in range(y.shape[1]):
            what = info.title + (f", {info.element(c)}" if y.shape[1] > 1 and info.per !=
                                 "scalar" else f" [{c + 1}]" if y.shape[1] > 1 else "")
            rows.append((what, unit, y[:, c]))
    return rows


def _num(v: float) -> str:
    if np.isnan(v):
        return "NaN"
    if np.isinf(v):
        return "inf" if v > 0 else "−inf"
    return f"{v:.4g}"


def table_figure(title: str, runs: Sequence[Run], header: Sequence[str],
                 rows: Sequence[Sequence[str]], name: str, kind: str = "table",
                 note: str | None = None, subtitle: str | None = None) -> ReportFigure:
    """A page holding a table of text (first column left-aligned, the rest right-aligned),
    the page's footer and an optional note under it."""
    from matplotlib.figure import Figure

    from flexrun.report.style import PAGE_SIZE, footer_text

    fig = Figure(figsize=PAGE_SIZE)
    fig.suptitle(shorten(title, 120), fontsize=12, y=0.975)
    if subtitle:
        fig.text(0.5, 0.925, shorten(subtitle, 160), ha="center", va="center", fontsize=9,
                 color="0.3")
    lines = textwrap.wrap(note, 190)[:4] if note else []
    bottom = 0.06 + 0.025 * len(lines)
    ax = fig.add_axes([0.03, bottom, 0.94, 0.88 - bottom])
    ax.axis("off")
    n_cols = len(header)
    first = min(0.42, max(0.22, 0.012 * max(len(r[0]) for r in rows)))
    widths = [first] + [(1.0 - first) / max(n_cols - 1, 1)] * (n_cols - 1)
    tab = ax.table(cellText=[list(r) for r in rows], colLabels=list(header),
                   colWidths=widths, loc="upper center", cellLoc="right", colLoc="center")
    tab.auto_set_font_size(False)
    size = 8 if len(rows) <= 30 else 6.5
    tab.set_fontsize(size)
    tab.scale(1.0, min(1.25, 30 / max(len(rows), 1) * 1.1) if len(rows) > 30 else 1.25)
    for (r, c), cell in tab.get_celld().items():
        cell.set_linewidth(0.3)
        if c == 0:
            cell.set_text_props(ha="left")
        if r == 0:
            cell.set_text_props(weight="bold")
            cell.set_facecolor("0.92")
    if lines:
        fig.text(0.03, 0.03, "\n".join(lines), ha="left", va="bottom", fontsize=7.5,
                 color="0.2")
    fig.text(0.01, 0.008, footer_text(runs), ha="left", va="bottom", fontsize=6,
             color="0.35")
    return ReportFigure(name, fig, list(runs), kind)


#: Most rows a table page holds.
_MAX_ROWS = 60


def _level_table(runs, factor: Factor, names: Sequence[str], table, note: str,
                 ) -> ReportFigure:
    """One column per value of a categorical factor: the metric of its run, or the median
    and range over its runs when several share the value."""
    levels = factor.levels()
    members = [[i for i, v in enumerate(factor.values) if repr(_key(v)) == repr(lv)]
               for lv in levels]
    header = ["metric [unit]", *[shorten(str(lv), 26) for lv in levels]]
    body = []
    for what, unit, y in _rows_of(names, table):
        cells = []
        for idx in members:
            v = y[idx]
            if len(v) == 1:
                cells.append(_num(float(v[0])))
            else:
                finite = v[np.isfinite(v)]
                cells.append("NaN" if not finite.size else
                             f"{_num(float(np.median(finite)))} "
                             f"({_num(float(finite.min()))}–{_num(float(finite.max()))})")
        body.append([f"{what} [{unit or '-'}]", *cells])
    many = any(len(m) > 1 for m in members)
    sweeps = sorted({r.sweep_id for r in runs if r.sweep_id})
    head = f"Sweep {', '.join(sweeps)}" if sweeps else "Runs"
    extra = ("Several runs per value: median (min–max) over them. " if many else "") + \
        "NaN: not reached or not defined (a settling time never reached)."
    covary = [k for k in factor.keys if k != factor.key]
    subtitle = (f"{factor.key} varies together with " + ", ".join(covary[:4])
                + (" …" if len(covary) > 4 else "")) if covary else None
    if len(body) > _MAX_ROWS:
        extra += (f" First {_MAX_ROWS} of {len(body)} rows: `flexrun runs ls --format csv` "
                  "lists every metric.")
    return table_figure(f"{head}: metrics by {factor.key}", runs, header, body[:_MAX_ROWS],
                        f"table_{_slug(factor.key)}", note=(extra + " " + note).strip(),
                        subtitle=subtitle)


def _key(v):
    return "none" if v is None else v


def _diagnostics_table(runs, names: Sequence[str], table) -> ReportFigure:
    """Minimum, median and maximum over the runs of each diagnostic, and the run of the
    maximum (its number on the runs page and its parameters)."""
    body = []
    for what, unit, y in _rows_of(names, table):
        finite = np.isfinite(y)
        if not finite.any():
            body.append([f"{what} [{unit or '-'}]", "NaN", "NaN", "NaN", ""])
            continue
        k = int(np.nanargmax(np.where(finite, y, -np.inf)))
        body.append([f"{what} [{unit or '-'}]", _num(float(np.min(y[finite]))),
                     _num(float(np.median(y[finite]))), _num(float(y[k])),
                     shorten(f"#{k + 1} {runs[k].label}", 40)])
    return table_figure(f"Diagnostics of the {len(runs)} runs", runs,
                        ["diagnostic [unit]", "min", "median", "max", "run of the max"],
                        body[:_MAX_ROWS], "table_diagnostics",
                        note="How the runs were computed or where they ended, not how well "
                             "they did: energy balance residual, final energy and angles, "
                             "closed-loop eigenvalues, controller scales. "
                             "# = row on the runs page."
                             + (f" First {_MAX_ROWS} of {len(body)} rows." if len(body) >
                                _MAX_ROWS else ""))


def _heat_maps(runs, fx: Factor, fy: Factor, names: Sequence[str], table,
               ) -> list[ReportFigure]:
    """Filled contours of each metric (and link) over a two-parameter grid."""
    x = np.asarray(fx.values, float)
    yv = np.asarray(fy.values, float)
    xs, ys = np.unique(x), np.unique(yv)
    rows = _rows_of(names, table)
    out = []
    for p in range(0, len(rows), _PER_PAGE):
        chunk = rows[p:p + _PER_PAGE]
        ncols = 3 if len(chunk) > 4 else 2
        nrows = int(np.ceil(len(chunk) / ncols))
        suffix = (f" ({p // _PER_PAGE + 1}/{int(np.ceil(len(rows) / _PER_PAGE))})"
                  if len(rows) > _PER_PAGE else "")
        fig, axes = new_figure(f"Sweep: metrics over {fx.key} and {fy.key}{suffix}", nrows,
                               ncols, runs, legend=([], []), overlay=Overlay("single"),
                               caption="Filled contours over the grid; dots: the runs, "
                                       "crosses: NaN.", hspace=0.8)
        for n_ax, (ax, (what, unit, v)) in enumerate(zip(axes, chunk, strict=False)):
            Z = np.full((len(ys), len(xs)), np.nan)
            Z[np.searchsorted(ys, yv), np.searchsorted(xs, x)] = v
            finite = Z[np.isfinite(Z)]
            if finite.size and np.ptp(finite) > 0 and min(Z.shape) >= 2:
                cs = ax.contourf(xs, ys, np.ma.masked_invalid(Z), levels=12, cmap="viridis")
                cb = fig.colorbar(cs, ax=ax, pad=0.02)
                cb.set_label(f"[{unit or '-'}]", fontsize=7)
                cb.ax.tick_params(labelsize=6)
            bad = ~np.isfinite(v)
            ax.plot(x[~bad], yv[~bad], ".", color="k", ms=2)
            if bad.any():
                ax.plot(x[bad], yv[bad], "x", color="red", ms=5)
            ax.set_title(shorten(f"({LETTERS[n_ax]}) {what}", 44), loc="left", fontsize=9,
                         pad=6)
            ax.set_xlabel(shorten(axis_label(fx.key, parameter_unit(fx.key)), 40), fontsize=8)
            ax.set_ylabel(shorten(axis_label(fy.key, parameter_unit(fy.key)), 34), fontsize=8)
            compact_ticks(ax, 7)
        for ax in axes[len(chunk):]:
            ax.remove()
        out.append(ReportFigure(f"heatmap_{_slug(fx.key)}_{_slug(fy.key)}"
                                + (f"_{p // _PER_PAGE + 1}" if suffix else ""), fig,
                                list(runs), "sweep"))
    return out


def _note(runs, table, constant, minority, method, factors) -> str:
    parts = []
    if method == "samples" and len(factors) > 1:
        parts.append("Sampled points (random or Latin hypercube): each metric against each "
                     "parameter, coloured by another; no lines.")
    if constant:
        parts.append("Constant over the runs (no panel): " + ", ".join(
            f"{n} = {_fmt(table[n])}" for n in constant[:8]) + (" …" if len(constant) > 8
                                                                 else "") + ".")
    if minority:
        parts.append("In fewer than half of the runs (no panel): " + ", ".join(
            f"{n} ({int(np.any(np.isfinite(table[n]), axis=1).sum())} of {len(runs)})"
            for n in minority[:8]) + (" …" if len(minority) > 8 else "") + ".")
    return " ".join(parts)


def _fmt(y: np.ndarray) -> str:
    v = y[np.isfinite(y[:, 0])][0] if np.any(np.isfinite(y[:, 0])) else y[0]
    return ", ".join(f"{x:.3g}" for x in v[np.isfinite(v)][:3])


def _colouring(others: Sequence[Factor], n: int):
    """Colour of each run from the first other factor, and its legend or colour bar."""
    from matplotlib.lines import Line2D

    if not others:
        return [PALETTE[0]] * n, None, None
    g = others[0]
    if g.numeric:
        norm, cmap = _sequential(g.values)
        return ([cmap(norm(v)) for v in g.values], None,
                (norm, cmap, axis_label(g.key, parameter_unit(g.key))))
    levels = [repr(v) for v in g.levels()]
    colours = [PALETTE[levels.index(repr("none" if v is None else v)) % len(PALETTE)]
               for v in g.values]
    handles = [Line2D([], [], color=PALETTE[i % len(PALETTE)], marker="o", ms=4, lw=0)
               for i in range(len(levels))]
    labels = [f"{g.key} = {v}" for v in g.levels()]
    return colours, (handles, labels), None


def _factor_page(runs, factor: Factor, others: Sequence[Factor], names: Sequence[str],
                 table: dict[str, np.ndarray], suffix: str, page: int, method: str,
                 note: str) -> ReportFigure:
    from matplotlib.lines import Line2D

    x, ticks = _positions(factor)
    rotate = ticks is not None and sum(len(t) for t in ticks) > 24
    lines = method == "grid" and ticks is None
    colours, legend, colourbar = _colouring(others, len(runs))
    keys = [tuple(repr(g.values[i]) for g in others) for i in range(len(runs))]
    groups = list(dict.fromkeys(keys))
    members = {g: np.array([i for i, k in enumerate(keys) if k == g]) for g in groups}
    ncols = 3 if len(names) > 4 else 2
    nrows = int(np.ceil(len(names) / ncols))
    covary = [k for k in factor.keys if k != factor.key]
    subtitle = (f"{factor.key} varies together with " + ", ".join(covary[:4])
                + (" …" if len(covary) > 4 else "")) if covary else None
    handles, labels = (list(legend[0]), list(legend[1])) if legend else ([], [])
    pers = {metric_info(n).per for n in names if table[n].shape[1] > 1}
    max_k = max(table[name].shape[1] for name in names)
    if max_k > 1:
        what = pers.pop() if len(pers) == 1 else "link/joint"
        for c in range(max_k):
            handles.append(Line2D([], [], color="k", ls=STYLES[c % len(STYLES)] if lines
                                  else "none", marker=_MARKERS[c % len(_MARKERS)], ms=4))
            labels.append(f"{what} {c + 1}")
    sweeps = sorted({r.sweep_id for r in runs if r.sweep_id})
    head = f"Sweep {', '.join(sweeps)}" if sweeps else "Sweep"
    with_nan = [metric_info(n).title for n in names if not np.all(np.isfinite(table[n]))]
    if with_nan:
        note = ("Red × on a panel's bottom edge: NaN, the metric was not reached or not "
                "computed in that run (" + ", ".join(with_nan[:4])
                + (" …" if len(with_nan) > 4 else "") + "). " + note).strip()
    fig, axes = new_figure(f"{head}: metrics against {factor.key}{suffix}", nrows, ncols,
                           runs, subtitle=subtitle, legend=(handles, labels),
                           overlay=Overlay("single"), caption=note or None,
                           colourbar=colourbar, hspace=0.9 if rotate else 0.75,
                           bottom_extra=0.05 if rotate else 0.0)
    for n_ax, (ax, name) in enumerate(zip(axes, names, strict=False)):
        y, unit = metric_display(name, table[name])
        info = metric_info(name)
        for c in range(y.shape[1]):
            if lines:
                for g in groups:
                    idx = members[g][np.argsort(x[members[g]], kind="stable")]
                    ax.plot(x[idx], y[idx, c], color=colours[idx[0]],
                            ls=STYLES[c % len(STYLES)], marker=_MARKERS[c % len(_MARKERS)],
                            ms=3, lw=1.0)
            else:
                dx = 0.0 if ticks is None else (c - (y.shape[1] - 1) / 2) * 0.12
                ax.scatter(x + dx, y[:, c], c=colours, marker=_MARKERS[c % len(_MARKERS)],
                           s=14, lw=0.3, edgecolors="k")
        bad = ~np.isfinite(y)
        if bad.any():          # NaN (never reached): a red cross on the bottom edge
            for c in range(y.shape[1]):
                sel = bad[:, c]
                ax.plot(x[sel], np.full(sel.sum(), 0.03), "x", color="red", ms=6, mew=1.2,
                        transform=ax.get_xaxis_transform(), clip_on=False)
        finite = y[np.isfinite(y)]
        if (finite.size and np.all(finite > 0)
                and float(finite.max()) > _LOG_SPAN * float(finite.min())):
            ax.set_yscale("log")
        if ticks is not None:
            ax.set_xticks(range(len(ticks)), ticks)
            ax.set_xlim(-0.5, len(ticks) - 0.5)
            if rotate:
                for lab in ax.get_xticklabels():
                    lab.set_rotation(20)
                    lab.set_ha("right")
        label_metric_panel(ax, LETTERS[n_ax], info.title, factor.key, unit)
    for ax in axes[len(names):]:
        ax.remove()
    return ReportFigure(f"sweep_{_slug(factor.key)}" + (f"_{page + 1}" if suffix else ""),
                        fig, list(runs), "sweep")


def _slug(key: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in key).strip("_")
