"""Page layout, footers, labels, colours and the line drawing every figure builder shares.

Conventions of all figures:

- one page per figure, A4 landscape, panels lettered (a), (b), ... as in the paper;
- every axis label carries its unit in brackets;
- legends never cover data: a panel legend sits to the right of its panel, the figure's
  run legend (or colour bar) in a column reserved on the right of the page;
- how runs are told apart depends on how many there are and how they differ
  (:class:`Overlay`): one run: colours mark the signals of a panel; up to
  :data:`MAX_LINES` runs that differ in one ordered numeric parameter: a sequential colour
  map and a labelled colour bar; up to :data:`MAX_LINES` other runs: distinct colours and
  a legend; more runs: the median and the 5-95 % band of each signal over the runs, with
  the runs of the largest and smallest peak drawn thin and named;
- several runs: line styles distinguish the signals of a panel (a panel legend of styles);
- a footer of fixed size on every page: flexrun version, the sweep, the run count and a
  digest of the run set (one run: its id and config hash); the full id list is on the
  last page (:func:`runs_pages`) and in the PDF metadata.

Matplotlib is imported lazily, and figures are plain :class:`matplotlib.figure.Figure`
objects (no pyplot state), so building a report works with any backend.
"""

from __future__ import annotations

import hashlib
import textwrap
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flexrun.report.runs import Factor, Run, common_label, parameter_unit, varied_factors
from flexrun.results.catalogue import metric_info
from flexrun.util.text import shorten
from flexrun.version import __version__

__all__ = ["PAGE_SIZE", "Signal", "ReportFigure", "Overlay", "overlay_for", "new_figure",
           "draw_signals", "finish", "axis_label", "page_title", "footer_text", "run_digest",
           "runs_pages", "compact_ticks", "STYLES", "LETTERS", "MAX_LINES", "PALETTE",
           "parameter_unit", "shorten", "legend_text", "list_named_runs", "label_metric_panel"]

#: Page size [in] (A4 landscape).
PAGE_SIZE = (11.69, 8.27)
#: Line styles of the signals in a panel when colours mark runs.
STYLES = ("-", "--", "-.", ":", (0, (8, 2, 1, 2, 1, 2)), (0, (1, 4)))
LETTERS = "abcdefghijklmnopqrstuvwxyz"
#: Most runs drawn as individual lines; more are summarised by median and band.
MAX_LINES = 12
#: Twelve distinct colours (tab10 and two more).
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
           "#7f7f7f", "#bcbd22", "#17becf", "#393b79", "#000000")
# Page geometry (figure fractions).
_LEFT, _BOTTOM = 0.08, 0.10
_RIGHT_SINGLE, _RIGHT_MULTI = 0.87, 0.72
_LEGEND_X = 0.835          # the run legend / colour bar column


@dataclass
class Signal:
    """One curve per run in a panel.

    Attributes
    ----------
    name : str
        Legend text (``"link angle θ1"``).
    get : callable
        ``get(run)`` -> ndarray of shape (N,), or None when the run has no such signal.
    colour : int, optional
        Colour index used when the figure shows a single run (default: signal order).
    style : str, optional
        Line style used when the figure shows a single run (default solid).
    """

    name: str
    get: Callable[[Run], np.ndarray | None]
    colour: int | None = None
    style: str = "-"


@dataclass
class ReportFigure:
    """A built page.

    Attributes
    ----------
    name : str
        File-name stem for PNG output (``"response_link1"``).
    figure : matplotlib.figure.Figure
    runs : list of Run
        The runs drawn on it (counted in the footer).
    kind : str
        ``"response"``, ``"control"``, ``"energy"``, ``"snapshots"``, ``"sweep"`` or
        ``"runs"``.
    paper : int
        The number of the paper's figure the page reproduces (0: none); a report puts
        these pages first, in the paper's order.
    """

    name: str
    figure: object
    runs: list[Run]
    kind: str
    paper: int = 0


