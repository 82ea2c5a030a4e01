"""Sweeps: every metric against every varied parameter.

For a set of runs whose configs differ (a sweep directory, or any files given together),
the varied parameters are found from the configs stored in the results (co-varying ones
merged into one factor, see :func:`~flexrun.report.runs.varied_factors`). For each factor
there is a page (or several, 9 metrics a page) with one panel per metric: the metric
against the factor's value, one line per combination of the other factors' values (colour)
and per link for per-link metrics (line style). A categorical factor (preset, joint type)
is drawn at equally spaced positions labelled with its values.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from flexrun.catalogue import BOOKKEEPING, metric_info
from flexrun.report.runs import Factor, Run, varied_factors
from flexrun.report.style import (
    LETTERS,
    STYLES,
    ReportFigure,
    axis_label,
    new_figure,
    run_colour,
)

__all__ = ["sweep_figures", "metric_table", "parameter_unit"]

#: Units of config fields, by the last name of the dotted path.
_PARAM_UNITS = {
    "length": "m", "rho": "kg/m", "EI": "N m²", "damping": "N m s", "Ir": "kg m²", "G": "-",
    "ks": "N m/rad", "hub_mass": "kg", "mass": "kg", "inertia": "kg m²", "amplitude": "N m",
    "duration": "s", "t0": "s", "switch": "-", "dt": "s", "t_end": "s", "output_dt": "s",
    "rtol": "-", "atol": "-", "t_d": "s", "theta0": "rad", "thetaf": "rad", "theta": "rad",
    "alpha": "rad", "theta_dot": "rad/s", "alpha_dot": "rad/s", "n_modes": "-",
    "saturation": "N m",
}
_PER_PAGE = 9


def parameter_unit(key: str) -> str:
    """Unit of a dotted config path (``"links.0.EI"`` -> ``"N m²"``); ``-`` when unknown."""
    names = [p for p in key.split(".") if not p.isdigit()]
    for name in reversed(names):
        if name in _PARAM_UNITS:
            return _PARAM_UNITS[name]
    return "-"


def metric_table(runs: Sequence[Run]) -> dict[str, np.ndarray]:
    """Every numeric metric of the runs: name -> array (n_runs, k), NaN where missing."""
    names = list(dict.fromkeys(k for r in runs for k, v in r.result.metrics.items()
                               if not isinstance(v, str) and k not in BOOKKEEPING))
    out = {}
    for name in names:
        vals = [np.atleast_1d(np.asarray(r.result.metrics.get(name, np.nan), float)).ravel()
                for r in runs]
        k = max(v.size for v in vals)
        table = np.full((len(runs), k), np.nan)
        for i, v in enumerate(vals):
            table[i, :v.size] = v
        if np.any(np.isfinite(table)):
            out[name] = table
    return out


def _positions(factor: Factor) -> tuple[np.ndarray, list | None]:
    """x of each run and the tick labels for a categorical factor (None if numeric)."""
    if factor.numeric:
        return np.asarray(factor.values, float), None
    levels = factor.levels()
    index = {repr(v): i for i, v in enumerate(levels)}
    x = np.array([index[repr("none" if v is None else v)] for v in factor.values], float)
    return x, [str(v) for v in levels]


def sweep_figures(runs: Sequence[Run], factors: Sequence[Factor] | None = None,
                  ) -> list[ReportFigure]:
    """Metric-against-parameter pages; none when the runs do not differ in any parameter."""
    factors = list(varied_factors(runs) if factors is None else factors)
    if not factors:
        return []
    table = metric_table(runs)
    if not table:
        return []
    names = list(table)
    out = []
    for f in factors:
        others = [g for g in factors if g is not f]
        pages = [names[i:i + _PER_PAGE] for i in range(0, len(names), _PER_PAGE)]
        for p, page in enumerate(pages):
            suffix = f" ({p + 1}/{len(pages)})" if len(pages) > 1 else ""
            out.append(_factor_page(runs, f, others, page, table, suffix, p))
    return out


def _factor_page(runs, factor: Factor, others: Sequence[Factor], names: Sequence[str],
                 table: dict[str, np.ndarray], suffix: str, page: int) -> ReportFigure:
    from matplotlib.lines import Line2D

    x, ticks = _positions(factor)
    keys = [tuple(repr(g.values[i]) for g in others) for i in range(len(runs))]
    groups = list(dict.fromkeys(keys))
    members = {g: np.array([i for i, k in enumerate(keys) if k == g]) for g in groups}
    ncols = 3 if len(names) > 4 else 2
    nrows = int(np.ceil(len(names) / ncols))
    covary = [k for k in factor.keys if k != factor.key]
    subtitle = (f"varies with {factor.key}: " + ", ".join(covary[:4])
                + (" ..." if len(covary) > 4 else "")) if covary else None
    handles, labels = [], []
    if len(groups) > 1:
        for gi, g in enumerate(groups):
            i = members[g][0]
            handles.append(Line2D([], [], color=run_colour(gi), marker="o", ms=3))
            labels.append(", ".join(f"{o.key}={o.values[i]}" for o in others))
    max_k = max(table[name].shape[1] for name in names)
    if max_k > 1:
        for c in range(max_k):
            handles.append(Line2D([], [], color="k", ls=STYLES[c % len(STYLES)]))
            labels.append(f"link {c + 1}")
    fig, axes = new_figure(f"Sweep: metrics against {factor.key}{suffix}", nrows, ncols,
                           runs, subtitle=subtitle, legend=(handles, labels))
    for n_ax, (ax, name) in enumerate(zip(axes, names, strict=False)):
        y = table[name]
        for gi, g in enumerate(groups):
            idx = members[g][np.argsort(x[members[g]], kind="stable")]
            for c in range(y.shape[1]):
                ax.plot(x[idx], y[idx, c], color=run_colour(gi), ls=STYLES[c % len(STYLES)],
                        marker="o", ms=3, lw=1.0)
        if ticks is not None:
            ax.set_xticks(range(len(ticks)), ticks)
        ax.set_title(f"({LETTERS[n_ax]}) {name}", loc="left", fontsize=9, pad=10)
        ax.set_xlabel(axis_label(factor.key, parameter_unit(factor.key)), fontsize=8)
        ax.set_ylabel(axis_label(name, metric_info(name).unit), fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, lw=0.3, alpha=0.6)
    for ax in axes[len(names):]:
        ax.remove()
    return ReportFigure(f"sweep_{_slug(factor.key)}" + (f"_{page + 1}" if suffix else ""),
                        fig, list(runs), "sweep")


def _slug(key: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in key).strip("_")
