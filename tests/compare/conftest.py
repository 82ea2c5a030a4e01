"""Result files made to order for the compare tests: synthetic signals and edited copies."""

from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest


def write_synthetic(path: Path, t: np.ndarray, series: dict[str, np.ndarray], *,
                    model: str = "synthetic", run_id: str = "synthetic0000000",
                    config_toml: str = "", metrics: dict | None = None,
                    static: dict[str, np.ndarray] | None = None, schema: int = 1,
                    status: str = "ok") -> Path:
    """A minimal result file of layout schema 1 holding the given time series."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "w") as f:
        f.attrs.update({"schema": schema, "model": model, "status": status, "run_id": run_id,
                        "config_hash": run_id * 4, "config_toml": config_toml,
                        "label": f"synthetic {run_id}", "flexrun_version": "test",
                        "error": "" if status == "ok" else "boom: it failed"})
        ds = f.create_dataset("time", data=t)
        ds.make_scale("time")
        for k, v in series.items():
            f.create_dataset(k, data=v).dims[0].attach_scale(ds)
        for k, v in (static or {}).items():
            f.create_dataset(k, data=v)
        g = f.create_group("metrics")
        for k, v in (metrics or {}).items():
            g.attrs[k] = v
    return path


def edited_copy(src: Path, dst: Path, edit: dict | None = None, attrs: dict | None = None,
                delete: tuple[str, ...] = ()) -> Path:
    """Copy a result file, then apply ``edit`` {dataset: fn(array) -> array}, set root
    ``attrs`` (``metrics/<name>`` keys set metrics) and delete datasets."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dst)
    with h5py.File(dst, "r+") as f:
        for k, fn in (edit or {}).items():
            f[k][...] = fn(f[k][()])
        for k, v in (attrs or {}).items():
            if k.startswith("metrics/"):
                f["metrics"].attrs[k.removeprefix("metrics/")] = v
            else:
                f.attrs[k] = v
        for k in delete:
            del f[k]
    return dst


@pytest.fixture
def model1(simulate_case) -> Path:
    """Model I bang-bang, 1 s (RK4 1 ms): a real result to compare and perturb."""
    return simulate_case("model1_bangbang", "solver.t_end=1.0")


@pytest.fixture
def synthetic():
    """:func:`write_synthetic`."""
    return write_synthetic


@pytest.fixture
def edited():
    """:func:`edited_copy`."""
    return edited_copy