@dataclass
class Overlay:
    """How the runs of a page are told apart.

    Attributes
    ----------
    mode : {"single", "distinct", "ordered", "band"}
    colours : list
        Colour of each run (``"single"``: unused; ``"band"``: unused).
    factor : Factor, optional
        The ordered parameter of ``"ordered"``.
    norm, cmap :
        Its colour scale.
    """

    mode: str
    colours: list[Any] = field(default_factory=list)
    factor: Factor | None = None
    norm: Any = None
    cmap: Any = None

    @property
    def multi(self) -> bool:
        return self.mode != "single"


def _sequential(values: Sequence[float]):
    from matplotlib import colormaps
    from matplotlib.colors import Normalize

    lo, hi = float(np.nanmin(values)), float(np.nanmax(values))
    if hi == lo:
        hi = lo + 1.0
    cmap = colormaps["viridis"].resampled(256)
    from matplotlib.colors import ListedColormap

    cmap = ListedColormap(cmap(np.linspace(0.0, 0.88, 256)), name="viridis_dark")
    return Normalize(lo, hi), cmap


_FACTORS_CACHE: dict[str, Any] = {}


def overlay_for(runs: Sequence[Run]) -> Overlay:
    """The :class:`Overlay` of ``runs`` (see the module notes)."""
    if len(runs) == 1:
        return Overlay("single")
    if len(runs) > MAX_LINES:
        return Overlay("band")
    key = tuple(id(r) for r in runs)
    if _FACTORS_CACHE.get("key") != key:       # one flattening of the configs per run set
        _FACTORS_CACHE.update(key=key, factors=varied_factors(runs), runs=list(runs))
    factors = _FACTORS_CACHE["factors"]
    if len(factors) == 1 and factors[0].numeric:
        f = factors[0]
        norm, cmap = _sequential(f.values)
        return Overlay("ordered", [cmap(norm(v)) for v in f.values], f, norm, cmap)
    return Overlay("distinct", [PALETTE[i % len(PALETTE)] for i in range(len(runs))])


def page_title(subject: str, runs: Sequence[Run], what: str = "",
               paper: str | None = None) -> str:
    """``"Responses of Model IV bang-bang: link 1 (cf. paper Fig. 6)"``: the subject, the
    model (the runs' shared name, else their preset), what the page shows and the paper's
    figure it reproduces."""
    common = common_label(runs)
    presets = {r.preset for r in runs}
    if not common and len(presets) == 1 and None not in presets:
        common = f"Model {presets.pop()} ({len(runs)} runs)"
    head = f"{subject} of {common}" if common else subject
    head = f"{head}: {what}" if what else head
    return f"{head} (cf. paper Fig. {paper})" if paper else head


def legend_text(label: str, width: int = 30, lines: int = 3) -> str:
    """A legend entry wrapped onto at most ``lines`` lines of ``width`` characters: what
    tells runs apart is at the end of their labels, so labels are wrapped, not cut."""
    parts = textwrap.wrap(label, width, break_on_hyphens=False, break_long_words=False) or [""]
    if len(parts) > lines:
        parts = [*parts[:lines - 1], shorten(" ".join(parts[lines - 1:]), width)]
    return "\n".join(parts)


def axis_label(quantity: str, unit: str) -> str:
    """``"tip deflection [m]"``; a dimensionless quantity gets ``[-]``."""
    return f"{quantity} [{unit or '-'}]"


