"""Analysis pages of a report: natural frequencies (and margins) against a swept parameter.

Drawn for runs whose result files carry ``/analysis`` (``flexrun simulate --analyze``,
``flexrun sweep --analyze``; docs/analysis.md) and that differ in at least one numeric
parameter: for each such parameter, the pinned and the clamped undamped frequencies of each
mode [rad/s] against it, and for controlled runs the gain and phase margins of each loop.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from flexrun.report.runs import Factor, Run, varied_factors
from flexrun.report.style import (
    PALETTE,
    Overlay,
    ReportFigure,
    axis_label,
    finish,
    new_figure,
    page_title,
    parameter_unit,
)

__all__ = ["analysis_figures"]

_KEYS = ("analysis/pinned/omega_undamped", "analysis/clamped/omega_undamped")


def _series(runs: Sequence[Run], key: str) -> np.ndarray:
    """(runs, k) NaN-padded values of ``key``."""
    rows = [np.atleast_1d(np.asarray(r.result[key], float)) if key in r.result
            else np.empty(0) for r in runs]
    k = max((len(v) for v in rows), default=0)
    out = np.full((len(runs), k), np.nan)
    for i, v in enumerate(rows):
        out[i, :len(v)] = v
    return out


def _factor_page(runs: Sequence[Run], f: Factor) -> ReportFigure:
    x = np.array([float(v) for v in f.values])
    order = np.argsort(x, kind="stable")
    x = x[order]
    controlled = all("analysis/closed_loop/gain_margin" in r.result for r in runs)
    panels = [("pinned", _KEYS[0], "natural frequency", "rad/s", True),
              ("clamped", _KEYS[1], "natural frequency", "rad/s", True)]
    if controlled:
        panels += [("gain margin", "analysis/closed_loop/gain_margin", "gain margin", "dB",
                    False),
                   ("phase margin", "analysis/closed_loop/phase_margin", "phase margin",
                    "deg", False)]
    ncols = 2
    nrows = (len(panels) + 1) // 2
    caption = ("Undamped natural frequencies of the chain linearised at rest at each run's "
               "initial angles; pinned: every joint free (rigid-body modes removed), "
               "clamped: joint 1 held." + (" Margins of the loop broken at each torque "
                                            "input, the controller linearised about the "
                                            "final configuration." if controlled else ""))
    # the x axis is the parameter: no run colours, no colour bar
    single = Overlay("single")
    fig, axes = new_figure(page_title("Linear analysis", runs, f"against {f.key}"), nrows,
                           ncols, runs, legend=([], []), overlay=single, caption=caption)
    xlabel = axis_label(f.key, parameter_unit(f.key))
    for k, (title, key, quantity, unit, log) in enumerate(panels):
        ax = axes[k]
        y = _series(runs, key)[order]
        for j in range(y.shape[1]):
            name = f"mode {j + 1}" if log else f"loop at tau{j + 1}"
            ax.plot(x, y[:, j], "o-" if len(x) <= 15 else "-", ms=3, lw=1.2,
                    color=PALETTE[j % len(PALETTE)], label=name)
        if log:
            ax.set_yscale("log")
        ax.legend(fontsize=6.5, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False,
                  borderaxespad=0.0)
        finish(ax, k, title, xlabel, axis_label(quantity, unit), runs, overlay=single)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    return ReportFigure(f"analysis_{f.key.replace('.', '_')}", fig, list(runs), "analysis")


def analysis_figures(runs: Sequence[Run]) -> list[ReportFigure]:
    """One page per numeric varied parameter; none unless two or more runs carry
    ``/analysis``."""
    runs = [r for r in runs if _KEYS[0] in r.result]
    if len(runs) < 2:
        return []
    return [_factor_page(runs, f) for f in varied_factors(runs) if f.numeric]
