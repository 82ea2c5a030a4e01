"""Hostile input to the fields beyond the paper (``gravity``, ``kinematics``, ``[motion]``,
``[metrics] deflection_limit`` / ``rate_limit``; docs/config.md) through ``simulate``,
``validate``, ``sweep`` (``--param``, ``--set`` and ``[sweep.params]``) and ``analyze``:
each is exit code 2 with one line naming the file and the field, nothing in the store.
The refusals of tests/config/test_motion.py and tests/run/test_physics_config.py are not
repeated here."""

from __future__ import annotations

from pathlib import Path

import pytest
from config_cases import MOTION_BASE, MOTION_PARAMETERS, assert_refused, message_lines, run

from flexrun.config import parse_config
from flexrun.errors import ConfigError
from flexrun.models.chain_model import ChainModel
from flexrun.registry import model_registry
from flexrun.run.build import build_model

PAPER = Path(__file__).resolve().parents[2] / "experiments" / "paper"
MODEL1 = PAPER / "model1_bangbang.toml"

MOTION, KINDS = MOTION_BASE, MOTION_PARAMETERS


def _motion(tmp_path, kind: str = "spin-up", extra: str = "") -> Path:
    path = tmp_path / f"{kind}.toml"
    path.write_text(MOTION + f'type = "{kind}"\n' + KINDS[kind] + extra)
    return path


def _one_line(res, field: str) -> str:
    assert res.exit_code == 2, res.output
    lines = message_lines(res.output)
    assert len(lines) == 1 and field in lines[0] and "Traceback" not in res.output, res.output
    return lines[0]


PHYSICS = {   # override on Model I bang-bang -> field named, words in the message
    "gravity-one": ("gravity=[9.81]", "gravity", "2 values"),
    "gravity-empty": ("gravity=[]", "gravity", "2 values"),
    "gravity-text": ('gravity="down"', "gravity", "valid list"),
    "gravity-scalar": ("gravity=9.81", "gravity", "valid list"),
    "gravity-element": ('gravity=["a", 1.0]', "gravity.0", "valid number"),
    "gravity-bool": ("gravity=[true, 0.0]", "gravity.0", "valid number"),
    "gravity-nested": ("gravity=[[0.0], [1.0]]", "gravity.0", "valid number"),
    "gravity-nan": ("gravity=[nan, 0.0]", "gravity.0", "finite"),
    "gravity-inf": ("gravity=[0.0, -inf]", "gravity.1", "finite"),
    "gravity-huge": ("gravity=[0.0, -1e300]", "gravity", "not a gravity"),
    "gravity-1e6": ("gravity=[1e6, 0.0]", "gravity", "at most 10000"),
    "kinematics-case": ('kinematics="Exact"', "kinematics", "did you mean 'exact'?"),
    "kinematics-empty": ('kinematics=""', "kinematics", "linear, second or exact"),
    "kinematics-number": ("kinematics=1", "kinematics", "valid string"),
    "deflection-negative": ("metrics.deflection_limit=-0.1", "metrics.deflection_limit",
                            "greater than 0"),
    "deflection-zero": ("metrics.deflection_limit=0", "metrics.deflection_limit",
                        "greater than 0"),
    "deflection-nan": ("metrics.deflection_limit=nan", "metrics.deflection_limit", "finite"),
    "rate-negative": ("metrics.rate_limit=-1", "metrics.rate_limit", "greater than 0"),
    "rate-nan": ("metrics.rate_limit=nan", "metrics.rate_limit", "finite"),
    "rate-inf": ("metrics.rate_limit=inf", "metrics.rate_limit", "finite"),
    "rate-text": ('metrics.rate_limit="0.5"', "metrics.rate_limit", "valid number"),
}


@pytest.mark.parametrize("case", list(PHYSICS))
def test_physics_fields_refused_by_simulate(tmp_path, case):
    setting, field, words = PHYSICS[case]
    assert_refused(MODEL1, [setting], tmp_path / "store", field)
    line = _one_line(run("simulate", MODEL1, "--set", setting, "--store", tmp_path / "s2"),
                     field)
    assert words in line and "model1_bangbang.toml" in line


