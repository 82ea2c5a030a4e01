"""`flexrun schema`: every config field and every built-in controller option has a
description, numbers have a unit, and the schema checks controller options."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from flexrun.cli import main
from flexrun.config import load_config
from flexrun.registry import controller_registry

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = sorted((ROOT / "experiments").rglob("*.toml"))
BUILT_IN = ["open-loop", "pd", "computed-torque", "composite-sp", "paper-gains",
            "lqr-tracking"]

_PATH = {"quasi_static": "reference", "quasi_static_rates": False, "path": "reference",
         "path_extend": 0.5, "path_basis": 8, "path_modes": None, "path_accel_weight": 0.0}
_CT = {"Kps": 5.0, "Kvs": 2.0, "velocity_terms": False}
#: The option defaults the controllers had before they declared option models.
DEFAULTS = {
    "open-loop": {},
    "pd": {"Kp": 10.0, "Kd": 4.0, "on": "link"},
    "computed-torque": _CT,
    "composite-sp": {**_CT, "Q": None, "R": 4.0, "schedule": "final", "schedule_points": 11,
                     **_PATH},
    "paper-gains": {**_CT, **_PATH, "Kpf": None, "Kvf": None, "scaling": "paper", "sign": 1},
    "lqr-tracking": {"Q": None, "R": 0.1, "deflection": True, "velocity_terms": True},
}


def _is_number(prop: dict) -> bool:
    """Whether a property holds numbers (a number, arrays of numbers, or either)."""
    kinds = [prop] + prop.get("anyOf", [])
    for k in kinds:
        while k.get("type") == "array":
            k = k.get("items", {})
        if k.get("type") in ("number", "integer"):
            return True
    return False


@pytest.fixture(scope="module")
def schema():
    r = CliRunner().invoke(main, ["schema"])
    assert r.exit_code == 0, r.output
    return json.loads(r.output)


def test_every_field_has_a_description_and_numbers_a_unit(schema):
    defs = schema["$defs"]
    objects = {"Config": schema, **defs}
    checked = 0
    for oname, obj in objects.items():
        for pname, prop in obj.get("properties", {}).items():
            where = f"{oname}.{pname}"
            assert prop.get("description", "").strip(), f"{where} has no description"
            if _is_number(prop):
                assert prop.get("unit"), f"{where} is a number without a unit"
            checked += 1
    assert checked > 60
    assert defs["LinkConfig"]["properties"]["EI"]["unit"] == "N m^2"
    assert defs["JointConfig"]["properties"]["ks"]["unit"] == "N m/rad"
    assert defs["SolverConfig"]["properties"]["t_end"]["unit"] == "s"


def test_controller_options_in_the_schema(schema):
    defs = schema["$defs"]
    rules = defs["ControllerConfig"]["allOf"]
    named = {r["if"]["properties"]["name"]["const"]: r["then"] for r in rules}
    assert set(BUILT_IN) <= set(named)
    for name in BUILT_IN:
        cls = controller_registry.get(name)
        key = f"{cls.__name__}Options"
        props = defs[key]["properties"]
        assert {k: p.get("default") for k, p in props.items()} == DEFAULTS[name], name
        assert named[name]["additionalProperties"] is False
        assert set(named[name]["properties"]) == set(props) | {"name", "sampling",
                                                               "saturation", "design"}
        assert getattr(cls, "OPTIONS", {}) == DEFAULTS[name]
    assert defs["PDOptions"]["properties"]["Kp"]["unit"] == "N m/rad"
    assert defs["CompositeSPOptions"]["properties"]["path_extend"]["unit"] == "s"


def test_shipped_configs_validate_against_the_schema(schema):
    jsonschema = pytest.importorskip("jsonschema")
    validator = jsonschema.Draft202012Validator(schema)
    assert len(CONFIGS) >= 10
    for path in CONFIGS:
        data = load_config(path).resolved()
        data.pop("sweep", None)
        errors = list(validator.iter_errors(data))
        assert not errors, f"{path.name}: {errors[0].message}"
    base = load_config(ROOT / "experiments/paper/model4_pd.toml").resolved()
    bad = json.loads(json.dumps(base))
    bad["controller"]["Kp_typo"] = 3.0
    assert list(validator.iter_errors(bad))
    bad = json.loads(json.dumps(base))
    bad["controller"]["on"] = "hub"
    assert list(validator.iter_errors(bad))


@pytest.mark.parametrize("option, message", [
    ("controller.Kp_typo=3", "unknown option for controller 'pd'"),
    ('controller.on="hub"', "controller.on"),
    ('controller.Kd="fast"', "controller.Kd"),
])
def test_validate_checks_controller_options(tmp_path, option, message):
    r = CliRunner().invoke(main, ["validate", str(ROOT / "experiments/paper/model4_pd.toml"),
                                  "--set", option])
    assert r.exit_code == 2, r.output
    assert message in r.output and "Traceback" not in r.output
    assert "model4_pd.toml" in r.output


def test_open_loop_refuses_options():
    r = CliRunner().invoke(main, ["validate", str(ROOT / "experiments/paper/model1_bangbang.toml"),
                                  "--set", "controller.Kp=3"])
    assert r.exit_code == 2 and "unknown option for controller 'open-loop'" in r.output


def test_the_physics_fields_state_their_choices_and_size(schema):
    """An editor checking against the schema sees what the validators refuse: two gravity
    components and the three kinematics."""
    p = schema["properties"]
    assert p["gravity"]["minItems"] == p["gravity"]["maxItems"] == 2
    assert p["kinematics"]["enum"] == ["linear", "second", "exact", None]
