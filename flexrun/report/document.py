"""Assemble the pages of a report and write them as one PDF or as PNG files.

Runs are drawn together (overlaid) only when they are runs of the same model, structure and
excitation (:func:`flexrun.report.runs.group_key`: preset, links, joint types, modes, input
type, reference), or each on its own pages with ``separate=True``. For each group: the
response pages (one per link), the three control pages (runs with a reference), the energy
page, the arm snapshots, then the group's sweep pages (one per varied parameter) and
analysis pages (runs with ``/analysis``, :mod:`flexrun.report.analysis`).

Pages that reproduce a figure of the paper (Figs 4-11) come first, in the paper's order;
then every other page in the order above; with several runs the list of runs last (the
footer names only their count and digest; the PDF metadata hold the ids too).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from pathlib import Path

from flexrun.errors import StoreError
from flexrun.io.atomic import atomic_path
from flexrun.report.analysis import analysis_figures
from flexrun.report.control import control_figures
from flexrun.report.energy import energy_figures
from flexrun.report.kinematics import kinematics_figures
from flexrun.report.response import response_figures
from flexrun.report.robustness import robustness_figures
from flexrun.report.runs import Run, assign_labels, group_runs, read_runs, sample_runs
from flexrun.report.snapshots import snapshot_figures
from flexrun.report.style import (
    ReportFigure,
    footer_text,
    list_named_runs,
    run_digest,
    runs_pages,
)
from flexrun.report.sweep import sweep_figures
from flexrun.version import __version__

__all__ = ["build_figures", "write_pdf", "write_pngs", "write_report", "DEFAULT_DPI"]

#: Resolution of PNG output [dots per inch].
DEFAULT_DPI = 150
#: A report of more runs than this lists on its runs pages only the runs its pages of time
#: series draw (by their numbers); every run id is in the PDF's keywords.
LIST_RUNS = 1000
#: The kinds of page that draw time series (of a sample of the runs, in a large report).
SERIES_KINDS = ("response", "control", "energy", "snapshots", "kinematics", "analysis")


def build_figures(inputs: Iterable, separate: bool = False, sweep: bool | None = None,
                  store: str | Path = "results", notes: list[str] | None = None,
                  ) -> list[ReportFigure]:
    """Build every page of a report.

    Parameters
    ----------
    inputs : iterable of path, ResultFile or Run
        Result files, directories of results, sweep manifests, sweep ids of ``store``.
    separate : bool
        Draw each run on its own pages instead of overlaying the runs of one model,
        structure and excitation.
    sweep : bool, optional
        Draw the metric-against-parameter pages; default: when the runs differ in some
        parameter.
    store : path
        Result store in which sweep ids are looked up.
    notes : list, optional
        Receives a line for every input left out or incomplete.

    Returns
    -------
    list of ReportFigure
        In page order; each ``.figure`` is a matplotlib Figure.
    """
    runs = read_runs(inputs, store=store, notes=notes)
    position_of = {id(r): i for i, r in enumerate(runs)}
    pages: list[ReportFigure] = []
    groups = group_runs(runs)
    for group in groups:
        if len(groups) > 1:             # labels tell apart the runs drawn together
            if len(group) > 1:
                assign_labels(group)
            else:
                group[0].label = group[0].base_label
        # the time series of at most SAMPLE_RUNS runs of the group, said on each page;
        # the metric pages use every run
        sample = sample_runs(group)
        series: list[ReportFigure] = []
        for drawn in group_runs(sample, separate):
            series += response_figures(drawn)
            series += control_figures(drawn)
            series += energy_figures(drawn)
            series += snapshot_figures(drawn)
        series += kinematics_figures(sample)     # runs that differ only in kinematics
        metric: list[ReportFigure] = []
        analysis: list[ReportFigure] = []
        if sweep is None or sweep:
            metric = sweep_figures(group) + robustness_figures(group)
            analysis = analysis_figures(sample)
        if len(sample) < len(group):
            for page in series + analysis:
                _note_sample(page, len(sample), group, position_of)
        pages += series + metric + analysis
    for page in pages:
        list_named_runs(page.figure)
    # the paper's figures first, in its order (a stable sort keeps the rest in place)
    pages.sort(key=lambda p: (0, p.paper) if p.paper else (1, 0))
    if len(runs) > LIST_RUNS:   # the runs drawn, by their numbers; every id in the keywords
        drawn_rows = {position_of[id(r)] for page in pages if page.kind in SERIES_KINDS
                      for r in page.runs}
        pages += runs_pages(runs, listed=sorted(drawn_rows))
    elif len(runs) > 1:
        pages += runs_pages(runs)
    return pages


def _note_sample(page: ReportFigure, drawn: int, group: Sequence[Run],
                 position: dict[int, int]) -> None:
    """Say on a page of time series that it draws ``drawn`` of the group's runs
    (:func:`~flexrun.report.runs.sample_runs`): in its title (``(200 of 300 runs)``) and its
    footer, which describes the whole group (its count and digest).
    Number the runs it names (``max: run #k``) by their row on the runs page, not by their
    place in the sample."""
    fig = page.figure
    of = len(group)

    def row(k: int) -> int:
        return position[id(page.runs[k - 1])] + 1

    named = fig.__dict__.get("flexrun_named")
    if named:
        fig.flexrun_named = {row(k): label for k, label in named.items()}
        for ax in fig.axes:   # the panel legends' "max: run #k" entries
            legend = ax.get_legend()
            for text in legend.get_texts() if legend is not None else ():
                text.set_text(re.sub(r"run #(\d+)", lambda m: f"run #{row(int(m[1]))}",
                                     text.get_text()))
    title = fig._suptitle
    if title is not None:
        title.set_text(re.sub(rf"\({drawn} runs\)", f"({drawn} of {of} runs)",
                              title.get_text()))
    footer = fig.texts[-1] if fig.texts else None   # the footer stays the last text
    if footer is not None:
        footer.remove()
        fig.text(0.01, 0.008, f"{footer_text(group)} | time series of {drawn} of the {of} "
                 "runs, evenly spaced in parameter order; the metric pages use every run",
                 ha="left", va="bottom", fontsize=6, color="0.35")


def write_pdf(pages: Sequence[ReportFigure], path: str | Path) -> Path:
    """All pages into one PDF (written under a temporary name, then renamed)."""
    import matplotlib
    from matplotlib.backends.backend_pdf import PdfPages

    path = Path(path)
    runs = list({id(r): r for page in pages for r in page.runs}.values())
    ids = " ".join(r.run_id for r in runs)
    # TrueType fonts: the text of the PDF stays searchable and extractable
    with atomic_path(path, ".pdf.tmp") as tmp, matplotlib.rc_context(
            {"pdf.fonttype": 42}), PdfPages(tmp, metadata={
                "Title": "flexrun report", "Creator": f"flexrun {__version__}",
                "Subject": f"{len(runs)} runs, run-set digest {run_digest(runs)}" if runs else "",
                "Keywords": ids}) as pdf:
        for page in pages:
            pdf.savefig(page.figure)
    return path


def write_pngs(pages: Sequence[ReportFigure], directory: str | Path,
               dpi: int = DEFAULT_DPI) -> list[Path]:
    """One PNG per page, ``NN_<name>.png`` in ``directory``."""
    directory = Path(directory)
    out = []
    width = max(2, len(str(len(pages))))
    for i, page in enumerate(pages, start=1):
        path = directory / f"{i:0{width}d}_{page.name}.png"
        with atomic_path(path, ".png.tmp") as tmp:
            page.figure.savefig(tmp, format="png", dpi=dpi)
        out.append(path)
    return out


def write_report(inputs: Iterable, output: str | Path, fmt: str | None = None,
                 dpi: int = DEFAULT_DPI, separate: bool = False,
                 sweep: bool | None = None, store: str | Path = "results",
                 notes: list[str] | None = None) -> list[Path]:
    """Build the report of ``inputs`` and write it.

    Parameters
    ----------
    output : path
        A ``.pdf`` file, or a directory for PNG files.
    fmt : {"pdf", "png"}, optional
        Default: ``pdf`` when ``output`` ends in ``.pdf``, ``png`` (a directory) otherwise.
    dpi : int
        Resolution of PNG files.
    separate, sweep, store, notes : see :func:`build_figures`.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    StoreError
        Unreadable inputs, an output that cannot be written.
    """
    output = Path(output)
    if fmt is None:
        fmt = "pdf" if output.suffix.lower() == ".pdf" else "png"
    if fmt not in ("pdf", "png"):
        raise StoreError(f"unknown report format {fmt!r} (pdf or png)")
    if fmt == "pdf" and output.is_dir():
        raise StoreError(f"{output} is a directory; give a .pdf file name or --format png")
    if fmt == "png" and output.exists() and not output.is_dir():
        raise StoreError(f"{output} is a file; PNG output needs a directory")
    import matplotlib

    # labels come from result files: drawn as plain text, never parsed as mathtext
    with matplotlib.rc_context({"text.parse_math": False}):
        pages = build_figures(inputs, separate=separate, sweep=sweep, store=store, notes=notes)
    try:
        with matplotlib.rc_context({"text.parse_math": False}):
            if fmt == "pdf":
                return [write_pdf(pages, output)]
            return write_pngs(pages, output, dpi=dpi)
    except OSError as exc:
        raise StoreError(f"cannot write the report to {output}: {exc}") from None
