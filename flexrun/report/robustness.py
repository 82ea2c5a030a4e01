"""Robustness pages: control metrics of runs whose controller was designed on another model.

Drawn for runs with ``[controller.design]`` (at least two): the controller knew the design
(the result's ``design_toml`` and ``design_run_id`` attributes, docs/controllers.md), the
plant differs from it. The plant parameters are the configs' varied keys outside
``[controller]``.

- a grid over plant parameters (one page per parameter): each control metric (final, max
  and RMS tracking error, residual vibration, peak torque, settling time) against the plant
  parameter, one curve per controller (colour), one line style per link or joint, the
  design's value of the parameter marked by a dashed vertical line;
- random or Latin-hypercube samples (Monte Carlo): one page of the metrics' distributions,
  a box per controller and link or joint.

Angles below 0.1 rad are drawn in mrad. Units and titles come from
:mod:`flexrun.results.catalogue`.
"""

from __future__ import annotations

import tomllib
from collections.abc import Sequence

import numpy as np

from flexrun.report.runs import Factor, Run, sweep_method, varied_factors
from flexrun.report.style import (
    LETTERS,
    PALETTE,
    STYLES,
    Overlay,
    ReportFigure,
    axis_label,
    label_metric_panel,
    metric_display,
    new_figure,
    shorten,
)
from flexrun.results.catalogue import metric_info
from flexrun.util.dotted import flatten

__all__ = ["ROBUSTNESS_METRICS", "robustness_figures", "design_value"]

#: The control metrics drawn, in page order.
ROBUSTNESS_METRICS = ("final_tracking_error", "max_tracking_error", "rms_tracking_error",
                      "residual_tip_vibration", "peak_torque", "settling_time")
_MARKERS = ("o", "s", "^", "D")


def _has_design(run: Run) -> bool:
    return "design_toml" in run.result.attrs


def design_value(run: Run, key: str):
    """The value of the config key ``key`` in the run's design (None when unknown)."""
    try:
        data = tomllib.loads(str(run.result.attrs.get("design_toml", "")))
    except tomllib.TOMLDecodeError:
        return None
    return flatten(data).get(key)


def _controller(run: Run) -> str:
    return str(run.config.get("controller", {}).get("name", "open-loop"))


def _plant_factors(runs: Sequence[Run]) -> list[Factor]:
    return [f for f in varied_factors(runs) if not f.key.startswith("controller")
            and f.numeric]


def _metric(runs: Sequence[Run], name: str) -> np.ndarray:
    vals = [np.atleast_1d(np.asarray(r.result.metrics.get(name, np.nan), float)).ravel()
            for r in runs]
    k = max(v.size for v in vals)
    out = np.full((len(runs), k), np.nan)
    for i, v in enumerate(vals):
        out[i, :v.size] = v
    return out


def robustness_figures(runs: Sequence[Run]) -> list[ReportFigure]:
    """The robustness pages of ``runs`` (none without at least two designed runs)."""
    runs = [r for r in runs if _has_design(r)]
    if len(runs) < 2:
        return []
    names = [m for m in ROBUSTNESS_METRICS if np.any(np.isfinite(_metric(runs, m)))]
    if not names:
        return []
    factors = _plant_factors(runs)
    controllers = list(dict.fromkeys(_controller(r) for r in runs))
    if not factors:
        return []
    if sweep_method(runs, factors) == "samples":
        return [_distribution_page(runs, names, controllers, factors)]
    return [_factor_page(runs, f, names, controllers) for f in factors]


def _legend(controllers, k_max, per, design=True):
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=PALETTE[i % len(PALETTE)], lw=1.5, marker="o", ms=4)
               for i in range(len(controllers))]
    labels = list(controllers)
    for c in range(k_max if k_max > 1 else 0):
        handles.append(Line2D([], [], color="k", ls=STYLES[c % len(STYLES)],
                              marker=_MARKERS[c % len(_MARKERS)], ms=4))
        labels.append(f"{per} {c + 1}")
    if design:
        handles.append(Line2D([], [], color="k", ls=":", lw=1.4))
        labels.append("design point")
    return handles, labels


