"""Issue 16, sweeps: damaged results are recomputed (exactly those points), sweep ids cannot
leave the store, and a full store stops the sweep with its failure table."""

from __future__ import annotations

import json
import os
import subprocess

import pytest
from click.testing import CliRunner
from config_cases import message_lines
from damage import DAMAGE, foreign

from flexrun.cli import main

PARAMS = "payload.mass=" + ",".join(f"{0.05 * i:.2f}" for i in range(len(DAMAGE) + 3))


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_sweep_recomputes_exactly_the_damaged_points(make_config, tmp_path):
    cfg = make_config(t_end=0.05)
    store = tmp_path / "store"
    r = run("sweep", cfg, "--store", store, "--param", PARAMS, "-j", "2", "-q")
    assert r.exit_code == 0, r.output
    manifest = json.loads((store / "sweeps" / "sweep.json").read_text())
    ids = [p["run_id"] for p in manifest["points"]]
    kinds = sorted(DAMAGE)
    damaged = {}
    for i, kind in enumerate(kinds):
        DAMAGE[kind](store / f"{ids[i]}.h5")
        damaged[i] = kind
    foreign(store / f"{ids[len(kinds)]}.h5", store / f"{ids[-1]}.h5")
    damaged[len(kinds)] = "foreign"
    untouched = {i: (store / f"{ids[i]}.h5").stat().st_mtime_ns for i in range(len(ids))
                 if i not in damaged}

    r = run("sweep", cfg, "--store", store, "--param", PARAMS, "--dry-run")
    assert r.exit_code == 0
    rows = {int(line.split()[0]): line for line in r.output.splitlines()[2:]}
    will_run = {i for i, line in rows.items() if "will run" in line}
    assert will_run == set(damaged), (will_run, damaged)
    assert f"{len(ids)} points, {len(ids) - len(damaged)} in store, {len(damaged)} to run" in (
        r.output)

    r = run("sweep", cfg, "--store", store, "--param", PARAMS, "-j", "2")
    assert r.exit_code == 0, r.output
    assert f"{len(damaged)} computed now, {len(ids) - len(damaged)} were in store" in r.output
    for i, stamp in untouched.items():
        assert (store / f"{ids[i]}.h5").stat().st_mtime_ns == stamp
    assert run("runs", "verify", "--store", store).exit_code == 0


@pytest.mark.parametrize("bad", ["/anywhere/x", "../../escape", "a/b", "..", ".hidden",
                                 "x" * 300, "esc\x1b[2J", "nul\x00", "tab\tid"])
def test_sweep_ids_cannot_leave_the_store(make_config, tmp_path, bad):
    cfg = make_config(t_end=0.05)
    store = tmp_path / "deep" / "store"
    before = set(tmp_path.rglob("*"))
    r = run("sweep", cfg, "--store", store, "--param", "payload.mass=0.1", "--sweep-id", bad)
    assert r.exit_code == 2, r.output
    lines = message_lines(r.output)
    assert len(lines) == 1 and "bad sweep id" in lines[0] and "\x1b" not in lines[0]
    assert set(tmp_path.rglob("*")) == before  # nothing created, inside or outside
    assert not os.path.exists("/anywhere")


def test_runs_ls_sweep_cannot_read_outside_the_store(tmp_path):
    store = tmp_path / "a" / "store"
    (store / "sweeps").mkdir(parents=True)
    (tmp_path / "outside.json").write_text("{}")
    r = run("runs", "ls", "--store", store, "--sweep", "../../outside")
    assert r.exit_code == 2 and "bad sweep id" in r.output


def test_a_manifest_without_run_ids_is_a_readable_error(make_config, tmp_path):
    cfg = make_config(t_end=0.05)
    store = tmp_path / "store"
    assert run("sweep", cfg, "--store", store, "--param", "payload.mass=0.1", "-q").exit_code == 0
    path = store / "sweeps" / "sweep.json"
    m = json.loads(path.read_text())
    del m["points"][0]["run_id"]
    path.write_text(json.dumps(m))
    r = run("runs", "ls", "--store", store, "--sweep", "sweep")
    assert r.exit_code == 2 and "no valid run_id" in r.output and r.output.count("\n") == 1


