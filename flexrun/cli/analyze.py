"""``flexrun analyze``: linear models, natural frequencies, zeros and margins of a config."""

from __future__ import annotations

import json
import zlib
from pathlib import Path

import click
import numpy as np

from flexrun.cli.common import handle_errors, main
from flexrun.cli.simulate import set_option
from flexrun.errors import ConfigError, StoreError
from flexrun.run.analyze import analyze as run_analysis
from flexrun.run.analyze import parse_at

#: Most configurations one ``analyze`` call linearises (``--at`` values times the
#: ``--sweep-at`` values): each is a linearisation and an eigen/zero analysis.
MAX_CONFIGURATIONS = 1000
#: Largest link angle accepted [rad]: beyond it sin/cos lose every digit (angles are
#: periodic: give them in one turn or a few).
MAX_ANGLE = 1000.0


def _check_angles(values, source: str) -> None:
    for v in values:
        if not isinstance(v, int | float) or isinstance(v, bool):
            continue  # not an angle at all: the analysis names what is wrong
        if not np.isfinite(v) or abs(v) > MAX_ANGLE:
            raise ConfigError(f"link angle {v!r} rad is not within +-{MAX_ANGLE:g} rad",
                              source=source)


def _c(z) -> str:
    re_, im = z
    if abs(im) <= 1e-9 * max(abs(re_), 1e-300):
        return f"{re_:.4g}"
    return f"{re_:.4g}{'+' if im >= 0 else '-'}{abs(im):.4g}j"


def _rigid(k: int) -> str:
    return f"{k} rigid mode{'' if k == 1 else 's'}"


def _zeros_text(zs: list) -> str:
    shown = [z for z in zs if z[1] >= 0 or abs(z[1]) <= 1e-9 * abs(z[0])]   # one per pair
    return ", ".join(_c(z) + (" (pair)" if abs(z[1]) > 1e-9 * abs(z[0]) else "")
                     for z in shown) or "none"


def _print_static(st: dict) -> None:
    """The static equilibrium under gravity the linear model is about (docs/model.md, 14)."""
    click.echo("  static equilibrium under gravity (the linear model is about it):")
    click.echo(f"    tip deflection [m]    {', '.join(f'{v:.4g}' for v in st['tip_deflection'])}")
    click.echo(f"    holding torque [N m]  {', '.join(f'{v:.4g}' for v in st['tau'])}")
    q = "; ".join(", ".join(f"{v:.4g}" for v in row) for row in st["q"])
    click.echo(f"    q* (per link)         [{q}]")


def _print_text(result: dict) -> None:
    for note in result.get("notes", ()):
        click.echo(f"note: {note}")
    for conf in result["configurations"]:
        th = ", ".join(f"{v:.4g}" for v in conf["theta"])
        head = f"theta = [{th}] rad"
        if conf.get("sweep"):
            head += "   (" + ", ".join(f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}"
                                       for k, v in conf["sweep"].items()) + ")"
        click.echo(head)
        if conf.get("static"):
            _print_static(conf["static"])
        p, c = conf["pinned"], conf["clamped"]
        click.echo(f"  pinned  [rad/s]   {', '.join(f'{w:.4g}' for w in p['omega_undamped'])}"
                   f"   ({_rigid(p['rigid_modes'])} removed)")
        pairs = list(zip(p["omega"], p["zeta"], strict=True))
        osc = [(w, z) for w, z in pairs if z < 1.0 - 1e-9]
        real = [w for w, z in pairs if z >= 1.0 - 1e-9]
        click.echo("          damped    " + (", ".join(
            f"{w:.4g} (zeta {z:.3g})" for w, z in osc) or "none"))
        if real:
            click.echo("          overdamped (real poles, zeta = 1)   "
                       + ", ".join(f"{w:.4g}" for w in real))
        click.echo(f"  clamped [rad/s]   {', '.join(f'{w:.4g}' for w in c['omega_undamped'])}"
                   + (f"   ({_rigid(c['rigid_modes'])} removed)" if c["rigid_modes"] else ""))
        for t in conf["transfer"]:
            dc = "none (pole at 0)" if t["dc_gain"] is None else f"{t['dc_gain']:.4g}"
            zero = t["order"] == 0 and not t["zeros"] and not t["dc_gain"]
            flag = ("identically zero here (no phase character)" if zero
                    else "NON-MINIMUM PHASE" if t["nonminimum_phase"] else "minimum phase")
            click.echo(f"  {t['input']} -> {t['output']}: order {t['order']}, DC gain {dc}, "
                       f"{flag}")
            click.echo(f"      zeros [1/s]: {_zeros_text(t['zeros'])}")
    cl = result.get("closed_loop")
    if cl:
        click.echo(f"closed loop ({cl['controller']}) about theta = "
                   f"[{', '.join(f'{v:.4g}' for v in cl['theta'])}] rad: "
                   f"max Re {cl['max_real']:.4g} 1/s, "
                   f"{'stable' if cl['stable'] else 'UNSTABLE'}")
        for m in cl["loops"]:
            gm = "inf" if m["gain_margin_db"] is None else f"{m['gain_margin_db']:.3g} dB"
            pm = "inf" if m["phase_margin_deg"] is None else f"{m['phase_margin_deg']:.3g} deg"
            bw = "-" if m["bandwidth"] is None else f"{m['bandwidth']:.4g} rad/s"
            click.echo(f"  loop broken at {m['input']}: gain margin {gm}, phase margin {pm}, "
                       f"bandwidth {bw}")