def _factor_page(runs, factor: Factor, names, controllers) -> ReportFigure:
    x = np.asarray(factor.values, float)
    tables = {n: _metric(runs, n) for n in names}
    k_max = max(t.shape[1] for t in tables.values())
    designs = sorted({v for v in (design_value(r, factor.key) for r in runs)
                      if isinstance(v, int | float)})
    others = sorted({f.key for f in _plant_factors(runs)} - {factor.key})
    subtitle = ("design at " + ", ".join(f"{v:.4g}" for v in designs)
                + (f"; also varied: {', '.join(others[:3])}" if others else ""))
    ncols = 3
    nrows = int(np.ceil(len(names) / ncols))
    fig, axes = new_figure(f"Robustness: control metrics against {factor.key}", nrows, ncols,
                           runs, subtitle=subtitle,
                           legend=_legend(controllers, k_max, "link/joint", bool(designs)),
                           overlay=Overlay("single"),
                           caption="Controllers designed on a fixed model ([controller."
                           "design]), run on plants that differ in " + factor.key + "; a "
                           "missing settling time: never settled within the band.")
    for i, (ax, name) in enumerate(zip(axes, names, strict=False)):
        y, unit = metric_display(name, tables[name])
        for ci, ctrl in enumerate(controllers):
            idx = np.array([j for j, r in enumerate(runs) if _controller(r) == ctrl])
            idx = idx[np.argsort(x[idx], kind="stable")]
            for c in range(y.shape[1]):
                ax.plot(x[idx], y[idx, c], color=PALETTE[ci % len(PALETTE)],
                        ls=STYLES[c % len(STYLES)], marker=_MARKERS[c % len(_MARKERS)],
                        ms=3, lw=1.0)
        for v in designs:
            ax.axvline(v, color="k", ls=":", lw=1.4, zorder=0)
        info = metric_info(name)
        label_metric_panel(ax, LETTERS[i], info.title, factor.key, unit)
    for ax in axes[len(names):]:
        ax.remove()
    slug = "".join(c if c.isalnum() else "_" for c in factor.key).strip("_")
    return ReportFigure(f"robustness_{slug}", fig, list(runs), "robustness")


def _distribution_page(runs, names, controllers, factors) -> ReportFigure:
    tables = {n: _metric(runs, n) for n in names}
    ncols = 3
    nrows = int(np.ceil(len(names) / ncols))
    keys = ", ".join(f.key for f in factors[:4]) + (" …" if len(factors) > 4 else "")
    fig, axes = new_figure(f"Robustness: distributions over {len(runs)} sampled plants",
                           nrows, ncols, runs, subtitle=f"plant parameters sampled: {keys}",
                           legend=_legend(controllers, 1, "", design=False),
                           overlay=Overlay("single"),
                           caption="Monte Carlo over the plant (random or Latin-hypercube "
                           "samples), the controllers designed on a fixed model: one box per "
                           "controller and link or joint (median, quartiles, 1.5 IQR "
                           "whiskers, outliers as points).")
    for i, (ax, name) in enumerate(zip(axes, names, strict=False)):
        y, unit = metric_display(name, tables[name])
        k = y.shape[1]
        ticks, labels = [], []
        for ci, ctrl in enumerate(controllers):
            rows = [j for j, r in enumerate(runs) if _controller(r) == ctrl]
            for c in range(k):
                v = y[rows, c]
                v = v[np.isfinite(v)]
                pos = ci * (k + 1) + c
                if v.size:
                    bp = ax.boxplot([v], positions=[pos], widths=0.7, patch_artist=True,
                                    manage_ticks=False, flierprops={"ms": 2})
                    for patch in bp["boxes"]:
                        patch.set_facecolor(PALETTE[ci % len(PALETTE)])
                        patch.set_alpha(0.6)
                ticks.append(pos)
                labels.append(str(c + 1) if k > 1 else shorten(ctrl, 12))
        ax.set_xticks(ticks, labels, fontsize=7)
        info = metric_info(name)
        ax.set_title(shorten(f"({LETTERS[i]}) {info.title}", 40), loc="left", fontsize=9,
                     pad=6)
        ax.set_xlabel(f"{info.per} per controller" if k > 1 else "controller", fontsize=8)
        ax.set_ylabel(axis_label("", unit).strip(), fontsize=8)
        ax.grid(True, axis="y", lw=0.3, alpha=0.6)
    for ax in axes[len(names):]:
        ax.remove()
    return ReportFigure("robustness_distributions", fig, list(runs), "robustness")