def test_where_nesting_and_length_are_limited(tmp_path):
    store = tmp_path / "s"
    store.mkdir()
    for expr in ["(" * 1000 + "a == 1" + ")" * 1000, " or ".join(["a == 1"] * 3000),
                 "not " * 500 + "a == 1"]:
        r = run("runs", "ls", "--store", store, "--where", expr)
        assert r.exit_code == 2 and r.output.count("\n") == 1 and len(r.output) < 300, r.output


def _tmpfs(tmp_path, options):
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(mnt)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    return mnt


@pytest.fixture
def small_tmpfs(tmp_path):
    mnt = _tmpfs(tmp_path, "size=400k")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], check=False)


@pytest.fixture
def read_only_fs(tmp_path):
    mnt = _tmpfs(tmp_path, "size=1m,ro")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], check=False)


def test_read_only_store_is_one_line_everywhere(make_config, read_only_fs, tmp_path):
    cfg = make_config(t_end=0.05)
    store = read_only_fs / "store"
    want = f"error: cannot write {store}: Read-only file system\n"
    r = run("simulate", cfg, "-o", store)
    assert r.exit_code == 2 and r.output == want, r.output
    r = run("sweep", cfg, "--store", store, "--param", "payload.mass=0.1,0.2", "-q")
    assert r.exit_code == 2 and r.output.endswith(want), r.output
    out = read_only_fs / "runs.csv"
    r = run("runs", "export", "--store", tmp_path, "-o", out)
    assert r.exit_code == 2 and f"cannot write {out}: Read-only file system" in r.output


def test_full_disk_stops_the_sweep_with_its_table_and_a_right_manifest(make_config,
                                                                       small_tmpfs, run_cli):
    cfg = make_config(t_end=0.5)  # about 40 kB a result: the 400 kB disk fills midway
    store = small_tmpfs / "store"
    params = "payload.mass=" + ",".join(f"{0.02 * i:.2f}" for i in range(20))
    p = run_cli("sweep", cfg, "--store", store, "--param", params, "-j", "2")
    assert p.returncode == 2, p.stdout + p.stderr
    full = f"error: cannot write {store}: No space left on device"
    assert p.stderr.strip().splitlines()[-2] == full
    assert "failed point" in p.stderr and "Traceback" not in p.stderr
    assert "Segmentation" not in p.stderr and p.returncode != -11
    m = json.loads((store / "sweeps" / "sweep.json").read_text())
    on_disk = {f.stem for f in store.glob("*.h5")}
    for pt in m["points"]:  # never ok for a file that is not there, never a false failure
        # (a full disk cannot take the last manifest update either: a point written then
        # may still read pending, and the next run finds it in the store)
        assert pt["status"] != "ok" or pt["run_id"] in on_disk
        assert pt["status"] in ("ok", "pending")
    assert not list(store.glob(".*.tmp"))
    assert len(on_disk) < 20


def test_dask_empty_scheduler_and_security_file(make_config, tmp_path):
    pytest.importorskip("distributed")
    from flexrun.sweeps.executors.dask import load_security

    cfg = make_config(t_end=0.05)
    store = tmp_path / "store"
    r = run("sweep", cfg, "--store", store, "--param", "payload.mass=0.1", "--scheduler", "")
    assert r.exit_code == 2 and "empty scheduler address" in r.output
    sec = tmp_path / "tls.toml"
    sec.write_text('tls_ca_file = "/no/such/ca.pem"\n')
    r = run("sweep", cfg, "--store", store, "--param", "payload.mass=0.1", "--scheduler",
            "tls://127.0.0.1:1", "--security", sec)
    assert r.exit_code == 2 and "tls_ca_file: no such file" in r.output
    sec.write_text('tls_cert = "x"\n')
    r = run("sweep", cfg, "--store", store, "--param", "payload.mass=0.1", "--security", sec)
    assert r.exit_code == 2 and "unknown key" in r.output
    assert not store.exists()
    sec.write_text("require_encryption = false\n")
    assert load_security(sec).require_encryption is False
