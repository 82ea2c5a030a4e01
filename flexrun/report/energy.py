"""Energy balance and end-effector path, for every run.

(a) E(t) - E(0) (solid) against the net work W_in - W_d (dashed): the two curves must lie
on each other (docs/model.md, section 8); (b) their difference, the balance residual; (c) the
energy terms: kinetic T, potential U, input work W_in, dissipated work W_d; (d) the path of
the end effector in the base frame (equal scales; a circle marks the start, a square the end).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from flexrun.report.runs import Run, column
from flexrun.report.style import (
    ReportFigure,
    Signal,
    axis_label,
    draw_signals,
    finish,
    new_figure,
    overlay_for,
    page_title,
)

__all__ = ["energy_figures"]

_T = axis_label("time", "s")


def _balance(which: int):
    def get(run: Run):
        e = run.energy()
        return None if e is None else e[which]
    return get


def _residual(run: Run):
    e = run.energy()
    return None if e is None else e[0] - e[1]


def energy_figures(runs: Sequence[Run]) -> list[ReportFigure]:
    """One page with the energy balance and end-effector path of all ``runs``.

    With several runs panel (c) shows the kinetic energy alone (four terms per run would
    not be readable).
    """
    overlay = overlay_for(runs)
    fig, axes = new_figure(page_title("Energy balance and end-effector path", runs), 2, 2,
                           runs, overlay=overlay)
    terms = [Signal("kinetic T", column("outputs/energy/kinetic")),
             Signal("potential U", column("outputs/energy/potential")),
             Signal("input work W_in", column("outputs/energy/input_work")),
             Signal("dissipated W_d", column("outputs/energy/dissipated"))]
    panels = [
        ("energy balance", "energy", [Signal("E − E0", _balance(0)),
                                      Signal("W_in − W_d", _balance(1), style="--")]),
        ("balance residual (E − E0) − (W_in − W_d)", "residual", [Signal("residual",
                                                                         _residual)]),
        ("energy terms", "energy", terms) if not overlay.multi else
        ("kinetic energy", "kinetic energy T", terms[:1]),
    ]
    for letter, (ax, (ptitle, quantity, signals)) in enumerate(zip(axes[:3], panels,
                                                                   strict=True)):
        draw_signals(ax, runs, signals, overlay)
        finish(ax, letter, ptitle, _T, axis_label(quantity, "J"), runs, signals, overlay)
    _path(axes[3], runs, overlay)
    return [ReportFigure("energy_path", fig, list(runs), "energy")]


def _path(ax, runs: Sequence[Run], overlay) -> None:
    shown = runs if overlay.mode != "band" else []
    for i, run in enumerate(shown):
        p = run.get("outputs/end_effector")
        if p is None:
            continue
        colour = overlay.colours[i] if overlay.multi else "C0"
        ax.plot(p[:, 0], p[:, 1], color=colour, lw=1.0,
                label=run.label if overlay.multi else "path")
        ends = np.stack([p[0], p[-1]])
        ax.plot(ends[:1, 0], ends[:1, 1], "o", color=colour, ms=5, mfc="none")
        ax.plot(ends[1:, 0], ends[1:, 1], "s", color=colour, ms=5, mfc="none")
    if overlay.mode == "band":
        # many runs: every path thin and grey, their ends marked
        for run in runs:
            p = run.get("outputs/end_effector")
            if p is not None:
                ax.plot(p[:, 0], p[:, 1], color="0.3", lw=0.3, alpha=0.4)
                ax.plot(p[-1:, 0], p[-1:, 1], "s", color="0.3", ms=2, mfc="none")
    ax.set_aspect("equal", adjustable="datalim")
    finish(ax, 3, "end-effector path (○ start, □ end)", axis_label("x", "m"),
           axis_label("y", "m"), runs, overlay=overlay)
