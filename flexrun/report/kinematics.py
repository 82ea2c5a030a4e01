"""The kinematics page: one case under the linear, second-order and exact kinematics.

``flexrun report`` draws it for every set of runs (at least two) that differ in
``kinematics`` and in nothing else but their names (docs/model.md, section 15): the same
model, input, controller and solver. One colour per kinematics (linear blue, second orange,
exact green, whatever the run order), one line style per link:

(a) the link angle theta_1 at the hub [rad]; (b) the tip deflections w_i(l_i) [m]; (c) the
tip axial shortening u_i(l_i) [mm] (``/outputs/tip_axial``; zero under "linear", which has
no shortening); (d) the tip deflections minus those of the reference run [mm] (the "exact"
run, else the last of linear, second, exact present); (e) a table per kinematics and link
of the validity indicators (largest tip slope, largest deflection ratio |w|/l, largest rate
ratio, the validity warning) and the largest difference of theta_1 and w_i from the
reference run over the whole run, in % of its range: how far the cheaper model is off.
The reference is drawn broad and light under the others, so curves that agree stay
visible.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from flexrun.report.runs import Run, column, common_words
from flexrun.report.style import (
    PALETTE,
    STYLES,
    Overlay,
    ReportFigure,
    Signal,
    axis_label,
    finish,
    new_figure,
)
from flexrun.util.dotted import flatten

__all__ = ["KINEMATICS", "kinematics_of", "kinematics_sets", "kinematics_figures",
           "validity_rows"]

#: The kinematics in page order, with their colours.
KINEMATICS = ("linear", "second", "exact")
_COLOUR = dict(zip(KINEMATICS, PALETTE[:3], strict=True))
#: Config keys a kinematics set may differ in besides ``kinematics``.
_FREE = ("name", "label", "kinematics", "sweep")
_T = axis_label("time", "s")
#: The validity indicators of the table (result metrics, per link) and their headings.
INDICATORS = (("max_tip_slope", "max tip slope\nmax |v'(l)| [-]"),
              ("max_deflection_ratio", "deflection ratio\nmax |w|/l [-]"),
              ("max_rate_ratio", "rate ratio\n[-]"))


def kinematics_of(run: Run) -> str:
    """The run's kinematics.

    Parameters
    ----------
    run : Run

    Returns
    -------
    str
        ``"linear"``, ``"second"``, ``"exact"`` (``"linear"`` when its config does not set
        it).
    """
    return str(run.config.get("kinematics") or "linear")


def _order(name: str) -> tuple[int, str]:
    return (KINEMATICS.index(name), "") if name in KINEMATICS else (len(KINEMATICS), name)


def kinematics_sets(runs: Sequence[Run]) -> list[list[Run]]:
    """The sets of runs that differ only in ``kinematics`` (and names).

    Parameters
    ----------
    runs : sequence of Run

    Returns
    -------
    list of list of Run
        Each set with at least two kinematics, one run per kinematics (the first given), in
        the order linear, second, exact.
    """
    sets: dict[str, dict[str, Run]] = {}
    for run in runs:
        if not run.config:
            continue
        rest = flatten({k: v for k, v in run.config.items() if k not in _FREE})
        key = repr(sorted(rest.items()))
        sets.setdefault(key, {}).setdefault(kinematics_of(run), run)
    return [[s[k] for k in sorted(s, key=_order)] for s in sets.values() if len(s) >= 2]


def _colour(run: Run, i: int) -> str:
    return _COLOUR.get(kinematics_of(run), PALETTE[(3 + i) % len(PALETTE)])


def _reference(runs: Sequence[Run]) -> Run:
    """The run the others are compared with: the "exact" one, else the last in order."""
    return next((r for r in runs if kinematics_of(r) == "exact"), runs[-1])


def _on(t: np.ndarray, run: Run, y: np.ndarray) -> np.ndarray:
    """Columns of y (run's times) on the times t."""
    if len(run.t) == len(t) and np.array_equal(run.t, t):
        return y
    return np.column_stack([np.interp(t, run.t, y[:, j]) for j in range(y.shape[1])])


def _difference(run: Run, ref: Run, key: str) -> np.ndarray | None:
    """``run``'s dataset ``key`` minus ``ref``'s on ``ref``'s times, (N, n); None when one
    of them lacks it or their widths differ."""
    a, b = run.get(key), ref.get(key)
    if a is None or b is None or a.shape[1:] != b.shape[1:]:
        return None
    return _on(ref.t, run, a.reshape(len(a), -1)) - b.reshape(len(b), -1)


def _range_percent(d: np.ndarray | None, ref: np.ndarray | None) -> np.ndarray | None:
    """``max_t |d| / range(ref)`` [%] per column."""
    if d is None or ref is None:
        return None
    span = np.ptp(ref.reshape(len(ref), -1), axis=0)
    return 100.0 * np.nanmax(np.abs(d), axis=0) / np.where(span > 0, span, 1.0)


def validity_rows(runs: Sequence[Run]) -> tuple[list[str], list[list[str]]]:
    """The table under the panels.

    Parameters
    ----------
    runs : sequence of Run
        One set of :func:`kinematics_sets`.

    Returns
    -------
    head : list of str
        Column headings: kinematics, link, the :data:`INDICATORS`, the validity warning,
        and the largest difference of theta_1 and w_i from the reference run ("exact" when
        among the runs) [% of the reference's range].
    rows : list of list of str
        One row per kinematics and link, as text.
    """
    ref = _reference(runs)
    vs = kinematics_of(ref)
    head = ["kinematics", "link", *(h for _, h in INDICATORS), "validity\nwarning",
            f"Δθ1 vs {vs}\n[% of range]", f"Δw vs {vs}\n[% of range]"]
    th_ref = ref.get("states/theta")
    w_ref = ref.get("outputs/tip_deflection")
    rows = []
    for run in runs:
        m = run.result.metrics
        warn = m.get("validity_warning")
        d_th = _range_percent(_difference(run, ref, "states/theta"), th_ref)
        d_w = _range_percent(_difference(run, ref, "outputs/tip_deflection"), w_ref)
        for i in range(run.n):
            row = [kinematics_of(run) if i == 0 else "", str(i + 1)]
            for name, _ in INDICATORS:
                v = np.atleast_1d(np.asarray(m.get(name, np.nan), float)).ravel()
                row.append(f"{v[i]:.3g}" if i < v.size and np.isfinite(v[i]) else "-")
            row.append("-" if warn is None else ("yes" if float(np.max(warn)) else "no")
                       if i == 0 else "")
            row.append("" if i else "-" if d_th is None else f"{d_th[0]:.3g}")
            row.append("-" if d_w is None or i >= d_w.size else f"{d_w[i]:.3g}")
            rows.append(row)
    return head, rows


def _table(fig, box: list[float], runs: Sequence[Run]) -> None:
    head, rows = validity_rows(runs)
    ax = fig.add_axes(box)
    ax.axis("off")
    widths = np.array([1.2, 0.5, 1.3, 1.3, 1.0, 0.9, 1.3, 1.3])
    tab = ax.table(cellText=rows, colLabels=head, loc="upper center", cellLoc="center",
                   colLoc="center", bbox=[0.0, 0.0, 1.0, 1.0],
                   colWidths=list(widths / widths.sum()))
    tab.auto_set_font_size(False)
    tab.set_fontsize(7.5)
    colour = {kinematics_of(r): _colour(r, i) for i, r in enumerate(runs)}
    current = None
    for r, row in enumerate(rows, start=1):
        current = row[0] or current
        tab[r, 0].get_text().set_color(colour.get(current, "k"))
        tab[r, 0].get_text().set_fontweight("bold")
    for c in range(len(head)):
        tab[0, c].get_text().set_fontweight("bold")
        tab[0, c].set_facecolor("0.92")
        tab[0, c].set_height(2 * tab[1, c].get_height() if rows else 0.2)
    ax.set_title("(e) validity indicators and the difference from the reference",
                 loc="left", fontsize=10, pad=6)


#: Line width by kinematics: the reference ("exact") broad and underneath, the cheaper
#: models narrower on top of it, so where they agree every curve stays visible.
_WIDTH = {"exact": 3.2, "second": 1.3, "linear": 0.9}


def _draw(ax, runs: Sequence[Run], curves, overlay: Overlay) -> None:
    """``curves(run)`` -> (t, Y (N, k)) or None; one colour per run, style per column."""
    for i, run in enumerate(runs):
        got = curves(run)
        if got is None:
            continue
        t, Y = got
        kin = kinematics_of(run)
        for j in range(Y.shape[1]):
            ax.plot(t, Y[:, j], color=overlay.colours[i], ls=STYLES[j % len(STYLES)],
                    lw=_WIDTH.get(kin, 1.2), zorder=3 if kin == "exact" else 4,
                    alpha=0.45 if kin == "exact" else 1.0, solid_capstyle="butt")


def _series(key: str, scale: float = 1.0, columns: slice = slice(None)):
    def curves(run: Run):
        y = run.get(key)
        if y is None and key == "outputs/tip_axial" and kinematics_of(run) == "linear":
            y = np.zeros((len(run.t), run.n))    # not stored: no shortening by definition
        if y is None:
            return None
        return run.t, scale * y.reshape(len(y), -1)[:, columns]
    return curves


def _figure(runs: Sequence[Run], index: int) -> ReportFigure:
    from matplotlib.lines import Line2D

    n = max(r.n for r in runs)
    names = [kinematics_of(r) for r in runs]
    ref = _reference(runs)
    vs = kinematics_of(ref)
    overlay = Overlay("distinct", [_colour(r, i) for i, r in enumerate(runs)])
    legend = ([Line2D([], [], color=c, lw=_WIDTH.get(k, 1.2), alpha=0.45 if k == "exact"
                      else 1.0) for c, k in zip(overlay.colours, names, strict=True)],
              [f"{k} kinematics" + (" (reference)" if k == vs else "") for k in names])
    subject = common_words(runs).rstrip(",;:") or runs[0].base_label
    rows = sum(r.n for r in runs)
    table_h = 0.06 + 0.028 * rows
    fig, axes = new_figure(
        f"Kinematics compared: {subject} ({', '.join(names)})", 2, 2, runs,
        subtitle="the same case under each kinematics (docs/model.md, section 15); one "
                 "colour per kinematics" + (", one line style per link" if n > 1 else ""),
        legend=legend, overlay=overlay, hspace=0.55, bottom_extra=table_h + 0.035,
        caption="(e): rate ratio: the largest rate of the link's base frame over its first "
                "clamped frequency; validity warning: the linear kinematics "
                "ran beyond the range calibrated against \"exact\". Δ: the largest "
                f"difference from the {vs} run over the run, in % of that run's range.")
    links = [Signal(f"link {i + 1}", column("outputs/tip_deflection", i)) for i in range(n)]
    others = [r for r in runs if r is not ref]

    def diff(run):
        d = _difference(run, ref, "outputs/tip_deflection")
        return None if d is None else (ref.t, 1e3 * d)

    panels = [
        ("link angle θ1 at the hub", axis_label("θ1", "rad"),
         _series("states/theta", columns=slice(0, 1)), runs, links[:1]),
        ("tip deflection w(l)", axis_label("tip deflection", "m"),
         _series("outputs/tip_deflection"), runs, links),
        ("tip axial shortening u(l)", axis_label("axial shortening", "mm"),
         _series("outputs/tip_axial", 1e3), runs, links),
        (f"tip deflection minus the {vs} run's", axis_label("Δw", "mm"), diff, others,
         links),
    ]
    for k, (ax, (title, ylabel, curves, drawn, signals)) in enumerate(zip(axes, panels,
                                                                         strict=True)):
        _draw(ax, drawn, curves, Overlay("distinct", [overlay.colours[runs.index(r)]
                                                      for r in drawn]))
        finish(ax, k, title, _T, ylabel, runs, signals, overlay)
    left = axes[2].get_position().x0
    right = axes[3].get_position().x1
    bottom = axes[2].get_position().y0 - 0.075
    _table(fig, [left, bottom - table_h, right - left, table_h], runs)
    name = "kinematics" if index == 0 else f"kinematics_{index + 1}"
    return ReportFigure(name, fig, list(runs), "kinematics")


def kinematics_figures(runs: Sequence[Run]) -> list[ReportFigure]:
    """The kinematics pages of ``runs``.

    Parameters
    ----------
    runs : sequence of Run

    Returns
    -------
    list of ReportFigure
        One page per set of :func:`kinematics_sets` (none when no runs differ in their
        kinematics alone).
    """
    return [_figure(s, i) for i, s in enumerate(kinematics_sets(runs))]
