"""``flexrun simulate``, ``validate``, ``info``, ``schema`` and ``plugins``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click
import numpy as np

from flexrun.cli.common import (
    EXIT_FAILED,
    allow_large_option,
    echo,
    handle_errors,
    main,
    store_option,
)
from flexrun.config import json_schema, load_config, run_id
from flexrun.errors import FlexrunError
from flexrun.io.hdf5 import read_result
from flexrun.io.manifest import Manifest
from flexrun.io.store import Store, result_files
from flexrun.registry import controller_registry, input_registry, model_registry
from flexrun.results.catalogue import metric_info
from flexrun.results.metrics import energy_warning
from flexrun.run.limits import wall_time_limit
from flexrun.run.simulate import preflight
from flexrun.run.simulate import simulate as run_simulation

set_option = click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
                          help="Override a config field (dotted path, TOML literal value). "
                               "Repeatable.")


#: Metrics ``simulate`` prints for a tracking run.
_TRACKING_ROWS = ("rms_tracking_error", "max_tracking_error", "final_tracking_error",
                  "max_end_effector_error", "settling_time", "overshoot",
                  "residual_tip_vibration", "max_joint_deflection", "peak_torque", "rms_torque")


def _compile_note(info) -> str:
    """``"; compiling 12.3 s (once per structure)"`` when the run compiled kernels."""
    c = float(info.get("compile_time_s", 0.0))
    return f"; compiling {c:.1f} s (once per structure)" if c > 0 else ""


#: How a NaN of a metric reads where NaN has a meaning (docs/model.md, outputs and metrics).
_NAN_MEANS = {"settling_time": "not settled"}


def _fmt(v, nan: str = "nan") -> str:
    a = np.atleast_1d(np.asarray(v, dtype=float))
    return ", ".join(nan if np.isnan(x) else f"{x:.4g}" for x in a)


def _with_unit(name: str, value) -> str:
    """``"0.004, 0.002 rad"``: the value with its unit from the metric catalogue."""
    if isinstance(value, str):
        return value
    unit = metric_info(name, value).unit
    nan = _NAN_MEANS.get(name, "nan")
    text = _fmt(value, nan)
    if unit and unit != "-" and set(text.split(", ")) != {nan}:
        text += f" {unit}"
    return text


@main.command()
@click.argument("config", type=click.Path(path_type=Path))
@store_option("Result store directory (-o is an alias of --store, kept for older scripts).",
              "-o")
@set_option
@click.option("-q", "--quiet", is_flag=True, help="Print only the result path.")
@click.option("--force", is_flag=True,
              help="Recompute even if the store already holds a good result of this run id.")
@click.option("--timeout", type=click.FloatRange(min=0, min_open=True), metavar="S",
              help="Stop the run after S seconds of wall time (exit 1, nothing written).")
@allow_large_option
@click.option("--analyze", is_flag=True,
              help="Also write the linear analysis (frequencies, zeros, margins) to /analysis "
                   "(docs/analysis.md). A run already in the store is kept unless --force.")
@handle_errors
def simulate(config: Path, store: Path, overrides: tuple[str, ...], quiet: bool, force: bool,
             timeout: float | None, allow_large: bool, analyze: bool) -> None:
    """Simulate one TOML CONFIG into one HDF5 result in the store.

    The run id is a hash of the resolved config: a run already stored "ok" (and readable,
    the check `flexrun sweep` uses) is reported as cached and not recomputed; --force
    recomputes it.
    """
    cfg = load_config(config, overrides)
    st = Store(store)
    rid = run_id(cfg)
    state = None if force else st.status(rid)  # the check the sweep planner uses
    if state is not None and state.ok:
        _print_cached(cfg, rid, st.path(rid), state.metrics, quiet)
        return
    with wall_time_limit(timeout):  # checks the config first: bad input writes nothing
        result = run_simulation(cfg, allow_large=allow_large, analyze=analyze)
    # written under the run's lock, like a sweep job (a sweep's clean-up leaves it alone)
    fresh = not (st.root / ".locks").exists()
    try:
        with st.run_lock(rid):
            path = st.write(result)
    except BaseException:
        if fresh:  # a store that cannot be written keeps nothing of this attempt
            import shutil

            shutil.rmtree(st.root / ".locks", ignore_errors=True)
        raise
    if quiet:
        click.echo(str(path))
    else:
        rows = [("run id", result.run_id), ("result", path), ("status", result.status),
                ("wall time", f"{result.info.get('wall_time_s', 0):.3f} s "
                              f"({result.info.get('nfev', 0)} rhs evaluations)"
                              + _compile_note(result.info))]
        if result.info.get("substeps", 1) > 1:
            rows.append(("rk4 sub-steps", result.info["substep_reason"]))
        _print_rows(rows + _metric_rows(cfg, result.metrics))
    # a failed run's own error says what went wrong; its accuracy is beside the point
    warning = energy_warning(result.metrics) if result.ok else None
    if warning:
        click.echo(f"warning: {warning}", err=True)
    if result.info.get("validity_warning"):
        click.echo(f"warning: {result.info['validity_warning']}", err=True)
    if not result.ok:
        click.echo(f"error: run failed: {result.error.splitlines()[0]}", err=True)
        sys.exit(EXIT_FAILED)


def _metric_rows(cfg, m: dict) -> list[tuple[str, str]]:
    if not m:
        return []
    rows = [("max |tip defl.|", f"{_fmt(m['max_tip_deflection'])} m"),
            ("energy residual", f"{m['energy_residual']:.3g}")]
    if cfg.reference is not None:
        rows += [(key, _with_unit(key, m[key])) for key in _TRACKING_ROWS if key in m]
    return rows


def _print_rows(rows: list[tuple[str, object]]) -> None:
    width = max(19, *(len(label) + 2 for label, _ in rows))
    for label, value in rows:
        click.echo(f"{label + ':':<{width}}{value}")


def _print_cached(cfg, rid: str, path: Path, metrics: dict, quiet: bool) -> None:
    if quiet:
        click.echo(str(path))
        return
    _print_rows([("run id", rid), ("result", path),
                 ("status", "ok (cached: in the store, not recomputed; --force recomputes)"),
                 *_metric_rows(cfg, metrics)])


@main.command()
@click.argument("config", type=click.Path(path_type=Path))
@set_option
@allow_large_option
@handle_errors
def validate(config: Path, overrides: tuple[str, ...], allow_large: bool) -> None:
    """Check a CONFIG without running it: every check ``simulate`` makes before it
    integrates (limits, model, controller built, RK4 step and its sub-steps)."""
    cfg = load_config(config, overrides)
    checked = preflight(cfg, allow_large=allow_large)
    n = len(cfg.links)
    physics = physics_summary(cfg.resolved())
    click.echo(f"{config}: ok ({cfg.label}, {n} link{'s' if n != 1 else ''}, {cfg.n_modes} "
               f"mode{'s' if cfg.n_modes != 1 else ''}"
               f"{'; ' + physics if physics else ''}, run id {run_id(cfg)})")
    sub = checked.substeps
    if sub is not None and sub.count > 1:
        click.echo(f"note: dt = {sub.dt:g} s is above the largest stable RK4 step "
                   f"{sub.dt_max:.3g} s: the run will take {sub.count} sub-steps of "
                   f"{sub.internal_dt:.3g} s per step")


@main.command()
@click.argument("results", nargs=-1, required=True, metavar="RESULT.h5|DIR|RUN_ID|SWEEP_ID...")
@store_option("Result store in which run ids and sweep ids are looked up.")
@handle_errors
def info(results: tuple[str, ...], store: Path) -> None:
    """Summarise results: files, directories, run ids (or unique prefixes) and sweep ids of
    the store."""
    st = Store(store)
    files: list[Path] = []
    for item in results:
        p = st.resolve(item)
        if p.is_dir():
            found = result_files(p)
        elif p.suffix.lower() == ".json":
            found = [f for f in Manifest.read(p)[1] if f.exists()]
        else:
            found = [p]
        if not found:
            from flexrun.errors import StoreError

            raise StoreError(f"{item}: no result files")
        files += found
    for path in files:
        _info_one(path)


def physics_summary(data: dict) -> str:
    """What a resolved config sets beyond the paper's model (docs/model.md, sections
    14-17), as one phrase: ``kinematics exact; gravity [0, -9.81] m/s^2; motion spin-up of
    joint 1``; empty for the paper's model.

    Parameters
    ----------
    data : dict
        A resolved config (:meth:`flexrun.config.Config.resolved`, or a result's stored
        config).

    Returns
    -------
    str
    """
    parts = []
    if data.get("kinematics", "linear") != "linear":
        parts.append(f"kinematics {data['kinematics']}")
    g = data.get("gravity")
    if g and any(v != 0 for v in g):
        parts.append(f"gravity [{', '.join(f'{v:g}' for v in g)}] m/s^2")
    mo = data.get("motion")
    if mo:
        joints = mo["joint"] if isinstance(mo["joint"], list) else [mo["joint"]]
        parts.append(f"motion {mo['type']} of joint{'s' if len(joints) > 1 else ''} "
                     f"{', '.join(map(str, joints))}")
    return "; ".join(parts)


def _info_one(result: Path) -> None:

    r = read_result(result)
    a = r.attrs
    echo(f"{result}")
    for k in ("run_id", "label", "model", "controller", "status", "solver", "created_utc",
              "wall_time_s", "compile_time_s", "flexrun_version"):
        if k in a:
            echo(f"  {k:<16}{a[k]}")
    try:
        physics = physics_summary(r.config_data())
    except (FlexrunError, ValueError):   # an old or damaged config: the rest still shows
        physics = None
    if physics:
        echo(f"  {'physics':<16}{physics}")
    if a.get("error"):
        echo(f"  {'error':<16}{a['error'].splitlines()[0]}")
    t = r.time
    if len(t):
        echo(f"  {'time':<16}{t[0]:g} .. {t[-1]:g} s, {len(t)} samples")
    natural = _natural_frequencies(r)
    if natural is not None:
        pinned, clamped = natural
        echo(f"  {'natural frequencies of the arm [rad/s], at the initial angles:'}")
        echo(f"    {'pinned':<14}{_fmt(pinned)}   (every joint free; as flexrun analyze)")
        echo(f"    {'clamped':<14}{_fmt(clamped)}   (joint 1 held)")
    if "modes/omega" in r:
        echo(f"  {'basis [rad/s]':<16}{_fmt(r['modes/omega'].ravel())}   (assumed-mode basis "
             "of each link alone, clamped with its tip body: not the arm's frequencies)")
    width = max((len(k) for k in r.metrics), default=0) + 2
    for k, v in sorted(r.metrics.items()):
        echo(f"  {k:<{width}}{_with_unit(k, v)}")


def _natural_frequencies(r) -> tuple[np.ndarray, np.ndarray] | None:
    """The arm's undamped natural frequencies [rad/s] (pinned, clamped): from the result's
    ``/analysis`` when it has one, else from its model rebuilt from the stored config and
    linearised at the initial angles; None when the model cannot be rebuilt."""
    keys = ("analysis/pinned/omega_undamped", "analysis/clamped/omega_undamped")
    if all(k in r for k in keys):
        return tuple(np.asarray(r[k], float).ravel() for k in keys)
    # deferred: the analysis package loads only where info shows frequencies (cold start)
    from flexrun.analysis.frequencies import clamped_modes, pinned_modes
    from flexrun.config import parse_config
    from flexrun.errors import FlexrunError
    from flexrun.run.analyze import initial_theta, model_of

    try:
        data = {k: v for k, v in r.config_data().items() if k != "sweep"}
        cfg, model = model_of(parse_config(data, source=str(r.path)))
        th = initial_theta(cfg, model.n)
        return (pinned_modes(model, th, False).omega_undamped,
                clamped_modes(model, th, False).omega_undamped)
    except (FlexrunError, ValueError, AttributeError, np.linalg.LinAlgError):
        return None


@main.command()
@handle_errors
def schema() -> None:
    """Print the JSON schema of a config."""
    click.echo(json.dumps(json_schema(), indent=2))


@main.command()
@handle_errors
def plugins() -> None:
    """List the registered models, controllers and inputs."""
    for reg in (model_registry, controller_registry, input_registry):
        click.echo(f"{reg.group}:")
        for name, source in reg.items():
            click.echo(f"  {name:<20}{source}")
