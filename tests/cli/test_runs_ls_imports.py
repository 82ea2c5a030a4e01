"""``flexrun runs ls`` of a store whose index knows every file unchanged loads no HDF5,
config schema or numba code (as tests/test_lazy_import.py): it reads the index and the
manifest only. A file changed behind the index's back is read again (and then h5py is
loaded)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from tests.sweep_cases import run_tiny, tiny_sweep

HEAVY = ("pydantic", "numba", "scipy", "h5py")
DATA = tiny_sweep("imports", {"payload.mass": "0.0, 0.2, 0.1"})


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("ls-imports") / "st"
    run_tiny(root, DATA, "imports.toml", "imp")
    return root


def _ls(store, *args) -> tuple[list[str], list[str]]:
    """The output lines of ``flexrun runs ls ARGS`` in a fresh process, and the heavy
    modules it loaded."""
    code = ("import sys\nfrom flexrun.cli import main\ntry:\n"
            f"    main(['runs', 'ls', '--store', {str(store)!r}, '--width', '0', *{list(args)!r}],"
            " standalone_mode=False)\nfinally:\n"
            f"    print('LOADED', *[m for m in {HEAVY!r} if m in sys.modules], file=sys.stderr)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    loaded = [ln for ln in out.stderr.splitlines() if ln.startswith("LOADED")][-1].split()[1:]
    return out.stdout.splitlines(), loaded


def test_runs_ls_of_an_indexed_store_loads_no_heavy_module(store):
    _ls(store, "--sweep", "imp")                 # the index is complete after the sweep
    lines, loaded = _ls(store, "--sweep", "imp")
    assert loaded == []
    assert len(lines) == 1 + 3 and "payload.mass" in lines[0]
    assert all(" ok " in f" {ln} " for ln in lines[1:])
    lines, loaded = _ls(store, "--where", "payload.mass > 0.05", "--format", "csv")
    assert loaded == [] and len(lines) == 1 + 2


def test_a_file_changed_behind_the_index_is_read_again(store):
    victim = sorted(store.glob("*.h5"))[0]
    st = victim.stat()
    os.utime(victim, ns=(st.st_atime_ns, st.st_mtime_ns + 1000))   # same bytes, new stamp
    lines, loaded = _ls(store, "--sweep", "imp")
    assert "h5py" in loaded                      # the file was opened and checked
    assert len(lines) == 1 + 3
    lines, loaded = _ls(store, "--sweep", "imp")
    assert loaded == []                          # its new entry is in the index
