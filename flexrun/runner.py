"""Run one configuration: build the model, input and controller, integrate, sample outputs.

This is the Python API under ``flexrun simulate``::

    from flexrun import load_config, simulate
    result = simulate(load_config("experiments/paper/model4_bangbang.toml"))
    result.data["outputs/tip_deflection"]        # (N, n) array

:func:`simulate` never writes files; :func:`run_to_store` adds the HDF5 result.
"""

from __future__ import annotations

import json
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flexrun import inputs as _inputs
from flexrun.compilation import structure_label
from flexrun.compilation import watch as watch_compilation
from flexrun.config import Config, config_hash, load_config, run_id
from flexrun.controllers.options import validate_options
from flexrun.errors import ConfigError, FlexrunError, RunTimeout
from flexrun.integrators import StepTooLarge, SubSteps, integrate, rk4_substeps
from flexrun.io.hdf5 import write_result
from flexrun.limits import check_run
from flexrun.metrics import DEFAULT_SETTLE_BAND, rigid_end_effector, run_metrics
from flexrun.registry import UnknownPlugin, controller_registry, input_registry, model_registry

__all__ = ["RunResult", "Preflight", "preflight", "check_controller_options", "build_model",
           "model_key", "MODEL_KEYS",
           "build_signal", "build_reference", "build_controller", "simulate", "simulate_batch",
           "run_to_store"]


@dataclass
class RunResult:
    """Everything one run produced, keyed like the result file.

    Attributes
    ----------
    config : Config
    run_id, config_hash : str
    status : str
        ``"ok"`` or ``"failed"``.
    error : str or None
    time : ndarray, shape (N,)
    data : dict of str to ndarray
        Time series keyed by result-file path (``"states/theta"`` ...).
    modes : dict of str to ndarray
        ``beta``, ``omega``, ``phi_tip``, ``phi_tip_slope``, each (n, n_m).
    metrics : dict
    info : dict
        Solver diagnostics (``nfev``, ``n_steps``, ``message``), ``closed_loop``
        (``"compiled"`` or ``"python"``, closed-loop runs), ``wall_time_s`` (the run,
        without compilation) and ``compile_time_s`` (numba compiling kernels for a new
        structure during the run; 0 when they came from the disk cache) [s].
    analysis : dict of str to ndarray
        The ``/analysis`` datasets (``simulate(..., analyze=True)``, docs/analysis.md) and
        ``"analysis/pairs"``, the transfer pairs in order; empty otherwise.
    analysis_units : dict of str to str
        Their units.
    """

    config: Config
    run_id: str
    config_hash: str
    status: str
    error: str | None
    time: np.ndarray
    data: dict[str, np.ndarray]
    modes: dict[str, np.ndarray]
    metrics: dict[str, Any]
    info: dict[str, Any] = field(default_factory=dict)
    analysis: dict[str, np.ndarray] = field(default_factory=dict)
    analysis_units: dict[str, str] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"


#: The config entries a model is built from (the Model contract: ``from_data`` depends on
#: these alone); runs equal in them share one built model in a process.
MODEL_KEYS = ("links", "joints", "payload", "n_modes", "basis")
#: Models built in this process, by model name and MODEL_KEYS data (oldest first), with
#: what has been found about each (the RK4 sub-steps by initial state and step). A sweep's
#: pre-check fills it before the local workers fork, so they do not build again.
_MODELS: dict[str, tuple[Any, dict]] = {}
_MODELS_MAX = 1024


def model_key(config: Config) -> str:
    """The key of ``config``'s model in the process's model cache."""
    data = config.resolved()
    return json.dumps([config.model, {k: data.get(k) for k in MODEL_KEYS}], sort_keys=True)


