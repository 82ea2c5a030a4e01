"""``flexrun analyze`` end to end: text, JSON, selections, sweeps and bad input."""

import json
import re
from pathlib import Path

import numpy as np
from click.testing import CliRunner
from config_cases import message_lines

import flexrun
from flexrun.cli import main

ROOT = Path(__file__).resolve().parents[2]
M1 = ROOT / "experiments/paper/model1_bangbang.toml"
M4 = ROOT / "experiments/paper/model4_bangbang.toml"


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_json_has_the_documented_shape():
    r = run("analyze", M4, "--json", "--at", "theta=[0, 0.5]", "--at", "theta=[0.1, 1.0]",
            "--pair", "tau1:ee_y", "--pair", "tau2:theta2")
    assert r.exit_code == 0, r.output
    out = json.loads(r.output)
    confs = out["configurations"]
    assert [c["theta"] for c in confs] == [[0.0, 0.5], [0.1, 1.0]]
    c = confs[0]
    assert c["rigid_modes"] == 2 and len(c["pinned"]["omega"]) == len(c["pinned"]["zeta"])
    assert np.all(np.diff(c["pinned"]["omega_undamped"]) > 0)
    assert [(t["input"], t["output"]) for t in c["transfer"]] == [("tau1", "ee_y"),
                                                                  ("tau2", "theta2")]
    t = c["transfer"][0]
    assert t["nonminimum_phase"] is True and t["dc_gain"] is None
    z = t["zeros"]
    assert all(len(p) == 2 for p in z) and [p[1] for p in z] == sorted(p[1] for p in z)
    # the same numbers as the Python API
    api = flexrun.analyze(M4, at=[[0.0, 0.5]], pairs=["tau1:ee_y"])
    assert api["configurations"][0]["transfer"][0]["zeros"] == z


def test_text_and_default_pairs():
    r = run("analyze", M1)
    assert r.exit_code == 0, r.output
    for s in ("pinned  [rad/s]", "clamped [rad/s]", "tau1 -> theta1", "tau1 -> tip1",
              "tau1 -> ee_y", "NON-MINIMUM PHASE", "(1 rigid mode removed)"):
        assert s in r.output


def test_sweep_over_a_link_angle_and_a_config_field():
    r = run("analyze", M4, "--json", "--sweep-at", "theta.1=linspace(0, 3, 4)",
            "--pair", "tau1:tip1")
    assert r.exit_code == 0, r.output
    confs = json.loads(r.output)["configurations"]
    assert [c["theta"][1] for c in confs] == [0.0, 1.0, 2.0, 3.0]
    assert [c["sweep"]["theta.1"] for c in confs] == [0.0, 1.0, 2.0, 3.0]
    w = [c["pinned"]["omega_undamped"][0] for c in confs]
    assert len(set(np.round(w, 9))) == 4
    r = run("analyze", M4, "--json", "--sweep-at", "payload.mass=0.1,0.4", "--pair",
            "tau1:tip1")
    assert r.exit_code == 0, r.output
    w = [c["pinned"]["omega_undamped"][0] for c in json.loads(r.output)["configurations"]]
    assert w[1] < w[0]                          # a heavier payload lowers the frequency


def test_bad_input_is_one_line_and_exit_2():
    for args in (("--pair", "tau1:tip9"), ("--pair", "tau1"), ("--at", "theta=[1]"),
                 ("--at", "theta=1"), ("--at", "alpha=[0, 0]"), ("--sweep-at", "theta.5=[1]"),
                 ("--sweep-at", "theta.1=interval(0, 1)"), ("--set", "links.0.EI=-1")):
        r = run("analyze", M4, *args)
        assert r.exit_code == 2, (args, r.output)
        lines = message_lines(r.output)
        assert len(lines) == 1 and lines[0].startswith("error: "), (args, r.output)
        assert "Traceback" not in r.output


def test_linearize_from_a_config():
    sys = flexrun.linearize(M4, theta=[0.0, 0.5], inputs=["tau1"], outputs=["ee_y", "tip2"])
    assert sys.ninputs == 1 and sys.noutputs == 2 and sys.nstates == 16
    assert sys.output_labels == ["ee_y", "tip2"]
    default = flexrun.linearize(M4, overrides=["initial.theta=[0.0, 0.5]"])
    np.testing.assert_array_equal(default.A, sys.A)


