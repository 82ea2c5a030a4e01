"""Report pages of ``flexrun analyze -o``: frequencies, Bode plots, pole-zero maps, mode
shapes and the closed loop.

Each page is a :class:`flexrun.report.style.ReportFigure` (A4 landscape, units on every
axis) written by the report's own PDF/PNG writers. Matplotlib is imported inside the
functions (cold start of the command line).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from flexrun.analysis.frequencies import clamped_modes, link_deflection, pinned_modes
from flexrun.analysis.linearize import linear_model
from flexrun.errors import StoreError
from flexrun.report.document import write_pdf, write_pngs
from flexrun.report.style import PAGE_SIZE, PALETTE, ReportFigure, axis_label, parameter_unit
from flexrun.run.analyze import closed_loop_of, model_of
from flexrun.version import __version__

__all__ = ["analysis_pages", "write_analysis_report", "output_format", "frequency_response",
           "OUTPUT_UNITS", "phase_deg"]

#: Units of the outputs per unit torque (Bode magnitudes and DC gains).
OUTPUT_UNITS = {"theta": "rad", "alpha": "rad", "joint_deflection": "rad", "tip": "m",
                "ee_x": "m", "ee_y": "m", "q": "sqrt(kg) m"}
PER_PAGE = 4


def _unit(output: str) -> str:
    for k in sorted(OUTPUT_UNITS, key=len, reverse=True):
        if output.startswith(k):
            return OUTPUT_UNITS[k]
    return "-"


def frequency_response(lm, inp: str, out: str, omega: np.ndarray) -> np.ndarray:
    """``G(j omega) = c^T (K - omega^2 M + j omega D)^-1 b``, shape (k,)."""
    s = lm.select([inp], [out])
    b, c = s.B_Q[:, 0], s.C_Q[0]
    return np.array([c @ np.linalg.solve(s.K - w * w * s.M + 1j * w * s.Dq, b)
                     for w in omega])


def phase_deg(g: np.ndarray) -> np.ndarray:
    """Unwrapped phase [deg] of a frequency response, shifted by whole turns so that it
    starts in (-315, 45] deg: the convention that puts a double integrator (or a negative
    real gain reached through two poles at the origin) at -180 deg, not +180."""
    ph = np.degrees(np.unwrap(np.angle(g)))
    if ph.size:
        ph = ph - 360.0 * np.ceil((ph[0] - 45.0) / 360.0)
    return ph


def _page(title: str, subtitle: str, nrows: int, ncols: int, caption: str = "",
          right: float = 0.98):
    from matplotlib.figure import Figure

    fig = Figure(figsize=PAGE_SIZE)
    grid = fig.add_gridspec(nrows, ncols, left=0.07, right=right, top=0.87,
                            bottom=0.12 if caption else 0.09, hspace=0.5,
                            wspace=0.42 if ncols > 2 else 0.25)
    axes = [fig.add_subplot(grid[i, j]) for i in range(nrows) for j in range(ncols)]
    fig.suptitle(title, fontsize=13, y=0.975)
    fig.text(0.5, 0.925, subtitle, ha="center", fontsize=9, color="0.3")
    if caption:
        fig.text(0.08, 0.035, caption, ha="left", fontsize=7.5, color="0.2", wrap=True)
    fig.text(0.01, 0.008, f"flexrun {__version__} analyze", fontsize=6, color="0.35")
    return fig, axes


def _letter(ax, i: int, title: str) -> None:
    ax.set_title(f"({'abcdefghijklmnop'[i]}) {title}", fontsize=9, loc="left")
    ax.grid(True, which="both", lw=0.3, alpha=0.5)


def _x_of(result: dict) -> tuple[np.ndarray, str, list[str] | None]:
    confs = result["configurations"]
    keys = {k for c in confs for k in c.get("sweep", {})}
    if len(keys) == 1:
        key = keys.pop()
        unit = "rad" if key.startswith("theta.") else parameter_unit(key)
        label = f"link angle theta_{int(key.split('.')[1]) + 1}" if key.startswith(
            "theta.") else key
        return np.array([float(c["sweep"][key]) for c in confs]), axis_label(label, unit), None
    ticks = ["[" + ", ".join(f"{v:.3g}" for v in c["theta"]) + "]" for c in confs]
    return np.arange(len(confs), dtype=float), "configuration theta [rad]", ticks


def static_caption(conf: dict) -> str:
    """The static point under gravity of one configuration as a line of text ("" without
    gravity): tip deflections [m], holding torques [N m]."""
    st = conf.get("static")
    if not st:
        return ""
    return ("about the static equilibrium under gravity at theta = ["
            + ", ".join(f"{v:.4g}" for v in conf["theta"]) + "] rad: tip deflection ["
            + ", ".join(f"{v:.4g}" for v in st["tip_deflection"]) + "] m, holding torque ["
            + ", ".join(f"{v:.4g}" for v in st["tau"]) + "] N m")


def _frequency_page(result: dict, subject: str) -> ReportFigure:
    fig, (a, b) = _page(f"Natural frequencies of {subject}", "undamped, rigid-body modes "
                        "removed; pinned: every joint free; clamped: joint 1 held", 1, 2,
                        caption=static_caption(result["configurations"][0]))
    x, xlabel, ticks = _x_of(result)
    confs = result["configurations"]
    for ax, kind, k in ((a, "pinned", 0), (b, "clamped", 1)):
        n_max = max(len(c[kind]["omega_undamped"]) for c in confs)
        for j in range(n_max):
            y = np.array([c[kind]["omega_undamped"][j] if j < len(c[kind]["omega_undamped"])
                          else np.nan for c in confs])
            ax.plot(x, y, "o-" if len(x) < 12 else "-", ms=4, lw=1.2,
                    color=PALETTE[j % len(PALETTE)], label=f"mode {j + 1}")
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(axis_label("natural frequency", "rad/s"))
        if ticks is not None:
            ax.set_xticks(x, ticks, fontsize=7, rotation=20)
            ax.set_xlim(x[0] - 0.5, x[-1] + 0.5)
        ax.legend(fontsize=7, ncol=2, loc="best")
        r = confs[0][kind]["rigid_modes"]
        _letter(ax, k, f"{kind} ({r} rigid mode{'' if r == 1 else 's'} removed)")
    return ReportFigure("frequencies", fig, [], "analysis")


def _omega_grid(conf: dict) -> np.ndarray:
    w = [v for v in conf["pinned"]["omega_undamped"] + conf["clamped"]["omega_undamped"]
         if v > 0]
    lo, hi = (min(w), max(w)) if w else (1.0, 100.0)
    return np.logspace(np.log10(lo) - 1.5, np.log10(hi) + 0.5, 2000)


def _bode_pages(result: dict, lm, subject: str) -> list[ReportFigure]:
    conf = result["configurations"][0]
    pairs = [(t["input"], t["output"]) for t in conf["transfer"]]
    omega = _omega_grid(conf)
    theta = ", ".join(f"{v:.3g}" for v in conf["theta"])
    pages = []
    for p0 in range(0, len(pairs), PER_PAGE):
        chunk = pairs[p0:p0 + PER_PAGE]
        cols = len(chunk)        # as many columns as pairs: no blank half page
        fig, axes = _page(f"Bode plots of {subject}", f"at theta = [{theta}] rad, damping "
                          "included; phase unwrapped, low-frequency phase in (-315, 45] deg "
                          "(a double integrator starts at -180)", 2, cols)
        for k, (i, o) in enumerate(chunk):
            g = frequency_response(lm, i, o, omega)
            mag, ph = axes[k], axes[cols + k]
            if np.max(np.abs(g)) <= 1e-12 * max(1.0, np.max(np.abs(lm.C_Q))):
                for ax in (mag, ph):
                    ax.text(0.5, 0.5, "identically zero\nat this configuration",
                            ha="center", va="center", transform=ax.transAxes, fontsize=9)
                    ax.set_xscale("log")
                    ax.set_xlim(omega[0], omega[-1])
            else:
                mag.semilogx(omega, 20 * np.log10(np.abs(g)), lw=1.0)
                ph.semilogx(omega, phase_deg(g), lw=1.0, color=PALETTE[1])
            mag.set_ylabel(axis_label("magnitude", f"dB re 1 {_unit(o)}/(N m)"))
            ph.set_ylabel(axis_label("phase", "deg"))
            for ax in (mag, ph):
                ax.set_xlabel(axis_label("frequency", "rad/s"))
            _letter(mag, 2 * k, f"{i} -> {o}: magnitude")
            _letter(ph, 2 * k + 1, f"{i} -> {o}: phase")
        pages.append(ReportFigure(f"bode_{p0 // PER_PAGE + 1}", fig, [], "analysis"))
    return pages


def _pz(ax, poles, zeros, letter: int, title: str) -> None:
    p = np.array([complex(*v) for v in poles]) if len(poles) else np.empty(0)
    z = np.array([complex(*v) for v in zeros]) if len(zeros) else np.empty(0)
    if len(p):
        ax.scatter(p.real, p.imag, marker="x", s=30, color=PALETTE[0], label="poles",
                   zorder=3)
    rhp = z.real > 1e-6 * np.abs(z) if len(z) else np.zeros(0, bool)
    if np.any(~rhp):
        ax.scatter(z[~rhp].real, z[~rhp].imag, marker="o", s=30, facecolors="none",
                   edgecolors=PALETTE[2], label="zeros", zorder=3)
    if np.any(rhp):
        ax.scatter(z[rhp].real, z[rhp].imag, marker="o", s=30, facecolors="none",
                   edgecolors=PALETTE[3], lw=1.5, label="RHP zeros (NMP)",
                   zorder=3)
    ax.set_xscale("symlog", linthresh=1.0)
    ax.set_yscale("symlog", linthresh=1.0)
    pts = np.concatenate([p, z])
    if len(pts):
        xr = 2.0 * max(float(np.max(np.abs(pts.real))), 10.0)
        yr = 2.0 * max(float(np.max(np.abs(pts.imag))), 10.0)
        ax.set_xlim(-xr, xr)
        ax.set_ylim(-yr, yr)
        for lim, setter in ((xr, ax.set_xticks), (yr, ax.set_yticks)):
            top = int(np.floor(np.log10(lim)))
            dec = [10.0**k for k in range(top % 2, top + 1, 2)]
            setter([-d for d in dec[::-1]] + [0.0] + dec)
    else:
        ax.set_xlim(-10, 10)
        ax.set_ylim(-10, 10)
        ax.text(0.5, 0.5, "no poles or zeros\n(identically zero)", ha="center",
                va="center", transform=ax.transAxes, fontsize=9)
    ax.axvline(0, color="0.4", lw=0.6)
    ax.axhline(0, color="0.4", lw=0.6)
    ax.set_xlabel(axis_label("Re s (symlog)", "1/s"))
    ax.set_ylabel(axis_label("Im s (symlog)", "1/s"))
    _letter(ax, letter, title)


def _pz_legend(fig) -> None:
    """One legend of the markers for the page, in the right margin (never clipped)."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], ls="", marker="x", color=PALETTE[0]),
               Line2D([], [], ls="", marker="o", mfc="none", color=PALETTE[2]),
               Line2D([], [], ls="", marker="o", mfc="none", mew=1.5, color=PALETTE[3])]
    fig.legend(handles, ["poles", "zeros", "RHP zeros\n(non-minimum\nphase)"], fontsize=8,
               loc="upper left", bbox_to_anchor=(0.845, 0.87), frameon=False,
               borderaxespad=0.0)


