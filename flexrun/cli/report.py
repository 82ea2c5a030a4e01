"""``flexrun report``: the paper's figures for results, as a PDF or PNG files."""

from __future__ import annotations

import time
from pathlib import Path

import click

from flexrun.cli.common import handle_errors, main, store_option


@main.command()
@click.argument("inputs", nargs=-1, required=True, metavar="RESULT.h5|DIR|RUN_ID|SWEEP_ID...")
@click.option("-o", "--output", type=click.Path(path_type=Path), default=Path("report.pdf"),
              show_default=True, help="A .pdf file, or a directory for --format png.")
@click.option("--format", "fmt", type=click.Choice(["pdf", "png"]), default=None,
              help="Output format [default: from the -o suffix: .pdf -> pdf, else png].")
@click.option("--dpi", type=click.IntRange(min=20, max=1200), default=150, show_default=True,
              help="Resolution of PNG files.")
@click.option("--separate", is_flag=True,
              help="Draw each run on its own pages instead of overlaying runs.")
@store_option("Result store in which run ids and sweep ids are looked up.")
@click.option("--sweep/--no-sweep", "sweep", default=None,
              help="Draw (or leave out) the metric-against-parameter pages [default: when "
                   "the runs differ in some parameter].")
@handle_errors
def report(inputs: tuple[str, ...], output: Path, fmt: str | None, dpi: int, separate: bool,
           store: Path, sweep: bool | None) -> None:
    """Draw the figures of result files, directories of results or sweeps.

    A RUN_ID (or a unique prefix of one) names a run of the store (--store), a SWEEP_ID a
    sweep of it; a sweep manifest (STORE/sweeps/<id>.json) may be given as a path too.

    Several results are overlaid on the same axes (runs with the same number of links),
    labelled by what differs between their configs; more than 12 runs are drawn as median
    and 5-95 % band. Every page has a one-line footer (flexrun version, run id or run
    count and digest); with several runs the last page lists every run id.
    """
    import matplotlib

    matplotlib.use("Agg")
    # deferred: the report package (about 0.15 s) loads only for this command (cold start)
    from flexrun.report import write_report

    start = time.perf_counter()
    if fmt == "png" and output == Path("report.pdf"):
        output = Path("figures")
    notes: list[str] = []
    files = write_report(inputs, output, fmt=fmt, dpi=dpi, separate=separate, sweep=sweep,
                         store=store, notes=notes)
    elapsed = time.perf_counter() - start
    for note in notes:
        click.echo(f"note: {note}", err=True)
    if len(files) == 1:
        click.echo(f"wrote {files[0]} ({elapsed:.1f} s)")
    else:
        click.echo(f"wrote {len(files)} figures to {files[0].parent}/ ({elapsed:.1f} s)")
