"""A pytest plugin that writes each test's CPU time (for finding what the suite spends).

Load it with ``-p cpu_table`` (``tests/`` on the path, as ``pyproject.toml`` puts it) and
name the output with ``FLEXRUN_CPU_TABLE=path``: every process (each xdist worker too)
appends one tab-separated line per test phase to ``path``::

    nodeid  phase  wall_s  cpu_self_s  cpu_children_s  worker

``cpu_self_s`` is the process's user+system time (``resource.RUSAGE_SELF``) over the phase,
``cpu_children_s`` that of its subprocesses in the phase: those it waited for
(``RUSAGE_CHILDREN``) plus the change in the CPU of the live descendants, each with the
children it reaped (psutil). The second part counts what a wait of this process never
sees: a multiprocessing forkserver (the sweep runner's start method under xdist, whose
worker threads make ``fork`` unsafe) forks and reaps the sweep's workers itself and is
never waited for. Fixtures of a wider scope are charged to the phase of the test that
built them. A line ``<collection>`` gives the process's CPU up to the first test.
``python tests/cpu_table.py path [N]`` sums the phases per test and per module and prints
the N largest.
"""

from __future__ import annotations

import os
import resource
import sys
import time
from collections import defaultdict
from pathlib import Path

import psutil
import pytest


def _cpu(who: int) -> float:
    usage = resource.getrusage(who)
    return usage.ru_utime + usage.ru_stime


def _has_children() -> bool:
    """Whether this process has a live child (Linux's per-thread lists; true if unknown)."""
    try:
        return any(Path(task, "children").read_text().strip()
                   for task in Path("/proc/self/task").iterdir())
    except OSError:
        return True


def _tree() -> float:
    """CPU of the live descendants of this process, with what each has reaped (a walk of
    the process table, 2.5 ms here: only when there is a child)."""
    total = 0.0
    if not _has_children():
        return total
    for child in psutil.Process().children(recursive=True):
        try:
            t = child.cpu_times()
        except psutil.Error:  # gone meanwhile (its CPU is then its parent's)
            continue
        total += t.user + t.system + t.children_user + t.children_system
    return total


def _write(line: str) -> None:
    path = os.environ.get("FLEXRUN_CPU_TABLE")
    if path:
        with open(path, "a", encoding="utf-8") as out:
            out.write(line + "\n")


_WORKER = os.environ.get("PYTEST_XDIST_WORKER", "main")
_STARTED = [False]


def _phase(item: pytest.Item, phase: str):
    wall, own = time.perf_counter(), _cpu(resource.RUSAGE_SELF)
    kids = _cpu(resource.RUSAGE_CHILDREN) + _tree()
    yield
    kids = _cpu(resource.RUSAGE_CHILDREN) + _tree() - kids
    _write("\t".join((item.nodeid, phase, f"{time.perf_counter() - wall:.3f}",
                      f"{_cpu(resource.RUSAGE_SELF) - own:.3f}", f"{kids:.3f}", _WORKER)))


@pytest.hookimpl(wrapper=True)
def pytest_runtest_setup(item):
    if not _STARTED[0]:
        _STARTED[0] = True
        _write("\t".join(("<collection>", "all", "0",
                          f"{_cpu(resource.RUSAGE_SELF):.3f}",
                          f"{_cpu(resource.RUSAGE_CHILDREN):.3f}", _WORKER)))
    return (yield from _timed(item, "setup"))


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item):
    return (yield from _timed(item, "call"))


@pytest.hookimpl(wrapper=True)
def pytest_runtest_teardown(item, nextitem):
    return (yield from _timed(item, "teardown"))


def _timed(item, phase: str):
    """The body of a phase's hook wrapper: :func:`_phase` around pytest's own hook."""
    gen = _phase(item, phase)
    next(gen)
    try:
        return (yield)
    finally:
        next(gen, None)


def summarise(path: str, count: int = 60) -> None:
    """Print the ``count`` most expensive tests and modules (CPU self + children)."""
    tests: dict[str, list[float]] = defaultdict(lambda: [0.0, 0.0, 0.0])
    collection = []
    with open(path, encoding="utf-8") as table:
        for line in table:
            nodeid, phase, wall, own, kids, worker = line.rstrip("\n").split("\t")
            if nodeid == "<collection>":
                collection.append((worker, float(own), float(kids)))
                continue
            entry = tests[nodeid]
            entry[0] += float(wall)
            entry[1] += float(own)
            entry[2] += float(kids)
    modules: dict[str, list[float]] = defaultdict(lambda: [0.0, 0.0, 0.0, 0])
    for nodeid, (wall, own, kids) in tests.items():
        entry = modules[nodeid.split("::")[0]]
        entry[0] += wall
        entry[1] += own
        entry[2] += kids
        entry[3] += 1
    total = sum(own + kids for _, own, kids in tests.values())
    print(f"{len(tests)} tests, {total:.1f} s CPU in tests (self + children)")
    for worker, own, kids in collection:
        print(f"collection {worker}: {own:.1f} s self, {kids:.1f} s children")
    print(f"\n{'cpu':>7} {'self':>7} {'child':>7} {'wall':>7}  test")
    ranked = sorted(tests.items(), key=lambda kv: -(kv[1][1] + kv[1][2]))
    for nodeid, (wall, own, kids) in ranked[:count]:
        print(f"{own + kids:7.1f} {own:7.1f} {kids:7.1f} {wall:7.1f}  {nodeid}")
    print(f"\n{'cpu':>7} {'self':>7} {'child':>7} {'wall':>7} {'n':>4}  module")
    ranked = sorted(modules.items(), key=lambda kv: -(kv[1][1] + kv[1][2]))
    for name, (wall, own, kids, n) in ranked[:count]:
        print(f"{own + kids:7.1f} {own:7.1f} {kids:7.1f} {wall:7.1f} {n:4d}  {name}")


if __name__ == "__main__":
    summarise(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 60)
