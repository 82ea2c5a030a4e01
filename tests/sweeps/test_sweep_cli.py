"""``flexrun sweep`` end to end, each in a fresh process: caching, failures, bad points,
changed definitions, a killed sweep resumed, Ctrl-C, concurrent sweeps, job timeouts."""

from __future__ import annotations

import json
import os
import shlex
import signal
import time
from pathlib import Path

from flexrun.io.hdf5 import read_result
from flexrun.io.store import Store


def results(store: Path) -> list[Path]:
    return sorted(store.glob("*.h5"))


def manifest(store: Path, sweep_id: str) -> dict:
    return json.loads((store / "sweeps" / f"{sweep_id}.json").read_text())


def all_ok(store: Path) -> bool:
    return all(read_result(p).status == "ok" for p in results(store))


def test_sweep_runs_then_caches(make_config, run_cli, tmp_path):
    cfg = make_config(params={"payload.mass": '"linspace(0, 0.3, 4)"'})
    store = tmp_path / "st"
    first = run_cli("sweep", cfg, "--store", store, "-j", "2", check=0)
    assert "4 to run" in first.stdout and "4 ok, 0 failed" in first.stdout
    files = results(store)
    assert len(files) == 4 and all_ok(store)
    masses = sorted(read_result(p).config_data()["payload"]["mass"] for p in files)
    assert masses == [0.0, 0.1, 0.2, 0.3]
    m = manifest(store, "sweep")
    assert m["state"] == "complete" and [p["status"] for p in m["points"]] == ["ok"] * 4
    assert {p["run_id"] for p in m["points"]} == {p.stem for p in files}
    assert all(p["metrics"]["max_tip_deflection"][0] > 0 for p in m["points"])
    stamps = {p: p.stat().st_mtime_ns for p in files}

    second = run_cli("sweep", cfg, "--store", store, check=0)
    assert "4 in store, 0 to run" in second.stdout and "0 computed now" in second.stdout
    assert {p: p.stat().st_mtime_ns for p in results(store)} == stamps  # nothing rewritten

    dry = run_cli("sweep", cfg, "--store", store, "--dry-run", "--force", check=0)
    assert dry.stdout.count("will run") == 4 and "--force (result in store)" in dry.stdout

    forced = run_cli("sweep", cfg, "--store", store, "--force", "--points", "1-2", "-q", check=0)
    assert forced.stdout == ""
    changed = [p for p in results(store) if p.stat().st_mtime_ns != stamps[p]]
    assert len(changed) == 2


def test_failing_points_are_recorded_and_listed_with_a_rerun_command(make_config, run_cli,
                                                                     tmp_path):
    # RK4 at dt = 20 ms (step check off) blows up: those points go non-finite
    cfg = make_config(params={"solver.dt": '"0.001, 0.02"', "payload.mass": '"0.1, 0.2"'},
                      extra="")
    store = tmp_path / "st"
    common = ("--store", store, "--set", "solver.check_step=false",
              "--set", "solver.output_dt=0.04")
    proc = run_cli("sweep", cfg, *common, "-j", "2", check=1)
    assert "FAILED point 2" in proc.stderr and "FAILED point 3" in proc.stderr
    assert "non-finite" in proc.stderr and "2 failed points" in proc.stderr
    rerun = proc.stderr.strip().splitlines()[-1].strip()
    assert rerun.endswith("--points 2,3")
    st = Store(store)
    m = manifest(store, "sweep")
    assert [p["status"] for p in m["points"]] == ["ok", "ok", "failed", "failed"]
    assert m["state"] == "failed"
    bad = read_result(store / f"{m['points'][2]['run_id']}.h5")
    assert bad.status == "failed" and "non-finite" in bad.attrs["error"]
    assert st.status(m["points"][0]["run_id"]).ok
    # the printed command reruns exactly the failed points
    again = run_cli(*shlex.split(rerun)[1:], check=1)
    assert "2 to run" in again.stdout and "2 failed" in again.stdout


def test_a_bad_point_fails_up_front_and_nothing_runs(make_config, run_cli, tmp_path):
    cfg = make_config(params={"payload.mass": '"0.1, -0.5, 0.2"'})
    store = tmp_path / "st"
    proc = run_cli("sweep", cfg, "--store", store, check=2)
    assert "sweep point 1" in proc.stderr and "payload.mass" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not store.exists() or not results(store)
    proc = run_cli("sweep", cfg, "--store", store, "--param", "payload.mass=linspace(0,1)",
                   check=2)
    assert "linspace() takes 3 arguments" in proc.stderr


def test_changed_definition_is_refused_with_the_difference(make_config, run_cli, tmp_path):
    cfg = make_config(params={"payload.mass": '"0.0, 0.2"'})
    store = tmp_path / "st"
    run_cli("sweep", cfg, "--store", store, "-j", "1", check=0)
    proc = run_cli("sweep", cfg, "--store", store, "--set", "solver.t_end=0.1", check=2)
    assert "defined differently" in proc.stderr and "solver.t_end: 0.2 -> 0.1" in proc.stderr
    assert len(results(store)) == 2
    dry = run_cli("sweep", cfg, "--store", store, "--set", "solver.t_end=0.1",
                  "--param", "payload.mass=0.0,0.2,0.4", "--dry-run", check=0)
    lines = [ln for ln in dry.stdout.splitlines() if "will run" in ln]
    assert len(lines) == 3
    assert "key differs from earlier run" in lines[0] and "solver.t_end: 0.2 -> 0.1" in lines[0]
    assert "new point" in lines[2] and "payload.mass: 0.2 -> 0.4" in lines[2]
    run_cli("sweep", cfg, "--store", store, "--set", "solver.t_end=0.1", "--update", check=0)
    assert len(results(store)) == 4


