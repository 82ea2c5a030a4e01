"""flexrun: dynamics and control of planar manipulators with flexible links and joints.

The public API, for notebooks and scripts::

    import flexrun
    cfg = flexrun.load_config("experiments/paper/model4_bangbang.toml", ["payload.mass=0.3"])
    res = flexrun.simulate(cfg)
    res.data["outputs/tip_deflection"]
    sys = flexrun.linearize(cfg, theta=[0.0, 0.5], inputs=["tau1"], outputs=["ee_y"])

Physics core (pure, no I/O): :mod:`flexrun.models.modes`, :mod:`flexrun.models.chain`,
:mod:`flexrun.inputs`, :mod:`flexrun.integrators`. Runner: :mod:`flexrun.config`,
:mod:`flexrun.runner`, :mod:`flexrun.io`. Plugins: :mod:`flexrun.registry`.
"""

from flexrun.analysis.api import analyze, linearize
from flexrun.config import Config, load_config, parse_config
from flexrun.controllers import Controller, OpenLoop
from flexrun.errors import ConfigError, FlexrunError, ModelError, SimulationError, StoreError
from flexrun.inputs import InputSignal, PiecewiseLinear, Quintic, bang_bang, constant, step, table
from flexrun.integrators import IntegrationResult, integrate, rk4_max_stable_step
from flexrun.io.hdf5 import ResultFile, read_result, write_result
from flexrun.io.store import load_runs
from flexrun.io.views import open_result
from flexrun.models.chain import Chain, ChainParams, Joint, Link, Payload
from flexrun.models.chain_model import ChainModel
from flexrun.models.modes import LinkModes, TipBody, link_modes
from flexrun.registry import controller_registry, input_registry, model_registry
from flexrun.runner import RunResult, run_to_store, simulate
from flexrun.version import MODEL_VERSION, __version__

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
    "ResultFile", "read_result", "write_result", "open_result", "load_runs",
    "linearize", "analyze",
]
