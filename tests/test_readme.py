"""The README's snippets run as written: every command of the tour (in a scratch folder
with the shipped experiments, so nothing is written in the repository) and the Python block.

Placeholders a reader fills in (``<run id>``, ``<id>``, ``<id2>``, ``baseline.h5``,
``new.h5``) are filled with the results the tour's own first commands wrote; a placeholder
this test does not know fails it, so that the README stays runnable.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
from pathlib import Path

import pytest
from click.testing import CliRunner

from flexrun.cli import main

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text()


#: What a reader fills in, as the markers this test fills: the 1st or 2nd simulated result.
_PLACEHOLDERS = {"results/<run id>.h5": "{RUN0}", "results/<id>.h5": "{RUN0}",
                 "results/<id2>.h5": "{RUN1}", "<run id prefix>": "{ID0}", "<id>": "{ID0}",
                 "<id2>": "{ID1}"}


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README, flags=re.S)


def _tour() -> list[list[str]]:
    """The tour's commands as argument lists (comments dropped); not the set-up block."""
    out = []
    for block in _blocks("sh"):
        for line in block.splitlines():
            for text, marker in _PLACEHOLDERS.items():
                line = line.replace(text, marker)
            words = shlex.split(line, comments=True)
            if words and (words[0] == "flexrun" or words[:3] == ["python", "-m", "flexrun"]):
                out.append(words[1:] if words[0] == "flexrun" else words[3:])
    return out


def test_readme_has_a_tour_and_a_python_block():
    assert len(_tour()) >= 10 and _blocks("python")


def test_tour_commands_run(tmp_path, monkeypatch):
    """Each command in-process (click's runner, as ``flexrun`` runs it; a fresh interpreter
    per command would only add its start-up, which tests/test_lazy_import.py covers)."""
    (tmp_path / "experiments").symlink_to(REPO / "experiments")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.delenv("COLUMNS", raising=False)
    runs: list[Path] = []
    for args in _tour():
        filled = []
        for a in args:
            if a == "{RUN0}":
                a = str(runs[0])
            elif a == "{RUN1}":
                a = str(runs[1] if len(runs) > 1 else runs[0])
            elif a in ("{ID0}", "{ID1}"):  # run ids (prefixes) resolved in results/
                a = (runs[1] if a == "{ID1}" and len(runs) > 1 else runs[0]).stem[:8]
            elif a in ("baseline.h5", "new.h5"):
                shutil.copy(runs[0], tmp_path / a)
            assert "<" not in a, f"README placeholder this test cannot fill: {a}"
            filled.append(a)
        res = CliRunner().invoke(main, filled)
        if res.exception is not None and not isinstance(res.exception, SystemExit):
            raise res.exception
        assert res.exit_code == 0, (f"flexrun {shlex.join(args)} exited "
                                    f"{res.exit_code}:\n{res.stdout}\n{res.stderr}")
        assert "Traceback" not in res.stderr
        if filled[0] == "simulate":
            found = re.search(r"^result:\s+(\S+\.h5)", res.stdout, flags=re.M)
            assert found, res.stdout
            runs.append(tmp_path / found.group(1))


@pytest.mark.parametrize("block", _blocks("python"))
def test_python_block_runs(block, monkeypatch):
    monkeypatch.chdir(REPO)
    before = set(REPO.glob("results/*.h5"))
    exec(compile(block, "README.md", "exec"), {})  # the README's own code, as a user runs it
    assert set(REPO.glob("results/*.h5")) == before    # "no file written"


def test_files_the_tour_writes_are_git_ignored():
    """What `-o FILE` of the tour writes into the working tree is ignored by the repository's
    own .gitignore (payload.mat, arm.gif, analysis.pdf, ...)."""
    outputs = sorted({words[words.index("-o") + 1] for words in _tour() if "-o" in words})
    assert {"payload.mat", "arm.gif", "analysis.pdf", "fig.pdf"} <= set(outputs)
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout")
    r = subprocess.run(["git", "check-ignore", "--no-index", *outputs], cwd=REPO,
                       capture_output=True, text=True)
    assert sorted(r.stdout.split()) == outputs, r.stdout