def _wait_for(cond, timeout=60.0, step=0.02):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(step)
    return False


def _no_children_left(pid_file_dir: Path) -> None:
    """No flexrun worker of the killed runner is still alive (they exit on their own)."""
    def gone():
        for d in Path("/proc").iterdir():
            if d.name.isdigit():
                try:
                    cmd = (d / "cmdline").read_bytes()
                    cwd = os.readlink(d / "cwd")
                except OSError:
                    continue
                if b"flexrun" in cmd and cwd == str(pid_file_dir):
                    return False
        return True
    assert _wait_for(gone, timeout=10), "worker processes outlived their runner"


def test_a_killed_sweep_resumes_where_it_stopped(make_config, run_cli, tmp_path, start_cli):
    # 12 points of 20 simulated seconds: long enough to be caught in the middle
    cfg = make_config(params={"payload.mass": '"linspace(0, 0.55, 12)"'}, t_end=20.0)
    store = tmp_path / "st"
    proc = start_cli("sweep", cfg, "--store", store, "-j", "2")
    assert _wait_for(lambda: len(results(store)) >= 2), proc.communicate()
    os.kill(proc.pid, signal.SIGKILL)  # the runner only; its workers must notice
    proc.communicate()
    _no_children_left(tmp_path)
    done = results(store)
    assert 2 <= len(done) < 12
    assert all_ok(store)  # every finished result is intact
    assert manifest(store, "sweep")["state"] == "running"  # as the runner left it
    assert not Store(store).sweep_running("sweep")       # but nobody runs it
    resumed = run_cli("sweep", cfg, "--store", store, "-j", "2", check=0)
    assert f"{len(done)} in store, {12 - len(done)} to run" in resumed.stdout
    assert len(results(store)) == 12 and all_ok(store)
    assert not list(store.glob(".*.tmp"))
    assert manifest(store, "sweep")["state"] == "complete"


def test_ctrl_c_stops_cleanly(make_config, tmp_path, start_cli):
    cfg = make_config(params={"payload.mass": '"linspace(0, 0.55, 12)"'}, t_end=20.0)
    store = tmp_path / "st"
    proc = start_cli("sweep", cfg, "--store", store, "-j", "2")
    assert _wait_for(lambda: len(results(store)) >= 2), proc.communicate()
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal sends on Ctrl-C: the whole group
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, out + err
    assert "interrupted" in err and "Traceback" not in err
    _no_children_left(tmp_path)
    assert all_ok(store) and not list(store.glob(".*.tmp"))
    m = manifest(store, "sweep")
    assert m["state"] == "interrupted"
    ok = {p["run_id"] for p in m["points"] if p["status"] == "ok"}
    assert ok <= {p.stem for p in results(store)}


def test_concurrent_sweeps_into_one_store(make_config, tmp_path, start_cli):
    a = make_config("a.toml", params={"payload.mass": '"0.0, 0.1, 0.2, 0.3"'})
    b = make_config("b.toml", params={"payload.mass": '"0.2, 0.3, 0.4, 0.5"'})
    store = tmp_path / "st"
    procs = [start_cli("sweep", c, "--store", store, "-j", "1") for c in (a, b)]
    outs = [p.communicate(timeout=180) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    assert len(results(store)) == 6 and all_ok(store)
    ma, mb = manifest(store, "a"), manifest(store, "b")
    assert ma["state"] == mb["state"] == "complete"
    # the two shared points were computed once, by one of the sweeps
    computed: dict[str, int] = {}
    for m in (ma, mb):
        for p in m["points"]:
            computed[p["run_id"]] = computed.get(p["run_id"], 0) + bool(p["computed"])
    assert sorted(computed.values()) == [1] * 6
    df = Store(store).runs()
    assert len(df) == 6 and not Store(store).problems


def test_a_second_runner_of_the_same_sweep_is_refused(make_config, tmp_path, run_cli, start_cli):
    # one point of 20000 simulated seconds: the first runner is busy for the whole test
    cfg = make_config(params={"payload.mass": "[0.1]"}, t_end=20000.0)
    store = tmp_path / "st"
    first = start_cli("sweep", cfg, "--store", store, "-j", "1",
                      "--set", "solver.output_dt=10.0")
    try:
        assert _wait_for(lambda: (store / "sweeps" / "sweep.json").exists()), \
            first.communicate()
        assert Store(store).sweep_running("sweep")
        second = run_cli("sweep", cfg, "--store", store, "--set", "solver.output_dt=10.0",
                         check=2)
        assert "being run by another process" in second.stderr
    finally:
        os.killpg(first.pid, signal.SIGKILL)
        first.communicate(timeout=60)


def test_job_timeout_records_a_failure(make_config, run_cli, tmp_path):
    # point 1 is 20000 simulated seconds (far beyond the limit at any speed); point 0 is short
    cfg = make_config(params={"solver.t_end": '"0.1, 20000.0"',
                              "solver.output_dt": '"0.01, 10.0"'},
                      extra='[sweep]\nzip = [["solver.t_end", "solver.output_dt"]]\n')
    store = tmp_path / "st"
    proc = run_cli("sweep", cfg, "--store", store, "--job-timeout", "2", "-j", "2", check=1)
    assert "timed out after 2 s" in proc.stderr
    m = manifest(store, "sweep")
    assert [p["status"] for p in m["points"]] == ["ok", "failed"]
    assert not list(store.glob(".*.tmp"))