@pytest.mark.parametrize("case", ["gravity-huge", "gravity-nan", "kinematics-case",
                                  "rate-negative"])
def test_physics_fields_refused_by_validate_and_analyze(case):
    setting, field, words = PHYSICS[case]
    for command in ("validate", "analyze"):
        assert words in _one_line(run(command, MODEL1, "--set", setting), field)


MOTIONS = {   # (kind, settings) -> field named, words in the message
    "joint-negative": ("spin-up", ["motion.joint=-1"], "motion.joint", "numbered from 1"),
    "joint-empty": ("spin-up", ["motion.joint=[]"], "motion.joint", "non-empty"),
    "joint-float": ("spin-up", ["motion.joint=1.0"], "motion.joint", "valid integer"),
    "joint-bool": ("spin-up", ["motion.joint=true"], "motion.joint", "valid integer"),
    "joint-text": ("spin-up", ['motion.joint="1"'], "motion.joint", "valid integer"),
    "Omega-nan": ("spin-up", ["motion.Omega=nan"], "motion.Omega", "finite"),
    "Omega-inf": ("spin-up", ["motion.Omega=inf"], "motion.Omega", "finite"),
    "Omega-list-nan": ("spin-up", ["motion.Omega=[nan]"], "motion.Omega.0", "finite"),
    "Omega-empty": ("spin-up", ["motion.Omega=[]"], "motion.Omega", "0 values for 1 "
                    "prescribed joint"),
    "T-nan": ("spin-up", ["motion.T=nan"], "motion.T", "finite"),
    "thetaf-nan": ("quintic", ["motion.thetaf=nan"], "motion.thetaf", "finite"),
    "t_d-negative": ("quintic", ["motion.t_d=-1.0"], "motion.t_d", "> 0"),
    "thetaf-length": ("quintic", ["motion.thetaf=[1.0, 2.0]"], "motion.thetaf",
                      "2 values for 1 prescribed joint"),
    "table-t-nan": ("table", ["motion.t=[0.0, nan]"], "motion.t.1", "finite"),
    "table-theta-nan": ("table", ["motion.theta=[0.0, nan]"], "motion.theta.1", "finite"),
    "table-theta-inf": ("table", ["motion.theta=[0.0, inf]"], "motion.theta.1", "finite"),
    "table-t-decreasing": ("table", ["motion.t=[0.5, 0.0]"], "motion.t", "increasing"),
    "table-theta-ragged": ("table", ["motion.theta=[[0.0, 1.0], 1.0]"], "motion.theta",
                           "one angle per time"),
    "controller": ("spin-up", ["controller.name='computed-torque'"], "controller.name",
                   "open loop"),
    "bang-bang-on-all": ("spin-up", ["input.type='bang-bang'", "input.amplitude=0.2"],
                         "input", "joint 1 is prescribed"),
    # an RK4 step that cannot resolve the profile (sampled at the half steps)
    "T-below-step": ("spin-up", ["motion.T=1e-300"], "motion.T", "shorter than the RK4 step"),
    "t_d-below-step": ("quintic", ["motion.t_d=5e-4"], "motion.t_d", "solver.dt = 0.001"),
    "table-spacing": ("table", ["motion.t=[0.0, 1e-300]"], "motion.t", "spacing of 1e-300"),
    "Omega-huge": ("spin-up", ["motion.Omega=1e300"], "motion.Omega", "per RK4 step"),
    "Omega-per-joint": ("spin-up", ["motion.Omega=[2000.0]"], "motion.Omega",
                        "turns the joint by 2 rad"),
    "thetaf-huge": ("quintic", ["motion.thetaf=1e300"], "motion.thetaf", "per RK4 step"),
    "table-theta-huge": ("table", ["motion.theta=[0.0, 1e300]"], "motion.theta",
                         "per RK4 step"),
    # adaptive methods: no step to compare with, but a degenerate spline is still refused
    "table-degenerate-adaptive": ("table", ["motion.t=[0.0, 1e-300]", "solver.method=RK45"],
                                  "motion.t", "not finite"),
}


