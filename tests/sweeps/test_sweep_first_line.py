"""Issue 23: a sweep's first line comes before its points are built and before the
simulation modules load (``import flexrun.sweeps`` does not import them), and says what it
is doing; a bad config is still its one line alone."""

from __future__ import annotations

import subprocess
import sys

from config_cases import message_lines

HEAVY = ("numba", "scipy", "h5py", "flexrun.run.simulate", "flexrun.run.batch",
         "flexrun.run.build", "flexrun.controllers.composite", "flexrun.analysis.frequencies")


def test_the_sweeps_package_loads_no_simulation_module():
    code = ("import sys\nimport flexrun.cli.sweep\nfrom flexrun.sweeps import run_sweep, "
            f"LocalPool\nprint(' '.join(m for m in {HEAVY!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.split() == []


def test_the_first_line_says_what_the_sweep_does(make_config, run_cli, tmp_path):
    cfg = make_config(params={"payload.mass": '"0.0, 0.1, 0.2"'}, t_end=0.05)
    proc = run_cli("sweep", cfg, "--store", tmp_path / "st", "-j", "1", check=0)
    first = proc.stdout.splitlines()[0]
    assert first.startswith("[") and " s] building the 3 points of " in first, proc.stdout
    assert str(cfg) in first


def test_a_bad_point_is_one_line_on_stderr(make_config, run_cli, tmp_path):
    cfg = make_config(params={"payload.mass": '"0.1, -0.5"'}, t_end=0.05)
    proc = run_cli("sweep", cfg, "--store", tmp_path / "st", check=2)
    assert len(message_lines(proc.stderr)) == 1 and "payload.mass" in proc.stderr
    assert not (tmp_path / "st").exists() or not list((tmp_path / "st").glob("*.h5"))
