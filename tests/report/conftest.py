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