def new_figure(title: str, nrows: int, ncols: int, runs: Sequence[Run],
               subtitle: str | None = None, legend: tuple[list, list[str]] | None = None,
               overlay: Overlay | None = None, caption: str | None = None,
               colourbar: tuple[Any, Any, str] | None = None, hspace: float = 0.62,
               bottom_extra: float = 0.0):
    """A page with an ``nrows`` x ``ncols`` grid of panels.

    Parameters
    ----------
    legend : (handles, labels), optional
        The figure legend (in the right-hand column); default from ``overlay``: the run of
        each colour, or what the band and the thin lines mean.
    overlay : Overlay, optional
        Default :func:`overlay_for` of ``runs``.
    caption : str, optional
        A note under the panels (wrapped).
    colourbar : (norm, cmap, label), optional
        A colour bar in the right-hand column (default: the overlay's, when ordered).
    hspace, bottom_extra : float
        Space between rows, extra space under the panels (rotated tick labels).

    Returns
    -------
    fig : Figure
    axes : list of Axes
        Row by row.
    """
    from matplotlib.figure import Figure

    overlay = overlay_for(runs) if overlay is None else overlay
    if legend is None:
        legend = _run_legend(runs, overlay)
    if colourbar is None and overlay.mode == "ordered":
        f = overlay.factor
        colourbar = (overlay.norm, overlay.cmap, axis_label(f.key, parameter_unit(f.key)))
    has_column = bool(legend and legend[1]) or colourbar is not None or overlay.multi
    fig = Figure(figsize=PAGE_SIZE)
    top = 0.86 if subtitle else 0.89
    lines = textwrap.wrap(caption, 190)[:3] if caption else []
    bottom = _BOTTOM + 0.028 * len(lines) + bottom_extra
    right = _RIGHT_MULTI if has_column else _RIGHT_SINGLE
    grid = fig.add_gridspec(nrows, ncols, left=_LEFT, right=right, top=top, bottom=bottom,
                            hspace=hspace, wspace=0.55 if ncols > 1 else 0.2)
    axes = [fig.add_subplot(grid[i, j]) for i in range(nrows) for j in range(ncols)]
    fig.suptitle(shorten(title, 120), fontsize=12 if len(title) > 95 else 13, y=0.975)
    if subtitle:
        fig.text(0.5, 0.925, shorten(subtitle, 160), ha="center", va="center", fontsize=9,
                 color="0.3")
    y_top = top
    if colourbar is not None:
        norm, cmap, label = colourbar
        from matplotlib.cm import ScalarMappable

        cax = fig.add_axes([_LEGEND_X + 0.03, top - 0.38, 0.015, 0.36])
        cb = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), cax=cax)
        cb.set_label(shorten(label, 40), fontsize=8)
        cb.ax.tick_params(labelsize=7)
        y_top = top - 0.45
    if legend and legend[1]:
        handles, labels = legend
        fig.legend(handles, [legend_text(t) for t in labels], loc="upper left",
                   bbox_to_anchor=(_LEGEND_X, y_top), fontsize=7, frameon=False,
                   borderaxespad=0.0, handlelength=2.2)
    if lines:
        fig.text(_LEFT, 0.03, "\n".join(lines), ha="left", va="bottom", fontsize=7.5,
                 color="0.2")
    fig.text(0.01, 0.008, footer_text(runs), ha="left", va="bottom", fontsize=6,
             color="0.35")
    return fig, axes


def _run_legend(runs: Sequence[Run], overlay: Overlay):
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    if overlay.mode == "distinct":
        return ([Line2D([], [], color=c, lw=1.5) for c in overlay.colours],
                [r.label for r in runs])
    if overlay.mode == "band":
        return ([Line2D([], [], color="0.2", lw=1.4), Patch(color="0.2", alpha=0.25),
                 Line2D([], [], color="0.2", lw=0.6, ls="--"), Line2D([], [], lw=0)],
                [f"median of {len(runs)} runs", "5–95 % of the runs",
                 "largest/smallest-peak run", "(# = row on the runs page)"])
    return None


def list_named_runs(fig) -> None:
    """The parameters of the runs a band page names by number (``max: run #109``), in the
    right-hand column under the legend, so the page says which runs they are."""
    named = fig.__dict__.get("flexrun_named")
    if not named:
        return
    lines = ["named runs:"]
    for k in sorted(named)[:8]:
        lines += textwrap.wrap(f"#{k}: {named[k]}", 26, subsequent_indent="  ",
                               break_on_hyphens=False)[:3]
    footer = fig.texts[-1] if fig.texts else None
    text = footer.get_text() if footer is not None else None
    if footer is not None:
        footer.remove()            # re-added below: the footer stays the last text
    fig.text(_LEGEND_X, 0.62, "\n".join(lines[:26]), ha="left", va="top", fontsize=6.5,
             color="0.2")
    if text is not None:
        fig.text(0.01, 0.008, text, ha="left", va="bottom", fontsize=6, color="0.35")