@pytest.mark.parametrize("case", list(MOTIONS))
def test_motion_refused_by_simulate_and_validate(tmp_path, case):
    kind, settings, field, words = MOTIONS[case]
    config = _motion(tmp_path, kind)
    assert_refused(config, settings, tmp_path / "store", field)
    args = [a for s in settings for a in ("--set", s)]
    line = _one_line(run("validate", config, *args), field)
    assert words in line and config.name in line


def test_a_resolved_profile_still_runs(tmp_path):
    """The step checks leave a profile the step resolves alone: T = dt, 0.99 rad/step."""
    config = _motion(tmp_path)
    res = run("simulate", config, "--store", tmp_path / "s", "--set", "motion.T=0.001",
              "--set", "motion.Omega=990.0", "--set", "solver.t_end=0.002")
    assert res.exit_code in (0, 1) and "error: " + config.name not in res.output, res.output


@pytest.mark.parametrize("how", ["param", "set", "table"])
def test_sweep_over_the_new_fields_refuses_a_bad_point(tmp_path, how):
    config = _motion(tmp_path)
    store = tmp_path / "store"
    if how == "param":
        res = run("sweep", config, "--store", store, "--param", "kinematics=linear,exakt")
        field = "kinematics"
    elif how == "set":
        res = run("sweep", config, "--store", store, "--param", "motion.Omega=1.0,2.0",
                  "--set", "gravity=[1.0]")
        field = "gravity"
    else:
        config.write_text(config.read_text() + '[sweep]\nmethod = "grid"\n[sweep.params]\n'
                          '"motion.T" = [0.5, 0.0]\n"gravity" = [[0.0, 0.0], [0.0, -9.81]]\n')
        res = run("sweep", config, "--store", store)
        field = "motion.T"
    line = _one_line(res, field)
    assert config.name in line
    assert not store.exists() or not any(store.rglob("*.h5"))


class LinearOnly(ChainModel):
    """A model plugin that builds the paper's model whatever the config asks for."""

    @classmethod
    def from_data(cls, data):
        return super().from_data({k: v for k, v in data.items()
                                  if k not in ("kinematics", "gravity")})


@pytest.fixture
def linear_only():
    model_registry.register("tests-linear-only", LinearOnly, source="tests")
    yield "tests-linear-only"
    model_registry._entries.pop("tests-linear-only")


@pytest.mark.parametrize("key, value", [("kinematics", "exact"), ("gravity", [0.0, -9.81])])
def test_a_model_plugin_that_ignores_a_field_is_refused(linear_only, key, value):
    cfg = parse_config({"preset": "I", "model": linear_only, key: value}, source="p.toml")
    with pytest.raises(ConfigError, match=f"does not implement {key}") as err:
        build_model(cfg)
    assert err.value.field == key
    build_model(parse_config({"preset": "I", "model": linear_only}))   # the defaults build


def test_validate_and_info_say_what_is_beyond_the_paper(tmp_path):
    config = _motion(tmp_path)
    res = run("validate", config, "--set", "kinematics=second", "--set",
              "gravity=[0.0, -9.81]")
    assert res.exit_code == 0, res.output
    assert ("2 links, 2 modes; kinematics second; gravity [0, -9.81] m/s^2; motion spin-up "
            "of joint 1, run id") in res.output
    res = run("simulate", config, "--store", tmp_path / "s", "-q", "--set", "kinematics=second")
    assert res.exit_code == 0, res.output
    info = run("info", res.output.strip().splitlines()[-1])
    assert "physics         kinematics second; motion spin-up of joint 1" in info.output
    plain = run("validate", MODEL1)
    assert "1 link, 2 modes, run id" in plain.output and "physics" not in plain.output