def build_model(config: Config):
    """The model plugin named by ``config.model``, built from the config data.

    Built once per distinct model data in a process (:data:`MODEL_KEYS`): a model is not
    changed after it is built (the Model contract), so runs share it.
    """
    key = model_key(config)
    hit = _MODELS.get(key)
    if hit is not None:
        return hit[0]
    try:
        cls = model_registry.get(config.model)
    except UnknownPlugin as exc:
        raise ConfigError(str(exc), source=config.source, field="model") from None
    try:
        model = cls.from_data(config.resolved())
    except FlexrunError as exc:
        raise ConfigError(str(exc), source=config.source, field="model") from None
    while len(_MODELS) >= _MODELS_MAX:
        _MODELS.pop(next(iter(_MODELS)))
    _MODELS[key] = (model, {})
    return model


def _memo(model) -> dict | None:
    """The memo of a model in the cache (``None`` for a model built elsewhere)."""
    for m, memo in reversed(_MODELS.values()):   # the model just built is last
        if m is model:
            return memo
    return None


def build_signal(config: Config, n: int) -> _inputs.InputSignal:
    """The open-loop torque signal of ``config.input`` (the input plugin ``input.type``)."""
    i = config.input
    try:
        cls = input_registry.get(i.type)
    except UnknownPlugin as exc:
        raise ConfigError(str(exc), source=config.source, field="input.type") from None
    return cls.signal(i, n)


def build_reference(config: Config) -> _inputs.Quintic | None:
    r = config.reference
    return None if r is None else _inputs.Quintic(r.theta0, r.thetaf, r.t_d)


def _controller_class(config: Config):
    try:
        return controller_registry.get(config.controller.name)
    except UnknownPlugin as exc:
        raise ConfigError(str(exc), source=config.source, field="controller.name") from None


def _in_config(config: Config, exc: ConfigError) -> ConfigError:
    """``exc`` with the config file as its source (a controller's errors have none)."""
    if exc.source is not None:
        return exc
    return ConfigError(exc.message, source=config.source, field=exc.field, line=exc.line)


def check_controller_options(config: Config) -> None:
    """Check the ``[controller]`` options against the controller's declared ``Options``
    model without building it (what ``flexrun validate`` adds to loading the config).

    Raises
    ------
    ConfigError
        Unknown controller, unknown option, or an option of the wrong type or choice.
    """
    cls = _controller_class(config)
    model = getattr(cls, "Options", None)
    if model is not None:
        try:
            validate_options(model, dict(config.controller.model_extra or {}),
                             config.controller.name)
        except ConfigError as exc:
            raise _in_config(config, exc) from None


def build_controller(config: Config, model, reference):
    """The controller plugin named by ``config.controller.name``."""
    c = config.controller
    cls = _controller_class(config)
    if getattr(cls, "requires_flexible_joints", False) and not np.all(model.flexible):
        raise ConfigError(f"controller {c.name!r} needs flexible joints on every link",
                          source=config.source, field="controller.name")
    options = dict(c.model_extra or {})
    try:
        return cls.from_options(model, options, reference)
    except ConfigError as exc:
        raise _in_config(config, exc) from None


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
    # here, not at the top: flexrun.analysis.api imports this module (an import cycle)
    from flexrun.analysis.api import closed_loop_metrics, closed_loop_of

    try:
        return closed_loop_metrics(closed_loop_of(config, model, controller, reference))
    except (FlexrunError, ArithmeticError, np.linalg.LinAlgError, ValueError):
        return {}


def _analysis(config: Config, model, controller, reference
              ) -> tuple[dict[str, Any], dict[str, str]]:
    # here, not at the top: flexrun.analysis.api imports this module (an import cycle)
    from flexrun.analysis.api import ANALYSIS_UNITS, result_analysis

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
        Skip the limits of :mod:`flexrun.limits` (steps, result size).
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


def _prepare(config: Config, model, start: float, compiled: bool) -> _Run:
    """Signal, reference, controller (with its compiled law when asked), initial state."""
    signal = build_signal(config, model.n)
    reference = build_reference(config)
    controller = build_controller(config, model, reference)
    ini = config.initial
    x0 = model.pack(ini.theta, ini.alpha, ini.q, ini.theta_dot, ini.alpha_dot, ini.q_dot)
    feedback = _feedback(controller, signal, config.controller.saturation, model.n)
    law = None
    if feedback is not None and compiled and config.solver.method == "rk4":
        law = controller.compiled_law()
    return _Run(config, model, signal, reference, controller, x0, feedback, law, start)


