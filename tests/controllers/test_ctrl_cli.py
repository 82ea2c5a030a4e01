"""Bad controller input through the CLI: one line naming the field, exit code 2, no result."""

import math
import subprocess
import sys
import textwrap

import pytest
from click.testing import CliRunner
from config_cases import message_lines

from flexrun.cli import main

CASE = textwrap.dedent(f"""\
    preset = "{{preset}}"
    [reference]
    theta0 = [0.0, 0.0]
    thetaf = [{math.pi / 2}, {math.pi / 6}]
    t_d = 2.0
    [controller]
    name = "{{name}}"
    {{options}}
    [solver]
    t_end = 0.01
""")


def _write(tmp_path, name, options="", preset="IV"):
    p = tmp_path / "case.toml"
    p.write_text(CASE.format(name=name, options=options, preset=preset))
    return p


@pytest.mark.parametrize("name, options, preset, field", [
    ("computed-torque", "Kps = [1.0, 2.0, 3.0]", "IV", "controller.Kps"),
    ("composite-sp", "R = [1.0, -1.0]", "IV", "controller.R"),
    ("composite-sp", "R = [[1.0, 2.0], [2.0, 1.0]]", "IV", "controller.R"),
    ("lqr-tracking", "Q = 0.0", "IV", "controller.Q"),
    ("paper-gains", "", "III", "controller.name"),
    ("paper-gains", "Kvf = [[1.0, 2.0]]", "IV", "controller.Kvf"),
    ("pd", "gain = 3.0", "IV", "controller.gain"),
    ("no-such-controller", "", "IV", "controller.name"),
])
def test_bad_controller_input_exits_2_naming_the_field(tmp_path, name, options, preset, field):
    store = tmp_path / "store"
    res = CliRunner().invoke(main, ["simulate", str(_write(tmp_path, name, options, preset)),
                                    "-o", str(store)])
    assert res.exit_code == 2, res.output
    assert f"case.toml: {field}" in res.output        # the file, then the field
    assert "Traceback" not in res.output
    assert not store.exists() or not any(store.iterdir())


def test_tracking_controller_without_reference(tmp_path):
    p = tmp_path / "case.toml"
    p.write_text('preset = "IV"\n[controller]\nname = "pd"\n[solver]\nt_end = 0.01\n')
    res = CliRunner().invoke(main, ["simulate", str(p), "-o", str(tmp_path / "s")])
    assert res.exit_code == 2 and "reference" in res.output


def test_exit_code_from_a_real_process(tmp_path):
    """The same through ``python -m flexrun`` (the installed entry point's code path)."""
    p = _write(tmp_path, "composite-sp", "R = 0.0")
    proc = subprocess.run([sys.executable, "-m", "flexrun", "simulate", str(p), "-o",
                           str(tmp_path / "store")], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert "controller.R" in proc.stderr and "Traceback" not in proc.stderr
    assert len(message_lines(proc.stderr)) == 1


def test_a_good_controller_config_runs(tmp_path):
    store = tmp_path / "store"
    res = CliRunner().invoke(main, ["simulate", str(_write(tmp_path, "composite-sp")),
                                    "-o", str(store)])
    assert res.exit_code == 0, res.output
    assert "final_tracking_error" in res.output
    assert len(list(store.glob("*.h5"))) == 1
