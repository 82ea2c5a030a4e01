"""Builders: a config's model (cached per distinct model data in a process), input signal,
reference and controller. What :mod:`flexrun.run.simulate`, the analysis and the report
pages build from a config."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from flexrun.config import Config
from flexrun.controllers.design import ReducedDesign
from flexrun.controllers.options import validate_options
from flexrun.errors import ConfigError, FlexrunError
from flexrun.registry import UnknownPlugin, controller_registry, input_registry, model_registry
from flexrun.simulation import inputs as _inputs
from flexrun.simulation import prescribed as _prescribed

__all__ = ["MODEL_KEYS", "model_key", "build_model", "model_memo", "hold_model",
           "release_model", "build_signal", "build_reference", "check_controller_options",
           "build_design", "build_controller", "build_motion"]


#: The config entries a model is built from (the Model contract: ``from_data`` depends on
#: these alone); runs equal in them share one built model in a process.
MODEL_KEYS = ("links", "joints", "payload", "n_modes", "basis", "gravity", "kinematics")
#: Models built in this process, by model name and MODEL_KEYS data (oldest first), with
#: what has been found about each (the RK4 sub-steps by initial state and step). A sweep's
#: pre-check fills it before the local workers fork, so they do not build again.
_MODELS: dict[str, tuple[Any, dict]] = {}
_MODELS_MAX = 1024
#: How many built models a process keeps (:data:`_MODELS`), besides the held ones.
MODELS_MAX = _MODELS_MAX
#: Models held for runs still to come in this process (:func:`hold_model`), out of
#: :data:`_MODELS` (never evicted) until their last run releases them: ``key: [model,
#: memo, holds, estimated bytes]``.
_HELD: dict[str, list] = {}
#: What the held models may take at most [bytes, estimated] (:func:`hold_model`).
HELD_BYTES = 256 * 2**20
_held = {"holder": None, "bytes": 0}
#: The memo of every model in either cache, by the model's identity.
_MEMOS: dict[int, tuple[Any, dict]] = {}
#: Estimated bytes of a model and of a controller, by type and size (:func:`_footprint`).
_FOOTPRINTS: dict[tuple, int] = {}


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
    hit = _MODELS.get(key) or _HELD.get(key)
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
    _check_physics(config, model)
    _cache(key, model, {})
    return model


def _cache(key: str, model, memo: dict) -> None:
    """Put a model and its memo in :data:`_MODELS` (the newest), the oldest out."""
    while len(_MODELS) >= _MODELS_MAX:
        old = _MODELS.pop(next(iter(_MODELS)))
        _MEMOS.pop(id(old[0]), None)
    _MODELS[key] = (model, memo)
    _MEMOS[id(model)] = (model, memo)


def hold_model(config: Config, holder: Any) -> bool:
    """Keep the model of ``config`` built in this process (by :func:`build_model`, with
    its memo: RK4 sub-steps, a spare controller) until :func:`release_model`.

    A sweep's pre-check on a worker holds the model of every point it checked, so the
    point's run there builds nothing again however many points the worker checked
    (:data:`MODELS_MAX` bounds the other models). A point held twice (two points of one
    model) is released twice. Held models take at most :data:`HELD_BYTES` (estimated);
    a hold for another ``holder`` (a new sweep run) first releases every hold of the
    previous one, so a long-lived worker keeps nothing a finished run held.

    Parameters
    ----------
    config : Config
    holder : hashable
        Who holds (one sweep run's token).

    Returns
    -------
    bool
        Held; False when the model is not in the cache or the budget is spent (its run
        then builds it again if it was evicted meanwhile).
    """
    if holder != _held["holder"]:
        for key in list(_HELD):
            _unhold(key)
        _held["holder"] = holder
    key = model_key(config)
    entry = _HELD.get(key)
    if entry is not None:
        entry[2] += 1
        return True
    hit = _MODELS.get(key)
    if hit is None:
        return False
    size = _footprint(hit[0]) + sum(_footprint(c) for c in hit[1].get("controllers", {}).values())
    if _held["bytes"] + size > HELD_BYTES:
        return False
    del _MODELS[key]
    _HELD[key] = [hit[0], hit[1], 1, size]
    _held["bytes"] += size
    return True


def release_model(config: Config) -> None:
    """One hold of the model of ``config`` released (:func:`hold_model`); the last puts it
    back among the cached models (the newest). Nothing when it is not held here."""
    if not _HELD:
        return
    key = model_key(config)
    entry = _HELD.get(key)
    if entry is not None:
        entry[2] -= 1
        if entry[2] <= 0:
            _unhold(key)


def _unhold(key: str) -> None:
    model, memo, _, size = _HELD.pop(key)
    _held["bytes"] -= size
    if key not in _MODELS:
        _cache(key, model, memo)


def _footprint(obj) -> int:
    """The estimated bytes of a model or controller: its numpy arrays (found through its
    attributes, lists, tuples and dicts, four levels deep) and 8 kB for its Python objects;
    measured once per type and size (``n_dof``), equal for the points of one structure."""
    key = (type(obj), getattr(obj, "n_dof", None))
    size = _FOOTPRINTS.get(key)
    if size is None:
        size = _FOOTPRINTS[key] = 8192 + _array_bytes(obj, 4, set())
    return size


def _array_bytes(obj, depth: int, seen: set) -> int:
    if id(obj) in seen or depth < 0:
        return 0
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        return obj.nbytes
    if isinstance(obj, dict):
        items = obj.values()
    elif isinstance(obj, list | tuple):
        items = obj
    else:
        items = getattr(obj, "__dict__", {}).values()
    return sum(_array_bytes(v, depth - 1, seen) for v in items)


def _check_physics(config: Config, model) -> None:
    """Refuse a model plugin that does not build the ``gravity`` and ``kinematics`` the
    config asks for (its ``params`` say what it built; a plugin whose params have no such
    entries is taken as the paper's model: no gravity, linear kinematics), rather than run
    the paper's model under a config that says otherwise.

    Raises
    ------
    ConfigError
        On ``kinematics`` or ``gravity``, naming the model.
    """
    params = getattr(model, "params", None)
    built = getattr(params, "kinematics", "linear")
    wanted = config.kinematics or "linear"
    if built != wanted:
        raise ConfigError(f"model {config.model!r} does not implement kinematics "
                          f"{wanted!r} (it built {built!r})", source=config.source,
                          field="kinematics")
    g = tuple(float(v) for v in getattr(params, "gravity", (0.0, 0.0)))
    if g != tuple(float(v) for v in (config.gravity or (0.0, 0.0))):
        raise ConfigError(f"model {config.model!r} does not implement gravity (it built "
                          f"{list(g)})", source=config.source, field="gravity")


def model_memo(model) -> dict | None:
    """The memo of a model in the cache or held (``None`` for a model built elsewhere)."""
    hit = _MEMOS.get(id(model))
    return hit[1] if hit is not None and hit[0] is model else None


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


def build_design(config: Config, model):
    """The model the controller is designed on: ``model`` itself without
    ``[controller.design]``, else the design's (built once per distinct design data, as
    every model, :func:`build_model`)."""
    try:
        design = config.design_config()
    except ValueError as exc:
        raise ConfigError(str(exc), source=config.source) from None
    return model if design is None else build_model(design)


def _spare_key(config: Config) -> str:
    """What a controller is built from, besides its model: the config but its solver."""
    data = config.resolved()
    return json.dumps({k: v for k, v in data.items() if k not in ("solver", "name", "sweep")},
                      sort_keys=True)


#: Spare controllers a model's memo holds at most (:func:`build_controller`).
SPARES_MAX = 64


def build_controller(config: Config, model, reference, *, spare: bool = False):
    """The controller plugin named by ``config.controller.name``, built on the design model
    (:func:`build_design`) and run on ``model``.

    ``spare``: a pre-check builds the controller its run will use (a rest-to-rest plan, an
    LQR: most of a controlled point's preparation); it is kept, unused, in the memo of the
    model (:func:`model_memo`) and the next build for an equal config (its solver aside)
    on that model in this process takes it, once: a run still gets a controller no other
    run has used, built for it (the Controller contract), and a sweep's worker does not
    build again what its pre-check built. Open-loop controllers are not kept (they cost
    nothing to build).
    """
    memo = model_memo(model)
    spares = memo.get("controllers") if memo is not None else None
    if spares and not spare:
        hit = spares.pop(_spare_key(config), None)
        if hit is not None:
            return hit
    controller = _build_controller(config, model, reference)
    if spare and memo is not None and not controller.is_open_loop:
        spares = memo.setdefault("controllers", {})
        key = _spare_key(config)
        spares.pop(key, None)
        while len(spares) >= SPARES_MAX:
            spares.pop(next(iter(spares)))
        spares[key] = controller
    return controller


def _build_controller(config: Config, model, reference):
    c = config.controller
    cls = _controller_class(config)
    if getattr(cls, "requires_flexible_joints", False) and not np.all(model.flexible):
        raise ConfigError(f"controller {c.name!r} needs flexible joints on every link",
                          source=config.source, field="controller.name")
    options = dict(c.model_extra or {})
    design = build_design(config, model)
    try:
        controller = cls.from_options(design, options, reference)
    except ConfigError as exc:
        raise _in_config(config, exc) from None
    if design.n_dof != model.n_dof and not controller.is_open_loop:
        return ReducedDesign(controller, model)
    return controller


def build_motion(config: Config, model, signal: _inputs.InputSignal
                 ) -> _prescribed.Motion | None:
    """The prescribed motion of ``config.motion`` (docs/model.md, prescribed joint motion),
    or None without one.

    The profile starts from the joint's initial angle (``initial.theta``; a table gives
    its own). Checked here, where the model and the input are built: the model must be
    the chain (its kernels solve the partitioned equations), the open-loop input must give
    a prescribed joint no torque (its column of ``signal`` zero), and a table must start
    at the joint's initial angle when ``initial.theta`` gives one.

    Raises
    ------
    ConfigError
        Naming ``motion``, ``input`` or ``initial.theta``.
    """
    mo = config.motion
    if mo is None:
        return None
    if getattr(model, "kernel_params", None) is None:
        raise ConfigError(f"model {config.model!r} has no compiled chain kernels; a "
                          "prescribed motion needs the chain", source=config.source,
                          field="motion")
    joints = [k - 1 for k in mo.joints]
    for k in joints:
        ch = signal.channels[k]
        if np.any(ch.left != 0.0) or np.any(ch.right != 0.0):
            raise ConfigError(f"joint {k + 1} is prescribed (motion.joint) and also gets an "
                              "input torque; give it none (a zero column)",
                              source=config.source, field="input")
    theta0 = np.zeros(model.n) if config.initial.theta is None else np.asarray(
        config.initial.theta, float)
    try:
        if mo.type == "spin-up":
            motion = _prescribed.spin_up(joints, theta0[joints], mo.Omega, mo.T)
        elif mo.type == "quintic":
            motion = _prescribed.quintic(joints, theta0[joints], mo.thetaf, mo.t_d)
        else:
            motion = _prescribed.spline_table(joints, mo.t, mo.theta)
    except FlexrunError as exc:
        raise ConfigError(str(exc), source=config.source, field="motion") from None
    except (ValueError, np.linalg.LinAlgError):   # the spline of a degenerate table
        motion = None
    if motion is not None:
        knots = np.unique(np.concatenate([[0.0], np.asarray(motion.breaks, float)]))
        with np.errstate(all="ignore"):
            finite = all(np.all(np.isfinite(a)) for a in motion(knots))
    if motion is None or not finite:
        raise ConfigError("the profile is not finite (the table's times too close or its "
                          "angles too large for a spline)", source=config.source,
                          field=f"motion.{'t' if mo.type == 'table' else 'type'}")
    start = motion(np.zeros(1))[0][0]
    if config.initial.theta is not None and not np.allclose(start, theta0[joints],
                                                            rtol=0.0, atol=1e-12):
        raise ConfigError(f"the table starts joint {joints[0] + 1} at {start[0]:.6g} rad, "
                          "not at its initial angle; leave the joint's initial angle out or "
                          "equal", source=config.source, field="initial.theta")
    return motion
