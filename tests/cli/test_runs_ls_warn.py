"""``flexrun runs ls``: the ``warn`` column names the validity warning of a linear run
beyond its range (docs/model.md, section 16) beside the energy warning."""

from pathlib import Path

from config_cases import run

MODEL1 = Path(__file__).resolve().parents[2] / "experiments" / "paper" / "model1_bangbang.toml"


def test_warn_column_shows_validity(tmp_path):
    for t_end in ("0.05", "1.0"):   # 1 s reaches max |w|/l = 0.078 > 0.05; 0.05 s does not
        res = run("simulate", MODEL1, "--store", tmp_path, "-q", "--set",
                  f"solver.t_end={t_end}")
        assert res.exit_code == 0, res.output
    res = run("runs", "ls", "--store", tmp_path, "--columns", "run_id,status,t_end",
              "--width", "0")
    assert res.exit_code == 0, res.output
    rows = {ln.split()[-1]: ln for ln in res.output.splitlines()[1:]}
    assert rows.keys() == {"0.05", "1"}, res.output
    assert " validity " in rows["1"] and "validity" not in rows["0.05"], res.output