def _pz_pages(result: dict, subject: str) -> list[ReportFigure]:
    conf = result["configurations"][0]
    tr = conf["transfer"]
    theta = ", ".join(f"{v:.3g}" for v in conf["theta"])
    pages = []
    for p0 in range(0, len(tr), PER_PAGE):
        chunk = tr[p0:p0 + PER_PAGE]
        rows = 1 if len(chunk) <= 2 else 2
        fig, axes = _page(f"Pole-zero maps of {subject}", f"at theta = [{theta}] rad, "
                          "minimal realisation of each pair; symmetric-log axes (linear "
                          "within +-1 1/s)", rows, 2, right=0.82)
        _pz_legend(fig)
        for k, t in enumerate(chunk):
            dc = ("none" if t["dc_gain"] is None
                  else f"{t['dc_gain']:.3g} {_unit(t['output'])}/(N m)")
            _pz(axes[k], t["poles"], t["zeros"], k,
                f"{t['input']} -> {t['output']} (DC gain {dc})")
        for ax in axes[len(chunk):]:
            ax.set_visible(False)
        pages.append(ReportFigure(f"pole_zero_{p0 // PER_PAGE + 1}", fig, [], "analysis"))
    return pages


def _mode_page(chain, conf: dict, subject: str, count: int = 4) -> ReportFigure:
    theta = conf["theta"]
    fig, axes = _page(f"Mode shapes of {subject}", f"elastic deflection w_i(x) of each link "
                      f"in its own frame, at theta = [{', '.join(f'{v:.3g}' for v in theta)}]"
                      " rad; each mode scaled to max |w| = 1 over the chain", 2, chain.n)
    x = np.linspace(0.0, 1.0, 201)
    lengths = [lk.length for lk in chain.params.links]
    for row, (kind, modes) in enumerate((("pinned", pinned_modes(chain, theta, False)),
                                         ("clamped", clamped_modes(chain, theta, False)))):
        for j in range(min(count, len(modes.omega_undamped))):
            w = link_deflection(chain, modes.shapes[j], x)
            w = w / max(np.max(np.abs(w)), 1e-300)
            for i in range(chain.n):
                ax = axes[row * chain.n + i]
                ax.plot(x * lengths[i], w[i], color=PALETTE[j],
                        label=f"mode {j + 1}: {modes.omega_undamped[j]:.4g} rad/s")
        for i in range(chain.n):
            ax = axes[row * chain.n + i]
            ax.set_xlabel(axis_label(f"position along link {i + 1}", "m"))
            ax.set_ylabel(axis_label("deflection (scaled)", "-"))
            ax.legend(fontsize=6.5, loc="best")
            _letter(ax, row * chain.n + i, f"{kind}: link {i + 1}")
    return ReportFigure("mode_shapes", fig, [], "analysis")