def run_digest(runs: Sequence[Run]) -> str:
    """12 hex digits identifying the set of run ids (order-free)."""
    key = tuple(map(id, runs))   # every page's footer asks: a 10,000-run set sorted once
    if _DIGEST.get("key") != key:
        ids = "\n".join(sorted(r.run_id for r in runs))
        _DIGEST.update(key=key, runs=list(runs),
                       digest=hashlib.sha256(ids.encode()).hexdigest()[:12])
    return _DIGEST["digest"]


_DIGEST: dict[str, Any] = {}


def footer_text(runs: Sequence[Run], width: int = 200) -> str:
    """One line: flexrun version, the sweep, run count and digest (or the one run's id)."""
    versions = sorted({r.version for r in runs})
    head = (f"flexrun {__version__} report; results written by flexrun "
            f"{', '.join(versions)}")
    if len(runs) == 1:
        r = runs[0]
        body = f"run id {r.run_id}  config hash {r.config_hash}  ({r.label})"
    else:
        sweeps = sorted({r.sweep_id for r in runs if r.sweep_id})
        body = (f"sweep {', '.join(sweeps)} | " if sweeps else "") + (
            f"{len(runs)} runs, run-set digest {run_digest(runs)} (ids: last page)")
    return shorten(f"{head} | {body}", width)


def _on_grid(runs: Sequence[Run], signal: Signal):
    """The signal of every run on the first run's time grid: (t, Y (k, N), run indices)."""
    t0 = None
    rows, idx = [], []
    for i, run in enumerate(runs):
        y = signal.get(run)
        if y is None:
            continue
        if t0 is None:
            t0 = run.t
        rows.append(y if len(run.t) == len(t0) and np.array_equal(run.t, t0)
                    else np.interp(t0, run.t, y, left=np.nan, right=np.nan))
        idx.append(i)
    if t0 is None:
        return None, None, []
    return t0, np.vstack(rows), idx


def draw_signals(ax, runs: Sequence[Run], signals: Sequence[Signal],
                 overlay: Overlay | None = None, transform=None) -> int:
    """Draw every signal of every run on ``ax``; returns the number of lines drawn.

    One ``plot`` call per (run, signal): whole arrays, no per-point work. In band mode
    one median, one band and two named runs per signal. ``transform(y)`` maps the values
    before drawing (``np.abs`` and a unit change for an error on a log axis).
    """
    overlay = overlay_for(runs) if overlay is None else overlay
    f = (lambda y: y) if transform is None else transform
    if overlay.mode == "band":
        return _draw_band(ax, runs, signals, f)
    drawn = 0
    for i, run in enumerate(runs):
        for j, sig in enumerate(signals):
            y = sig.get(run)
            if y is None:
                continue
            if overlay.multi:
                colour, style = overlay.colours[i], STYLES[j % len(STYLES)]
                label = f"{run.label}: {sig.name}"
            else:
                colour = PALETTE[(sig.colour if sig.colour is not None else j) % 10]
                style, label = sig.style, sig.name
            ax.plot(run.t, f(y), color=colour, ls=style, lw=1.0, label=label)
            drawn += 1
    return drawn


