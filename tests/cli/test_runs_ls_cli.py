"""``flexrun runs ls``: default columns, 1-based metric elements, --sort, --format, labels."""

from __future__ import annotations

import csv
import io

import pytest
from click.testing import CliRunner

from flexrun.cli import main
from flexrun.cli.runs import _column_of, _default_columns, _display, _factor_columns
from flexrun.io.store import Store
from tests.sweep_cases import run_tiny, tiny_sweep

LONG = "a study label long enough that twenty-eight characters would cut it before the end"
DATA = tiny_sweep(LONG, {"payload.mass": "0.0, 0.2, 0.1"}, duration=0.1)


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("ls") / "st"
    run_tiny(root, DATA, "ls.toml", "ls")
    return root


def invoke(*args, env=None):
    return CliRunner().invoke(main, [str(a) for a in args], env=env)


def test_metric_elements_are_printed_one_based_and_accepted_both_ways(store):
    r = invoke("runs", "ls", "--store", store, "--width", "0")
    header = r.output.splitlines()[0]
    assert "max_tip_deflection[1] [m]" in header and "max_tip_deflection[2] [m]" in header
    assert ".0 [" not in header and "[0]" not in header
    assert _display("peak_torque.0") == "peak_torque[1]"
    assert _display("links.0.EI") == "links.0.EI"        # a config path, as --set takes it
    df = Store(store).runs()
    assert _column_of("peak_torque[2]", df) == "peak_torque.1"
    a = invoke("runs", "ls", "--store", store, "--columns", "run_id,peak_torque[1]")
    b = invoke("runs", "ls", "--store", store, "--columns", "run_id,peak_torque.0")
    assert a.exit_code == 0 and a.output == b.output
    assert a.output.splitlines()[0].split() == ["run_id", "peak_torque[1]", "[N", "m]"]


def test_sort_ascending_descending_and_unknown_key(store):
    def masses(*extra):
        r = invoke("runs", "ls", "--store", store, "--columns", "payload.mass", *extra)
        assert r.exit_code == 0, r.output
        return [float(v) for v in r.output.split()[1:]]
    assert masses("--sort", "payload.mass") == [0.0, 0.1, 0.2]
    assert masses("--sort", "-payload.mass") == [0.2, 0.1, 0.0]
    r = invoke("runs", "ls", "--store", store, "--columns", "max_tip_deflection[1]",
               "--sort", "-max_tip_deflection[1]")
    tips = [float(v) for v in r.output.split()[2:]]
    assert len(tips) == 3 and tips == sorted(tips, reverse=True)
    r = invoke("runs", "ls", "--store", store, "--sort", "nope")
    assert r.exit_code == 2 and "--sort" in r.output and "nope" in r.output
    assert "Traceback" not in r.output


def test_formats_for_a_paper_and_a_spreadsheet(store):
    cols = ("--columns", "payload.mass,max_tip_deflection[1]", "--sort", "payload.mass")
    r = invoke("runs", "ls", "--store", store, "--format", "csv", *cols)
    rows = list(csv.reader(io.StringIO(r.output)))
    assert rows[0] == ["payload.mass", "max_tip_deflection[1] [m]"]
    df = Store(store).runs().sort_values("payload.mass")
    assert [float(x) for x in rows[1]] == [0.0, df["max_tip_deflection.0"].iloc[0]]  # exact
    r = invoke("runs", "ls", "--store", store, "--format", "markdown", *cols)
    lines = r.output.splitlines()
    assert lines[0] == "| payload.mass | max_tip_deflection[1] [m] |"
    assert lines[1] == "|---:|---:|" and len(lines) == 5
    r = invoke("runs", "ls", "--store", store, "--format", "latex", *cols)
    lines = r.output.splitlines()
    assert lines[0] == r"\begin{tabular}{rr}" and lines[1] == r"\toprule"
    assert lines[2] == r"payload.mass & max\_tip\_deflection[1] [m] \\"
    assert lines[-1] == r"\end{tabular}" and len(lines) == 9   # 3 runs
    # nothing is cut in an exported table, whatever the terminal
    r = invoke("runs", "ls", "--store", store, "--format", "markdown", env={"COLUMNS": "40"})
    assert LONG in r.output


def test_labels_use_the_room_the_terminal_has(store):
    r = invoke("runs", "ls", "--store", store, "--columns", "run_id,label", "--width", "200")
    assert LONG in r.output
    r = invoke("runs", "ls", "--store", store, "--columns", "run_id,label", "--width", "60")
    assert max(len(line) for line in r.output.splitlines()) <= 60
    assert LONG[:20] in r.output


def test_default_columns_are_the_parameters_that_tell_runs_apart():
    import pandas as pd

    df = pd.DataFrame({
        "run_id": ["a", "b", "c", "d"], "status": ["ok"] * 4, "label": ["x"] * 4,
        "preset": ["I", "II", "III", "IV"],
        "joints.0.type": ["rigid", "flexible", "rigid", "flexible"],   # follows from preset
        "joints.0.G": [1, 10, 1, 10],                                   # follows from preset
        "solver.dt": [0.001] * 4,                                       # constant
        "controller.name": ["open-loop"] * 4,
        "max_tip_deflection.0": [0.1, 0.2, 0.3, 0.4], "energy_residual": [1e-9] * 4,
        "rms_tracking_error.0": [float("nan")] * 4})
    cols = _default_columns(df, [])
    assert "preset" in cols
    assert not {"joints.0.type", "joints.0.G", "solver.dt"} & set(cols)
    assert "max_tip_deflection.0" in cols and "energy_residual" in cols
    assert "rms_tracking_error.0" not in cols              # open loop: not a headline
    controlled = df.assign(**{"controller.name": ["pd", "pd", "lqr", "lqr"],
                              "rms_tracking_error.0": [1.0, 2.0, 3.0, 4.0]})
    cols = _default_columns(controlled, [])
    assert "rms_tracking_error.0" in cols and "max_tip_deflection.0" not in cols
    # two parameters that vary independently are both kept
    assert _factor_columns(pd.DataFrame({"a": [1, 1, 2, 2], "b": [1, 2, 1, 2]}), ["a", "b"]) \
        == ["a", "b"]


def test_load_runs_file_opens_as_it_is(store, tmp_path, monkeypatch):
    import h5py

    from flexrun import load_runs

    monkeypatch.chdir(tmp_path)                   # elsewhere than the store
    df = load_runs(store)
    for f in df["file"]:
        assert f.startswith("/") and f.endswith(".h5")
        with h5py.File(f) as h:
            assert h.attrs["run_id"] in f
