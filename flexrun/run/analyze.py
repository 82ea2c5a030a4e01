"""Config-level entry points: ``flexrun.linearize(config, ...)`` and ``flexrun.analyze``.

These build the model through the runner's :func:`~flexrun.run.simulate.build_model` (the same
model ``flexrun simulate`` integrates) and hand it to the physics modules of
:mod:`flexrun.analysis`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from flexrun.analysis.linearize import linearize_model
from flexrun.analysis.margins import linear_closed_loop
from flexrun.analysis.summary import analyze_configuration, complex_pairs, parse_pair
from flexrun.config import Config, load_config, parse_config, parse_override
from flexrun.errors import ConfigError, ModelError
from flexrun.run.build import build_controller, build_model, build_reference

__all__ = ["linearize", "analyze", "model_of", "initial_theta", "parse_at", "THETA_KEY",
           "closed_loop_of", "closed_loop_dict", "closed_loop_metrics", "result_analysis"]

#: ``--sweep-at theta.K=...`` varies link angle K (0-based, as ``initial.theta.K``).
THETA_KEY = "theta"


def model_of(config: Config | str | Path, overrides: Sequence[str] = ()) -> tuple[Config, Any]:
    """The validated config and its built model."""
    if not isinstance(config, Config):
        config = load_config(config, list(overrides))
    return config, build_model(config)


def initial_theta(config: Config, n: int) -> np.ndarray:
    """The config's initial link angles (zero where not given) [rad], shape (n,)."""
    th = config.initial.theta
    return np.zeros(n) if th is None else np.asarray(th, dtype=float)


def _theta(config: Config, model, theta, field: str = "theta") -> np.ndarray:
    if theta is None:
        return initial_theta(config, model.n)
    th = np.atleast_1d(np.asarray(theta, dtype=float))
    if th.shape != (model.n,) or not np.all(np.isfinite(th)):
        raise ConfigError(f"needs {model.n} finite link angles [rad], got {th.tolist()}",
                          source=config.source, field=field)
    return th


def linearize(config: Config | str | Path, theta: Sequence[float] | None = None,
              inputs: Sequence[str] | None = None, outputs: Sequence[str] | None = None,
              overrides: Sequence[str] = (), damping: bool = True):
    """The chain of ``config`` linearised about rest at link angles ``theta``.

    Parameters
    ----------
    config : Config or path
        A validated config, or a TOML file (loaded with ``overrides``).
    theta : array_like, shape (n,), optional
        Link angles [rad]; default the config's initial state.
    inputs, outputs : list of str, optional
        Selected signal names (default all): inputs ``tau1..taun``; outputs ``theta{i}``,
        ``alpha{i}``, ``joint_deflection{i}`` (flexible joints), ``tip{i}``, ``ee_x``,
        ``ee_y``, ``q{i}_{j}``.
    damping : bool
        Include the modal damping (default).

    Returns
    -------
    control.StateSpace
        States ``alpha{i}, theta{i}, q{i}_{j}`` and their rates ``*_dot*`` (SI units).

    Raises
    ------
    ConfigError
        For a bad config, a wrong number of angles, or an unknown signal name.
    """
    cfg, model = model_of(config, overrides)
    th = _theta(cfg, model, theta)
    try:
        return linearize_model(model, th, inputs, outputs, damping)
    except ModelError as exc:
        raise ConfigError(str(exc), source=cfg.source, field="inputs/outputs") from None


def _finite(v: float | None) -> float | None:
    return None if v is None or not np.isfinite(v) else float(v)


def closed_loop_of(config: Config, model, controller=None, reference=None):
    """The linearised closed loop of a controlled config about the reference's final
    configuration, at ``t = solver.t_end``; ``None`` for an open-loop config."""
    if reference is None:
        reference = build_reference(config)
    if controller is None:
        controller = build_controller(config, model, reference)
    if controller.is_open_loop:
        return None
    theta_f = (np.asarray(reference.thetaf, float) if reference is not None
               else initial_theta(config, model.n))
    t = max(config.solver.t_end, reference.t_d if reference is not None else 0.0)
    return linear_closed_loop(model, controller, theta_f, t)