def test_report_pages_pdf_and_png(tmp_path):
    pdf = tmp_path / "a.pdf"
    r = run("analyze", ROOT / "experiments/paper/model4_pd.toml", "--pair", "tau1:ee_y",
            "--sweep-at", "theta.1=0,1,2", "-o", pdf)
    assert r.exit_code == 0, r.output
    data = pdf.read_bytes()
    assert data.startswith(b"%PDF") and data.count(b"/Type /Page\n") + data.count(
        b"/Type /Page ") + data.count(b"/Type /Page>") >= 1
    png = tmp_path / "pages"
    r = run("analyze", M1, "--pair", "tau1:ee_y", "-o", png, "--format", "png")
    assert r.exit_code == 0, r.output
    names = sorted(p.name for p in png.iterdir())
    assert names == ["01_frequencies.png", "02_bode_1.png", "03_pole_zero_1.png",
                     "04_mode_shapes.png"]
    r = run("analyze", M1, "-o", png)          # not a .pdf name: png; four default pairs
    assert r.exit_code == 0 and sorted(p.name for p in png.iterdir()) == names
    r = run("analyze", M1, "-o", png, "--format", "pdf")
    assert r.exit_code == 2 and r.output.startswith("error: ")


def test_report_pages_draw_a_dollar_in_the_name_as_written(tmp_path):
    """The config's name is text on every page: an unbalanced "$" is not mathtext."""
    png = tmp_path / "pages"
    r = run("analyze", M1, "--set", 'name="bad $x^$ label"', "--pair", "tau1:ee_y", "-o",
            png, "--format", "png")
    assert r.exit_code == 0, r.output
    assert len(list(png.glob("*.png"))) == 4


VERTICAL = ROOT / "experiments/physics/vertical_arm_pd.toml"


def _numbers(line: str, label: str) -> list[float]:
    """The numbers printed after ``label`` on ``line``."""
    return [float(v) for v in re.findall(r"[-+]?\d[\d.eE+-]*", line.split(label, 1)[1])]


def test_text_shows_the_static_point_under_gravity():
    """Under gravity the text output prints what --json holds in "static": the tip
    deflections, the holding torques and q*, in the configuration's block."""
    r = run("analyze", VERTICAL, "--at", "theta=[0, 0]", "--at", "theta=[-0.5, 0.3]",
            "--pair", "tau1:theta1")
    assert r.exit_code == 0, r.output
    js = json.loads(run("analyze", VERTICAL, "--json", "--at", "theta=[0, 0]", "--at",
                        "theta=[-0.5, 0.3]", "--pair", "tau1:theta1").output)
    blocks = r.output.split("\nclosed loop")[0].split("theta = [")[1:]   # one per --at
    assert len(blocks) == 2
    for block, conf in zip(blocks, js["configurations"], strict=True):
        lines = block.splitlines()
        assert "static equilibrium under gravity" in lines[1]
        st = conf["static"]
        tip = next(ln for ln in lines if "tip deflection [m]" in ln)
        tau = next(ln for ln in lines if "holding torque [N m]" in ln)
        q = next(ln for ln in lines if "q* (per link)" in ln)
        np.testing.assert_allclose(_numbers(tip, "[m]"), st["tip_deflection"], rtol=1e-3)
        np.testing.assert_allclose(_numbers(tau, "[N m]"), st["tau"], rtol=1e-3)
        np.testing.assert_allclose(_numbers(q, "(per link)"), np.ravel(st["q"]), rtol=1e-3,
                                   atol=1e-9)
    # horizontal: the links sag downwards and the joints hold the weight
    st = js["configurations"][0]["static"]
    assert all(w < 0 for w in st["tip_deflection"]) and all(t > 0 for t in st["tau"])


def test_text_has_no_static_point_without_gravity():
    r = run("analyze", M4, "--at", "theta=[0, 0.5]", "--pair", "tau1:theta1")
    assert r.exit_code == 0, r.output
    assert "static equilibrium" not in r.output


def test_pdf_pages_state_the_static_point(tmp_path):
    from flexrun.report.analysis_pages import static_caption

    js = json.loads(run("analyze", VERTICAL, "--json", "--at", "theta=[0, 0]",
                        "--pair", "tau1:theta1").output)
    cap = static_caption(js["configurations"][0])
    assert "static equilibrium under gravity" in cap and "N m" in cap
    assert f"{js['configurations'][0]['static']['tau'][0]:.4g}" in cap
    assert static_caption({"theta": [0.0]}) == ""
    out = tmp_path / "a.pdf"
    r = run("analyze", VERTICAL, "--at", "theta=[0, 0]", "--pair", "tau1:theta1", "-o", out)
    assert r.exit_code == 0, r.output
    assert out.stat().st_size > 0


def test_a_motion_config_is_analysed_as_the_free_arm_and_says_so():
    cfg = ROOT / "experiments" / "physics" / "spin_up_4.toml"
    text = CliRunner().invoke(main, ["analyze", str(cfg)])
    assert text.exit_code == 0, text.output
    assert text.output.startswith("note: [motion] (joint 1) is not part of the linear model")
    js = CliRunner().invoke(main, ["analyze", str(cfg), "--json"])
    assert json.loads(js.output)["notes"][0].startswith("[motion] (joint 1)")
    plain = CliRunner().invoke(main, ["analyze", str(M1)])
    assert "note:" not in plain.output
