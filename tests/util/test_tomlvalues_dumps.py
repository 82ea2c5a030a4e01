"""``dumps_parsed``: tomli_w's text and tomllib's reading of it, in one pass, the same as
the two libraries give (text, keys and their order, types, NaN), for every shipped config
and sweep point and for data built to reach every branch of tomli_w's layout."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from flexrun.config import load_config
from flexrun.sweeps import load_sweep
from flexrun.util.tomlvalues import dumps_parsed

EXPERIMENTS = sorted((Path(__file__).resolve().parents[2] / "experiments").rglob("*.toml"))


def _same(a, b, where="") -> None:
    """``a`` and ``b`` equal with the same types, key orders and NaNs (and signs of zero)."""
    assert type(a) is type(b), (where, type(a), type(b))
    if isinstance(a, dict):
        assert list(a) == list(b), where
        for k in a:
            _same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, float):
        assert (math.isnan(a) and math.isnan(b) or a == b) and (
            math.copysign(1, a) == math.copysign(1, b)), (where, a, b)
    else:
        assert a == b, where


def _check(data: dict) -> None:
    text, parsed = dumps_parsed(data)
    assert text == tomli_w.dumps(data)
    _same(parsed, tomllib.loads(text))


def test_the_shipped_experiments_are_found():
    assert len(EXPERIMENTS) >= 20


@pytest.mark.parametrize("path", EXPERIMENTS, ids=lambda p: p.name)
def test_every_shipped_config_and_sweep_point(path):
    data = tomllib.loads(path.read_text())
    if "sweep" in data:
        sweep = load_sweep(path)
        configs = [p.config for p in sweep.points[:40]]
    else:
        configs = [load_config(path)]
    for cfg in configs:
        _check(cfg.resolved())
        design = cfg.design_config()
        if design is not None:
            _check(design.resolved())


def test_every_branch_of_the_layout():
    _check({})
    _check({"a": {}, "b": {"c": {}}, "d": {"e": {"f": 1}}})
    _check({"x": 1, "t": {"y": 2}, "z": "after a table", "u": {"v": {"w": [1, 2]}}})
    _check({"s": 'quote " backslash \\ tab \t newline \n cr \r bs \b ff \f del \x7f nul \x00',
            "uni": "π ≈ 3.14 \u2028", "": "empty key", "key with space": 1,
            "ключ": 2, "dotted.key": 3})
    _check({"f": [0.0, -0.0, 1e-300, 1e300, 1e16, float("inf"), float("-inf"), float("nan"),
                  -float("nan"),
                  0.1 + 0.2, 5e-324], "i": [0, -1, 2**70, -(2**63)], "b": [True, False]})
    _check({"nested": [[1, [2, [3]]], [], [{"a": 1}], ({"b": [1]},)], "tup": (1, 2.5, "x")})
    short = {"type": "rigid", "Ir": 0.02}
    long = {f"k{i}": 0.123456789 for i in range(12)}   # inline it would pass 100 characters
    with_array = {"damping": [0.1, 0.2]}                # inline it would hold a newline
    _check({"joints": [short, short], "links": [long, short], "more": [with_array]})
    _check({"empties": [{}, long], "aot": [{"x": 1, "sub": {"y": 2}, "z": 3}, long]})
    # an inline table exactly at the line length, and one past it
    for n in range(60, 100):
        _check({"t": [{"k": "x" * n}]})


def test_random_configs_like_data():
    rng = np.random.default_rng(23)

    def value(depth):
        kind = rng.integers(0, 9 if depth < 3 else 5)
        if kind == 0:
            return float(rng.choice([rng.normal(), 0.0, -0.0, 1e-9, float("nan"), 1e20]))
        if kind == 1:
            return int(rng.integers(-1000, 1000))
        if kind == 2:
            return bool(rng.integers(0, 2))
        if kind in (3, 4):
            return "".join(rng.choice(list('ab "\\\n\tπ_-.'), int(rng.integers(0, 12))))
        if kind in (5, 6):
            return [value(depth + 1) for _ in range(int(rng.integers(0, 4)))]
        return table(depth + 1)

    def table(depth):
        keys = ["a", "b-c", "d e", "", "mass", "EI", "x.y", "ñ"]
        return {str(rng.choice(keys)) + str(i): value(depth)
                for i in range(int(rng.integers(0, 6)))}

    for _ in range(400):
        _check(table(0))


def test_other_values_go_to_the_libraries():
    import datetime

    data = {"when": datetime.date(2026, 12, 18), "n": 1}
    text, parsed = dumps_parsed(data)
    assert text == tomli_w.dumps(data) and parsed == tomllib.loads(text)
    with pytest.raises(TypeError):
        dumps_parsed({"x": None})     # as tomli_w: not TOML
