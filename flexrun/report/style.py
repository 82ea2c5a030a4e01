"""Page layout, footers, labels and the line drawing every figure builder shares.

Conventions of all figures:

- one page per figure, A4 landscape, panels lettered (a), (b), ... as in the paper;
- every axis label carries its unit in brackets;
- one run: colours distinguish the signals of a panel, each panel has its own legend;
- several runs: colours distinguish the runs (one figure legend under the title, shared by
  all panels), line styles distinguish the signals of a panel (a panel legend of styles);
- a footer with run id, config hash and flexrun version on every page.

Matplotlib is imported lazily, and figures are plain :class:`matplotlib.figure.Figure`
objects (no pyplot state), so building a report works with any backend.
"""

from __future__ import annotations

import textwrap
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from flexrun.report.runs import Run
from flexrun.version import __version__

__all__ = ["PAGE_SIZE", "Signal", "ReportFigure", "new_figure", "draw_signals", "finish",
           "axis_label", "page_title", "footer_text", "STYLES", "LETTERS", "run_colour"]

#: Page size [in] (A4 landscape).
PAGE_SIZE = (11.69, 8.27)
#: Line styles of the signals in a panel when colours mark runs.
STYLES = ("-", "--", "-.", ":", (0, (8, 2, 1, 2, 1, 2)), (0, (1, 4)))
LETTERS = "abcdefghijklmnopqrstuvwxyz"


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
        The runs drawn on it (named in the footer).
    kind : str
        ``"response"``, ``"control"``, ``"energy"`` or ``"sweep"``.
    """

    name: str
    figure: object
    runs: list[Run]
    kind: str


def run_colour(i: int) -> str:
    return f"C{i % 10}"


def page_title(subject: str, runs: Sequence[Run], what: str = "") -> str:
    """``"Responses of Model IV bang-bang: link 1"``, naming the runs when they share a label."""
    from flexrun.report.runs import common_label

    common = common_label(runs)
    head = f"{subject} of {common}" if common else subject
    return f"{head}: {what}" if what else head


def axis_label(quantity: str, unit: str) -> str:
    """``"tip deflection [m]"``; a dimensionless quantity gets ``[-]``."""
    return f"{quantity} [{unit or '-'}]"


def new_figure(title: str, nrows: int, ncols: int, runs: Sequence[Run],
               subtitle: str | None = None, legend: tuple[list, list[str]] | None = None):
    """A page with an ``nrows`` x ``ncols`` grid of panels.

    Parameters
    ----------
    legend : (handles, labels), optional
        The figure legend; default, with several runs, the run of each colour. A legend of
        up to five short entries sits under the title, a longer one in a column on the
        right.

    Returns
    -------
    fig : Figure
    axes : list of Axes
        Row by row.
    """
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    if legend is None and len(runs) > 1:
        legend = ([Line2D([], [], color=run_colour(i), lw=1.5) for i in range(len(runs))],
                  [r.label for r in runs])
    if legend is not None and not legend[1]:
        legend = None
    labels = legend[1] if legend else []
    side = len(labels) > 5 or sum(len(t) + 6 for t in labels) > 150
    fig = Figure(figsize=PAGE_SIZE)
    top = 0.86 if labels and not side else 0.88 if subtitle else 0.9
    right = 0.78 if side else 0.985
    grid = fig.add_gridspec(nrows, ncols, left=0.07, right=right, top=top, bottom=0.11,
                            hspace=0.5, wspace=0.22 if not side else 0.32)
    axes = [fig.add_subplot(grid[i, j]) for i in range(nrows) for j in range(ncols)]
    fig.suptitle(title, fontsize=13, y=0.985)
    if subtitle:
        fig.text(0.5, 0.945, subtitle, ha="center", va="center", fontsize=9, color="0.3")
    if legend and side:
        fig.legend(*legend, loc="center left", bbox_to_anchor=(0.795, 0.5), fontsize=7,
                   frameon=False)
    elif legend:
        fig.legend(*legend, loc="upper center", ncol=len(labels), bbox_to_anchor=(0.5, 0.935),
                   fontsize=8, frameon=False)
    fig.text(0.01, 0.008, footer_text(runs), ha="left", va="bottom", fontsize=6,
             color="0.35", wrap=False)
    return fig, axes


def footer_text(runs: Sequence[Run], width: int = 210) -> str:
    """``flexrun <version> | run <id> config <hash> (written by flexrun <v>)`` wrapped."""
    versions = sorted({r.version for r in runs})
    head = (f"flexrun {__version__} report; results written by flexrun "
            f"{', '.join(versions)}")
    if len(runs) == 1:
        r = runs[0]
        body = f"run id {r.run_id}  config hash {r.config_hash}  ({r.label})"
    else:
        body = "runs (run id / config hash): " + "; ".join(
            f"{r.run_id} / {r.config_hash[:16]}" for r in runs)
    return "\n".join(textwrap.wrap(f"{head} | {body}", width=width))


def draw_signals(ax, runs: Sequence[Run], signals: Sequence[Signal]) -> int:
    """Draw every signal of every run on ``ax``; returns the number of lines drawn.

    One ``plot`` call per (run, signal): whole arrays, no per-point work.
    """
    multi = len(runs) > 1
    drawn = 0
    for i, run in enumerate(runs):
        for j, sig in enumerate(signals):
            y = sig.get(run)
            if y is None:
                continue
            if multi:
                colour, style = run_colour(i), STYLES[j % len(STYLES)]
                label = f"{run.label}: {sig.name}"
            else:
                colour = run_colour(sig.colour if sig.colour is not None else j)
                style, label = sig.style, sig.name
            ax.plot(run.t, y, color=colour, ls=style, lw=1.0, label=label)
            drawn += 1
    return drawn


def finish(ax, letter_index: int, title: str, xlabel: str, ylabel: str,
           runs: Sequence[Run], signals: Sequence[Signal] = ()) -> None:
    """Title ``(a) title``, axis labels, grid, and the panel legend where it is needed.

    A panel legend lists the signals: by colour for one run, by line style (in black) for
    several runs, whose colours the figure legend explains.
    """
    from matplotlib.lines import Line2D

    ax.set_title(f"({LETTERS[letter_index]}) {title}", loc="left", fontsize=10, pad=12)
    ax.set_xlabel(xlabel, fontsize=9)
    ax.set_ylabel(ylabel, fontsize=9)
    ax.tick_params(labelsize=8)
    ax.grid(True, lw=0.3, alpha=0.6)
    present = [s for s in signals if any(s.get(r) is not None for r in runs)]
    if len(present) < 2:
        return
    if len(runs) == 1:
        ax.legend(fontsize=7, loc="upper right")
    else:
        handles = [Line2D([], [], color="k", ls=STYLES[signals.index(s) % len(STYLES)], lw=1)
                   for s in present]
        ax.legend(handles, [s.name for s in present], fontsize=7, loc="upper right")
