"""The pages as a reader sees them: nothing cut at the page edge, no legend on the data.

For every page of a 1-run, 12-run (grid), 8-point LHS and 300-run report, matplotlib's
renderer gives the extent of every text and legend: each lies inside the figure, and no
legend overlaps an axes' data area or title. The 1-run report is a real short tracking run;
the sweeps are synthetic results written through flexrun.io.hdf5.write_result
(tests/report/synthetic.py).
"""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
from synthetic import base_run, grid, samples, write_sweep

from flexrun.report import build_figures
from flexrun.report.style import MAX_LINES, overlay_for


@pytest.fixture(scope="module")
def base():
    return base_run()


#: The synthetic sweeps: points, method, and whether the folder has its store index.
SWEEPS = {"grid12": (lambda: grid(4, 3), "grid", False),
          "lhs8": (lambda: samples(8), "lhs", False),
          # a sweep's store has its index (the driver adds each result's entry): its 300
          # files are read as whole without the whole-file check of a plain folder
          # (0.06 s a file; the two small sweeps here are read through that check)
          "many300": (lambda: samples(300), "random", True)}


@pytest.fixture(scope="module")
def sweep_pages(tmp_path_factory, base):
    """``sweep_pages(name)`` -> (folder, pages of ``build_figures([folder])``), each sweep
    written and its report built once per module (on the worker that first asks for it)."""
    root = tmp_path_factory.mktemp("synthetic")
    built = {}

    def get(name: str):
        if name not in built:
            points, method, indexed = SWEEPS[name]
            folder = write_sweep(base, root / name, points(), method, indexed=indexed)
            built[name] = (folder, build_figures([folder]))
        return built[name]
    return get


def _renderer(fig):
    """Laid out as ``flexrun report`` draws it: with ``text.parse_math`` off.

    The whole draw runs (tick placement, title positions, legend locations, text layout,
    with the Agg renderer's font metrics) with the renderer's output switched off, as in
    matplotlib's ``Figure.draw_without_rendering``: every extent checked here is the one a
    rendering draw gives (compared on every page of these reports, all identical), at
    half the cost of rasterising pages nobody looks at."""
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    renderer = FigureCanvasAgg(fig).get_renderer()
    with matplotlib.rc_context({"text.parse_math": False}), renderer._draw_disabled():
        fig.draw(renderer)
    return renderer


@contextlib.contextmanager
def _ticks_as_drawn():
    """Each axis's ticks placed once, as the draw placed them, while a page is checked.

    After the draw nothing on the page changes, but matplotlib places an axis's ticks again
    (locator, formatter, every tick moved and relabelled: the same ticks, the same labels)
    for each extent that involves them: about 12 times per axis on these pages. Here the
    first placement after the draw is kept for the rest of the check of that page."""
    from matplotlib.axis import Axis

    place = Axis._update_ticks
    placed: dict[int, tuple] = {}

    def once(axis):
        key = id(axis)
        if key not in placed:
            placed[key] = (axis, place(axis))  # the axis held: its id stays its own
        return placed[key][1]

    Axis._update_ticks = once
    try:
        yield
    finally:
        Axis._update_ticks = place


def _tick_labels(fig) -> list[str]:
    return [t.get_text() for ax in fig.axes for axis in (ax.xaxis, ax.yaxis)
            for t in axis.get_ticklabels(which="both") + [axis.get_offset_text()]
            if t.get_visible() and t.get_text()]


def _texts(fig):
    """Every visible, non-empty text but the tick labels (those outside the view limits
    exist without being drawn; the figure's tight bounding box covers the drawn ones)."""
    from matplotlib.text import Text

    ticks = set()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                ticks |= {id(tick.label1), id(tick.label2)}
    return [t for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip()
            and id(t) not in ticks]


def _inside(box, outer, tol=1.0):
    return (box.x0 >= outer.x0 - tol and box.y0 >= outer.y0 - tol
            and box.x1 <= outer.x1 + tol and box.y1 <= outer.y1 + tol)


def _overlap(a, b, tol=0.5) -> bool:
    return (min(a.x1, b.x1) - max(a.x0, b.x0) > tol) and (min(a.y1, b.y1) - max(a.y0, b.y0)
                                                          > tol)


