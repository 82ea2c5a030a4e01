"""Fixtures of the sweep tests: short Model III sweep configs and a CLI runner.

Every sweep here is Model III with a 0.2 s horizon (RK4 1 ms, output every 10 ms), so a point
takes a fraction of a second and a sweep of a few points a few seconds including start-up.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

BASE = """\
name = "sweep test"
preset = "III"
[input]
type = "bang-bang"
amplitude = 0.2
duration = 0.1
[solver]
method = "rk4"
dt = 0.001
t_end = {t_end}
output_dt = 0.01
"""


def write_config(path: Path, params: dict[str, str] | None = None, t_end: float = 0.2,
                 extra: str = "") -> Path:
    """A Model III config with ``[sweep.params]`` from ``params`` (TOML value texts)."""
    text = BASE.format(t_end=t_end) + textwrap.dedent(extra)
    if params:
        text += "[sweep.params]\n" + "".join(f'"{k}" = {v}\n' for k, v in params.items())
    path.write_text(text)
    return path


@pytest.fixture
def make_config(tmp_path):
    """``make_config(name, params, t_end=0.2, extra="")`` -> path of a config in tmp_path."""
    def make(name="sweep.toml", params=None, t_end=0.2, extra=""):
        return write_config(tmp_path / name, params, t_end, extra)
    return make


def cli_env() -> dict:
    env = dict(os.environ)
    env["MPLBACKEND"] = "Agg"
    env.pop("COLUMNS", None)
    return env


@pytest.fixture
def run_cli(tmp_path):
    """``run_cli("sweep", cfg, "--store", store, ...)`` -> CompletedProcess (a fresh process)."""
    def run(*args, timeout=180, check=None):
        proc = subprocess.run([sys.executable, "-m", "flexrun", *map(str, args)],
                              cwd=tmp_path, env=cli_env(), capture_output=True, text=True,
                              timeout=timeout)
        if check is not None:
            assert proc.returncode == check, proc.stdout + proc.stderr
        return proc
    return run


@pytest.fixture
def start_cli(tmp_path):
    """``start_cli(ARGS...)`` -> Popen of ``flexrun ARGS`` in its own session (so a test can
    signal its process group, as a terminal does on Ctrl-C)."""
    procs = []

    def start(*args) -> subprocess.Popen:
        p = subprocess.Popen([sys.executable, "-m", "flexrun", *map(str, args)], cwd=tmp_path,
                             env=cli_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True, start_new_session=True)
        procs.append(p)
        return p

    yield start
    for p in procs:  # never leave a runner behind, whatever the test did
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
            p.communicate(timeout=30)
