"""Sweeps: many runs of one config, planned against the store, run on a backend.

The package reads in the order a sweep happens:

=====================  ======================================================================
:mod:`.grammar`        the values of a swept key: ``1,2,3``, ``range()``, ``linspace()``, ...
:mod:`.spec`           the ``[sweep]`` table: how the swept keys combine (grid, zip, lhs, ...)
:mod:`.build`          the base config and one validated config (:class:`Point`) per point
:mod:`.planner`        against the store: what is cached, what runs and why, what changed
:mod:`.run`            :func:`run_sweep`: manifest, lock, execute, record
:mod:`.executors`      where jobs run: the backend protocol, local processes, Dask, the driver
=====================  ======================================================================

Python API::

    from flexrun.sweeps import load_sweep, run_sweep
    report = run_sweep(load_sweep("experiments/sweeps/model3_payload.toml"), "results")
    report.failed                      # [(Point, Outcome), ...]
"""

from flexrun.sweeps.build import Point, Sweep, build_sweep, describe_point, load_sweep, sweep_size
from flexrun.sweeps.executors import (
    Backend,
    BackendEvent,
    DaskPool,
    Execution,
    Job,
    JobEvent,
    LocalPool,
    Outcome,
    execute,
    run_job,
)
from flexrun.sweeps.grammar import Axis, format_value, params_text, parse_param, parse_values
from flexrun.sweeps.planner import (
    Action,
    PlanEntry,
    definition_diff,
    format_diff,
    parse_points,
    plan_sweep,
)
from flexrun.sweeps.run import SweepEvent, SweepReport, run_sweep
from flexrun.sweeps.spec import SAMPLERS, SweepSpec, parse_spec

__all__ = [
    # grammar and spec
    "Axis", "parse_values", "parse_param", "format_value", "params_text",
    "SweepSpec", "parse_spec", "SAMPLERS",
    # build
    "Point", "Sweep", "build_sweep", "load_sweep", "sweep_size", "describe_point",
    # planning and running
    "Action", "PlanEntry", "plan_sweep", "parse_points", "definition_diff", "format_diff",
    "SweepReport", "SweepEvent", "run_sweep",
    # executors
    "Backend", "BackendEvent", "JobEvent", "Job", "Outcome", "Execution", "run_job",
    "execute", "LocalPool", "DaskPool",
]