@main.command()
@click.argument("config", type=click.Path(dir_okay=False, path_type=Path))
@set_option
@click.option("--at", "at", multiple=True, metavar="'theta=[...]'",
              help="Link angles [rad] to analyse at (TOML list, one per link). Repeatable; "
                   "default the config's initial angles.")
@click.option("--pair", "pairs", multiple=True, metavar="INPUT:OUTPUT",
              help="Transfer function to analyse, e.g. tau1:ee_y (outputs theta{i}, "
                   "alpha{i}, tip{i}, joint_deflection{i}, ee_x, ee_y, q{i}_{j}). "
                   "Repeatable; default every tau_i to theta_i, tip_i, ee_x, ee_y.")
@click.option("--sweep-at", "sweep_at", metavar="KEY=VALUES",
              help="Repeat over values in the sweep grammar: theta.K (link angle K, "
                   "0-based) or a config field, e.g. 'theta.1=linspace(0,3.14,31)' or "
                   "'payload.mass=linspace(0,0.5,6)'.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
@click.option("-o", "--output", type=click.Path(path_type=Path),
              help="Write report pages: a .pdf file, or a directory with --format png.")
@click.option("--format", "fmt", type=click.Choice(["pdf", "png"]), default=None,
              help="Page format (default: pdf for a .pdf name, else png into a directory).")
@handle_errors
def analyze(config: Path, overrides: tuple[str, ...], at: tuple[str, ...],
            pairs: tuple[str, ...], sweep_at: str | None, as_json: bool,
            output: Path | None, fmt: str | None) -> None:
    """Linear analysis of CONFIG: pinned and clamped natural frequencies, poles and zeros of
    the torque-to-output transfer functions (non-minimum phase flagged), and for a
    controlled config the closed-loop poles and margins (docs/analysis.md)."""
    if output is not None:
        # deferred: the analysis pages (report package, matplotlib) load only with -o (cold start)
        from flexrun.report.analysis_pages import output_format

        fmt = output_format(output, fmt)       # refuse a bad -o before any work
    thetas = [parse_at(a) for a in at] or None
    for a, th in zip(at, thetas or [], strict=False):
        _check_angles(th, f"--at {a}")
    sweep = None
    if sweep_at:
        # deferred: the sweeps package loads only for sweep commands and --sweep-at (cold start)
        from flexrun.sweeps.grammar import parse_param

        axis = parse_param(sweep_at)
        if not axis.discrete:
            raise ConfigError("needs discrete values (a list, range, linspace, ...)",
                              source=f"--sweep-at {sweep_at}")
        n = len(axis.values) * max(1, len(at))
        if n > MAX_CONFIGURATIONS:
            raise ConfigError(f"{n:,} configurations to analyse, over the limit of "
                              f"{MAX_CONFIGURATIONS:,}; use fewer values",
                              source=f"--sweep-at {sweep_at}")
        if axis.key.startswith("theta."):
            _check_angles(axis.values, f"--sweep-at {sweep_at}")
        sweep = (axis.key, list(axis.values))
    if len(at) > MAX_CONFIGURATIONS:
        raise ConfigError(f"{len(at):,} --at values, over the limit of {MAX_CONFIGURATIONS:,}",
                          source="--at")
    try:
        result = run_analysis(config, thetas, list(pairs) or None, overrides, sweep)
    except np.linalg.LinAlgError as exc:
        raise ConfigError(f"the linearisation cannot be analysed ({exc})",
                          source=str(config)) from None
    if as_json:
        click.echo(json.dumps(result, indent=1, allow_nan=False))
    else:
        _print_text(result)
    if output is not None:
        # deferred: the analysis pages (report package, matplotlib) load only with -o (cold start)
        from flexrun.report.analysis_pages import write_analysis_report

        try:
            written = write_analysis_report(config, overrides, result, output, fmt)
        except zlib.error as exc:  # a write refused inside the PDF's compressed stream
            cause = exc.__context__
            while cause is not None and not isinstance(cause, OSError):
                cause = cause.__context__
            raise StoreError.cannot_write(output, cause or exc) from None
        click.echo(f"report: {written}", err=as_json)

