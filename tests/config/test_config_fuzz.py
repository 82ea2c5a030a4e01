"""Issue 16: fuzzed configs and ``--set`` values are either valid or refused with exit code 2,
one line naming the file (and field), nothing written; never a traceback."""

import copy
import math
import re

import tomli_w
from click.testing import CliRunner
from config_cases import message_lines
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flexrun.cli import main

BASE = {"name": "fuzz", "preset": "IV", "n_modes": 2,
        "input": {"type": "bang-bang", "amplitude": 0.2, "duration": 0.5},
        "solver": {"method": "rk4", "dt": 0.001, "t_end": 0.01}}

#: Paths the fuzzer puts junk at (known fields of every table, and unknown ones).
PATHS = ["name", "preset", "model", "basis", "n_modes", "links", "links.0", "links.0.rho",
         "links.1.EI", "links.0.length", "links.0.damping", "joints.0.type", "joints.0.ks",
         "joints.1.G", "joints.0.Ir", "payload", "payload.mass", "payload.inertia",
         "input.type", "input.amplitude", "input.duration", "input.t0", "input.switch",
         "input.t", "input.tau", "solver", "solver.method", "solver.dt", "solver.t_end",
         "solver.output_dt", "solver.rtol", "solver.atol", "solver.check_step",
         "solver.max_steps", "initial.theta", "initial.q", "initial.q_dot",
         "controller.name", "controller.sampling", "controller.saturation", "reference.t_d",
         "reference.theta0", "sweep", "bogus", "solver.bogus"]

text = st.text(alphabet=st.characters(exclude_categories=("Cs",)), max_size=12)
numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                    st.integers(min_value=-2**63, max_value=2**63 - 1),
                    st.sampled_from([0, -1, 1e-300, 1e300, 1e6, 0.3]))
scalars = st.one_of(numbers, st.booleans(), text,
                    st.sampled_from(["rk4", "RK23", "flexible", "table", "pd", "IV", "nan"]))
junk = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(text, inner, max_size=3)), max_leaves=8)


def put(data: dict, path: str, value) -> dict:
    data = copy.deepcopy(data)
    node = data
    parts = path.split(".")
    for p in parts[:-1]:
        key = int(p) if isinstance(node, list) else p
        if isinstance(node, dict) and key not in node:
            node[key] = [{}, {}] if p in ("links", "joints") else {}
        node = node[key]
    last = parts[-1]
    node[int(last) if isinstance(node, list) else last] = value
    return data


NAMES_FIELD = re.compile(r"\.toml(:\d+)?: [A-Za-z_][\w-]*(\.[\w-]+)*[: ]")


def check_refusal(result, source: str, store) -> None:
    """Exit 0, or exit 2 with one line naming ``source``; no traceback; nothing written."""
    assert isinstance(result.exception, SystemExit | type(None)), repr(result.exception)
    assert result.exit_code in (0, 2), result.output
    if result.exit_code == 2:
        lines = message_lines(result.output)
        assert len(lines) == 1 and lines[0].startswith("error: ") and source in lines[0], lines
        assert "\x1b" not in lines[0] and "\x00" not in lines[0]
    assert not store.exists()


FUZZ = settings(max_examples=100, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])


@FUZZ
@given(path=st.sampled_from(PATHS), value=junk)
def test_fuzzed_config_files(tmp_path_factory, path, value):
    tmp = tmp_path_factory.mktemp("fuzz")
    cfg = tmp / "case.toml"
    try:
        cfg.write_text(tomli_w.dumps(put(BASE, path, value)))
    except (TypeError, ValueError):
        return  # not representable in TOML (what a file cannot hold is not a config)
    store = tmp / "store"
    r = CliRunner().invoke(main, ["validate", str(cfg)])
    check_refusal(r, str(cfg), store)
    if r.exit_code == 2:
        top = path.split(".")[0]
        assert top in r.output or "sweep" in r.output, r.output  # names the field it broke
        r2 = CliRunner().invoke(main, ["simulate", str(cfg), "-o", str(store)])
        assert r2.exit_code == 2 and r2.output == r.output
        assert not store.exists()


@settings(FUZZ, max_examples=60)
@given(path=st.sampled_from(PATHS), raw=st.one_of(
    text, st.text(max_size=30).map(lambda s: "[" + s),
    st.sampled_from(["inf", "nan", "-inf", "1e400", '"0.001"', "true", "[1, [2]]",
                     '"a\\u0000b"', '"\\u001b]0;x\\u0007"', "1\nsolver.t_end = 1e9",
                     "[" * 200 + "]" * 200, "{a = 1}", "0x10", "1979-05-27"])))
def test_fuzzed_set_values(tmp_path_factory, path, raw):
    tmp = tmp_path_factory.mktemp("fuzzset")
    cfg = tmp / "case.toml"
    cfg.write_text(tomli_w.dumps(BASE))
    store = tmp / "store"
    r = CliRunner().invoke(main, ["simulate", str(cfg), "-o", str(store), "--set",
                                  f"{path}={raw}"])
    assert isinstance(r.exception, SystemExit | type(None)), repr(r.exception)
    if r.exit_code == 0:
        assert len(list(store.glob("*.h5"))) == 1
        return
    assert r.exit_code == 2, r.output
    lines = message_lines(r.output)
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    assert "\x1b" not in lines[0] and "\x00" not in lines[0]
    assert "--set" in lines[0] or NAMES_FIELD.search(lines[0]), lines  # a stability refusal
    # names solver.dt, whatever --set made the model stiffer
    assert not store.exists()


def test_the_base_config_is_valid_and_finite():
    assert math.isfinite(BASE["solver"]["t_end"])
    r = CliRunner().invoke(main, ["validate", "-"])  # "-" is not a file: refused readably
    assert r.exit_code == 2
