"""Tiny open-loop sweeps (Model III, a few RK4 steps a point) shared by the store, index,
``runs ls``, compare and hardening tests: a store of real result files in about a second."""

from __future__ import annotations

from pathlib import Path

from flexrun.sweeps import LocalPool, build_sweep, run_sweep


def tiny_sweep(name: str, params: dict, *, duration: float = 0.01, t_end: float = 0.02
               ) -> dict:
    """A sweep definition as plain data: a bang-bang Model III over ``params`` (key ->
    value text of the sweep grammar), outputs every 10 ms."""
    return {"name": name, "preset": "III",
            "input": {"type": "bang-bang", "amplitude": 0.2, "duration": duration},
            "solver": {"t_end": t_end, "output_dt": 0.01},
            "sweep": {"params": params}}


def run_tiny(root: Path, data: dict, file: str, sweep_id: str | None = None, **options):
    """``run_sweep`` of ``data`` into the store ``root`` on one forked worker; its report."""
    return run_sweep(build_sweep(data, file, sweep_id=sweep_id), root,
                     LocalPool(1, start_method="fork"), **options)
