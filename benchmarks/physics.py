"""The v2 physics (issue 21) against the linear model, measured in the same run.

Prints medians of repeated warm runs, interleaved (linear, second, exact, linear, ...), and
the median of each run's time over the linear run next to it:

- Model I, 5 modes, 5 s RK4 at 1 ms bang-bang, kernels only (``rk4_integrate``):
  "second" and "exact" against "linear" with the same modes (targets: second within 1.5x,
  exact within 4x);
- the same with gravity [0, -9.81] (the gravity term is one initial value in the kernels);
- how far "linear" and "second" are from "exact" on that case (max |w - w_exact| over the
  range of w_exact, 5 s), and the "exact" quadrature's convergence (the doubled rule).

Usage::

    python benchmarks/physics.py            # 11 repeats
    python benchmarks/physics.py --quick    # 5 repeats
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import flexrun.models.chain as chain_module  # noqa: E402
from flexrun.models._jit import kernels  # noqa: E402
from flexrun.models.chain import Chain  # noqa: E402
from flexrun.models.chain_model import params_from_data  # noqa: E402
from flexrun.models.presets import preset_data  # noqa: E402


def model_I(n_modes: int, **changes) -> Chain:
    data = preset_data("I")
    data.update(n_modes=n_modes, **changes)
    return Chain(params_from_data(data))


def bang(n: int, amplitude: float = 2.0, duration: float = 0.5):
    knots = np.tile([0.0, duration / 2, duration], (n, 1))
    left = np.tile([0.0, amplitude, -amplitude], (n, 1))
    right = np.tile([amplitude, -amplitude, 0.0], (n, 1))
    return knots, left, right, np.full(n, 3, dtype=np.int64)


def run(chain: Chain, t_end: float = 5.0, dt: float = 1e-3):
    n_steps = int(round(t_end / dt))
    t = np.arange(n_steps + 1) * dt
    X, filled, _, _ = kernels.rk4_integrate(chain.pack(), 0.0, dt, n_steps, t,
                                            chain.kernel_params, bang(chain.n))
    return X[:filled]


def paired_times(chains: list[Chain], repeats: int) -> tuple[list[float], list[float]]:
    """Medians of warm runs of each chain and the medians of each one's time over the first
    chain's, from interleaved repeats (chain 0, 1, 2, chain 0, 1, 2, ...): on a loaded
    machine a ratio of neighbouring runs is steadier than a ratio of two medians."""
    for c in chains:
        run(c, t_end=0.01)                    # warm (compiles once per structure)
    times = [[] for _ in chains]
    for _ in range(repeats):
        for k, c in enumerate(chains):
            t0 = time.perf_counter()
            run(c)
            times[k].append(time.perf_counter() - t0)
    med = [statistics.median(t) for t in times]
    ratios = [statistics.median([a / b for a, b in zip(t, times[0], strict=True)])
              for t in times]
    return med, ratios


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    repeats = 5 if ap.parse_args().quick else 11
    print("| case (Model I, 5 modes, 5 s, RK4 1 ms) | median | linear | ratio | target |")
    print("|---|---|---|---|---|")
    for gravity in ((0.0, 0.0), (0.0, -9.81)):
        g = "" if gravity == (0.0, 0.0) else ", gravity"
        chains = [model_I(5, gravity=gravity, kinematics=k)
                  for k in ("linear", "second", "exact")]
        med, ratios = paired_times(chains, repeats)
        print(f"| linear{g} | {med[0]:.3f} s | {med[0]:.3f} s | 1.00 | |")
        for kin, target, t, r in (("second", 1.5, med[1], ratios[1]),
                                  ("exact", 4.0, med[2], ratios[2])):
            print(f"| {kin}{g} | {t:.3f} s | {med[0]:.3f} s | {r:.2f} | {target}x |")
    w = {}
    for kin in ("linear", "second", "exact"):
        c = model_I(5, kinematics=kin)
        w[kin] = c.sample(run(c))["tip_deflection"][:, 0]
    rng = np.ptp(w["exact"])
    print()
    print("| Model I bang-bang, 5 modes, 5 s | max abs(w - w_exact) / range(w_exact) |")
    print("|---|---|")
    for kin in ("linear", "second"):
        print(f"| {kin} | {np.abs(w[kin] - w['exact']).max() / rng:.3%} |")
    size = chain_module.exact_quadrature_size
    chain_module.exact_quadrature_size = lambda n: (2 * size(n)[0], size(n)[1])
    try:
        c = model_I(5, kinematics="exact")
        w2 = c.sample(run(c))["tip_deflection"][:, 0]
    finally:
        chain_module.exact_quadrature_size = size
    print(f"| exact, doubled quadrature | {np.abs(w2 - w['exact']).max() / rng:.2e} |")


if __name__ == "__main__":
    main()
