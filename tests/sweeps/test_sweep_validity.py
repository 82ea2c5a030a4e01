"""A sweep says which of its points ran the linear kinematics beyond its range (the
validity warning of docs/model.md, section 16), on the point's line and in the summary."""

from __future__ import annotations


def test_points_beyond_the_linear_range_are_named(make_config, run_cli, tmp_path):
    # Model III at 0.2 s: a 0.2 N m bang-bang stays in range (max |w|/l 0.017), 2 N m does not
    cfg = make_config(params={"input.amplitude": "[0.2, 2.0]"})
    out = run_cli("sweep", cfg, "--store", tmp_path / "s", "-j", "1", check=0)
    lines = out.stderr.splitlines() + out.stdout.splitlines()
    point_lines = [ln for ln in lines if "input.amplitude=" in ln and "] ok" in ln]
    assert len(point_lines) == 2, out.stdout + out.stderr
    warned = [ln for ln in point_lines if "validity warning" in ln]
    assert len(warned) == 1 and "input.amplitude=2" in warned[0], point_lines
    summary = [ln for ln in out.stderr.splitlines() if ln.startswith("warning: 1 point ")]
    assert len(summary) == 1 and 'kinematics = "exact"' in summary[0], out.stderr
    again = run_cli("sweep", cfg, "--store", tmp_path / "s", check=0)   # all stored
    assert "warning:" not in again.stderr
