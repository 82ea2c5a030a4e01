"""flexrun.compare.tolerance: tolerance tables and the --tol / --window parsers."""

from __future__ import annotations

import math

import pytest

from flexrun.compare import ToleranceTable, as_tolerance, parse_tolerance, parse_window


def test_tolerance_table_precedence():
    table = ToleranceTable(1e-6, 0.0, [("states/*", (1e-3, 0)), ("states/q", (1e-2, 0)),
                                       ("states/*_dot", (1e-1, 0))])
    assert table("states/q").rtol == 1e-2            # exact name beats patterns
    assert table("states/q_dot").rtol == 1e-1        # later pattern beats earlier
    assert table("states/theta").rtol == 1e-3
    assert table("outputs/tip_deflection").rtol == 1e-6
    assert table("/states/theta").rtol == 1e-3       # leading slash ignored
    assert table("metrics/energy_residual").rtol == 0.1     # built-in default
    assert table.unused(["states/q", "states/q_dot"]) == []
    assert table.unused(["states/q"]) == ["states/*_dot"]
    assert ToleranceTable(overrides=[("statse/q", (1, 0))]).unused(["states/q"]) == [
        "statse/q"]


def test_parsers():
    name, tol = parse_tolerance("states/q=1e-4,1e-9")
    assert name == "states/q" and (tol.rtol, tol.atol) == (1e-4, 1e-9)
    assert parse_tolerance("/metrics/*=0.1")[1].atol == 0.0
    for bad in ("states/q", "=1,2", "states/q=a,b", "states/q=1,2,3", "x=-1"):
        with pytest.raises(ValueError):
            parse_tolerance(bad)
    assert parse_window("1:2") == (1.0, 2.0)
    assert parse_window("1.5:") == (1.5, math.inf)
    assert parse_window(":3") == (-math.inf, 3.0)
    assert parse_window(None) is None
    for bad in ("3", "2:1", "a:b"):
        with pytest.raises(ValueError):
            parse_window(bad)


def test_as_tolerance_and_allowed():
    tol = as_tolerance((1e-3, 1e-9))
    assert (tol.rtol, tol.atol) == (1e-3, 1e-9) and as_tolerance(tol) is tol
    assert tol.allowed([0.0, 2.0]).tolist() == [1e-9, 1e-9 + 2e-3]
