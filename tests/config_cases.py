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


#: Two links: joint 1 rigid, joint 2 flexible; joint 1 prescribed (the [motion] table is
#: open: a type's parameters follow, MOTION_PARAMETERS).
MOTION_BASE = textwrap.dedent("""\
    n_modes = 2
    links = [ { length = 0.5, rho = 0.2, EI = 20.0 }, { length = 0.4, rho = 0.2, EI = 20.0 } ]
    joints = [ { type = "rigid", Ir = 0.02 },
               { type = "flexible", Ir = 0.01, G = 5.0, ks = 60.0 } ]
    [solver]
    t_end = 0.02
    [motion]
    joint = 1
""")
#: The parameters of each type of motion, as TOML lines of the [motion] table.
MOTION_PARAMETERS = {"spin-up": "Omega = 1.0\nT = 0.5\n", "quintic": "thetaf = 1.0\nt_d = 0.5\n",
                     "table": "t = [0.0, 0.5]\ntheta = [0.0, 1.0]\n"}


def run(*args) -> Result:
    """``flexrun ARGS`` in-process (click's runner), arguments turned into text."""
    return CliRunner().invoke(main, [str(a) for a in args])


#: Progress, not part of any message under test: numba's announcement of a kernel it
#: compiles (flexrun/models/compilation.py, printed before the work on a cold kernel cache)
#: and a sweep's timed progress lines (``[  0.0 s] building the N points of FILE ...``,
#: flexrun/cli/sweep.py, printed as soon as the sweep's size is known).
_PROGRESS = re.compile(r"^(compiling .+; once per structure|\[\s*\d+\.\d s\] .+)$")


def message_lines(text: str) -> list[str]:
    """The non-empty lines of a command's output, stripped, without progress lines (so that
    "one line" holds whether or not the kernel cache was warm, and for a sweep after its
    first progress line)."""
    return [ln.strip() for ln in text.splitlines()
            if ln.strip() and not _PROGRESS.match(ln.strip())]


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
