"""Synthetic sweeps for the report tests and benchmark: one real short run, copied into many
result files (written through :func:`flexrun.io.hdf5.write_result`) whose configs differ
in the sampled parameters and whose signals are scaled with them."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flexrun.config import config_hash, load_config, run_id
from flexrun.results.metrics import run_metrics
from flexrun.results.record import RunResult
from flexrun.run.simulate import simulate

REPO = Path(__file__).resolve().parents[2]
CASE = REPO / "experiments" / "paper" / "model4_bangbang.toml"
SHORT = ("solver.t_end=0.6", "solver.output_dt=0.005", "reference.theta0=[0.0, 0.0]",
         "reference.thetaf=[0.5, 0.2]", "reference.t_d=0.4")


def base_run() -> RunResult:
    """A 0.6 s Model IV run with a reference (about a second to simulate)."""
    return simulate(load_config(CASE, SHORT))


def write_sweep(base: RunResult, directory: Path, points: list[dict[str, float]],
                method: str, indexed: bool = False) -> Path:
    """One result per point (``{"payload.mass": 0.1, ...}``), the signals scaled by the
    point's position, the config's ``[sweep]`` table naming the method and parameters.

    ``indexed``: also the folder's store index, with the entries made from what was
    written, as a sweep's driver adds them (:func:`flexrun.io.index.entry_for_result`): a
    reader then takes the files as whole without checking each again (0.06 s a file)."""
    directory.mkdir(parents=True, exist_ok=True)
    from flexrun.io.hdf5 import write_result
    from flexrun.io.index import Index

    keys = list(points[0])
    entries = []
    for i, point in enumerate(points):
        sets = [f"{k}={v!r}" for k, v in point.items()]
        sets.append(f'sweep={{method = "{method}", params = {{'
                    + ", ".join(f'"{k}" = [0.0]' for k in keys) + "}}")
        cfg = load_config(CASE, (*SHORT, *sets))
        f = 1.0 + 0.5 * np.sin(1.0 + 2.3 * i) * (i + 1) / len(points)
        data = {k: (v * f if k.startswith(("states/q", "outputs/tip", "inputs/")) else v)
                for k, v in base.data.items()}
        metrics = run_metrics(base.time, data, 0.9, [lk.length for lk in cfg.links])
        res = RunResult(cfg, run_id(cfg), config_hash(cfg), "ok", None, base.time, data,
                        base.modes, metrics, dict(base.info))
        _, entry = write_result(res, directory / f"{res.run_id}.h5", with_entry=True)
        entries.append(entry)
    if indexed:
        index = Index(directory)
        index.put(entries)
        index.close()
    return directory


def grid(n_mass: int, n_amp: int) -> list[dict[str, float]]:
    return [{"payload.mass": round(0.05 + 0.05 * a, 4), "input.amplitude": 0.2 + 0.1 * b}
            for a in range(n_mass) for b in range(n_amp)]


def samples(n: int, seed: int = 1) -> list[dict[str, float]]:
    rng = np.random.default_rng(seed)
    return [{"payload.mass": round(float(m), 5), "links.0.EI": round(float(e), 5)}
            for m, e in zip(rng.uniform(0.0, 0.5, n), rng.uniform(0.8, 1.6, n), strict=True)]
