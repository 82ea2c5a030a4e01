"""``flexrun simulate``/``validate``/``info``/``schema``/``plugins`` end to end."""

import json
import subprocess
import sys
from pathlib import Path

import h5py
import pytest
from config_cases import model4_bangbang, run

ROOT = Path(__file__).resolve().parents[2]
SHORT = model4_bangbang(0.6, name="short Model IV")


@pytest.fixture
def case(tmp_path):
    p = tmp_path / "case.toml"
    p.write_text(SHORT)
    return p




def test_simulate_writes_one_result_named_by_run_id(case, tmp_path):
    store = tmp_path / "store"
    r = run("simulate", case, "-o", store)
    assert r.exit_code == 0, r.output
    files = list(store.glob("*.h5"))
    assert len(files) == 1
    rid = files[0].stem
    assert f"run id:            {rid}" in r.output
    assert "energy residual" in r.output and "max |tip defl.|" in r.output
    with h5py.File(files[0]) as f:
        assert f.attrs["run_id"] == rid and f.attrs["status"] == "ok"
        assert f["time"].shape == (601,)
    assert not list(store.glob(".*tmp"))


def test_set_override_changes_result_and_run_id(case, tmp_path):
    store = tmp_path / "s"
    run("simulate", case, "-o", store)
    r = run("simulate", case, "-o", store, "--set", "payload.mass=0.3", "--set",
            "links.0.EI=2")
    assert r.exit_code == 0, r.output
    files = sorted(store.glob("*.h5"))
    assert len(files) == 2
    with h5py.File([f for f in files if f.stem in r.output][0]) as f:
        assert "mass = 0.3" in f.attrs["config_toml"]


@pytest.mark.parametrize("text,fragment", [
    ("preset = \"IV\"\nlinks = [{EI = -1.0}]\n", "links.0.EI"),
    ("preset = \"IV\"\n[solver]\ndt = 0\n", "solver.dt"),
    ("preset = \"IV\"\n[solver\n", ":2"),
    ("preset = \"IV\"\nmystery = 1\n", "mystery: unknown key"),
])
def test_bad_config_exit_2_names_field_writes_nothing(tmp_path, text, fragment):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    store = tmp_path / "store"
    r = run("simulate", p, "-o", store)
    assert r.exit_code == 2
    assert str(p) in r.output and fragment in r.output
    assert "Traceback" not in r.output
    assert not store.exists() or not any(store.iterdir())


def test_missing_file_exit_2(tmp_path):
    r = run("simulate", tmp_path / "nope.toml")
    assert r.exit_code == 2 and "nope.toml" in r.output


def test_unstable_step_refused_exit_2(case, tmp_path):
    r = run("simulate", case, "-o", tmp_path / "s", "--set", "n_modes=3",
            "--set", 'solver.check_step="refuse"')
    assert r.exit_code == 2
    assert "solver.dt" in r.output and "stable only for dt <" in r.output
    assert not (tmp_path / "s").exists() or not list((tmp_path / "s").glob("*.h5"))


def test_unstable_step_substepped_by_default(case, tmp_path):
    r = run("simulate", case, "-o", tmp_path / "s", "--set", "n_modes=3",
            "--set", "solver.t_end=0.05")
    assert r.exit_code == 0, r.output
    assert "rk4 sub-steps:" in r.output and "above the largest stable RK4 step" in r.output
    (f,) = (tmp_path / "s").glob("*.h5")
    from flexrun.io.hdf5 import read_result

    attrs = read_result(f).attrs
    assert int(attrs["solver_substeps"]) > 1
    assert float(attrs["solver_internal_dt"]) == pytest.approx(1e-3 / int(attrs["solver_substeps"]))


def test_blow_up_recorded_as_failed_exit_1(case, tmp_path):
    store = tmp_path / "s"
    r = run("simulate", case, "-o", store, "--set", "n_modes=3", "--set",
            "solver.check_step=false")
    assert r.exit_code == 1
    assert "run failed" in r.output
    (f,) = store.glob("*.h5")
    with h5py.File(f) as h:
        assert h.attrs["status"] == "failed" and "non-finite" in h.attrs["error"]
        assert h["time"].shape[0] < 601


def test_validate_info_schema_plugins(case, tmp_path):
    r = run("validate", case)
    assert r.exit_code == 0 and "ok" in r.output
    run("simulate", case, "-o", tmp_path / "s")
    (f,) = (tmp_path / "s").glob("*.h5")
    r = run("info", f)
    assert r.exit_code == 0 and "short Model IV" in r.output
    # the arm's natural frequencies (as flexrun analyze), the basis labelled as the basis
    lines = r.output.splitlines()
    pinned = next(t for t in lines if t.strip().startswith("pinned"))
    basis = next(t for t in lines if t.strip().startswith("basis [rad/s]"))
    assert "natural frequencies of the arm" in r.output and "not the arm's" in basis
    a = run("analyze", case)
    first = a.output.splitlines()[1].split()          # "pinned [rad/s] 4.481, ..."
    assert first[2].rstrip(",") in pinned
    r = run("schema")
    schema = json.loads(r.output)
    assert "links" in schema["properties"]
    r = run("plugins")
    assert "chain" in r.output and "open-loop" in r.output


def test_python_dash_m_and_no_traceback(tmp_path, case):
    bad = tmp_path / "bad.toml"
    bad.write_text("preset = 'IV'\nn_modes = 0\n")
    p = subprocess.run([sys.executable, "-m", "flexrun", "simulate", str(bad), "-o",
                        str(tmp_path / "s")], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 2
    assert "n_modes" in p.stderr and "Traceback" not in p.stderr
    ok = subprocess.run([sys.executable, "-m", "flexrun", "simulate", str(case), "-o",
                         str(tmp_path / "s"), "-q"], capture_output=True, text=True, cwd=ROOT)
    assert ok.returncode == 0, ok.stderr
    assert Path(ok.stdout.strip()).exists()


@pytest.mark.parametrize("path", sorted((ROOT / "experiments").glob("*/*.toml")),
                         ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_every_shipped_config_validates(path):
    r = run("validate", path)
    assert r.exit_code == 0, r.output


def test_a_link_that_never_settles_reads_not_settled():
    """settling_time is NaN for a link still outside the band at the end (pd's gravity sag,
    experiments/physics/vertical_arm_pd.toml): printed as what it means."""
    from flexrun.cli.simulate import _with_unit

    assert _with_unit("settling_time", [float("nan"), 1.25]) == "not settled, 1.25 s"
    assert _with_unit("settling_time", [float("nan")] * 2) == "not settled, not settled"
    assert _with_unit("rms_tracking_error", [float("nan")]) == "nan"
    assert _with_unit("rms_tracking_error", [0.5]) == "0.5 rad"
