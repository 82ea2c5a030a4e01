"""An "exact" run whose slope reaches 1 (docs/model.md, section 15) through the CLI: exit
code 1, the link named (no energy-accuracy warning beside it), and the stored result
"failed" with no NaN or inf anywhere in it (every float dataset and metric), for a free
run and for a prescribed spin-up."""

from pathlib import Path

import h5py
import numpy as np
import pytest
from config_cases import run

ROOT = Path(__file__).resolve().parents[2] / "experiments"


def _non_finite(path: Path) -> list[str]:
    bad = []
    with h5py.File(path) as f:
        assert f.attrs["status"] == "failed"
        f.visititems(lambda name, o: bad.append(name) if isinstance(o, h5py.Dataset)
                     and o.dtype.kind == "f" and not np.all(np.isfinite(o[...])) else None)
        for key, value in f["metrics"].attrs.items():
            v = np.atleast_1d(value)
            if v.dtype.kind == "f" and not np.all(np.isfinite(v)):
                bad.append(f"metrics/{key}")
    return bad


@pytest.mark.parametrize("config, settings", [
    (ROOT / "paper" / "model1_bangbang.toml", ["input.amplitude=40.0", "solver.t_end=1.0"]),
    (ROOT / "physics" / "spin_up_10.toml", ["motion.T=1.0", "solver.t_end=3.0"]),
])
def test_slope_failure_stores_no_nan(tmp_path, config, settings):
    args = [a for s in ["kinematics=exact", *settings] for a in ("--set", s)]
    res = run("simulate", config, "--store", tmp_path, *args)
    assert res.exit_code == 1, res.output
    assert "error: run failed: link 1: the slope |v'| reached 1" in res.output
    assert "less accurate than documented" not in res.output   # no accuracy warning on it
    (path,) = tmp_path.glob("*.h5")
    assert _non_finite(path) == []
