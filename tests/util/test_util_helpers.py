"""The shared helpers of flexrun.util: each written once, used by config, io, sweeps, compare."""

import json
import math

import numpy as np
import pytest

from flexrun.errors import ConfigError, StoreError
from flexrun.util import (
    diff_flat,
    flatten,
    format_literal,
    json_safe,
    parse_literal,
    parse_stored_config,
    utc_timestamp,
)


def test_flatten_joins_keys_and_indices_with_dots():
    data = {"links": [{"EI": 1.0}, {"EI": 2.0}], "solver": {"dt": 1e-3}, "tags": [],
            "empty": {}}
    assert flatten(data) == {"links.0.EI": 1.0, "links.1.EI": 2.0, "solver.dt": 1e-3,
                             "tags": []}
    assert flatten(data, stop_at_lists=True)["links"] == data["links"]
    assert flatten({"a": 1}, prefix="metrics.") == {"metrics.a": 1}


def test_diff_flat_lists_changed_added_and_removed_keys_sorted():
    d = diff_flat({"b": 1, "a": 2, "same": 0}, {"b": 3, "c": 4, "same": 0})
    assert d == {"a": (2, None), "b": (1, 3), "c": (None, 4)}
    assert list(d) == ["a", "b", "c"]


def test_json_safe_has_one_nan_policy_and_strict_json():
    value = {1: np.array([1.0, np.nan]), "x": (np.float32(2.5), np.inf), "b": b"ok",
             "n": np.int64(3), "m": -math.inf}
    out = json_safe(value)
    assert out == {"1": [1.0, None], "x": [2.5, None], "b": "ok", "n": 3, "m": None}
    assert type(out["n"]) is int
    json.dumps(out, allow_nan=False)


@pytest.mark.parametrize(("text", "value"), [
    ("1e-3", 1e-3), ("3", 3), ("true", True), ('"a b"', "a b"), ("[1, 2]", [1, 2]),
    ("{mass = 0.1}", {"mass": 0.1}), ("Radau", "Radau"), ("model-1", "model-1"),
])
def test_parse_literal_reads_toml_with_the_bare_word_fallback(text, value):
    assert parse_literal(text, source="--set k") == value


@pytest.mark.parametrize("text", ["", "a b", "[1,", "x;y", "__import__('os')"])
def test_parse_literal_rejects_what_is_neither_toml_nor_a_bare_word(text):
    with pytest.raises(ConfigError, match="--set k"):
        parse_literal(text, source="--set k", field="k")


@pytest.mark.parametrize("value", [1, 0.1, 1e-300, True, "x y", [1.5, 2], {"a": 1},
                                   {"mass": 0.1, "a b": [{"c": "d"}]}, [{"x": 1}], {}])
def test_format_literal_round_trips(value):
    assert parse_literal(format_literal(value), source="x") == value


def test_parse_stored_config_reads_text_and_bytes_and_reports_corrupt_text():
    assert parse_stored_config('a = 1\n[b]\nc = "d"\n') == {"a": 1, "b": {"c": "d"}}
    assert parse_stored_config(b"a = 2") == {"a": 2}
    assert parse_stored_config("") == {} and parse_stored_config(None) == {}
    with pytest.raises(StoreError, match="r.h5: config_toml is not valid TOML"):
        parse_stored_config("a = [", where="r.h5")


def test_utc_timestamp_is_iso_seconds_in_utc():
    import datetime as dt

    t = dt.datetime.fromisoformat(utc_timestamp())
    assert t.utcoffset() == dt.timedelta(0) and t.microsecond == 0
    assert abs((dt.datetime.now(dt.UTC) - t).total_seconds()) < 5
