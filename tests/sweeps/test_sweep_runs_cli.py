"""``flexrun runs ls | show | export`` on a small store (in-process, click's CliRunner)."""

from __future__ import annotations

import io

import pandas as pd
import pytest
from click.testing import CliRunner

from flexrun.cli import main
from flexrun.sweeps import LocalPool, build_sweep, run_sweep
from tests.sweep_cases import tiny_sweep

DATA = tiny_sweep("runs test", {"payload.mass": "0.0, 0.2, 0.4"}, duration=0.1, t_end=0.05)


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    sweep = build_sweep(DATA, "demo.toml")
    report = run_sweep(sweep, root, LocalPool(1, start_method="fork"), points={0, 1})
    assert sorted(report.outcomes) == [0, 1]
    return root, sweep


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def test_ls_lists_runs_and_sweep_points(store):
    root, sweep = store
    out = invoke("runs", "ls", "--store", root)
    assert out.exit_code == 0
    assert all(p.run_id in out.output for p in sweep.points[:2])
    assert "payload.mass" in out.output  # the config field that varies
    out = invoke("runs", "ls", "--store", root, "--sweep", "demo", "--width", "0")
    lines = out.output.strip().splitlines()
    assert len(lines) == 4 and "pending" in lines[3] and sweep.points[2].run_id in lines[3]
    out = invoke("runs", "ls", "--store", root, "--sweep", "demo", "--width", "0", "--where",
                 'status == "ok" and payload.mass > 0.1')
    assert out.exit_code == 0 and len(out.output.strip().splitlines()) == 2
    assert sweep.points[1].run_id in out.output


def test_ls_bad_input_exits_2(store):
    root, _ = store
    out = CliRunner().invoke(main, ["runs", "ls", "--store", str(root), "--where",
                                    "payload.mass = 1"])
    assert out.exit_code == 2 and "use ==" in out.output
    out = CliRunner().invoke(main, ["runs", "ls", "--store", str(root), "--sweep", "nope"])
    assert out.exit_code == 2 and "no sweep 'nope'" in out.output


def test_show_run_and_sweep(store):
    root, sweep = store
    rid = sweep.points[1].run_id
    out = invoke("runs", "show", rid[:6], "--store", root)
    assert out.exit_code == 0 and f"run {rid}" in out.output
    assert "max_tip_deflection" in out.output and "mass = 0.2" in out.output
    out = invoke("runs", "show", "demo", "--store", root)
    assert out.exit_code == 0 and "payload.mass[3]" in out.output
    assert "2 ok" in out.output and "1 pending" in out.output


def test_export_csv_and_parquet(store, tmp_path):
    root, sweep = store
    out = invoke("runs", "export", "--format", "csv", "--store", root)
    df = pd.read_csv(io.StringIO(out.output))
    assert sorted(df["payload.mass"]) == [0.0, 0.2]
    assert {"run_id", "status", "energy_residual", "max_tip_deflection.1",
            "solver.t_end"} <= set(df.columns)
    target = tmp_path / "runs.parquet"
    out = invoke("runs", "export", "--format", "parquet", "-o", target, "--store", root,
                 "--sweep", "demo")
    assert out.exit_code == 0
    back = pd.read_parquet(target)
    assert list(back["point"]) == [0, 1, 2] and list(back["status"]) == ["ok", "ok", "pending"]


def test_a_corrupt_file_is_a_warning_not_a_crash(store, tmp_path):
    import shutil

    root, _ = store
    copy = tmp_path / "copy"
    shutil.copytree(root, copy)
    (copy / "deadbeefdeadbeef.h5").write_bytes(b"\x89HDF garbage")
    out = CliRunner().invoke(main, ["runs", "ls", "--store", str(copy)])
    assert out.exit_code == 0
    assert "warning: skipped" in out.output and "deadbeefdeadbeef.h5" in out.output
