"""Run one configuration: build the model, input and controller, integrate, sample outputs.

This is the Python API under ``flexrun simulate``::

    from flexrun import load_config, simulate
    result = simulate(load_config("experiments/paper/model4_bangbang.toml"))
    result.data["outputs/tip_deflection"]        # (N, n) array

:func:`simulate` never writes files; :func:`run_to_store` adds the HDF5 result.
"""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flexrun.analysis.frequencies import pinned_modes
from flexrun.config import Config, config_hash, load_config, run_id
from flexrun.config.schema import DEFLECTION_LIMIT, RATE_LIMIT
from flexrun.errors import ConfigError, FlexrunError, RunTimeout
from flexrun.io.hdf5 import write_result
from flexrun.models.compilation import structure_label
from flexrun.models.compilation import watch as watch_compilation
from flexrun.results.layout import ANALYSIS_UNITS
from flexrun.results.metrics import DEFAULT_SETTLE_BAND, rigid_end_effector, run_metrics
from flexrun.results.record import RunResult
from flexrun.run.analyze import closed_loop_metrics, closed_loop_of, result_analysis
from flexrun.run.build import (
    build_controller,
    build_model,
    build_motion,
    build_reference,
    build_signal,
    check_controller_options,
    model_memo,
)
from flexrun.run.limits import check_run, check_substeps
from flexrun.simulation.disturbances import applied_torques
from flexrun.simulation.integrate import integrate
from flexrun.simulation.prescribed import integrate_prescribed
from flexrun.simulation.sensors import with_sensor
from flexrun.simulation.shaping import apply_shaper
from flexrun.simulation.stability import StepTooLarge, SubSteps, rk4_substeps

__all__ = ["Preflight", "preflight", "simulate", "run_to_store"]


def _feedback(controller, signal, saturation, n):
    if controller.is_open_loop:
        return None
    if saturation is None:
        return controller.feedback
    limit = np.broadcast_to(np.asarray(saturation, float), (n,))

    def saturated(t, x):
        u0 = signal(np.array([t]))[0]
        total = np.clip(u0 + np.asarray(controller.feedback(t, x), float), -limit, limit)
        return total - u0

    return saturated


def _series(model, integ, reference, lengths) -> dict[str, np.ndarray]:
    out = model.sample(integ.x)
    data = {
        "inputs/torque": integ.tau,
        "states/theta": out["theta"], "states/theta_dot": out["theta_dot"],
        "states/alpha": out["alpha"], "states/alpha_dot": out["alpha_dot"],
        "states/q": out["q"], "states/q_dot": out["q_dot"],
        "outputs/tip_deflection": out["tip_deflection"],
        "outputs/joint_deflection": out["joint_deflection"],
        "outputs/end_effector": out["end_effector"],
        "outputs/energy/kinetic": out["kinetic"],
        "outputs/energy/potential": out["potential"],
        "outputs/energy/input_work": out["input_work"],
        "outputs/energy/dissipated": out["dissipated"],
    }
    if model.params.kinematics != "linear":         # docs/model.md, sections 11-12
        data["outputs/tip_axial"] = out["tip_axial"]
    if any(g != 0.0 for g in model.params.gravity):
        data["outputs/energy/gravity"] = out["gravity"]
    if reference is not None:
        pos, vel, _ = reference(integ.t)
        data["reference/theta_d"] = pos
        data["reference/theta_dot_d"] = vel
        data["reference/end_effector_d"] = rigid_end_effector(pos, lengths)
    return data


def _closed_loop_metrics(config: Config, model, controller, reference) -> dict[str, Any]:
    """Poles and margins of a controlled run's loop about its final configuration
    (docs/analysis.md); empty for open loop or when the linearisation cannot be formed."""
    if controller.is_open_loop:
        return {}
    try:
        return closed_loop_metrics(closed_loop_of(config, model, controller, reference))
    except (FlexrunError, ArithmeticError, np.linalg.LinAlgError, ValueError):
        return {}


def _analysis(config: Config, model, controller, reference
              ) -> tuple[dict[str, Any], dict[str, str]]:
    data, pairs = result_analysis(config, model, controller, reference)
    return {**data, "analysis/pairs": pairs}, dict(ANALYSIS_UNITS)