@dataclass(kw_only=True)
class Preflight:
    """What :func:`simulate` would run for a config, found without integrating.

    Attributes
    ----------
    model : Model
        The built model.
    controller : Controller
        The built controller (its options checked by building it: gains, plans, LQR).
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
    run = _prepare(config, model, time.perf_counter(), compiled=False)
    return Preflight(model=model, controller=run.controller, substeps=_substeps(run))


def _substeps(run: _Run) -> SubSteps | None:
    """The RK4 sub-steps of a prepared run; a refused step is a ConfigError on solver.dt."""
    s = run.config.solver
    if s.method != "rk4":
        return None
    memo = _memo(run.model)
    key = ("substeps", run.x0.tobytes(), s.dt, s.check_step)
    if memo is not None and key in memo:
        return memo[key]
    try:
        sub = rk4_substeps(run.model, run.x0, s.dt, s.check_step)
    except StepTooLarge as exc:
        raise ConfigError(str(exc), source=run.config.source, field="solver.dt") from None
    if memo is not None:
        memo[key] = sub
    return sub


def _integrate(run: _Run):
    """``(IntegrationResult or None, error or None)``; a StepTooLarge is a ConfigError."""
    config, s = run.config, run.config.solver
    try:
        integ = integrate(run.model, run.x0, s.t_end, method=s.method, dt=s.dt,
                          t_out=s.output_times(), signal=run.signal, feedback=run.feedback,
                          hold=config.controller.sampling == "zoh", rtol=s.rtol, atol=s.atol,
                          check_step=s.check_step, law=run.law,
                          saturation=config.controller.saturation)
        return integ, (None if integ.success else integ.message)
    except StepTooLarge as exc:
        raise ConfigError(str(exc), source=config.source, field="solver.dt") from None
    except RunTimeout:
        raise
    except FlexrunError as exc:  # a refusal of the model or controller: its message only
        return None, f"{type(exc).__name__}: {exc}"
    except (ArithmeticError, np.linalg.LinAlgError, ValueError) as exc:
        return None, f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"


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
    t_settle = reference.t_d + 0.5 if reference is not None else None
    band = config.metrics.settle_band if config.metrics is not None else DEFAULT_SETTLE_BAND
    metrics = run_metrics(t, data, t_settle, lengths, band) if len(t) else {}
    if len(t):
        metrics.update(controller.metrics(data))
        metrics.update(_closed_loop_metrics(config, model, controller, reference))
    analysis, units = _analysis(config, model, controller, reference) if analyze else ({}, {})
    info["compile_time_s"] = compile_s
    if wall_s is None:
        wall_s = time.perf_counter() - run.start - compile_s
    info["wall_time_s"] = wall_s
    return RunResult(config, run_id(config), config_hash(config),
                     "ok" if error is None else "failed", error, t, data, modes, metrics, info,
                     analysis, units)


def simulate_batch(configs, *, allow_large: bool = False, compiled: bool = True,
                   analyze: bool = False, n_threads: int | None = 1) -> list:
    """Run many configurations; those that can share one compiled call are integrated
    together (:mod:`flexrun.batch`).

    Runs share a call when they have the chain structure, the RK4 step, horizon and output
    times, and either no controller or a compiled law with the same sampling (open loop and
    each controller kind apart). Every member's result is exactly :func:`simulate`'s for
    its config (the batched kernels run the same arithmetic), except ``wall_time_s``: its
    own preparation and outputs plus its share of the batch. The rest run one by one.

    Parameters
    ----------
    configs : sequence of Config
    allow_large, compiled, analyze
        As :func:`simulate`.
    n_threads : int, optional
        Threads for a batch (default 1: a sweep worker is one process per core).

    Returns
    -------
    list
        Per config, its :class:`RunResult`, or the exception :func:`simulate` raises for it
        (a ConfigError, a LimitError, ...): one bad member fails alone.
    """
    from flexrun.batch import integrate_batch, integrate_closed_loop_batch, structure_key

    out: list = [None] * len(configs)
    groups: dict[tuple, list[tuple[int, _Run, float]]] = {}
    for i, config in enumerate(configs):
        t0 = time.perf_counter()
        try:
            check_run(config, allow_large)
            model = build_model(config)
            with watch_compilation(structure_label(model)) as compiling:
                run = _prepare(config, model, t0, compiled)
                key = _batch_key(run, structure_key(model))
                if key is not None:
                    run.substeps = _substeps(run)
                    key = key + (run.substeps.count,)
                if key is None:
                    integ, error = _integrate(run)
                    out[i] = _finish(run, integ, error, compiling.seconds, analyze=analyze)
                    continue
            run.busy_s = time.perf_counter() - t0 - compiling.seconds
            groups.setdefault(key, []).append((i, run, compiling.seconds))
        except RunTimeout:
            raise
        except Exception as exc:  # noqa: BLE001 - the member's own failure, as simulate's
            out[i] = exc
    for members in groups.values():
        runs = [r for _, r, _ in members]
        first = runs[0]
        s = first.config.solver
        label = structure_label(first.model)
        try:
            with watch_compilation(label) as compiling:
                t0 = time.perf_counter()
                common = dict(dt=s.dt, t_out=s.output_times(),
                              signals=[r.signal for r in runs], check_step=False,
                              n_threads=n_threads, n_sub=first.substeps.count)
                chains, x0 = [r.model for r in runs], np.stack([r.x0 for r in runs])
                if first.law is None:
                    batch = integrate_batch(chains, x0, s.t_end, **common)
                else:
                    batch = integrate_closed_loop_batch(
                        chains, x0, s.t_end, [r.law for r in runs],
                        hold=first.config.controller.sampling == "zoh",
                        saturation=[r.config.controller.saturation for r in runs], **common)
                share = (time.perf_counter() - t0 - compiling.seconds) / len(runs)
            shared_compile = compiling.seconds / len(runs)
        except RunTimeout:
            raise
        except Exception:  # noqa: BLE001 - e.g. a horizon not a whole number of steps
            batch = None
        for b, (i, run, compile_s) in enumerate(members):
            t0 = time.perf_counter()
            try:
                if batch is None:          # one by one, as simulate does
                    with watch_compilation(label) as compiling:
                        integ, error = _integrate(run)
                    out[i] = _finish(run, integ, error, compile_s + compiling.seconds,
                                     analyze=analyze)
                    continue
                integ = batch.member(b)
                integ.wall_time_s = share
                integ.extra["substeps"] = run.substeps
                error = None if integ.success else integ.message
                with watch_compilation(label) as compiling:
                    res = _finish(run, integ, error, 0.0, 0.0, analyze=analyze)
                res.info["compile_time_s"] = compile_s + shared_compile + compiling.seconds
                res.info["wall_time_s"] = (run.busy_s + share + time.perf_counter() - t0
                                           - compiling.seconds)
                out[i] = res
            except RunTimeout:
                raise
            except Exception as exc:  # noqa: BLE001
                out[i] = exc
    return out


def _batch_key(run: _Run, structure: tuple) -> tuple | None:
    """What runs must share to be integrated in one batched call; None: run it alone."""
    s = run.config.solver
    if s.method != "rk4" or (run.feedback is not None and run.law is None):
        return None
    kind = "open-loop" if run.law is None else run.law.kind
    sampling = run.config.controller.sampling if run.law is not None else ""
    return (structure, kind, sampling, float(s.dt), float(s.t_end),
            np.asarray(s.output_times(), float).tobytes())


def run_to_store(config: Config, store: str | Path = "results", *, allow_large: bool = False,
                 analyze: bool = False) -> tuple[RunResult, Path]:
    """Simulate and write ``STORE/<run_id>.h5`` atomically. Returns the result and the path."""
    result = simulate(config, allow_large=allow_large, analyze=analyze)
    path = Path(store) / f"{result.run_id}.h5"
    write_result(result, path)
    return result, path
