"""The golden cases of the CI regression check, their selection and their tolerances.

Tolerances are fractions of each signal's range (see :mod:`flexrun.compare`), chosen from
spreads measured on the four paper cases (5 s, RK4 1 ms; docs/compare.md has the table):

- float noise: a perturbation of EI and the payload mass by ~2e-15 (relative), a proxy for
  another platform's last-bit differences (libm, summation order), moves every output by
  at most 1.3e-12 of its range (Model IV end effector); pure-Python and numba kernels
  agree bit for bit;
- method error: RK4 at 1 ms against DOP853 at rtol 1e-11 differs by 3e-11 (rotor angle,
  Model IV) to 1.8e-3 (modal rates, Model IV, whose Ritz modes near 2.5e3 rad/s RK4 at
  1 ms barely resolves) of the range.

The re-simulation with the baseline's own solver is held to ``RTOL_SAME = 1e-9``: about
1000 times the float noise, below the method error of nearly every signal (exceptions: the
rotor angle and input work of Models II and IV, the rotor rate of Model II: 3e-11 to
4e-10), so any change of the model or of the numerics shows. The cross-check against an
adaptive solver is held to the measured method error with a margin of about 3.
"""

from __future__ import annotations

import fnmatch
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent.parent
#: Where the baselines live (FLEXRUN_BASELINES overrides it, for testing the mechanics).
BASELINE_DIR = Path(os.environ.get("FLEXRUN_BASELINES") or Path(__file__).resolve().parent)

#: case name -> config file (repository relative). The controller case is included once
#: its config exists.
CASES = {
    "model1_bangbang": "experiments/paper/model1_bangbang.toml",
    "model2_bangbang": "experiments/paper/model2_bangbang.toml",
    "model3_bangbang": "experiments/paper/model3_bangbang.toml",
    "model4_bangbang": "experiments/paper/model4_bangbang.toml",
    "model4_composite": "experiments/paper/model4_composite.toml",
}
#: Open-loop cases, also checked against an adaptive solver.
OPEN_LOOP = ("model1_bangbang", "model2_bangbang", "model3_bangbang", "model4_bangbang")

#: Same solver as the baseline: relative to range; absolute in each dataset's units.
RTOL_SAME, ATOL_SAME = 1e-9, 1e-14
#: Baseline (RK4 1 ms) against DOP853 rtol 1e-10: measured spread x ~3.
RTOL_ADAPTIVE, ATOL_ADAPTIVE = 1e-5, 1e-12
TOL_ADAPTIVE = [
    ("states/q", (5e-5, 1e-12)),                  # measured 1.2e-5 (Model IV)
    ("outputs/joint_deflection", (3e-4, 1e-12)),  # 9.1e-5 (Model IV)
    ("states/*_dot", (5e-3, 1e-12)),              # 1.8e-3 (Model IV q_dot)
    ("metrics/energy_residual", (0.0, 1e-6)),     # both below the 1e-6 of docs/model.md, section 8
    ("metrics/max_joint_deflection", (1e-5, 1e-12)),
]
#: Spacing of the stored samples [s].
BASELINE_STEP = 0.01


def available_cases() -> dict[str, Path]:
    return {name: REPO / rel for name, rel in CASES.items() if (REPO / rel).exists()}


def selected_cases(config) -> list[str]:
    """Cases chosen by ``--baseline-case`` (all when none); a pattern matching none fails."""
    cases = list(available_cases())
    patterns = config.getoption("--baseline-case")
    if not patterns:
        return cases
    chosen = []
    for p in patterns:
        hits = [c for c in cases if fnmatch.fnmatchcase(c, p)]
        if not hits:
            raise pytest.UsageError(f"--baseline-case {p!r} matches no baseline case "
                                    f"(cases: {', '.join(cases)})")
        chosen += [c for c in hits if c not in chosen]
    return chosen
