"""Parametrisation of the baseline tests by case (``--baseline-case``), and fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest
from baseline_cases import BASELINE_DIR, OPEN_LOOP, available_cases, selected_cases


def pytest_generate_tests(metafunc):
    if "case" in metafunc.fixturenames:
        cases = selected_cases(metafunc.config)
        if "open_loop" in metafunc.function.__name__:
            cases = [c for c in cases if c in OPEN_LOOP]
        metafunc.parametrize("case", cases)


@pytest.fixture
def regen(pytestconfig) -> bool:
    return pytestconfig.getoption("--regen-baselines")


@pytest.fixture
def baseline_path():
    def path(case: str) -> Path:
        return BASELINE_DIR / f"{case}.h5"
    return path


@pytest.fixture
def config_path():
    def path(case: str) -> Path:
        return available_cases()[case]
    return path