def _closed_loop_page(result: dict, model, config, subject: str) -> ReportFigure:
    cl = result["closed_loop"]
    loop = closed_loop_of(config, model)
    n = len(cl["loops"])
    fig, axes = _page(f"Closed loop of {subject} ({cl['controller']})",
                      f"linearised about theta_f = [{', '.join(f'{v:.3g}' for v in cl['theta'])}]"
                      f" rad; max Re {cl['max_real']:.3g} 1/s; loops broken at each torque "
                      "input, the others closed", 2, n + 1)
    _pz(axes[0], cl["poles"], [], 0, "closed-loop poles")
    slow = np.array([complex(*v) for v in cl["poles"]])
    slow = slow[np.abs(slow) <= 10 * max(np.min(np.abs(slow)), 1e-3)]
    z = axes[n + 1]
    z.scatter(slow.real, slow.imag, marker="x", s=30, color=PALETTE[0])
    z.axvline(0, color="0.4", lw=0.6)
    z.axhline(0, color="0.4", lw=0.6)
    z.set_xlabel(axis_label("Re s", "1/s"))
    z.set_ylabel(axis_label("Im s", "1/s"))
    _letter(z, 1, "slowest closed-loop poles (linear axes)")
    for i, m in enumerate(loop.loops):
        d = cl["loops"][i]
        lo = max(1e-2, 0.05 * min(v for v in (d["gain_crossover"], d["phase_crossover"],
                                                1.0) if v))
        omega = np.logspace(np.log10(lo), 4, 2000)
        g = m.response(omega)
        mag, ph = axes[1 + i], axes[n + 2 + i]
        mag.semilogx(omega, 20 * np.log10(np.maximum(np.abs(g), 1e-300)), lw=1.0)
        mag.axhline(0, color="0.4", lw=0.6)
        ph.semilogx(omega, phase_deg(g), lw=1.0, color=PALETTE[1])
        ph.axhline(-180, color="0.4", lw=0.6)
        gm = "inf" if d["gain_margin_db"] is None else f"{d['gain_margin_db']:.3g} dB"
        pm = "inf" if d["phase_margin_deg"] is None else f"{d['phase_margin_deg']:.3g} deg"
        if d["gain_crossover"]:
            for ax in (mag, ph):
                ax.axvline(d["gain_crossover"], color=PALETTE[2], lw=0.8, ls="--")
        if d["phase_crossover"]:
            for ax in (mag, ph):
                ax.axvline(d["phase_crossover"], color=PALETTE[3], lw=0.8, ls=":")
        mag.set_ylabel(axis_label(f"|L{i + 1}|", "dB"))
        ph.set_ylabel(axis_label("phase of L", "deg"))
        for ax in (mag, ph):
            ax.set_xlabel(axis_label("frequency", "rad/s"))
        _letter(mag, 2 + 2 * i, f"loop at {m.input}: GM {gm}, PM {pm}")
        bw = "-" if d["bandwidth"] is None else f"{d['bandwidth']:.3g} rad/s"
        _letter(ph, 3 + 2 * i, f"loop at {m.input}: phase (bandwidth {bw})")
    return ReportFigure("closed_loop", fig, [], "analysis")