def closed_loop_dict(cl, controller_name: str) -> dict:
    """The ``closed_loop`` entry of the JSON (infinite margins as ``null``)."""
    return {"controller": controller_name, "theta": [float(v) for v in cl.theta],
            "t": cl.t, "poles": complex_pairs(cl.poles), "max_real": cl.max_real,
            "stable": cl.stable, "tau_at_equilibrium": [float(v) for v in cl.tau0],
            "loops": [{"input": m.input, "gain_margin": _finite(m.gain_margin),
                       "gain_margin_db": _finite(m.gain_margin_db),
                       "phase_margin_deg": _finite(m.phase_margin_deg),
                       "phase_crossover": m.phase_crossover,
                       "gain_crossover": m.gain_crossover, "bandwidth": m.bandwidth}
                      for m in cl.loops]}


def closed_loop_metrics(cl) -> dict[str, Any]:
    """Result-file metrics of a closed loop: ``final_loop_max_real`` [1/s], and per torque
    input (n,) ``gain_margin`` [dB], ``phase_margin`` [deg] and ``loop_bandwidth`` [rad/s]
    (infinite margins as inf, no bandwidth as nan)."""
    return {"final_loop_max_real": cl.max_real,
            "gain_margin": np.array([m.gain_margin_db for m in cl.loops]),
            "phase_margin": np.array([m.phase_margin_deg for m in cl.loops]),
            "loop_bandwidth": np.array([np.nan if m.bandwidth is None else m.bandwidth
                                        for m in cl.loops])}


def _padded(rows: list[list[list[float]]]) -> np.ndarray:
    """Lists of ``[re, im]`` of different lengths as one (k, m, 2) array, NaN-padded."""
    m = max((len(r) for r in rows), default=0)
    out = np.full((len(rows), m, 2), np.nan)
    for i, r in enumerate(rows):
        if r:
            out[i, :len(r)] = r
    return out


def result_analysis(config: Config, model, controller=None, reference=None
                    ) -> tuple[dict[str, np.ndarray], str]:
    """The ``/analysis`` datasets of a result file and the list of its pairs.

    At the config's initial angles: pinned and clamped modes, every default pair (poles and
    zeros NaN-padded to ``(pairs, m, 2)`` as ``[re, im]``, ``dc_gain`` NaN where none), and
    for a controlled config the closed loop about the final configuration (infinite margins
    as inf, no bandwidth as NaN).

    Returns
    -------
    datasets : dict of str to ndarray
        Keyed by result-file path (``"analysis/pinned/omega_undamped"`` ...), units in
        :data:`flexrun.results.layout.ANALYSIS_UNITS`.
    pairs : str
        ``"tau1:theta1,tau1:tip1,..."``, the order of the first axis of the transfer
        datasets.
    """
    conf = analyze_configuration(model, initial_theta(config, model.n))
    d: dict[str, np.ndarray] = {"analysis/theta": np.asarray(conf["theta"], float)}
    for kind in ("pinned", "clamped"):
        for k in ("omega_undamped", "omega", "zeta"):
            d[f"analysis/{kind}/{k}"] = np.asarray(conf[kind][k], float)
        d[f"analysis/{kind}/rigid_modes"] = np.asarray(conf[kind]["rigid_modes"], float)
    tr = conf["transfer"]
    d["analysis/transfer/poles"] = _padded([t["poles"] for t in tr])
    d["analysis/transfer/zeros"] = _padded([t["zeros"] for t in tr])
    d["analysis/transfer/dc_gain"] = np.array([np.nan if t["dc_gain"] is None
                                               else t["dc_gain"] for t in tr], float)
    d["analysis/transfer/nonminimum_phase"] = np.array([t["nonminimum_phase"] for t in tr],
                                                       float)
    cl = closed_loop_of(config, model, controller, reference)
    if cl is not None:
        m = closed_loop_metrics(cl)
        d["analysis/closed_loop/poles"] = _padded([[[p.real, p.imag] for p in cl.poles]])[0]
        d["analysis/closed_loop/max_real"] = np.asarray(cl.max_real, float)
        d["analysis/closed_loop/gain_margin"] = m["gain_margin"]
        d["analysis/closed_loop/phase_margin"] = m["phase_margin"]
        d["analysis/closed_loop/bandwidth"] = m["loop_bandwidth"]
    return d, ",".join(f"{t['input']}:{t['output']}" for t in tr)


