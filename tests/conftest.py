"""Shared pytest set-up: headless matplotlib, the baseline options, simulated paper cases.

Options
-------
--regen-baselines
    Rewrite the golden results in ``tests/baselines/`` from fresh simulations (all cases,
    or those chosen with ``--baseline-case``) and print what changed.
--baseline-case NAME
    Restrict the baseline tests (and regeneration) to the cases matching NAME (a case
    name or a shell pattern, repeatable). A NAME that matches no case is an error.

Markers (declared in pyproject.toml, ``--strict-markers``)
-------
slow
    Left out unless the ``-m`` expression names it: ``pytest -m slow`` runs only those,
    ``pytest -m "slow or not slow"`` everything; ``-m "not dask"`` still leaves them out.
dask
    Runs a real Dask cluster; in the default run.

Fixtures
--------
repo_root
    The repository root (``Path``).
simulate_case
    ``simulate_case("model1_bangbang", "solver.t_end=1.0", ...)`` -> path of a result file
    for an ``experiments/paper`` case with ``--set`` style overrides, simulated once per
    session and shared by every test asking for the same case and overrides.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

REPO = Path(__file__).resolve().parent.parent


#: Modules of the longest tests (tens of seconds each on 2 cores), run first: with
#: ``-n 2 --dist worksteal`` (``make test``) a long test that starts last would leave one
#: worker running it alone at the end. Only the order changes (a module stays together).
FIRST = ("tests/test_readme.py", "tests/report/test_report_layout.py",
         "tests/cli/test_values_hardening_cli.py", "tests/controllers/test_ctrl_compiled.py",
         "tests/baselines/test_baseline_mechanics.py", "tests/cli/test_analyze_cli.py",
         "tests/models/test_kinematics_exact.py", "tests/models/test_chain.py")


def pytest_collection_modifyitems(config, items):
    """Deselect the ``slow`` tests unless the ``-m`` expression mentions ``slow``; move the
    modules of :data:`FIRST` to the front (a stable sort)."""
    if "slow" not in (config.getoption("markexpr") or ""):
        slow = [item for item in items if item.get_closest_marker("slow")]
        if slow:
            config.hook.pytest_deselected(items=slow)
            items[:] = [item for item in items if not item.get_closest_marker("slow")]
    first = {REPO / name: rank for rank, name in enumerate(FIRST)}
    items.sort(key=lambda item: first.get(item.path, len(first)))


def pytest_addoption(parser):
    group = parser.getgroup("flexrun baselines")
    group.addoption("--regen-baselines", action="store_true", default=False,
                    help="rewrite tests/baselines/ golden results (the --baseline-case "
                         "selection, or all) and print what changed")
    group.addoption("--baseline-case", action="append", default=[], metavar="NAME",
                    help="run (or regenerate) only the baseline cases matching NAME "
                         "(a name or shell pattern; repeatable)")


def pytest_configure(config):
    config._flexrun_baseline_messages = []


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    messages = getattr(config, "_flexrun_baseline_messages", [])
    if messages:
        terminalreporter.section("flexrun baselines")
        for m in messages:
            terminalreporter.write_line(m)


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO


@pytest.fixture(scope="session")
def baseline_messages(pytestconfig) -> list[str]:
    """Lines printed in the terminal summary (baseline regeneration and creation)."""
    return pytestconfig._flexrun_baseline_messages


@pytest.fixture(scope="session")
def simulate_case(tmp_path_factory):
    """Factory: simulate an ``experiments/paper`` case once per session, return its file."""
    from flexrun.config import load_config
    from flexrun.run.simulate import run_to_store

    cache: dict[tuple, Path] = {}
    store = tmp_path_factory.mktemp("cases")

    def run(case: str, *overrides: str) -> Path:
        key = (case, overrides)
        if key not in cache:
            cfg = load_config(REPO / "experiments" / "paper" / f"{case}.toml", overrides)
            result, path = run_to_store(cfg, store / f"c{len(cache)}")
            assert result.ok, result.error
            cache[key] = path
        return cache[key]

    return run
