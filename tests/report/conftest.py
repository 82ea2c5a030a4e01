"""Short simulated runs for the report tests (1 s or less, RK4 1 ms)."""

from __future__ import annotations

import shutil

import pytest

SHORT = "solver.t_end=1.0"
REFERENCE = ("reference.theta0=[0.0, 0.0]", "reference.thetaf=[0.5, 0.2]",
             "reference.t_d=0.5")


@pytest.fixture
def model1(simulate_case):
    return simulate_case("model1_bangbang", SHORT)


@pytest.fixture
def model2(simulate_case):
    return simulate_case("model2_bangbang", SHORT)


@pytest.fixture
def model4(simulate_case):
    return simulate_case("model4_bangbang", SHORT)


@pytest.fixture
def tracking(simulate_case):
    """Model IV open loop with a quintic reference: the run has /reference datasets."""
    return simulate_case("model4_bangbang", SHORT, *REFERENCE)


@pytest.fixture
def mass_sweep(simulate_case, tmp_path):
    """A directory of three Model I runs (0.5 s) that differ only in payload mass."""
    out = tmp_path / "sweep"
    out.mkdir()
    for m in (0.3, 0.1, 0.2):
        p = simulate_case("model1_bangbang", "solver.t_end=0.5", f"payload.mass={m}")
        shutil.copy(p, out / p.name)
    return out


@pytest.fixture
def sweep_store(mass_sweep, tmp_path):
    """A result store holding the mass sweep with a manifest (one point has no result)."""
    from flexrun.io.hdf5 import read_result
    from flexrun.io.manifest import Manifest
    from flexrun.io.store import Store

    store = Store(tmp_path / "store")
    store.root.mkdir()
    points = []
    for i, p in enumerate(sorted(mass_sweep.iterdir())):
        res = read_result(p)
        mass = res.config_data()["payload"]["mass"]
        shutil.copy(p, store.root / f"{res.run_id}.h5")
        points.append({"index": i, "params": {"payload.mass": mass}, "run_id": res.run_id,
                       "delta": {"payload.mass": mass}, "status": "ok"})
    points.append({"index": 3, "params": {"payload.mass": 0.4}, "run_id": "f" * 16,
                   "delta": {"payload.mass": 0.4}, "status": "pending"})
    definition = {"method": "grid", "params": {"payload.mass": [0.1, 0.2, 0.3, 0.4]}}
    store.save_manifest(Manifest("mass", "test", {"definition": definition}, "", points))
    return store.root
