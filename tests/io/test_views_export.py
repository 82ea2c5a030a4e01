"""flexrun.open_result with to_xarray / to_dataframe, and `runs export --series` to CSV,
parquet and .mat, read back equal to the HDF5 data."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest
import scipy.io
from click.testing import CliRunner

import flexrun
from flexrun.cli import main
from flexrun.errors import ConfigError, StoreError

ROOT = Path(__file__).resolve().parents[2]
OLD_LAYOUT = Path(__file__).parent / "data" / "old_layout_v0.1.0.h5"
SWEEP = ROOT / "experiments" / "sweeps" / "model3_payload.toml"


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture(scope="module")
def sweep_store(tmp_path_factory):
    """A store with a three-point Model III payload sweep (0.1 s) and one tracking run."""
    store = tmp_path_factory.mktemp("store")
    r = invoke("sweep", SWEEP, "--param", "payload.mass=0,0.25,0.5", "-j", "1", "--store",
               store, "--set", "solver.t_end=0.1", "--set", "solver.output_dt=0.01")
    assert r.exit_code == 0, r.output
    cfg = flexrun.load_config(ROOT / "experiments/paper/model4_composite.toml",
                              ["solver.t_end=0.1", "solver.output_dt=0.01"])
    flexrun.run_to_store(cfg, store)
    return store


def h5_series(path) -> dict[str, np.ndarray]:
    out = {}
    with h5py.File(path) as f:
        t = f["time"][()]
        f.visititems(lambda k, o: out.__setitem__(k, o[()])
                     if isinstance(o, h5py.Dataset) and o.ndim and o.dims[0].label == "time"
                     and "/" in k and not k.endswith("/time") else None)
    return t, out


def sweep_files(store) -> list[Path]:
    df = flexrun.load_runs(store, sweep="model3_payload")
    return [store / f for f in df["file"]]


def test_open_result_by_path_id_and_prefix(sweep_store):
    p = sweep_files(sweep_store)[0]
    for ident in (p, str(p), p.stem, p.stem[:6]):
        r = flexrun.open_result(ident, store=sweep_store)
        assert r.run_id == p.stem
    with pytest.raises(StoreError):
        flexrun.open_result("ffffffffffff", store=sweep_store)
    with pytest.raises(StoreError):
        flexrun.open_result(sweep_store / "nope.h5")


def test_dataframe_long_and_wide_equal_the_file(sweep_store):
    p = sweep_files(sweep_store)[1]
    t, series = h5_series(p)
    r = flexrun.open_result(p)
    long = r.to_dataframe()
    assert list(long.columns) == ["time", "signal", "index", "value"]
    assert set(long["signal"]) == set(series)
    q = long[long.signal == "states/q"]
    n, m = series["states/q"].shape[1:]
    np.testing.assert_array_equal(q["value"].to_numpy().reshape(len(t), n, m),
                                  series["states/q"])
    assert list(q["index"][: n * m]) == [f"{i},{j}" for i in range(1, n + 1)
                                         for j in range(1, m + 1)]
    ee = long[long.signal == "outputs/end_effector"]
    assert list(ee["index"][:2]) == ["x", "y"]
    wide = r.to_dataframe(form="wide", signals=["states/theta", "outputs/energy"])
    np.testing.assert_array_equal(wide["time"], t)
    np.testing.assert_array_equal(wide["states/theta[2]"], series["states/theta"][:, 1])
    np.testing.assert_array_equal(wide["outputs/energy/kinetic"],
                                  series["outputs/energy/kinetic"])
    assert len(wide.columns) == 1 + 2 + 4
    with pytest.raises(ConfigError):
        r.to_dataframe(signals=["states/nothing"])
    with pytest.raises(ConfigError):
        r.to_dataframe(form="tall")


def test_to_xarray_tree_and_flat(sweep_store):
    p = sweep_files(sweep_store)[2]
    t, series = h5_series(p)
    r = flexrun.open_result(p)
    tree = r.to_xarray()
    ds = tree["states"].to_dataset()
    np.testing.assert_array_equal(ds["time"], t)
    np.testing.assert_array_equal(ds["q"].sel(link=2, mode=1), series["states/q"][:, 1, 0])
    assert ds["q"].attrs["units"] == "m" and ds["q"].dims == ("time", "link", "mode")
    assert tree.attrs["config"]["payload"]["mass"] == 0.5
    assert tree["metrics"].attrs["max_tip_deflection"].shape == (2,)
    assert tree["metrics"]["peak_torque"].dims == ("joint",)
    flat = r.to_xarray(flat=True)
    np.testing.assert_array_equal(flat["outputs/end_effector"].sel(xy="y"),
                                  series["outputs/end_effector"][:, 1])
    assert set(flat.attrs["modes"]) == {"beta", "omega", "phi_tip", "phi_tip_slope"}
    assert "energy_residual" in flat.attrs["metrics"]


def test_first_layout_file_as_xarray_and_frame():
    r = flexrun.open_result(OLD_LAYOUT)
    tree = r.to_xarray()
    np.testing.assert_array_equal(tree["link"], [1, 2])
    np.testing.assert_array_equal(tree["states"]["theta"], r["states/theta"])
    assert tree["reference"]["theta_plan"].dims == ("time", "link")
    df = r.to_dataframe(signals=["inputs/torque"], form="wide")
    np.testing.assert_array_equal(df["inputs/torque[1]"], r["inputs/torque"][:, 0])


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_export_series_table_reads_back_equal(sweep_store, tmp_path, fmt):
    out = tmp_path / f"series.{fmt}"
    r = invoke("runs", "export", "--series", "--format", fmt, "-o", out, "--store",
               sweep_store, "--sweep", "model3_payload")
    assert r.exit_code == 0, r.output
    df = pd.read_csv(out, dtype={"index": str}) if fmt == "csv" else pd.read_parquet(out)
    files = sweep_files(sweep_store)
    assert list(df.columns) == ["run_id", "time", "signal", "index", "value"]
    assert sorted(df["run_id"].unique()) == sorted(p.stem for p in files)
    for p in files:
        t, series = h5_series(p)
        mine = df[df.run_id == p.stem]
        for key, arr in series.items():
            got = mine[mine.signal == key]
            np.testing.assert_allclose(got["value"].to_numpy().reshape(arr.shape), arr,
                                       rtol=1e-15 if fmt == "csv" else 0, err_msg=key)
            np.testing.assert_allclose(got["time"].to_numpy()[:: max(1, arr[0].size)], t)


def test_export_series_wide_with_signal_filter(sweep_store, tmp_path):
    out = tmp_path / "wide.csv"
    r = invoke("runs", "export", "--series", "--wide", "--signals",
               "states/theta,outputs/tip_deflection", "-o", out, "--store", sweep_store,
               "--where", 'status == "ok" and payload.mass > 0.2')
    assert r.exit_code == 0, r.output
    df = pd.read_csv(out)
    assert list(df.columns) == ["run_id", "time", "states/theta[1]", "states/theta[2]",
                                "outputs/tip_deflection[1]", "outputs/tip_deflection[2]"]
    ids = set(df["run_id"])
    assert len(ids) == 2  # masses 0.25 and 0.5 of the sweep (the Model IV run has none)
    for rid in ids:
        _, series = h5_series(sweep_store / f"{rid}.h5")
        np.testing.assert_allclose(df[df.run_id == rid]["states/theta[2]"],
                                   series["states/theta"][:, 1], rtol=1e-15)


def test_export_series_mat_reads_back_equal(sweep_store, tmp_path):
    out = tmp_path / "runs.mat"
    r = invoke("runs", "export", "--series", "--format", "mat", "-o", out, "--store",
               sweep_store)
    assert r.exit_code == 0, r.output
    m = scipy.io.loadmat(out, simplify_cells=True)
    ids = list(np.atleast_1d(m["run_ids"]))
    assert len(ids) == 4
    for rid in ids:
        s = m[f"run_{rid}"]
        t, series = h5_series(sweep_store / f"{rid}.h5")
        np.testing.assert_array_equal(s["time"], t)
        for key, arr in series.items():
            node = s
            for part in key.split("/"):
                node = node[part]
            np.testing.assert_array_equal(node, arr, err_msg=key)
        assert s["units"]["states"]["q"] == "m"
        with h5py.File(sweep_store / f"{rid}.h5") as f:
            assert s["config_toml"] == f.attrs["config_toml"]
            np.testing.assert_array_equal(s["metrics"]["max_tip_deflection"],
                                          f["metrics"].attrs["max_tip_deflection"])
            np.testing.assert_array_equal(s["modes"]["omega"], f["modes/omega"][()])
        assert s["config"]["links"][0]["EI"] > 0 and s["status"] == "ok"


def test_export_series_bad_requests_exit_2(sweep_store, tmp_path):
    r = invoke("runs", "export", "--series", "--signals", "states/nothing", "--store",
               sweep_store)
    assert r.exit_code == 2 and "states/nothing" in r.output and "Traceback" not in r.output
    r = invoke("runs", "export", "--series", "--format", "mat", "--store", sweep_store)
    assert r.exit_code == 2 and "-o" in r.output
    r = invoke("runs", "export", "--format", "mat", "-o", tmp_path / "x.mat", "--store",
               sweep_store)
    assert r.exit_code == 2 and "--series" in r.output
    assert not (tmp_path / "x.mat").exists()