def simulate(config: Config | str | Path, overrides=(), *, allow_large: bool = False,
             analyze: bool = False, compiled: bool = True) -> RunResult:
    """Run one configuration.

    Parameters
    ----------
    config : Config or path
        A validated config, or a TOML file to load (with ``overrides``).
    allow_large : bool
        Skip the limits of :mod:`flexrun.run.limits` (steps, result size).
    analyze : bool
        Also compute the linear analysis of the config (``RunResult.analysis``, written to
        ``/analysis``; docs/analysis.md).
    compiled : bool
        Run a closed loop compiled when the controller provides its law as data
        (:meth:`Controller.compiled_law`; RK4 only); False calls its ``feedback`` from
        Python at every step (the reference path). ``info["closed_loop"]`` says which ran.

    Returns
    -------
    RunResult
        ``status == "failed"`` when the integration blew up or raised; what was computed
        up to then is kept.

    Raises
    ------
    ConfigError
        For a config that cannot run at all (bad controller options, an unstable RK4 step);
        :class:`~flexrun.errors.LimitError` for one over the limits, before any work.
    RunTimeout
        When the caller's wall-time limit expires (nothing is returned then).
    """
    if not isinstance(config, Config):
        config = load_config(config, overrides)
    check_run(config, allow_large)
    start = time.perf_counter()
    model = build_model(config)
    with watch_compilation(structure_label(model)) as compiling:
        run = _prepare(config, model, start, compiled)
        _substeps(run, allow_large)  # the sub-steps count against the step limit
        integ, error = _integrate(run)
        return _finish(run, integ, error, compiling.seconds, analyze=analyze)


@dataclass
class _Run:
    """A run between its preparation and its end (:func:`simulate`, :func:`simulate_batch`)."""

    config: Config
    model: Any
    signal: Any
    reference: Any
    controller: Any
    x0: np.ndarray
    feedback: Any
    law: Any
    start: float
    busy_s: float = 0.0         # time spent on this run alone (batched runs)
    substeps: Any = None        # the RK4 SubSteps of a batched run
    shaper: Any = None          # the input shaper's Impulses ([shaper])
    motion: Any = None          # the prescribed motion ([motion])


def _prepare(config: Config, model, start: float, compiled: bool, spare: bool = False
             ) -> _Run:
    """Signal, reference, controller (with its compiled law when asked), initial state;
    ``spare``: the controller is kept for the run of the config (a pre-check,
    :func:`flexrun.run.build.build_controller`)."""
    signal, reference, shaper = apply_shaper(config, model, build_signal(config, model.n),
                                             build_reference(config), pinned_modes)
    controller = build_controller(config, model, reference, spare=spare)
    ini = config.initial
    x0 = model.pack(ini.theta, ini.alpha, ini.q, ini.theta_dot, ini.alpha_dot, ini.q_dot)
    reads = with_sensor(controller, config, model)   # [sensor]: what the controller reads
    feedback = _feedback(reads, signal, config.controller.saturation, model.n)
    law = None
    if feedback is not None and compiled and config.solver.method == "rk4":
        law = reads.compiled_law()
    motion = build_motion(config, model, signal)
    if motion is not None:
        x0 = motion.start(model, x0)
    return _Run(config, model, signal, reference, controller, x0, feedback, law, start,
                shaper=shaper, motion=motion)


@dataclass(kw_only=True)
class Preflight:
    """What :func:`simulate` would run for a config, found without integrating.

    Attributes
    ----------
    model : Model
        The built model.
    controller : Controller
        The built controller (its options checked by building it: gains, plans, LQR).
        The run of the same config in this process takes this very object (it is built
        once, :func:`flexrun.run.build.build_controller`): do not run it yourself.
    substeps : SubSteps or None
        The RK4 sub-steps the run will take (None for adaptive methods).
    """

    model: Any
    controller: Any
    substeps: SubSteps | None


