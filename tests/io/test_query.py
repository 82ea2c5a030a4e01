"""The ``--where`` mini-language: comparisons with and/or/not, never evaluated as code."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from flexrun.errors import ConfigError
from flexrun.io.query import where


@pytest.fixture
def df():
    return pd.DataFrame({
        "status": ["ok", "failed", "ok", "ok"],
        "payload.mass": [0.0, 0.2, 0.3, math.nan],
        "joints.0.ks": [10, 100, 1000, 5],
        "label": ["a", "b", None, "d"],
        "max_tip_deflection.1": [0.01, 0.02, 0.03, 0.04],
    })


def rows(df, text):
    return [i for i, v in enumerate(where(df, text)) if v]


def test_comparisons_and_logic(df):
    assert rows(df, 'status == "ok" and payload.mass > 0.1') == [2]
    assert rows(df, "status == 'failed' or joints.0.ks >= 1000") == [1, 2]
    assert rows(df, "not (joints.0.ks < 100)") == [1, 2]
    assert rows(df, "max_tip_deflection.1 <= 0.02") == [0, 1]
    assert rows(df, 'status in ["failed", "ok"] and joints.0.ks != 10') == [1, 2, 3]
    assert rows(df, "joints.0.ks not in [10, 5]") == [1, 2]
    # and binds tighter than or
    assert rows(df, 'status == "failed" or status == "ok" and joints.0.ks > 500') == [1, 2]


def test_missing_values_never_match(df):
    assert rows(df, "payload.mass >= 0") == [0, 1, 2]
    assert rows(df, "payload.mass != 0") == [1, 2]
    assert rows(df, 'label != "a"') == [1, 3]


@pytest.mark.parametrize("text", [
    "status = 'ok'", "__import__('os').system('echo hi')", "payload.mass >",
    "payload.mass > 0 and", "(status == 'ok'", "status.__class__ == 1",
    "payload.mass > 0; import os", "df.eval('1')", "",
])
def test_bad_or_hostile_expressions_are_config_errors(df, text):
    with pytest.raises(ConfigError):
        where(df, text)


def test_unknown_column_suggests_close_names(df):
    with pytest.raises(ConfigError, match="did you mean payload.mass"):
        where(df, "payload.mas > 0")
