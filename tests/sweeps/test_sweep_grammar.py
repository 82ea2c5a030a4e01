"""Sweep definitions: the override grammar, grid/zip/random/LHS expansion, point validation."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from flexrun.config import parse_config, run_id
from flexrun.errors import ConfigError
from flexrun.sweeps import build_sweep, parse_param, parse_spec, parse_values

BASE = {"preset": "III", "input": {"type": "bang-bang", "amplitude": 0.2},
        "solver": {"t_end": 0.2}}


def data_with(sweep: dict) -> dict:
    return {**BASE, "sweep": sweep}


# ---------------------------------------------------------------------------- grammar
def test_comma_list_of_literals():
    a = parse_param("joints.0.ks=50,100,200.5")
    assert a.key == "joints.0.ks" and a.values == (50, 100, 200.5)
    assert parse_values('"paper", clamped-mass, true').values == ("paper", "clamped-mass", True)
    # nested arrays are one value each (the Hydra form for list-valued keys)
    assert parse_values("[0, 0.1], [0.2, 0.3]").values == ([0, 0.1], [0.2, 0.3])
    assert parse_values("choice(1, 2)").values == (1, 2)
    assert parse_values("0.5").values == (0.5,)


def test_range_follows_python_semantics():
    assert parse_values("range(0, 5)").values == (0, 1, 2, 3, 4)
    assert parse_values("range(3)").values == (0, 1, 2)
    assert parse_values("range(10, 0, -4)").values == (10, 6, 2)
    vals = parse_values("range(0, 0.5, 0.05)").values
    assert len(vals) == 10 and vals[-1] == 0.45          # the stop is excluded
    assert vals[3] == 0.15                               # rounded: not 0.15000000000000002
    assert np.allclose(vals, np.arange(10) * 0.05, rtol=0, atol=1e-15)


def test_linspace_logspace_geomspace():
    assert parse_values("linspace(0, 0.5, 11)").values == tuple(
        float(f"{v:.12g}") for v in np.linspace(0, 0.5, 11))
    assert np.allclose(parse_values("logspace(1, 3, 5)").values, np.logspace(1, 3, 5),
                       rtol=1e-12)
    g = parse_values("geomspace(10, 1000, 3)").values
    assert g[0] == 10 and g[-1] == 1000 and abs(g[1] - 100) < 1e-9


def test_intervals_are_continuous():
    a = parse_values("interval(0.1, 0.5)")
    assert not a.discrete and a.interval == (0.1, 0.5) and not a.log
    assert parse_values("loginterval(10, 1000)").log


@pytest.mark.parametrize("text", [
    "range(0, 1, 0)", "linspace(0, 1, 0)", "linspace(0, 1, 2.5)", "foo(1, 2)",
    "range(a, 2)", "__import__('os').system('true')", "linspace(0, 1)", "interval(2, 1)",
    "logspace(10, 1000, 3)", "1,,2", "x y",
])
def test_bad_values_are_config_errors(text):
    with pytest.raises(ConfigError):
        parse_values(text, "payload.mass")


def test_param_needs_key_and_value():
    for text in ("payload.mass", "=1,2", "payload..mass=1"):
        with pytest.raises(ConfigError):
            parse_param(text)


# ---------------------------------------------------------------------------- expansion
def test_grid_is_the_product_first_key_slowest():
    spec = parse_spec({"params": {"payload.mass": [0.0, 0.1], "joints.0.Ir": "1,2,3"}})
    pts = spec.expand()
    assert len(pts) == 6
    assert pts[0] == {"payload.mass": 0.0, "joints.0.Ir": 1}
    assert pts[1] == {"payload.mass": 0.0, "joints.0.Ir": 2}
    assert pts[3] == {"payload.mass": 0.1, "joints.0.Ir": 1}
    assert {tuple(p.values()) for p in pts} == {(m, i) for m in (0.0, 0.1) for i in (1, 2, 3)}


def test_zip_pairs_values():
    spec = parse_spec({"method": "zip", "params": {"a.x": "1,2,3", "b.y": "4,5,6"}})
    assert spec.expand() == [{"a.x": 1, "b.y": 4}, {"a.x": 2, "b.y": 5}, {"a.x": 3, "b.y": 6}]
    # zip groups inside a grid
    spec = parse_spec({"zip": [["a.x", "b.y"]],
                       "params": {"a.x": "1,2", "c.z": "7,8,9", "b.y": "4,5"}})
    pts = spec.expand()
    assert len(pts) == 6 and all((p["a.x"], p["b.y"]) in ((1, 4), (2, 5)) for p in pts)
    with pytest.raises(ConfigError, match="equal numbers"):
        parse_spec({"method": "zip", "params": {"a.x": "1,2", "b.y": "1,2,3"}}).expand()


def test_random_is_reproducible_and_in_range():
    table = {"method": "random", "samples": 50, "seed": 7,
             "params": {"payload.mass": "interval(0.0, 0.5)",
                        "joints.0.ks": "loginterval(10, 1000)", "basis": "paper,clamped-mass"}}
    a, b = parse_spec(table).expand(), parse_spec(table).expand()
    assert a == b and len(a) == 50
    c = parse_spec({**table, "seed": 8}).expand()
    assert a != c
    m = np.array([p["payload.mass"] for p in a])
    k = np.array([p["joints.0.ks"] for p in a])
    assert np.all((m >= 0) & (m < 0.5)) and np.all((k >= 10) & (k < 1000))
    assert {p["basis"] for p in a} == {"paper", "clamped-mass"}


def test_latin_hypercube_fills_every_stratum_once():
    n = 20
    spec = parse_spec({"method": "lhs", "samples": n, "seed": 3,
                       "params": {"a.x": "interval(0, 1)", "b.y": "interval(-2, 2)",
                                  "c.z": "range(0, 20)"}})
    pts = spec.expand()
    for key, lo, hi in (("a.x", 0, 1), ("b.y", -2, 2)):
        u = (np.array([p[key] for p in pts]) - lo) / (hi - lo)
        assert sorted(np.floor(u * n).astype(int)) == list(range(n))
    # a discrete key with as many values as samples: each value exactly once
    assert sorted(p["c.z"] for p in pts) == list(range(20))


def test_random_needs_samples_and_grid_rejects_intervals():
    with pytest.raises(ConfigError, match="samples"):
        parse_spec({"method": "lhs", "params": {"a.x": "interval(0, 1)"}}).expand()
    with pytest.raises(ConfigError, match="continuous"):
        parse_spec({"params": {"a.x": "interval(0, 1)"}}).expand()
    with pytest.raises(ConfigError, match="unknown"):
        parse_spec({"methd": "grid"})
    with pytest.raises(ConfigError, match="method"):
        parse_spec({"method": "sobol"})


def test_nested_toml_params_are_dotted_keys():
    table = tomllib.loads('[sweep.params]\npayload.mass = "0, 0.1"\n"joints.0.ks" = [1.0]\n')
    spec = parse_spec(table["sweep"])
    assert list(spec.params) == ["payload.mass", "joints.0.ks"]


# ---------------------------------------------------------------------------- points
def test_points_are_resolved_configs_with_their_own_run_ids():
    sw = build_sweep(data_with({"params": {"payload.mass": "linspace(0, 0.5, 6)"}}), "t.toml")
    assert [p.params["payload.mass"] for p in sw.points] == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    for p in sw.points:
        assert p.config.payload.mass == p.params["payload.mass"]
        assert p.config.sweep is None  # a point is a single run
        single = parse_config({**BASE, "payload": {"mass": p.params["payload.mass"]}})
        assert p.run_id == run_id(single)
    assert len({p.run_id for p in sw.points}) == 6
    # linspace and the explicit list are the same points
    sw2 = build_sweep(data_with({"params": {"payload.mass": [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]}}))
    assert [p.run_id for p in sw2.points] == [p.run_id for p in sw.points]
    # the base (what the file runs alone) keeps the default
    assert sw.base.payload.mass == 0.1
    assert sw.id == "t"


def test_cli_params_replace_file_params():
    sw = build_sweep(data_with({"params": {"payload.mass": "0, 0.1", "joints.0.Ir": "0.02"}}),
                     params=["payload.mass=0.3,0.4,0.5"])
    assert [p.params["payload.mass"] for p in sw.points] == [0.3, 0.4, 0.5]
    assert list(sw.points[0].params) == ["payload.mass", "joints.0.Ir"]


def test_a_bad_point_fails_the_whole_sweep():
    with pytest.raises(ConfigError) as err:
        build_sweep(data_with({"params": {"payload.mass": "0.1, -1, 0.2"}}), "t.toml")
    msg = str(err.value)
    assert "sweep point 1" in msg and "payload.mass" in msg and "t.toml" in msg
    with pytest.raises(ConfigError, match="unknown key"):
        build_sweep(data_with({"params": {"payload.mas": "0.1, 0.2"}}))
    with pytest.raises(ConfigError, match="out of range"):
        build_sweep(data_with({"params": {"joints.5.ks": "1, 2"}}))
    with pytest.raises(ConfigError, match="unknown controller"):
        build_sweep(data_with({"params": {"controller.name": "open-loop, no-such-controller"}}))
    with pytest.raises(ConfigError, match="nothing to sweep"):
        build_sweep(dict(BASE))


def test_samplers_have_their_own_name():
    """Issue 20: one name, one meaning. The sweep's sampling methods are ``SAMPLERS``;
    ``METHODS`` is the solvers' (flexrun.simulation.integrate)."""
    import pytest

    import flexrun.sweeps as sweeps
    from flexrun.errors import ConfigError
    from flexrun.simulation.integrate import METHODS
    from flexrun.sweeps.spec import parse_spec

    assert sweeps.SAMPLERS == ("grid", "zip", "random", "lhs")
    assert not hasattr(sweeps, "METHODS") and "rk4" in METHODS
    with pytest.raises(ConfigError, match="expected one of .'grid', 'zip', 'random', 'lhs'"):
        parse_spec({"method": "rk4"})