def preflight(config: Config, *, allow_large: bool = False, model=None) -> Preflight:
    """Every check :func:`simulate` makes before it integrates, in the same order and with
    the same errors: limits, controller options, the model, the input, the reference and
    the controller built, and the RK4 step (the sub-steps it will take, or the refusal).

    Parameters
    ----------
    config : Config
    allow_large : bool
        As :func:`simulate`.
    model : Model, optional
        The model of ``config`` when the caller has built it already (sweep points that
        share one model).

    Raises
    ------
    ConfigError
        Anything :func:`simulate` would refuse with exit code 2.
    """
    check_run(config, allow_large)
    check_controller_options(config)
    model = build_model(config) if model is None else model
    # the controller built here is the one the run of this config in this process takes
    run = _prepare(config, model, time.perf_counter(), compiled=False, spare=True)
    return Preflight(model=model, controller=run.controller,
                     substeps=_substeps(run, allow_large))


def _substeps(run: _Run, allow_large: bool = False) -> SubSteps | None:
    """The RK4 sub-steps of a prepared run; a refused step is a ConfigError on solver.dt,
    sub-steps over the step limit a LimitError (:func:`flexrun.run.limits.check_substeps`)."""
    s = run.config.solver
    if s.method != "rk4":
        return None
    memo = model_memo(run.model)
    key = ("substeps", run.x0.tobytes(), s.dt, s.check_step)
    if memo is not None and key in memo:
        check_substeps(run.config, memo[key], allow_large)
        return memo[key]
    try:
        sub = rk4_substeps(run.model, run.x0, s.dt, s.check_step)
    except StepTooLarge as exc:
        raise ConfigError(str(exc), source=run.config.source, field="solver.dt") from None
    if memo is not None:
        memo[key] = sub
    check_substeps(run.config, sub, allow_large)
    return sub


def _integrate(run: _Run):
    """``(IntegrationResult or None, error or None)``; a StepTooLarge is a ConfigError."""
    config, s = run.config, run.config.solver
    try:
        if run.motion is not None:      # [motion]: the prescribed joints' rows dropped
            integ = integrate_prescribed(run.model, run.x0, s.t_end, run.motion,
                                         method=s.method, dt=s.dt, t_out=s.output_times(),
                                         signal=run.signal, rtol=s.rtol, atol=s.atol,
                                         check_step=s.check_step)
            return _outcome(run, integ)
        integ = integrate(run.model, run.x0, s.t_end, method=s.method, dt=s.dt,
                          t_out=s.output_times(), signal=run.signal, feedback=run.feedback,
                          hold=config.controller.sampling == "zoh", rtol=s.rtol, atol=s.atol,
                          check_step=s.check_step, law=run.law,
                          saturation=config.controller.saturation,
                          applied=applied_torques(config, run.model))
        return _outcome(run, integ)
    except StepTooLarge as exc:
        raise ConfigError(str(exc), source=config.source, field="solver.dt") from None
    except RunTimeout:
        raise
    except FlexrunError as exc:  # a refusal of the model or controller: its message only
        return None, f"{type(exc).__name__}: {exc}"
    except (ArithmeticError, np.linalg.LinAlgError, ValueError) as exc:
        return None, f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"


def _outcome(run: _Run, integ):
    """``(integ, None)`` for a finished run, else ``(integ, why it failed)``."""
    if integ.success:
        return integ, None
    explain = getattr(run.model, "failure_message", None)
    why = explain(integ.x) if explain is not None else None
    return integ, why or integ.message


def _validity(config: Config, model, X, metrics: dict) -> str | None:
    """The validity indicators (docs/model.md, section 14) into ``metrics``; the warning
    line when the linear kinematics is used beyond its range, else None."""
    indicate = getattr(model, "validity", None)
    if indicate is None:
        return None
    ind = indicate(X)
    metrics.update(ind)
    lim = config.metrics
    d_lim = lim.deflection_limit if lim is not None and lim.deflection_limit else DEFLECTION_LIMIT
    r_lim = lim.rate_limit if lim is not None and lim.rate_limit else RATE_LIMIT
    warning = None
    if model.params.kinematics == "linear":
        d, r = ind["max_deflection_ratio"], ind["max_rate_ratio"]
        parts = []
        if np.any(d > d_lim):
            i = int(np.argmax(d))
            parts.append(f"link {i + 1}: max |w|/l = {d[i]:.3g} exceeds the linear model's "
                         f"range ({d_lim:g})")
        if np.any(r > r_lim):
            i = int(np.argmax(r))
            parts.append(f"link {i + 1}: its rate reaches {r[i]:.3g} of its first clamped "
                         f"frequency (limit {r_lim:g})")
        if parts:   # one line; a fast link needs the stiffening, a large deflection "exact"
            remedy = ('use kinematics = "second" or "exact" (centrifugal stiffening)'
                      if np.any(r > r_lim) and not np.any(d > d_lim) else
                      'use kinematics = "exact" (large deflection)' if not np.any(r > r_lim)
                      else 'use kinematics = "exact" (large deflection; "second" for the '
                      'stiffening alone)')
            warning = "; ".join(parts) + "; " + remedy
    metrics["validity_warning"] = int(warning is not None)
    return warning


