"""flexrun's performance figures (issue 6), each next to a baseline measured in the same run.

Prints tables of medians over repeated runs:

- one right-hand-side evaluation and a 10 s RK4 run at 1 ms, Models I-IV, warm: flexrun's
  compiled kernels against the sympy baseline (Lagrange's equations derived with sympy, cse,
  lambdify, the same RK4; :mod:`benchmarks.sympy_baseline`), after checking that the two
  agree to 1e-9 (M and h at random states). The baseline's 10 s figure is its 1 s run times 10,
  except for Model IV without ``--quick``, which runs the 10 s;
- cold start: ``flexrun simulate experiments/paper/model4_bangbang.toml`` in a fresh process
  (against ``python -c pass``), and the 10 s Model IV run in a fresh process with the numba
  cache, with an empty cache (compilation included), and (without ``--quick``) the sympy
  baseline's fresh process (import, derivation, lambdify, the run);
- the same 10 s Model IV with adaptive solvers (rtol 1e-8), with nfev; Radau also with the
  sympy model (without ``--quick``);
- scaling: cost per step with 1-6 modes per link and 1-5 links, against the smallest case
  grown as dof^3, the log-log slope, and the wall time per simulated second at a stable step;
- 256 Model III variants (5 s each): the batched path (``flexrun.batch``, 1 and 2 threads)
  against the same runs one by one in one process, and (without ``--quick``) ``flexrun
  sweep -j 2`` with its result files, against one cold ``flexrun simulate``.

Usage::

    python benchmarks/run.py            # everything (about five minutes on 2 cores)
    python benchmarks/run.py --quick    # fewer repeats; no sympy cold run, no CLI sweep
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks import sympy_baseline as _sb  # noqa: E402
from flexrun.inputs import bang_bang  # noqa: E402
from flexrun.integrators import integrate  # noqa: E402
from flexrun.models._jit import kernels  # noqa: E402
from flexrun.models.chain import Chain, ChainParams, Joint, Link, Payload  # noqa: E402


def row(name: str, value: str, baseline: str = "", ratio: str = "") -> None:
    print(f"| {name:<46} | {value:>14} | {baseline:>16} | {ratio:>9} |")


def header(title: str) -> None:
    print(f"\n{title}\n")
    print(f"| {'figure':<46} | {'flexrun':>14} | {'baseline':>16} | {'ratio':>9} |")
    print(f"|{'-' * 48}|{'-' * 16}|{'-' * 18}|{'-' * 11}|")


AMPLITUDE = {"I": 2.0, "II": 2.0, "III": 0.2, "IV": 0.2}


def rhs_and_runs(sb, repeats: int, full: bool) -> dict:
    """The per-model table; returns the sympy models by name."""
    header("Right-hand side and RK4 runs (medians; baseline = sympy lambdify, same RK4)")
    return {name: model_figures(sb, name, repeats, full and name == "IV")
            for name in ("I", "II", "III", "IV")}


def model_figures(sb, name: str, repeats: int, full: bool = False):
    """Rows of one model; returns its sympy model. ``full``: the 10 s baseline run itself."""
    params = sb.preset_params(name)
    chain = Chain(params)
    t0 = time.perf_counter()
    model = sb.build(params)
    derive = time.perf_counter() - t0
    agree = sb.agreement(model, chain)
    worst = max(agree.values()) if isinstance(agree, dict) else max(agree)
    if worst > 1e-9:
        raise SystemExit(f"Model {name}: sympy baseline disagrees with flexrun ({agree})")
    rng = np.random.default_rng(1)
    x = chain.pack()
    x[:chain.n_dof] = rng.normal(size=chain.n_dof) * 0.1
    x[chain.n_dof:2 * chain.n_dof] = rng.normal(size=chain.n_dof)
    tau = np.full(chain.n, 0.1)
    P = chain.kernel_params
    k = 2000
    kernels.rhs(x, tau, P)
    t_fast = _sb.median_time(lambda: [kernels.rhs(x, tau, P) for _ in range(k)], repeats) / k
    kb = 200
    t_base = _sb.median_time(lambda: [model.rhs(x, tau) for _ in range(kb)], repeats) / kb
    row(f"Model {name}: one rhs (python call) [us]", f"{t_fast * 1e6:.2f}",
        f"{t_base * 1e6:.1f}", f"{t_base / t_fast:.0f}x")
    sig = bang_bang(chain.n, AMPLITUDE[name], 0.5)
    t_end = 10.0
    def run():
        return integrate(chain, chain.pack(), t_end, dt=1e-3, signal=sig)
    run()
    t_run = _sb.median_time(run, repeats)
    t_b1 = _sb.median_time(lambda: model.simulate_rk4(chain.pack(), 1.0, 1e-3, sig),
                           max(1, repeats // 2))
    if full:    # the baseline's own 10 s run (once: it takes about half a minute)
        t_b10 = _sb.median_time(lambda: model.simulate_rk4(chain.pack(), t_end, 1e-3, sig), 1)
        base = f"{t_b10:.2f}"
    else:
        t_b10 = 10 * t_b1
        base = f"{t_b10:.2f} (1 s x10)"
    row(f"Model {name}: 10 s RK4 1 ms warm [s]", f"{t_run:.4f}", base, f"{t_b10 / t_run:.0f}x")
    row(f"Model {name}: per rhs inside the run [us]", f"{t_run / 40000 * 1e6:.2f}",
        f"{t_b1 / 4000 * 1e6:.1f}", "")
    print(f"|   (sympy derivation {derive:.1f} s; agreement {worst:.1e})"
          f"{'':<14}|{'':>16}|{'':>18}|{'':>11}|")
    return model




def cold_start(repeats: int, sympy_cold: bool) -> None:
    header("Cold start (fresh process; medians)")
    with tempfile.TemporaryDirectory() as store:
        cmd = [sys.executable, "-m", "flexrun", "simulate",
               str(ROOT / "experiments/paper/model4_bangbang.toml"), "-o", store, "-q"]
        subprocess.run(cmd, check=True, capture_output=True)  # fills the numba cache

        def once(c):
            t0 = time.perf_counter()
            subprocess.run(c, check=True, capture_output=True)
            return time.perf_counter() - t0
        t_sim = statistics.median(once(cmd) for _ in range(repeats))
        t_py = statistics.median(once([sys.executable, "-c", "pass"]) for _ in range(repeats))
        t_imp = statistics.median(once([sys.executable, "-c", "import flexrun.cli"])
                                  for _ in range(repeats))
    row("flexrun simulate model4_bangbang (5 s) [s]", f"{t_sim:.2f}", f"{t_py:.2f} (python)",
        "")
    row("  of which: import flexrun.cli [s]", f"{t_imp:.2f}", "", "")
    # 10 s Model IV at RK4 1 ms in a fresh process: imports, cached code (or compilation)
    t_cached = statistics.median(_fresh(COLD_FLEXRUN) for _ in range(repeats))
    with tempfile.TemporaryDirectory() as cache:
        t_compile = _fresh(COLD_FLEXRUN, {"NUMBA_CACHE_DIR": cache})
    if sympy_cold:
        t_base = _fresh(COLD_SYMPY)
        base, ratio = f"{t_base:.1f} (sympy)", f"{t_base / t_cached:.0f}x"
    else:
        base, ratio = "(--quick: not run)", ""
    row("Model IV 10 s RK4 1 ms, fresh process [s]", f"{t_cached:.2f}", base, ratio)
    row("  the same with an empty numba cache [s]", f"{t_compile:.1f}", "", "")


# a fresh process: import, build Model IV, 10 s of RK4 at 1 ms (paper bang-bang)
COLD_FLEXRUN = f"""
import sys; sys.path.insert(0, {str(ROOT)!r})
from flexrun.models.chain import Chain
from flexrun.inputs import bang_bang
from flexrun.integrators import integrate
from flexrun.models.chain_model import params_from_data
from flexrun.models.presets import preset_data
chain = Chain(params_from_data(preset_data("IV")))
assert integrate(chain, chain.pack(), 10.0, dt=1e-3, signal=bang_bang(2, 0.2, 0.5)).success
"""
# the same for the sympy baseline: import sympy, derive, lambdify, 10 s of the same RK4
COLD_SYMPY = f"""
import sys; sys.path.insert(0, {str(ROOT)!r})
from benchmarks import sympy_baseline as sb
from flexrun.models.chain import Chain
params = sb.preset_params("IV")
model = sb.build(params)
model.simulate_rk4(Chain(params).pack(), 10.0, 1e-3, sb.bang_bang_signal("IV", 2))
"""


def _fresh(code: str, env: dict | None = None) -> float:
    """Wall time of ``python -c code`` in a new process [s]."""
    import os

    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                   env={**os.environ, **(env or {})})
    return time.perf_counter() - t0


def adaptive(repeats: int, model=None) -> None:
    header("Model IV, 10 s, adaptive solvers (rtol 1e-8, atol 1e-10; medians)")
    chain = Chain(_sb.preset_params("IV"))
    sig = bang_bang(2, 0.2, 0.5)
    t_rk4 = _sb.median_time(lambda: integrate(chain, chain.pack(), 10.0, signal=sig), repeats)
    row("RK4 1 ms (reference for this table) [s]", f"{t_rk4:.3f}", "", "")
    for method in ("DOP853", "RK45", "Radau"):
        res = {}

        def run(method=method, res=res):
            res["r"] = integrate(chain, chain.pack(), 10.0, method=method, rtol=1e-8,
                                 atol=1e-10, signal=sig)
        t = _sb.median_time(run, max(1, repeats // 2) if method == "Radau" else repeats)
        base, ratio = "", f"{t / t_rk4:.1f}x RK4"
        if method == "Radau" and model is not None:
            out = {}

            def run_base(out=out):
                out["r"] = model.simulate_adaptive(chain.pack(), 10.0, sig, "Radau", 1e-8, 1e-10)
            tb = _sb.median_time(run_base, 1)
            base, ratio = f"{tb:.1f} (nfev {out['r'][2]})", f"{tb / t:.0f}x"
        row(f"{method} [s] (nfev {res['r'].nfev})", f"{t:.3f}", base, ratio)


def scaling(repeats: int) -> None:
    """Cost per RK4 step from 1 to 6 modes and 1 to 5 links, against dof^3 growth."""
    from flexrun.integrators import rk4_max_stable_step

    header("Cost per RK4 step against size (tiny dt so every size is stable; medians; "
           "baseline = the smallest case grown as dof^3)")
    steps = 2000
    dofs, costs, per_sim = [], [], []

    def chain_of(n, nm):
        links = tuple(Link(0.5, 0.2, 1.0, (0.015, 0.02)) for _ in range(n))
        joints = tuple(Joint(True, 0.02, 10.0, 100.0) for _ in range(n))
        return Chain(ChainParams(links, joints, Payload(0.1, 0.005), n_modes=nm))

    cases = [(2, m) for m in range(1, 7)] + [(k, 2) for k in range(1, 6)]
    first = None
    for n, nm in cases:
        chain = chain_of(n, nm)
        sig = bang_bang(n, 0.01, 0.5)
        t_end = steps * 1e-6

        def run(chain=chain, sig=sig, t_end=t_end):
            integrate(chain, chain.pack(), t_end, dt=1e-6, signal=sig, check_step=False,
                      t_out=np.array([0.0, t_end]))
        run()
        t = _sb.median_time(run, repeats) / steps
        dofs.append(chain.n_dof)
        costs.append(t)
        first = first or (chain.n_dof, t)
        cubic = first[1] * (chain.n_dof / first[0]) ** 3
        row(f"{n} links x {nm} modes (dof {chain.n_dof}) [us/step]", f"{t * 1e6:.2f}",
            f"{cubic * 1e6:.2f}", f"{t / cubic:.2f}")
        dt = min(1e-3, 0.9 * rk4_max_stable_step(np.linalg.eigvals(chain.linearize()))[0])
        per_sim.append((n, nm, dt, t / dt))
    slope = np.polyfit(np.log(dofs), np.log(costs), 1)[0]
    row("log-log slope of cost against dof", f"{slope:.2f}", "3 (target max)", "")
    print("\nWall time per simulated second at RK4 dt = min(1 ms, 0.9 x the stable step):\n")
    for n, nm, dt, w in per_sim:
        print(f"  {n} links x {nm} modes: dt = {dt * 1e6:7.1f} us -> {w:8.3f} s per simulated s")


def sweep(n: int = 256) -> None:
    header(f"Sweep of {n} Model III variants, 5 s each, -j 2 (one run)")
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "sweep.toml"
        cfg.write_text('preset = "III"\n[input]\ntype = "bang-bang"\namplitude = 0.2\n'
                       '[solver]\nt_end = 5.0\n')
        cmd = [sys.executable, "-m", "flexrun", "sweep", str(cfg), "--param",
               f"payload.mass=linspace(0,0.5,{n})", "-j", "2", "--store",
               str(Path(tmp) / "store"), "-q"]
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if p.returncode != 0:
            print(p.stdout[-2000:], p.stderr[-2000:])
            raise SystemExit("sweep failed")
        one = [sys.executable, "-m", "flexrun", "simulate", str(cfg), "-o",
               str(Path(tmp) / "one"), "-q"]
        t0 = time.perf_counter()
        subprocess.run(one, check=True, capture_output=True)
        single = time.perf_counter() - t0
    row(f"{n} runs, -j 2, wall [s]", f"{wall:.2f}", f"{n * single:.0f} (n x cold)", "")
    row("runs per second", f"{n / wall:.1f}", f"{1 / single:.2f}", f"{single * n / wall:.0f}x")


def batch_sweep(repeats: int, n: int = 256) -> None:
    """256 Model III variants through flexrun.batch, against the same runs one by one."""
    from flexrun.batch import integrate_batch, sample_batch
    from flexrun.models.chain_model import params_from_data
    from flexrun.models.presets import preset_data

    header(f"Sweep of {n} Model III variants (payload 0-0.5 kg), 5 s each, RK4 1 ms; medians")
    masses = np.linspace(0.0, 0.5, n)
    sig = bang_bang(2, 0.2, 0.5)

    def chains():
        out = []
        for m in masses:
            d = preset_data("III")
            d["payload"]["mass"] = float(m)
            out.append(Chain(params_from_data(d)))
        return out

    def batched(threads):
        cs = chains()
        res = integrate_batch(cs, None, 5.0, dt=1e-3, signals=sig, n_threads=threads)
        sample_batch(cs, res, n_threads=threads)
        assert res.success.all()

    def one_by_one():
        for c in chains():
            c.sample(integrate(c, c.pack(), 5.0, dt=1e-3, signal=sig).x)

    batched(2)
    t1 = _sb.median_time(one_by_one, max(1, repeats // 2))
    for threads in (1, 2):
        t = _sb.median_time(lambda threads=threads: batched(threads), max(1, repeats // 2))
        row(f"flexrun.batch, {threads} thread(s): {n} runs [s]", f"{t:.2f}",
            f"{t1:.2f} (1 by 1)", f"{t1 / t:.1f}x")
        row("  runs per second", f"{n / t:.0f}", f"{n / t1:.0f}", "")
    print("|   (model build, integration, sampled outputs; no files: the next table has them)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, no sweep")
    args = ap.parse_args()
    repeats = 3 if args.quick else 5
    print(f"flexrun benchmarks: python {sys.version.split()[0]}, numpy {np.__version__}; "
          f"medians of {repeats} repeats")
    models = rhs_and_runs(_sb, repeats, not args.quick)
    cold_start(repeats, not args.quick)
    adaptive(repeats, None if args.quick else models["IV"])
    scaling(repeats)
    batch_sweep(repeats)
    if not args.quick:
        sweep()
    return 0


if __name__ == "__main__":
    sys.exit(main())
