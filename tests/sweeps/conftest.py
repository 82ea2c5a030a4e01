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
from dataclasses import dataclass
from pathlib import Path

import pytest
from click.testing import CliRunner

from flexrun.cli import main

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


@dataclass
class Completed:
    """What a CLI run returned: the fields of :class:`subprocess.CompletedProcess` the tests
    read."""

    returncode: int
    stdout: str
    stderr: str


@pytest.fixture
def run_cli(tmp_path, monkeypatch):
    """``run_cli("sweep", cfg, "--store", store, ...)`` -> :class:`Completed`.

    In-process (click's runner, cwd ``tmp_path``): the sweep's workers are real processes
    all the same. ``fresh=True`` starts ``python -m flexrun`` instead, for a test about the
    process itself (its start-up, its imports).
    """
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.delenv("COLUMNS", raising=False)

    def run(*args, timeout=180, check=None, fresh=False):
        if fresh:
            proc = subprocess.run([sys.executable, "-m", "flexrun", *map(str, args)],
                                  cwd=tmp_path, env=cli_env(), capture_output=True, text=True,
                                  timeout=timeout)
            done = Completed(proc.returncode, proc.stdout, proc.stderr)
        else:
            res = CliRunner().invoke(main, [str(a) for a in args])
            if res.exception is not None and not isinstance(res.exception, SystemExit):
                raise res.exception
            done = Completed(res.exit_code, res.stdout, res.stderr)
        if check is not None:
            assert done.returncode == check, done.stdout + done.stderr
        return done
    return run


def _sigint_default() -> None:
    """In the child before exec: SIGINT as a terminal's program has it."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture
def start_cli(tmp_path):
    """``start_cli(ARGS...)`` -> Popen of ``flexrun ARGS`` in its own session (so a test can
    signal its process group, as a terminal does on Ctrl-C), with SIGINT's default
    disposition as a terminal gives it (an ignored SIGINT is inherited: a test runner's
    worker that ignores it would leave the sweep deaf to the test's Ctrl-C)."""
    procs = []

    def start(*args) -> subprocess.Popen:
        p = subprocess.Popen([sys.executable, "-m", "flexrun", *map(str, args)], cwd=tmp_path,
                             env=cli_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True, start_new_session=True, preexec_fn=_sigint_default)
        procs.append(p)
        return p

    yield start
    for p in procs:  # never leave a runner behind, whatever the test did
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
            p.communicate(timeout=30)