def _finish(run: _Run, integ, error, compile_s: float, wall_s: float | None = None, *,
            analyze: bool = False) -> RunResult:
    """Outputs, metrics and the RunResult of an integrated run. ``wall_s``: the run's own
    wall time when it was not one block of time (batched runs)."""
    config, model, reference, controller = run.config, run.model, run.reference, run.controller
    lengths = [lk.length for lk in config.links]
    modes = {"beta": model.beta, "omega": model.omega, "phi_tip": model.phi_tip,
             "phi_tip_slope": model.phi_tip_slope}
    if integ is None or len(integ.t) == 0:
        t = np.empty(0)
        data: dict[str, np.ndarray] = {}
        info: dict[str, Any] = {}
    else:
        t = integ.t
        data = _series(model, integ, reference, lengths)
        data.update(controller.series(t))
        if config.disturbance is not None:
            data["inputs/disturbance"] = applied_torques(config, model).signal(t)
        info = {"nfev": integ.nfev, "n_steps": integ.n_steps, "message": integ.message}
        sub = integ.extra.get("substeps")
        if sub is not None:
            info["substeps"] = sub.count
            info["internal_dt"] = sub.internal_dt
            if sub.count > 1:
                info["substep_reason"] = (
                    f"dt = {sub.dt:g} s is above the largest stable RK4 step "
                    f"{sub.dt_max:.3g} s: {sub.count} sub-steps of {sub.internal_dt:.3g} s "
                    "per step (outputs and controller sampling stay on the dt grid)")
    if run.feedback is not None:
        info["closed_loop"] = "compiled" if run.law is not None else "python"
    if run.shaper is not None:
        info["shaper"] = run.shaper
    t_settle = reference.t_d + 0.5 if reference is not None else None
    band = config.metrics.settle_band if config.metrics is not None else DEFAULT_SETTLE_BAND
    metrics = run_metrics(t, data, t_settle, lengths, band) if len(t) else {}
    if len(t):
        metrics.update(controller.metrics(data))
        if run.shaper is not None:
            metrics["shaper_duration"] = run.shaper.duration
        warning = _validity(config, model, integ.x, metrics)
        if warning:
            info["validity_warning"] = warning
        metrics.update(_closed_loop_metrics(config, model, controller, reference))
    analysis, units = _analysis(config, model, controller, reference) if analyze else ({}, {})
    info["compile_time_s"] = compile_s
    if wall_s is None:
        wall_s = time.perf_counter() - run.start - compile_s
    info["wall_time_s"] = wall_s
    return RunResult(config, run_id(config), config_hash(config),
                     "ok" if error is None else "failed", error, t, data, modes, metrics, info,
                     analysis, units)


def run_to_store(config: Config, store: str | Path = "results", *, allow_large: bool = False,
                 analyze: bool = False) -> tuple[RunResult, Path]:
    """Simulate and write ``STORE/<run_id>.h5`` atomically.

    Parameters
    ----------
    config : Config
    store : str or Path
        The result store directory.
    allow_large, analyze : bool
        As :func:`simulate`.

    Returns
    -------
    result : RunResult
    path : Path
        The result file written.
    """
    result = simulate(config, allow_large=allow_large, analyze=analyze)
    path = Path(store) / f"{result.run_id}.h5"
    write_result(result, path)
    return result, path