def _draw_band(ax, runs, signals, f) -> int:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    entries = []
    drawn = 0
    for j, sig in enumerate(signals):
        t, Y, idx = _on_grid(runs, sig)
        if t is None:
            continue
        Y = f(Y)
        colour = PALETTE[(sig.colour if sig.colour is not None else j) % 10]
        pct = np.nanpercentile if np.isnan(Y).any() else np.percentile   # nan*: 20x slower
        lo, med, hi = pct(Y, [5, 50, 95], axis=0)
        ax.fill_between(t, lo, hi, color=colour, alpha=0.25, lw=0)
        ax.plot(t, med, color=colour, lw=1.3, ls=sig.style)
        entries.append((Line2D([], [], color=colour, lw=1.3, ls=sig.style), sig.name))
        drawn += 1
        if j == 0 or len(signals) <= 2:
            peak = np.nanmax(np.abs(Y), axis=1)
            for which, k in (("max", int(np.nanargmax(peak))), ("min", int(np.nanargmin(peak)))):
                ax.plot(t, Y[k], color=colour, lw=0.6, ls="--")
                entries.append((Line2D([], [], color=colour, lw=0.6, ls="--"),
                                f"{which}: run #{idx[k] + 1}"))
                named = ax.figure.__dict__.setdefault("flexrun_named", {})
                named[idx[k] + 1] = runs[idx[k]].label
                drawn += 1
    entries.append((Patch(color="0.3", alpha=0.25), "5–95 %"))
    ax.flexrun_legend = entries
    return drawn


def finish(ax, letter_index: int, title: str, xlabel: str, ylabel: str,
           runs: Sequence[Run], signals: Sequence[Signal] = (),
           overlay: Overlay | None = None) -> None:
    """Title ``(a) title``, axis labels, grid, and the panel legend where it is needed.

    The panel legend sits right of the panel (never on the data). It lists the signals:
    by colour for one run, by line style (in black) for several runs, whose colours the
    figure legend or colour bar explains; in band mode the medians and the named runs.
    """
    from matplotlib.lines import Line2D

    overlay = overlay_for(runs) if overlay is None else overlay
    ax.set_title(shorten(f"({LETTERS[letter_index]}) {title}", 52), loc="left", fontsize=10,
                 pad=8)
    ax.set_xlabel(xlabel, fontsize=9)
    ax.set_ylabel(shorten(ylabel, 34), fontsize=9)
    compact_ticks(ax)
    ax.grid(True, lw=0.3, alpha=0.6)
    place = dict(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0,
                 fontsize=7, frameon=False, handlelength=2.0)
    entries = getattr(ax, "flexrun_legend", None)
    if entries:
        ax.legend([h for h, _ in entries], [legend_text(t, 17) for _, t in entries], **place)
        return
    present = [s for s in signals if any(s.get(r) is not None for r in runs)]
    if len(present) < 2:
        return
    if not overlay.multi:
        ax.legend(**place)
    else:
        handles = [Line2D([], [], color="k", ls=STYLES[signals.index(s) % len(STYLES)], lw=1)
                   for s in present]
        ax.legend(handles, [shorten(s.name, 16) for s in present], **place)


def metric_display(name: str, y: np.ndarray) -> tuple[np.ndarray, str]:
    """Values of metric ``name`` and their unit as drawn: small angles in mrad.

    Parameters
    ----------
    name : str
        Metric name (its unit from the metric catalogue).
    y : ndarray
        Values in the metric's unit.

    Returns
    -------
    (ndarray, str)
        The values as drawn and their unit.
    """
    unit = metric_info(name).unit
    finite = y[np.isfinite(y)]
    if unit == "rad" and finite.size and np.max(np.abs(finite)) < 0.1:
        return y * 1e3, "mrad"
    return y, unit


def label_metric_panel(ax, letter: str, title: str, key: str, unit: str) -> None:
    """Title, axis labels, ticks and grid of a panel of one metric against parameter
    ``key`` (the sweep and robustness pages).

    Parameters
    ----------
    ax : matplotlib Axes
    letter : str
        The panel's letter, ``"a"``.
    title : str
        The metric's title.
    key : str
        The dotted parameter on the x axis (its unit from :func:`parameter_unit`).
    unit : str
        The metric's unit.
    """
    ax.set_title(shorten(f"({letter}) {title}", 40), loc="left", fontsize=9, pad=6)
    ax.set_xlabel(shorten(axis_label(key, parameter_unit(key)), 40), fontsize=8)
    ax.set_ylabel(axis_label("", unit).strip(), fontsize=8)
    compact_ticks(ax, 7)
    ax.grid(True, lw=0.3, alpha=0.6)


