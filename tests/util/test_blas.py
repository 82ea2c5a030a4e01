"""One BLAS thread in flexrun's command-line processes (flexrun.util.blas)."""

from __future__ import annotations

import os
import subprocess
import sys


def test_a_flexrun_command_runs_with_one_blas_thread():
    """OpenBLAS keeps its pool spinning after each small call: a CLI process limits it to
    one thread before any work (checked in a fresh process, after a command ran)."""
    code = (
        "import numpy, threadpoolctl\n"
        "from click.testing import CliRunner\n"
        "from flexrun.cli import main\n"
        "before = max(i['num_threads'] for i in threadpoolctl.threadpool_info())\n"
        "r = CliRunner().invoke(main, ['plugins'])\n"
        "assert r.exit_code == 0, r.output\n"
        "after = [i['num_threads'] for i in threadpoolctl.threadpool_info()]\n"
        "print(before, max(after))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "OPENBLAS_NUM_THREADS": "2",
                              "OMP_NUM_THREADS": "2"},
                         check=True).stdout.split()
    assert out == ["2", "1"]
