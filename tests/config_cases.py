"""Short config texts and a CLI runner shared by the config, limits and CLI tests."""

from __future__ import annotations

import re
import textwrap

from click.testing import CliRunner, Result

from flexrun.cli import main


def model4_bangbang(t_end: float, name: str | None = None) -> str:
    """A Model IV bang-bang config (0.2 N m for 0.5 s) over ``t_end`` [s], as TOML text."""
    head = f'name = "{name}"\n' if name else ""
    return head + textwrap.dedent(f"""\
        preset = "IV"
        [input]
        type = "bang-bang"
        amplitude = 0.2
        duration = 0.5
        [solver]
        t_end = {t_end!r}
    """)


def run(*args) -> Result:
    """``flexrun ARGS`` in-process (click's runner), arguments turned into text."""
    return CliRunner().invoke(main, [str(a) for a in args])


#: numba's announcement of a kernel it compiles (flexrun/models/compilation.py): progress a
#: cold kernel cache prints before the work, not part of any message under test.
_COMPILING = re.compile(r"^compiling .+; once per structure$")


def message_lines(text: str) -> list[str]:
    """The non-empty lines of a command's output, stripped, without compile announcements
    (so that "one line" holds whether or not the kernel cache was warm)."""
    return [ln.strip() for ln in text.splitlines()
            if ln.strip() and not _COMPILING.match(ln.strip())]


def assert_refused(config, settings, store, field: str) -> None:
    """``flexrun simulate CONFIG --set S ... --store STORE`` exits 2 with one line naming
    ``field`` and writes no result."""
    args = ["simulate", config, "--store", store]
    for setting in settings:
        args += ["--set", setting]
    res = run(*args)
    assert res.exit_code == 2, res.output
    lines = message_lines(res.output)
    assert len(lines) == 1 and field in lines[0], res.output
    assert not store.exists() or not any(store.rglob("*.h5"))