def _figure_tightbbox(fig, renderer, panels):
    """``fig.get_tightbbox(renderer)`` (inches) from the panels' extents already taken.

    matplotlib's own takes every panel's extent again (their tick placement is most of the
    cost of a page check); this is its union with those extents given, artist for artist
    the same: the figure's other visible children in the layout, then the visible panels,
    the empty and non-finite boxes left out."""
    from matplotlib.transforms import Bbox, TransformedBbox

    boxes = [a.get_tightbbox(renderer) for a in fig.get_children()
             if a not in fig.axes and a.get_visible() and a.get_in_layout()]
    boxes += [box for ax, box in zip(fig.axes, panels, strict=True) if ax.get_visible()]
    boxes = [b for b in boxes if b is not None and np.isfinite(b.width)
             and np.isfinite(b.height) and (b.width != 0 or b.height != 0)]
    if not boxes:
        return fig.bbox_inches
    return TransformedBbox(Bbox.union(boxes), fig.dpi_scale_trans.inverted())


def check_page(page) -> None:
    fig = page.figure
    r = _renderer(fig)
    with _ticks_as_drawn():
        _check_drawn_page(page, fig, r)


def _check_drawn_page(page, fig, r) -> None:
    frame = fig.bbox
    # tick labels are plain text: mathtext ("$\\mathdefault{10^{3}}$") would be drawn as
    # written, since the report does not parse its texts as math
    for label in _tick_labels(fig):
        assert "$" not in label and "mathdefault" not in label, (page.name, label)
    # every text: figure texts, titles, axis labels, legend entries, tick labels drawn
    for t in _texts(fig):
        assert _inside(t.get_window_extent(r), frame), (page.name, t.get_text()[:60])
    panels = [ax.get_tightbbox(r) for ax in fig.axes]   # each panel's extent, once a page
    tight = _figure_tightbbox(fig, r, panels)  # inches; includes the tick labels drawn
    assert _inside(tight, fig.bbox_inches, tol=0.02), (page.name, tight, fig.bbox_inches)
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    for leg in legends:
        box = leg.get_window_extent(r)
        assert _inside(box, frame), (page.name, "legend off the page")
        for ax in fig.axes:
            assert not _overlap(box, ax.bbox), (page.name, "legend on the data of",
                                                ax.get_title(loc="left"))
            for title in (ax.title, ax._left_title):
                if title.get_text():
                    assert not _overlap(box, title.get_window_extent(r)), (
                        page.name, "legend on the title", title.get_text())
        for other in legends:
            if other is not leg:
                assert not _overlap(box, other.get_window_extent(r)), (page.name,
                                                                      "legends overlap")
    # the page's own texts (title, subtitle, notes, footer) stay clear of every panel,
    # its tick labels and axis labels included
    for t in fig.texts + ([fig._suptitle] if fig._suptitle else []):
        if not t.get_text().strip():
            continue
        ext = t.get_window_extent(r)
        for panel in panels:
            assert not _overlap(ext, panel), (page.name, t.get_text()[:50])
    # a panel's labels stay clear of its neighbours' data
    for ax in fig.axes:
        for lab in (ax.yaxis.label, ax._left_title):
            if not lab.get_text():
                continue
            ext = lab.get_window_extent(r)
            for other in fig.axes:
                if other is not ax:
                    assert not _overlap(ext, other.bbox), (page.name, lab.get_text())


def test_one_run_report_pages_are_readable(tracking):
    pages = build_figures([tracking])
    assert [p.kind for p in pages] == ["response", "response", "control", "control", "control",
                                       "energy", "snapshots"]
    for page in pages:
        check_page(page)


@pytest.mark.parametrize("name, mode", [("grid12", "distinct"), ("lhs8", "distinct"),
                                        ("many300", "band")])
def test_sweep_report_pages_are_readable(sweep_pages, name, mode):
    _, pages = sweep_pages(name)
    runs = pages[0].runs
    assert overlay_for(runs).mode == mode
    kinds = [p.kind for p in pages]
    assert kinds.count("sweep") >= 2 and kinds[-1] == "runs"
    for page in pages:
        check_page(page)                 # draws the page
    if name == "many300":
        # the median and band, not 300 lines, and a footer of one line
        ax = next(p for p in pages if p.name == "response_link1").figure.axes[0]
        assert len(ax.lines) <= 4 * 3 and len(runs) > MAX_LINES
        assert "300 runs" in pages[0].figure.texts[-1].get_text()
        # its speed is a benchmark's figure (benchmarks/report_bench.py), not a test's


