"""A sweep checks every point as ``simulate`` would before anything runs, and points past the
RK4 stability limit run on sub-steps instead of failing."""

from __future__ import annotations

import h5py
from config_cases import message_lines

M4 = """\
name = "payload past the RK4 limit"
preset = "IV"
[input]
type = "bang-bang"
amplitude = 0.2
duration = 0.1
[solver]
method = "rk4"
dt = 0.001
t_end = 0.2
output_dt = 0.01
{extra}
[sweep.params]
"payload.mass" = "linspace(0.05, 0.5, 20)"
"""


def test_payload_sweep_past_the_rk4_limit_runs_every_point(tmp_path, run_cli):
    cfg = tmp_path / "m4.toml"
    cfg.write_text(M4.format(extra=""))
    store = tmp_path / "st"
    proc = run_cli("sweep", cfg, "--store", store, "-j", "2", check=0)
    assert "20 ok, 0 failed" in proc.stdout, proc.stdout + proc.stderr
    counts = []
    for f in sorted(store.glob("*.h5")):
        with h5py.File(f, "r") as h:
            assert h.attrs["status"] == "ok"
            counts.append((float(h["metrics"].attrs["energy_residual"]),
                           int(h.attrs["solver_substeps"])))
    assert len(counts) == 20
    # the heavy payloads are past the limit (Model IV: dt_max < 1 ms from about 0.3 kg)
    assert 0 < sum(c > 1 for _, c in counts) < 20
    assert all(r < 1e-6 for r, _ in counts)


def test_refused_point_stops_the_sweep_before_anything_runs(tmp_path, run_cli):
    cfg = tmp_path / "m4.toml"
    cfg.write_text(M4.format(extra='check_step = "refuse"'))
    store = tmp_path / "st"
    proc = run_cli("sweep", cfg, "--store", store, "-j", "2", check=2)
    err = proc.stderr
    assert "point " in err and "payload.mass=" in err and "solver.dt" in err, err
    assert "stable only for dt <" in err and "Traceback" not in err
    assert len(message_lines(err)) == 1
    assert not list(store.glob("**/*.h5")) and not list(store.glob("**/*.json"))


def test_controller_refusal_names_the_point(tmp_path, run_cli):
    cfg = tmp_path / "m4.toml"
    # composite-sp needs a [reference]: the first point already says so
    cfg.write_text(M4.format(extra="") + '[controller]\nname = "composite-sp"\n')
    proc = run_cli("sweep", cfg, "--store", tmp_path / "st", check=2)
    assert "point 0 (payload.mass=0.05)" in proc.stderr and "reference" in proc.stderr