def analysis_pages(config, model, result: dict) -> list[ReportFigure]:
    """Every page for an analysis ``result`` of ``config`` (built ``model``)."""
    # the one free text on the pages: a literal "$" (mathtext is on for the tick labels)
    subject = config.label.replace("$", r"\$")
    conf = result["configurations"][0]
    lm = linear_model(model, conf["theta"])
    pages = [_frequency_page(result, subject)]
    if conf["transfer"]:
        pages += _bode_pages(result, lm, subject) + _pz_pages(result, subject)
    pages.append(_mode_page(model, conf, subject))
    if "closed_loop" in result:
        pages.append(_closed_loop_page(result, model, config, subject))
    return pages


def output_format(output: Path, fmt: str | None) -> str:
    """``"pdf"`` or ``"png"`` for ``-o output [--format fmt]``.

    Raises
    ------
    StoreError
        A directory given for a PDF, or an existing file for PNG pages.
    """
    output = Path(output)
    fmt = fmt or ("pdf" if output.suffix.lower() == ".pdf" else "png")
    if fmt == "pdf" and output.is_dir():
        raise StoreError(f"{output}: is a directory; give a .pdf file or --format png")
    if fmt == "png" and output.exists() and not output.is_dir():
        raise StoreError(f"{output}: exists and is not a directory (--format png)")
    return fmt


def write_analysis_report(config, overrides: Sequence[str], result: dict, output: Path,
                 fmt: str | None = None) -> Path:
    """Write the pages to ``output`` (a .pdf, or a directory of PNGs); returns the path."""
    cfg, model = model_of(config, overrides)
    output = Path(output)
    fmt = output_format(output, fmt)
    pages = analysis_pages(cfg, model, result)
    try:
        if fmt == "pdf":
            write_pdf(pages, output)
        else:
            write_pngs(pages, output)
    except OSError as exc:
        raise StoreError(f"{output}: cannot be written ({exc.strerror or exc})") from None
    return output