def compact_ticks(ax, size: float = 8) -> None:
    """Tick labels of at most about five characters: a power-of-ten offset above the axis
    for values below 1e-3 or above 1e4; a log axis is labelled 0.01, 0.1, 1, 10, 100, ...

    Plain text only: a report draws with ``text.parse_math`` off (its labels come from
    result files), so matplotlib's mathtext tick labels (``$\\mathdefault{10^{3}}$``)
    would be drawn as written.
    """
    from matplotlib.ticker import FuncFormatter, LogFormatter

    ax.tick_params(labelsize=size)
    for axis, scale in ((ax.xaxis, ax.get_xscale()), (ax.yaxis, ax.get_yscale())):
        if scale == "log":
            axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            axis.set_minor_formatter(LogFormatter(labelOnlyBase=False,
                                                  minor_thresholds=(1, 0.4)))
    if ax.get_yscale() == "linear":
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4), useMathText=False)
    ax.yaxis.get_offset_text().set_fontsize(size - 1)


def runs_pages(runs: Sequence[Run], per_column: int = 48,
               listed: Sequence[int] | None = None) -> list[ReportFigure]:
    """The last page(s): every run of the report. Up to 96 runs: number, run id, config
    hash and label in two columns; more: the run ids alone in six columns of 60 (labels and
    hashes are one ``flexrun runs show`` away), so that 1000 runs take three pages.
    ``listed`` (0-based rows): only those runs, by their numbers, with a line saying that
    every id is in the PDF's keywords (a report of thousands of runs lists the runs its
    pages of time series draw: 17 pages of ids cost 40 s to write)."""
    from matplotlib.figure import Figure

    if listed is not None:
        columns, per_column, head = 3, 60, "     #  run id            parameters"
        rows = [f"{i + 1:>6}  {runs[i].run_id}  {shorten(runs[i].label, 32)}"
                for i in listed]
    elif len(runs) <= 2 * per_column:
        columns, head = 2, "   #  run id            config hash   label"
        rows = []
        for i, r in enumerate(runs):
            text = r.base_label if r.label in r.base_label else f"{r.base_label}: {r.label}"
            parts = textwrap.wrap(text, 52, break_on_hyphens=False) or [""]
            rows.append(f"{i + 1:>4}  {r.run_id}  {r.config_hash[:12]}  {parts[0]}")
            rows += [f"{'':>4}  {'':16}  {'':12}  {more}" for more in parts[1:3]]
    else:
        columns, per_column, head = 3, 60, "   #  run id            parameters"
        rows = [f"{i + 1:>4}  {r.run_id}  {shorten(r.label, 34)}" for i, r in enumerate(runs)]
    per_page = per_column * columns
    chunks = [rows[i:i + per_page] for i in range(0, len(rows), per_page)]
    out = []
    for p, chunk in enumerate(chunks):
        fig = Figure(figsize=PAGE_SIZE)
        suffix = f" ({p + 1}/{len(chunks)})" if len(chunks) > 1 else ""
        fig.suptitle(f"Runs of this report: {len(runs)}, run-set digest "
                     f"{run_digest(runs)}{suffix}", fontsize=13, y=0.975)
        if listed is not None:
            fig.text(0.5, 0.945, f"{len(rows)} of them listed, by number: the runs the "
                     "pages of time series draw; every run id is in this PDF's keywords "
                     "(pdfinfo -meta) and in `flexrun runs ls`", ha="center", fontsize=8,
                     color="0.3")
        for c in range(columns):
            part = chunk[c * per_column:(c + 1) * per_column]
            if not part:
                break
            fig.text(0.03 + c * 0.96 / columns, 0.92, "\n".join([head, *part]), ha="left",
                     va="top", fontsize=7 if columns == 2 else 6.5, family="monospace")
        fig.text(0.01, 0.008, footer_text(runs), ha="left", va="bottom", fontsize=6,
                 color="0.35")
        out.append(ReportFigure("runs" + (f"_{p + 1}" if suffix else ""), fig, list(runs),
                                "runs"))
    return out
