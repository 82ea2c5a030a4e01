"""Closed-loop tracking performance (paper Figs 10, 11), for runs with a reference.

Page 1: (a) reference theta_d,i (dashed) against the link angles theta_i, and the planned
path theta*_i (dotted) of runs that track one (composite-sp, path = "rest-to-rest"); (b) joint
deflections alpha_i - theta_i; (c) tip deflections w_i; (d) control torques tau_i.
Page 2: the modal coordinates, one row per link: first mode, second (and higher) modes.
"""

from __future__ import annotations

from collections.abc import Sequence

from flexrun.io.hdf5 import UNITS
from flexrun.report.runs import Run, column
from flexrun.report.style import (
    ReportFigure,
    Signal,
    axis_label,
    draw_signals,
    finish,
    new_figure,
    page_title,
)

__all__ = ["control_figures"]

_T = axis_label("time", "s")


def _per_link(n: int, key: str, symbol: str) -> list[Signal]:
    return [Signal(f"{symbol}{i + 1}", column(key, i), colour=i) for i in range(n)]


def control_figures(runs: Sequence[Run]) -> list[ReportFigure]:
    """The two tracking pages for the ``runs`` that have a reference (none if no run has)."""
    runs = [r for r in runs if r.has_reference]
    if not runs:
        return []
    return [_tracking_figure(runs), _modes_figure(runs)]


def _tracking_figure(runs: Sequence[Run]) -> ReportFigure:
    n = max(r.n for r in runs)
    title = page_title("Control performance", runs, "tracking, deflections and torques")
    fig, axes = new_figure(title, 2, 2, runs, subtitle="cf. paper Figs. 10, 11")
    tracking = []
    for i in range(n):
        tracking += [Signal(f"θ{i + 1}", column("states/theta", i), colour=i),
                     Signal(f"θd{i + 1} (reference)", column("reference/theta_d", i),
                            colour=i, style="--"),
                     Signal(f"θ*{i + 1} (planned path)", column("reference/theta_plan", i),
                            colour=i, style=":")]
    panels = [
        ("reference vs actual link angles", "angle", "states/theta", tracking),
        ("joint deflections", "α − θ", "outputs/joint_deflection",
         _per_link(n, "outputs/joint_deflection", "α−θ ")),
        ("tip deflections", "w(l)", "outputs/tip_deflection",
         _per_link(n, "outputs/tip_deflection", "w")),
        ("control torques", "torque τ", "inputs/torque", _per_link(n, "inputs/torque", "τ")),
    ]
    for letter, (ax, (ptitle, quantity, key, signals)) in enumerate(zip(axes, panels,
                                                                         strict=True)):
        draw_signals(ax, runs, signals)
        finish(ax, letter, ptitle, _T, axis_label(quantity, UNITS[key]), runs, signals)
    return ReportFigure("control_tracking", fig, list(runs), "control")


def _modes_figure(runs: Sequence[Run]) -> ReportFigure:
    n = max(r.n for r in runs)
    m = max(r.n_modes for r in runs)
    cols = min(max(m, 1), 2)
    title = page_title("Control performance", runs, "modal coordinates")
    fig, axes = new_figure(title, n, cols, runs, subtitle="cf. paper Figs. 10(c, d), 11(a, b)")
    unit = UNITS["states/q"]
    letter = 0
    for i in range(n):
        for c in range(cols):
            ax = axes[i * cols + c]
            if c == 0:
                signals = [Signal(f"q{i + 1}1", column("states/q", i, 0))]
                what, quantity = f"link {i + 1} first mode", f"q{i + 1}1"
            else:
                signals = [Signal(f"q{i + 1}{j + 1}", column("states/q", i, j))
                           for j in range(1, m)]
                what = f"link {i + 1} second mode" if m == 2 else f"link {i + 1} higher modes"
                quantity = f"q{i + 1}2" if m == 2 else f"q{i + 1}j"
            draw_signals(ax, runs, signals)
            finish(ax, letter, what, _T, axis_label(quantity, unit), runs, signals)
            letter += 1
    return ReportFigure("control_modes", fig, list(runs), "control")
