"""flexrun: dynamics and control of planar manipulators with flexible links and joints.

The public API, for notebooks and scripts::

    import flexrun
    cfg = flexrun.load_config("experiments/paper/model4_bangbang.toml", ["payload.mass=0.3"])
    res = flexrun.simulate(cfg)
    res.data["outputs/tip_deflection"]
    sys = flexrun.linearize(cfg, theta=[0.0, 0.5], inputs=["tau1"], outputs=["ee_y"])

``import flexrun`` is lazy (PEP 562): each name below is imported from its module on first
use, so the command line and spawned workers do not pay for numba, scipy or h5py until
they need them. The layers, bottom up: :mod:`flexrun.models` (the physics, no I/O),
:mod:`flexrun.controllers`, :mod:`flexrun.simulation`, :mod:`flexrun.analysis`,
:mod:`flexrun.config`, :mod:`flexrun.results`, :mod:`flexrun.io`, :mod:`flexrun.run`,
:mod:`flexrun.sweeps` and :mod:`flexrun.compare`, :mod:`flexrun.report`, :mod:`flexrun.cli`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from flexrun.errors import ConfigError, FlexrunError, ModelError, SimulationError, StoreError
from flexrun.util.lazy import lazy_attributes
from flexrun.version import MODEL_VERSION, __version__

#: Public name -> the module that defines it.
_LAZY = {
    "LinkModes": "flexrun.models.modes", "TipBody": "flexrun.models.modes",
    "link_modes": "flexrun.models.modes",
    "Chain": "flexrun.models.chain", "ChainParams": "flexrun.models.chain",
    "Link": "flexrun.models.chain", "Joint": "flexrun.models.chain",
    "Payload": "flexrun.models.chain", "ChainModel": "flexrun.models.chain_model",
    **dict.fromkeys(["InputSignal", "PiecewiseLinear", "Quintic", "bang_bang", "step",
                     "constant", "table"], "flexrun.simulation.inputs"),
    "IntegrationResult": "flexrun.simulation.integrate",
    "integrate": "flexrun.simulation.integrate",
    "rk4_max_stable_step": "flexrun.simulation.stability",
    "model_registry": "flexrun.registry", "controller_registry": "flexrun.registry",
    "input_registry": "flexrun.registry",
    "Controller": "flexrun.controllers.base", "OpenLoop": "flexrun.controllers.base",
    "Config": "flexrun.config", "load_config": "flexrun.config",
    "parse_config": "flexrun.config",
    "RunResult": "flexrun.results.record",
    "simulate": "flexrun.run.simulate", "run_to_store": "flexrun.run.simulate",
    "ResultFile": "flexrun.io.hdf5", "read_result": "flexrun.io.hdf5",
    "write_result": "flexrun.io.hdf5",
    "open_result": "flexrun.io.store", "load_runs": "flexrun.io.store",
    "open_sweep": "flexrun.io.sweep",
    "linearize": "flexrun.run.analyze", "analyze": "flexrun.run.analyze",
}

__all__ = [
    "__version__", "MODEL_VERSION",
    "FlexrunError", "ConfigError", "ModelError", "SimulationError", "StoreError",
    "LinkModes", "TipBody", "link_modes",
    "Chain", "ChainParams", "Link", "Joint", "Payload", "ChainModel",
    "InputSignal", "PiecewiseLinear", "Quintic", "bang_bang", "step", "constant", "table",
    "IntegrationResult", "integrate", "rk4_max_stable_step",
    "model_registry", "controller_registry", "input_registry", "Controller", "OpenLoop",
    "Config", "load_config", "parse_config",
    "RunResult", "simulate", "run_to_store",
    "ResultFile", "read_result", "write_result", "open_result", "load_runs", "open_sweep",
    "linearize", "analyze",
]


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY, __all__)


if TYPE_CHECKING:  # for type checkers and IDEs: the same names, eagerly
    from flexrun.config import Config, load_config, parse_config
    from flexrun.controllers.base import Controller, OpenLoop
    from flexrun.io.hdf5 import ResultFile, read_result, write_result
    from flexrun.io.store import load_runs, open_result
    from flexrun.io.sweep import open_sweep
    from flexrun.models.chain import Chain, ChainParams, Joint, Link, Payload
    from flexrun.models.chain_model import ChainModel
    from flexrun.models.modes import LinkModes, TipBody, link_modes
    from flexrun.registry import controller_registry, input_registry, model_registry
    from flexrun.results.record import RunResult
    from flexrun.run.analyze import analyze, linearize
    from flexrun.run.simulate import run_to_store, simulate
    from flexrun.simulation.inputs import (
        InputSignal,
        PiecewiseLinear,
        Quintic,
        bang_bang,
        constant,
        step,
        table,
    )
    from flexrun.simulation.integrate import IntegrationResult, integrate
    from flexrun.simulation.stability import rk4_max_stable_step
