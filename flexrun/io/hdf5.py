"""HDF5 result files, layout schema 1 (spec section 10).

Writes are atomic: the file is written under a temporary name in the same directory and
renamed into place, so an interrupted run never leaves a partial file under the final name.
"""

from __future__ import annotations

import platform
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

from flexrun.errors import StoreError
from flexrun.io.atomic import atomic_path
from flexrun.util.timestamps import utc_timestamp
from flexrun.util.tomlvalues import parse_stored_config
from flexrun.version import SCHEMA, __version__

__all__ = ["UNITS", "write_result", "read_result", "ResultFile", "git_commit"]

#: Units of every dataset of the layout.
UNITS = {
    "time": "s",
    "inputs/torque": "N m",
    "states/theta": "rad", "states/theta_dot": "rad/s",
    "states/alpha": "rad", "states/alpha_dot": "rad/s",
    "states/q": "m", "states/q_dot": "m/s",
    "outputs/tip_deflection": "m",
    "outputs/joint_deflection": "rad",
    "outputs/end_effector": "m",
    "outputs/energy/kinetic": "J", "outputs/energy/potential": "J",
    "outputs/energy/input_work": "J", "outputs/energy/dissipated": "J",
    "reference/theta_d": "rad", "reference/theta_dot_d": "rad/s",
    "reference/end_effector_d": "m",
    "reference/theta_plan": "rad", "reference/theta_dot_plan": "rad/s",
    "modes/beta": "1/m", "modes/omega": "rad/s", "modes/phi_tip": "-",
    "modes/phi_tip_slope": "1/m",
}

_GIT: str | None | bool = False


def git_commit() -> str | None:
    """Commit of the flexrun source tree, when it is a git checkout."""
    global _GIT
    if _GIT is False:
        try:
            here = Path(__file__).resolve().parent
            out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                                 text=True, timeout=5)
            _GIT = out.stdout.strip() if out.returncode == 0 else None
        except (OSError, subprocess.SubprocessError):
            _GIT = None
    return _GIT


def _attr_value(v: Any) -> Any:
    if isinstance(v, np.ndarray | list | tuple):
        return np.asarray(v, dtype=float)
    if isinstance(v, bool | np.bool_):
        return int(v)
    if v is None:
        return "none"
    return v


def write_result(result, path: str | Path) -> Path:
    """Write a :class:`flexrun.runner.RunResult` to ``path`` atomically."""
    import h5py
    import scipy

    from flexrun.config import to_toml

    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StoreError(f"cannot write in {path.parent}: {exc}") from None
    with atomic_path(path, ".h5.tmp") as tmp, h5py.File(tmp, "w") as f:
        a = f.attrs
        a["schema"] = SCHEMA
        a["flexrun_version"] = __version__
        a["run_id"] = result.run_id
        a["config_hash"] = result.config_hash
        a["config_toml"] = to_toml(result.config)
        a["model"] = result.config.preset or result.config.model
        a["label"] = result.config.label
        a["controller"] = result.config.controller.name
        a["status"] = result.status
        a["error"] = result.error or ""
        a["created_utc"] = utc_timestamp()
        a["wall_time_s"] = float(result.info.get("wall_time_s", 0.0))
        a["python"] = platform.python_version()
        a["numpy"] = np.__version__
        a["scipy"] = scipy.__version__
        a["solver"] = result.config.solver.method
        for k in ("nfev", "n_steps", "message"):
            if k in result.info:
                a[f"solver_{k}"] = result.info[k]
        commit = git_commit()
        if commit:
            a["git_commit"] = commit
        tds = f.create_dataset("time", data=np.asarray(result.time, float))
        tds.attrs["units"] = "s"
        tds.make_scale("time")
        for key, arr in result.data.items():
            ds = f.create_dataset(key, data=np.asarray(arr))
            ds.attrs["units"] = UNITS.get(key, "")
            ds.dims[0].attach_scale(tds)
            ds.dims[0].label = "time"
        for key, arr in result.modes.items():
            ds = f.create_dataset(f"modes/{key}", data=np.asarray(arr, float))
            ds.attrs["units"] = UNITS[f"modes/{key}"]
        g = f.create_group("metrics")
        for k, v in result.metrics.items():
            g.attrs[k] = _attr_value(v)
    return path


class ResultFile:
    """A result file read into memory.

    Attributes
    ----------
    path : Path
    attrs : dict
        Root attributes.
    time : ndarray, shape (N,)
    data : dict of str to ndarray
        Every dataset by path (``"states/theta"``, ``"modes/omega"``, ...).
    metrics : dict
    """

    def __init__(self, path: str | Path):
        import h5py

        self.path = Path(path)
        try:
            with h5py.File(self.path, "r") as f:
                self.attrs = {k: _plain(v) for k, v in f.attrs.items()}
                self.data: dict[str, np.ndarray] = {}
                f.visititems(self._visit)
                self.metrics = ({k: _plain(v) for k, v in f["metrics"].attrs.items()}
                                if "metrics" in f else {})
        except (OSError, KeyError) as exc:
            raise StoreError(f"{self.path}: not a readable flexrun result ({exc})") from None
        if "schema" not in self.attrs or "time" not in self.data:
            raise StoreError(f"{self.path}: not a flexrun result file (no schema or /time)")
        self.time = self.data["time"]

    def _visit(self, name, obj):
        import h5py

        if isinstance(obj, h5py.Dataset):
            self.data[name] = obj[()]

    def __getitem__(self, key: str) -> np.ndarray:
        return self.data[key.lstrip("/")]

    def __contains__(self, key: str) -> bool:
        return key.lstrip("/") in self.data

    @property
    def run_id(self) -> str:
        return self.attrs.get("run_id", self.path.stem)

    @property
    def label(self) -> str:
        return self.attrs.get("label") or self.attrs.get("model", self.path.stem)

    @property
    def status(self) -> str:
        return self.attrs.get("status", "?")

    @property
    def n_links(self) -> int:
        return int(self.data["modes/omega"].shape[0])

    def config_data(self) -> dict:
        """The resolved config stored in the file, as a dict."""
        return parse_stored_config(self.attrs.get("config_toml", ""), where=str(self.path))

    def series_keys(self) -> list[str]:
        """Paths of all time series (datasets whose first axis is time)."""
        n = len(self.time)
        return sorted(k for k, v in self.data.items()
                      if k != "time" and not k.startswith("modes/") and v.ndim >= 1
                      and v.shape[0] == n)


def _plain(v):
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.generic):
        return v.item()
    return v


def read_result(path: str | Path) -> ResultFile:
    """Read a result file (raises :class:`StoreError` for a corrupt or foreign file)."""
    return ResultFile(path)
