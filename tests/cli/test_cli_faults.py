"""Issue 16: a CONFIG that is not a TOML file gives one line and exit 2 in every command."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner
from config_cases import message_lines

from flexrun.cli import main

ROOT = Path(__file__).resolve().parents[2]


def flexrun(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "flexrun", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def bad_configs(tmp_path):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    files = {"directory": (tmp_path / "dir.toml", "is a directory"),
             "fifo": (fifo, "not a regular file"),
             "latin-1": (tmp_path / "latin.toml", "not UTF-8 text"),
             "utf-16": (tmp_path / "u16.toml", "UTF-16"),
             "binary": (tmp_path / "bin.toml", "binary file"),
             "nested": (tmp_path / "deep.toml", "nested too deeply"),
             "missing": (tmp_path / "nothing.toml", "No such file")}
    files["directory"][0].mkdir()
    files["latin-1"][0].write_bytes('name = "caf\xe9"\npreset = "IV"\n'.encode("latin-1"))
    files["utf-16"][0].write_bytes('preset = "IV"\n'.encode("utf-16"))
    files["binary"][0].write_bytes(bytes(range(256)))
    files["nested"][0].write_text("a = " + "[" * 2000 + "]" * 2000 + "\n")
    return files


@pytest.mark.parametrize("command", ["validate", "simulate", "sweep"])
def test_bad_config_files_one_line_exit_2(tmp_path, command):
    store = tmp_path / "store"
    extra = {"simulate": ["-o", store], "sweep": ["--store", store, "--param",
                                                  "payload.mass=0.1,0.2"]}.get(command, [])
    for kind, (path, what) in bad_configs(tmp_path).items():
        r = CliRunner().invoke(main, [command, str(path), *map(str, extra)])
        assert r.exit_code == 2, (kind, r.output)
        lines = message_lines(r.output)
        assert len(lines) == 1 and lines[0].startswith("error: "), (kind, r.stderr)
        assert what in lines[0] and str(path) in lines[0], (kind, lines)
        assert "Usage" not in r.output and isinstance(r.exception, SystemExit)
    assert not store.exists()


def test_fifo_as_config_does_not_hang_the_cli(tmp_path):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    r = flexrun("simulate", fifo, "-o", tmp_path / "store", timeout=60)
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0
    assert "not a regular file" in r.stderr


def test_nul_in_name_refused_before_the_run(tmp_path):
    # in-process: the NUL comes from the TOML escape, not from the argument list
    store = tmp_path / "store"
    r = CliRunner().invoke(main, ["simulate", str(ROOT / "experiments/paper/model4_bangbang.toml"),
                                  "-o", str(store), "--set", 'name="a\\u0000b"'])
    assert r.exit_code == 2 and r.stderr.count("\n") == 1 and "name:" in r.stderr
    assert "control characters" in r.stderr and not store.exists()
    assert isinstance(r.exception, SystemExit)               # no traceback: a clean exit


def test_unreadable_file(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root reads any file (the in-process test covers the message)")
    p = tmp_path / "locked.toml"
    p.write_text('preset = "IV"\n')
    p.chmod(0)
    r = flexrun("validate", p)
    assert r.returncode == 2 and "Permission denied" in r.stderr