def test_lhs_pages_are_scatter_plots_per_parameter(sweep_pages):
    pages = [p for p in sweep_pages("lhs8")[1] if p.kind == "sweep"]
    names = {p.name for p in pages}
    assert {"sweep_payload_mass", "sweep_links_0_EI"} <= names   # a page per parameter
    for page in pages:
        assert not any(t.get_text().startswith("varies") for t in page.figure.texts)
        for ax in page.figure.axes:
            if getattr(ax, "_colorbar", None) is None:
                assert not ax.lines and ax.collections        # points, never lines


def test_ordered_parameter_gets_a_colour_bar(tmp_path, base):
    d = write_sweep(base, tmp_path / "mass", [{"payload.mass": m} for m in
                                              (0.0, 0.1, 0.2, 0.3, 0.4)], "grid")
    pages = build_figures([d])
    fig = pages[0].figure
    (cbar,) = [a for a in fig.axes if getattr(a, "_colorbar", None) is not None]
    assert cbar.get_ylabel() == "payload.mass [kg]"
    colours = [tuple(line.get_color()) for line in fig.axes[0].lines]
    assert len(set(colours)) == 5 and not fig.legends
    for page in pages:
        check_page(page)


def test_animation_has_the_requested_frames(tracking, model4, tmp_path):
    from PIL import Image

    from flexrun.report.animation import write_animation
    from flexrun.report.runs import read_runs

    runs = read_runs([tracking, model4])
    out, frames, k = write_animation(runs, tmp_path / "arm.gif", fps=10, duration=1.2,
                                     dpi=40)
    assert frames == 12 and k >= 1
    with Image.open(out) as im:
        assert im.n_frames == 12
    assert not list(tmp_path.glob(".*"))                     # no temporary file left


def test_arm_lines_follow_the_tip_deflection(model4):
    from flexrun.report.arm import arm_lines
    from flexrun.report.runs import read_runs

    (run,) = read_runs([model4])
    idx = np.array([0, len(run.t) // 2, len(run.t) - 1])
    line, joints = arm_lines(run, idx, k=1.0)
    # at true scale the tip of the centre line is the stored end effector
    np.testing.assert_allclose(joints[:, -1], run.get("outputs/end_effector")[idx], atol=1e-9)


def test_categorical_comparison_pages_are_readable(simulate_case):
    """Two variants of one controller (a categorical parameter): distinct colours, a table
    of the metrics by the parameter's value (no panels of two points)."""
    short = ("solver.t_end=0.6", "reference.t_d=0.4")
    a = simulate_case("model4_pd", *short, 'controller.on="link"')
    b = simulate_case("model4_pd", *short, 'controller.on="rotor"')
    pages = build_figures([a, b])
    assert not any(p.kind == "sweep" for p in pages)
    table = next(p for p in pages if p.kind == "table")
    (tab,) = table.figure.axes[0].tables
    cells = [c.get_text().get_text() for c in tab.get_celld().values()]
    assert "link" in cells and "rotor" in cells
    assert any(c.startswith("max tip deflection, link 1 [") for c in cells)
    for page in pages:
        check_page(page)


def test_labels_with_dollar_signs_are_drawn_as_written(simulate_case, tmp_path):
    """A run named with an unbalanced mathtext ("$x^$") is text, not math: the report and
    the animation draw it as written (mathtext would stop them with a parse error)."""
    from flexrun.report.animation import write_animation
    from flexrun.report.runs import read_runs

    path = simulate_case("model1_bangbang", "solver.t_end=0.2", 'name="bad $x^$ label"')
    runs = read_runs([path])
    assert runs[0].base_label.startswith("bad $x^$")
    out, frames, _ = write_animation(runs, tmp_path / "arm.gif", fps=10, dpi=30)
    assert frames >= 2 and out.stat().st_size > 0
    from flexrun.report.document import write_report

    written = write_report([path], tmp_path / "report.pdf", store=tmp_path)
    assert written[0].stat().st_size > 0
