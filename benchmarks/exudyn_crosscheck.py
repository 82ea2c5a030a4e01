"""flexrun against a geometrically exact beam: Exudyn's ANCF cables (issue 21).

The reference model, built from Exudyn's own elements, is ``tests/exudyn_reference.py``
(the cross-check test shares it). Both models are undamped (flexrun's modal damping has no
beam counterpart). Prints:

- the natural frequencies of both models linearised at rest (flexrun's ``analyze``
  linearisation with 5 modes; Exudyn with 4, 8, 16 elements per link): the same system;
- the reference's convergence: elements per link, the step (and the Richardson
  extrapolation used as the reference), the axial stiffness EA (flexrun's axis is
  inextensible), and its energy against its input work;
- flexrun's energy and input work against the reference's;
- the error table: max |flexrun - reference| / range of the reference over the window
  (Model I 5 s, Model III 2 s), of the joint angles and the tip deflections, for
  kinematics "linear", "second", "exact" and n_m = 2..5.

Requires ``pip install exudyn`` (the ``crosscheck`` extra). Usage::

    python benchmarks/exudyn_crosscheck.py              # both cases, full convergence study
    python benchmarks/exudyn_crosscheck.py --case I     # one case
    python benchmarks/exudyn_crosscheck.py --quick      # the reference and the table only
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))   # the reference model lives with the tests

import exudyn_reference as ref  # noqa: E402

KINEMATICS = ("linear", "second", "exact")
MODES = (2, 3, 4, 5)


def pct(x) -> str:
    return " / ".join(f"{100 * float(v):.3g}%" for v in np.atleast_1d(x))


def frequencies(case: ref.Case) -> None:
    fx = ref.flexrun_frequencies(case, 5)
    nz = case.params.n                       # rigid-body modes (every joint free)
    print(f"\n### Model {case.name}: natural frequencies at rest [rad/s], every joint free\n")
    print("| model | " + " | ".join(f"f{k + 1}" for k in range(5)) + " |")
    print("|---|" + "---|" * 5)
    print("| flexrun, 5 modes | " + " | ".join(f"{v:.5f}" for v in fx[nz:nz + 5]) + " |")
    for ne in (4, 8, 16):
        ex = ref.exudyn_frequencies(case, ne)
        print(f"| Exudyn, {ne} elements | " + " | ".join(f"{v:.5f}" for v in ex[nz:nz + 5])
              + " |")


def convergence(case: ref.Case, coarse: dict, half: dict, best: dict) -> None:
    ne0, dt0 = ref.REFERENCE[case.name]
    print(f"\n### Model {case.name}: the reference's convergence (change of theta / tip "
          "deflection, % of range)\n")
    print("| change | theta | tip deflection |")
    print("|---|---|---|")

    def row(name, a, b):
        print(f"| {name} | {pct(ref.relative_error(a['theta'], b['theta']))} | "
              f"{pct(ref.relative_error(a['tip_deflection'], b['tip_deflection']))} |")

    row(f"step {dt0:g} -> {dt0 / 2:g} s ({ne0} elements)", coarse, half)
    row(f"step {dt0 / 2:g} s -> extrapolated", half, best)
    row(f"elements {ne0 // 2} -> {ne0} (step {dt0:g})",
        ref.exudyn_response(case, ne0 // 2, dt=dt0), coarse)
    row(f"elements {ne0} -> {2 * ne0} (step {dt0:g})", coarse,
        ref.exudyn_response(case, 2 * ne0, dt=dt0))
    row(f"EA l^2/EI 1e5 -> 1e6 ({ne0} elements, step {dt0:g})",
        ref.exudyn_response(case, ne0, dt=dt0, axial_ratio=1e5), coarse)


def energies(case: ref.Case, best: dict) -> None:
    fx = ref.flexrun_response(case, "exact", 5)
    scale = np.abs(best["input_work"]).max()
    print(f"\n### Model {case.name}: energy (exact, 5 modes)\n")
    print("| | flexrun | Exudyn |")
    print("|---|---|---|")
    print(f"| input work at the end [J] | {fx['input_work'][-1]:.6f} | "
          f"{best['input_work'][-1]:.6f} |")
    print(f"| energy at the end [J] | {fx['energy'][-1]:.6f} | {best['energy'][-1]:.6f} |")
    for name, r in (("flexrun", fx), ("Exudyn", best)):
        res = np.abs(r["energy"] - r["energy"][0] - r["input_work"]).max() / scale
        print(f"| max abs(E - E0 - W_in) / max W_in, {name} | "
              + (f"{res:.1e} | |" if name == "flexrun" else f"| {res:.1e} |"))


def table(case: ref.Case, best: dict) -> None:
    n = case.params.n
    print(f"\n### Model {case.name}: max abs(flexrun - Exudyn) / range(Exudyn) over "
          f"{case.t_end:g} s (theta" + (" 1 / 2" if n > 1 else "") + "; tip deflection"
          + (" 1 / 2" if n > 1 else "") + ")\n")
    print("| kinematics | " + " | ".join(f"n_m = {m}" for m in MODES) + " |")
    print("|---|" + "---|" * len(MODES))
    for kin in KINEMATICS:
        cells = []
        for m in MODES:
            r = ref.flexrun_response(case, kin, m)
            cells.append(f"{pct(ref.relative_error(r['theta'], best['theta']))}; "
                         f"{pct(ref.relative_error(r['tip_deflection'], best['tip_deflection']))}")
        print(f"| {kin} | " + " | ".join(cells) + " |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=sorted(ref.CASES), action="append")
    ap.add_argument("--quick", action="store_true",
                    help="the reference and the error table only")
    args = ap.parse_args()
    for name in args.case or sorted(ref.CASES):
        case = ref.load_case(name)
        t0 = time.perf_counter()
        ne, dt = ref.REFERENCE[name]
        coarse = ref.exudyn_response(case, ne, dt=dt)
        half = ref.exudyn_response(case, ne, dt=dt / 2)
        best = ref.extrapolate(coarse, half)
        print(f"\n## Model {name}: reference {ne} elements per link, steps {dt:g} and "
              f"{dt / 2:g} s extrapolated ({time.perf_counter() - t0:.0f} s); the step change "
              f"{100 * best['step_change']:.3g}% of range")
        if not args.quick:
            frequencies(case)
            convergence(case, coarse, half, best)
        energies(case, best)
        table(case, best)


if __name__ == "__main__":
    main()