def parse_at(text: str) -> list[float]:
    """``theta=[0.0, 1.2]`` (a TOML literal; nothing evaluated) -> the angles [rad]."""
    path, value = parse_override(text)
    if path != [THETA_KEY] or not isinstance(value, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise ConfigError("expected theta=[angle, ...] with one angle [rad] per link",
                          source=f"--at {text}")
    return [float(v) for v in value]


def analyze(config: Config | str | Path, at: Sequence[Sequence[float]] | None = None,
            pairs: Sequence[str | tuple[str, str]] | None = None,
            overrides: Sequence[str] = (), sweep: tuple[str, Sequence[Any]] | None = None
            ) -> dict:
    """What ``flexrun analyze --json`` prints.

    Parameters
    ----------
    config : Config or path
    at : list of angle lists, optional
        Configurations [rad]; default the config's initial angles.
    pairs : list of ``"input:output"`` or (input, output), optional
        Default: every ``tau_i`` to ``theta_i``, ``tip_i``, ``ee_x``, ``ee_y``.
    sweep : (key, values), optional
        ``("theta.K", angles)`` repeats the analysis at each ``--at`` configuration with link
        angle K (0-based) replaced by each value; any other key is a config field
        (``payload.mass``), rebuilding the model for each value. Each configuration then
        carries ``"sweep": {key: value}``.

    Returns
    -------
    dict
        ``{"configurations": [...]}``, see :func:`~flexrun.analysis.summary
        .analyze_configuration`; ``"notes"``: lines on what the linear model leaves out
        (a ``[motion]``), when there are any.
    """
    cfg, model = model_of(config, overrides)
    thetas = [None] if not at else list(at)
    sel = None
    if pairs is not None:
        try:
            sel = [parse_pair(p) if isinstance(p, str) else tuple(p) for p in pairs]
        except ModelError as exc:
            raise ConfigError(str(exc), source=cfg.source, field="--pair") from None
    points: list[tuple[dict, Any, Config]] = [({}, model, cfg)]
    angle = None
    if sweep is not None:
        key, values = sweep
        parts = key.split(".")
        if parts[0] == THETA_KEY:
            if len(parts) != 2 or not parts[1].isdigit() or int(parts[1]) >= model.n:
                raise ConfigError(f"expected theta.K with K in 0..{model.n - 1}",
                                  source=f"--sweep-at {key}")
            angle = int(parts[1])
            points = [({key: v}, model, cfg) for v in values]
        else:
            points = []
            data = cfg.model_dump(mode="json", exclude_none=True)
            for v in values:
                c2 = parse_config(data, cfg.source, [f"{key}={json.dumps(v)}"])
                points.append(({key: v}, build_model(c2), c2))
    confs = []
    for params, m, c in points:
        for th in thetas:
            t = _theta(c, m, th, "--at")
            if angle is not None:
                t = t.copy()
                t[angle] = float(params[f"theta.{angle}"])
            try:
                entry = analyze_configuration(m, t, sel)
            except ModelError as exc:
                raise ConfigError(str(exc), source=c.source, field="--pair") from None
            if params:
                entry["sweep"] = params
            confs.append(entry)
    out: dict[str, Any] = {"configurations": confs}
    if cfg.motion is not None:
        joints = cfg.motion.joint if isinstance(cfg.motion.joint, list) else [cfg.motion.joint]
        held = ", ".join(str(j) for j in joints)
        out["notes"] = [f"[motion] (joint {held}) is not part of the linear model: it is "
                        "the free arm about the angles below"]
    cl = closed_loop_of(cfg, model)
    if cl is not None:
        out["closed_loop"] = closed_loop_dict(cl, cfg.controller.name)
    return out
