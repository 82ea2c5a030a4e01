"""The ``[motion]`` table (docs/config.md, docs/model.md section 17): what it accepts, and
every refusal in one line naming the file and the field, exit code 2, nothing written."""


import pytest
from config_cases import MOTION_BASE, MOTION_PARAMETERS, assert_refused, run

from flexrun.config import config_hash, load_config

BASE, PARAMETERS = MOTION_BASE, MOTION_PARAMETERS


def _write(path, kind="spin-up", parameters=None):
    path.write_text(BASE + f'type = "{kind}"\n'
                    + (PARAMETERS[kind] if parameters is None else parameters))
    return path


@pytest.fixture
def config(tmp_path):
    return _write(tmp_path / "motion.toml")


def test_a_motion_config_runs(config, tmp_path):
    res = run("simulate", config, "--store", tmp_path / "store")
    assert res.exit_code == 0, res.output
    assert "status:            ok" in res.output


@pytest.mark.parametrize("kind", list(PARAMETERS))
def test_each_type_validates(tmp_path, kind):
    res = run("validate", _write(tmp_path / "m.toml", kind))
    assert res.exit_code == 0, res.output


def test_parameters_per_joint(tmp_path):
    text = BASE.replace("type = \"flexible\", Ir = 0.01, G = 5.0, ks = 60.0", "Ir = 0.01")
    path = tmp_path / "m.toml"
    path.write_text(text.replace("joint = 1", "joint = [1, 2]")
                    + 'type = "quintic"\nthetaf = [1.0, -0.5]\nt_d = 0.5\n')
    cfg = load_config(path)
    assert cfg.motion.joints == [1, 2] and cfg.motion.thetaf == [1.0, -0.5]
    path.write_text(text.replace("joint = 1", "joint = [1, 2]")
                    + 'type = "table"\nt = [0.0, 1.0]\ntheta = [[0.0, 0.0], [1.0, -1.0]]\n')
    assert run("validate", path).exit_code == 0


def test_without_motion_the_run_id_is_unchanged(config):
    plain = config.with_name("plain.toml")
    plain.write_text(BASE.split("[motion]")[0])
    a = load_config(plain)
    assert "motion" not in a.resolved()
    b = load_config(config)
    assert config_hash(a) != config_hash(b)


REFUSALS = {
    "flexible-joint": ("spin-up", None, ["motion.joint=2"], "motion.joint"),
    "out-of-range": ("spin-up", None, ["motion.joint=3"], "motion.joint"),
    "index-zero": ("spin-up", None, ["motion.joint=0"], "motion.joint"),
    "repeated": ("spin-up", None, ["motion.joint=[1, 1]"], "motion.joint"),
    "input-torque": ("spin-up", None, ["input.type='constant'", "input.amplitude=0.1"],
                     "input"),
    "input-column": ("spin-up", None, ["input.type='step'", "input.amplitude=[0.1, 0.0]"],
                     "input"),
    "controller": ("spin-up", None, ["controller.name='pd'"], "controller.name"),
    "friction": ("spin-up", None, ["joints.0.friction={coulomb = 0.01}"],
                 "joints.0.friction"),
    "friction-elsewhere": ("spin-up", None, ["joints.1.friction={coulomb = 0.01}"],
                           "joints.1.friction"),
    "disturbance": ("spin-up", None, ["disturbance={type = 'step', amplitude = 0.1}"],
                    "disturbance"),
    "T-zero": ("spin-up", None, ["motion.T=0.0"], "motion.T"),
    "T-negative": ("spin-up", None, ["motion.T=[-1.0]"], "motion.T"),
    "missing-T": ("spin-up", "Omega = 1.0\n", [], "motion.T"),
    "foreign-key": ("quintic", None, ["motion.Omega=2.0"], "motion.Omega"),
    "t_d-zero": ("quintic", None, ["motion.t_d=0.0"], "motion.t_d"),
    "Omega-length": ("spin-up", None, ["motion.Omega=[1.0, 2.0]"], "motion.Omega"),
    "table-not-increasing": ("table", None, ["motion.t=[0.0, 0.5, 0.5]",
                                             "motion.theta=[0.0, 1.0, 2.0]"], "motion.t"),
    "table-one-point": ("table", None, ["motion.t=[0.0]", "motion.theta=[0.0]"], "motion.t"),
    "table-lengths": ("table", None, ["motion.t=[0.0, 0.5, 1.0]"], "motion.theta"),
    "table-columns": ("table", None, ["motion.theta=[[0.0, 1.0], [1.0, 1.0]]"],
                      "motion.theta"),
    "table-start": ("table", None, ["motion.theta=[0.3, 1.0]", "initial.theta=[0.0, 0.0]"],
                    "initial.theta"),
    "initial-rate": ("spin-up", None, ["initial.theta_dot=[1.0, 0.0]"], "initial.theta_dot"),
    "unknown-type": ("spin-up", None, ["motion.type='ramp'"], "motion.type"),
    "unknown-key": ("spin-up", None, ["motion.omega=1.0"], "motion.omega"),
}


@pytest.mark.parametrize("case", list(REFUSALS))
def test_refusals_name_the_field(tmp_path, case):
    kind, parameters, settings, field = REFUSALS[case]
    config = _write(tmp_path / "m.toml", kind, parameters)
    assert_refused(config, settings, tmp_path / "store", field)
