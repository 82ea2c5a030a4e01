"""The kinematics page: one case under the linear, second and exact kinematics overlaid."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from flexrun.report.document import build_figures
from flexrun.report.kinematics import (
    kinematics_figures,
    kinematics_of,
    kinematics_sets,
    validity_rows,
)
from flexrun.report.runs import read_runs

SHORT = "solver.t_end=0.6"


@pytest.fixture
def three(simulate_case, tmp_path):
    """Model I bang-bang (0.6 s) under each kinematics, given exact first."""
    out = tmp_path / "kin"
    out.mkdir()
    paths = [simulate_case("model1_bangbang", SHORT, f'kinematics="{k}"')
             for k in ("exact", "linear", "second")]
    for i, p in enumerate(paths):
        shutil.copy(p, out / f"{i}_{p.name}")
    return out


def _runs(path):
    return read_runs([path])


def test_sets_hold_the_runs_that_differ_only_in_kinematics(three, simulate_case):
    heavier = simulate_case("model1_bangbang", SHORT, 'kinematics="second"',
                            "payload.mass=0.3")
    runs = _runs(three) + read_runs([heavier])
    sets = kinematics_sets(runs)
    assert len(sets) == 1                      # the heavier run differs in the payload too
    assert [kinematics_of(r) for r in sets[0]] == ["linear", "second", "exact"]
    assert kinematics_sets(runs[:1]) == []
    # runs of one kinematics only: no page
    assert kinematics_sets([runs[0], read_runs([heavier])[0]]) == []


def test_report_draws_one_kinematics_page(three, mass_sweep):
    pages = build_figures([three])
    kin = [p for p in pages if p.kind == "kinematics"]
    assert [p.name for p in kin] == ["kinematics"]
    assert len(kin[0].runs) == 3
    assert not [p for p in build_figures([mass_sweep]) if p.kind == "kinematics"]


def test_page_draws_each_kinematics_in_its_colour_with_units(three):
    runs = _runs(three)
    (page,) = kinematics_figures(runs)
    fig = page.figure
    axes = [ax for ax in fig.axes if ax.get_lines()]
    assert len(axes) == 4
    for ax in axes:
        assert "[s]" in ax.get_xlabel() and "[" in ax.get_ylabel()
    legend = fig.legends[0]
    assert [t.get_text() for t in legend.get_texts()] == [
        "linear kinematics", "second kinematics", "exact kinematics (reference)"]
    # the legend sits right of every panel: it covers no data
    fig.canvas.draw()
    box = legend.get_window_extent()
    assert all(box.x0 > ax.get_window_extent().x1 for ax in fig.axes)
    by_kin = {kinematics_of(r): r for r in runs}
    colours = {line.get_color() for line in axes[0].get_lines()}
    assert len(colours) == 3
    # (c) the axial shortening in mm: zero under "linear", negative (shorter) otherwise
    lines = axes[2].get_lines()
    lin = [ln for ln in lines if ln.get_linewidth() < 1.0][0]
    assert np.all(lin.get_ydata() == 0.0)
    exact = by_kin["exact"].get("outputs/tip_axial")[:, 0]
    drawn = [ln for ln in lines if ln.get_linewidth() > 3.0][0]
    np.testing.assert_allclose(drawn.get_ydata(), 1e3 * exact)
    assert exact.min() < -1e-4 and exact.max() <= 1e-12
    # (d) no line for the reference itself: two curves of differences
    assert len(axes[3].get_lines()) == 2


def test_table_holds_the_indicators_and_the_difference_from_exact(three):
    runs = kinematics_sets(_runs(three))[0]
    head, rows = validity_rows(runs)
    assert head[0] == "kinematics" and "exact" in head[-1]
    assert [r[0] for r in rows] == ["linear", "second", "exact"]
    for run, row in zip(runs, rows, strict=True):
        m = run.result.metrics
        assert row[2] == f"{float(np.ravel(m['max_tip_slope'])[0]):.3g}"
        assert row[3] == f"{float(np.ravel(m['max_deflection_ratio'])[0]):.3g}"
        assert row[5] == ("yes" if float(np.max(m["validity_warning"])) else "no")
    exact = runs[2]
    w_x = exact.get("outputs/tip_deflection")[:, 0]
    for run, row in zip(runs[:2], rows[:2], strict=True):
        w = np.interp(exact.t, run.t, run.get("outputs/tip_deflection")[:, 0])
        want = 100 * np.max(np.abs(w - w_x)) / np.ptp(w_x)
        assert float(row[-1]) == pytest.approx(want, rel=2e-3)
        assert want > 0.1                   # the cheap models are visibly off
    assert rows[2][-1] == "0" and rows[2][-2] == "0"
    assert float(rows[0][-1]) > float(rows[1][-1])   # "second" closer than "linear"
