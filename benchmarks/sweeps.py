"""Issue 23's sweep targets: a sweep at the cost of its physics, and a 10,000-run store.

Each figure is printed with its target and the baseline measured in the same run:

- ``small``: 256 open-loop Model III points (5 s each) and 32 composite-sp Model IV points
  (the plan, payload 0.05-0.2 kg), ``flexrun sweep -j 2`` into a fresh store, against the
  ideal n x the warm single run (``simulate`` in one process with one BLAS thread, as the
  workers run, median of 5) / 2 cores;
  targets 1.3 x ideal + 1 s and 1.3 x ideal + 2 s. The warm single run repeats one point,
  whose model and controller design come from the caches; each point of a sweep builds its
  own, so the ratio against n x a warm run of a point never run before is printed too. The
  same 256 points on a Dask LocalCluster of 2 workers (``--executor dask -j 2``): within
  1.5 x the local figure. Also the time to the sweep's first progress line (target 2 s).
- ``large``: 10,000 open-loop Model III points of 0.05 s, ``-j 2``: wall time (40 s),
  the driver's peak memory (1 GB) and that every point is a whole file; then on that
  store ``runs ls --sweep`` in a fresh process (3 s), the re-run with every point stored
  (5 s), ``open_sweep(...).to_xarray()`` (10 s), ``flexrun report`` of the sweep (60 s)
  and ``flexrun compare`` of it with a second sweep of the same points (seconds).

- ``point``: one point end to end in one process (no pool), CPU time per stage, median
  over ``--n`` points of 5 s: building the sweep, the pre-check, ``simulate``, writing the
  file (the first of a structure and the rest), checking it whole, the planner's status
  from the index.
- ``file``: the result file of a 10,000-point sweep's point (open-loop Model III, 0.05 s,
  a payload sweep of ``--n`` points, 300 by default), CPU time per file in one process,
  median, with ``--root``'s checkout in the same run (alternating, each a fresh process):
  as a sweep's group writes it (``stage_result`` and its commit with the index entry, no
  disk flush) and as one run writes it (``write_result`` with its entry: two fsyncs).

Every command runs in a fresh process; the CPU time of all its processes is printed
beside the wall time (on a machine shared with other jobs the wall time moves with the
load, which is printed too). ``--root DIR`` runs the ``small`` and ``large`` commands with
the flexrun of another checkout as well (a baseline in the same run: ``git archive REV |
tar -x -C DIR``), alternating with this one. Usage::

    python benchmarks/sweeps.py                 # small, then large
    python benchmarks/sweeps.py --only small
    python benchmarks/sweeps.py --only small --no-dask --root /tmp/base
    python benchmarks/sweeps.py --only large --n 10000
    python benchmarks/sweeps.py --only large --n 2000 --root /tmp/base --no-report
    python benchmarks/sweeps.py --only large --stores /work/stores --root /tmp/base --repeat 3
    python benchmarks/sweeps.py --only point --n 32
    python benchmarks/sweeps.py --only file --root /tmp/base --repeat 3
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

OPEN = ('preset = "III"\n[input]\ntype = "bang-bang"\namplitude = 0.2\n'
        '[solver]\nt_end = 5.0\n')
#: Runs the flexrun CLI in this process and prints its peak memory (the driver alone: the
#: workers are other processes) to stderr as the last line.
_WRAPPED = """
import resource, sys
from flexrun.cli import main
try:
    main(sys.argv[1:], standalone_mode=False)
finally:
    print(f"maxrss_kb {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}", file=sys.stderr)
"""


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.1f} {five:.1f} {fifteen:.1f}"


def row(name: str, value: str, target: str = "", verdict: str = "") -> None:
    print(f"| {name:<58} | {value:>22} | {target:>22} | {verdict:>6} |", flush=True)


def run(args: list[str], first_line: bool = False, timeout: float | None = None,
        root: Path = ROOT) -> dict:
    """``flexrun ARGS`` in a fresh process (the flexrun of checkout ``root``): wall, CPU of
    all its processes, the driver's peak memory [MB] and (``first_line``) when its first
    line of output came [s]."""
    env = {**os.environ, "PYTHONPATH": str(root), "MPLBACKEND": "Agg"}
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", _WRAPPED, *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=root)
    first = None
    out = []
    if first_line:
        line = proc.stdout.readline()
        first = time.perf_counter() - t0
        out.append(line)
    try:
        rest, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise SystemExit(f"flexrun {' '.join(args[:2])} ... still running after {timeout:g} s"
                         ) from None
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    out.append(rest)
    if proc.returncode != 0:
        print("".join(out)[-3000:], err[-3000:])
        raise SystemExit(f"flexrun {' '.join(args[:3])} ... failed ({proc.returncode})")
    rss = [int(x.split()[1]) for x in err.splitlines() if x.startswith("maxrss_kb ")]
    return {"wall": wall, "cpu": (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime),
            "rss_mb": rss[-1] / 1024 if rss else float("nan"), "first": first,
            "out": "".join(out)}


def single_run(config: Path, override: str, repeats: int = 5) -> float:
    """Median wall time of ``simulate`` of one point, warm, in this process [s] (the same
    point again: its model and controller design come from the caches), with one BLAS
    thread as a sweep's workers run (:func:`flexrun.util.blas.single_threaded_blas`)."""
    from threadpoolctl import threadpool_limits

    from flexrun.config import load_config
    from flexrun.run.simulate import simulate

    cfg = load_config(config, [override])
    with threadpool_limits(1):
        simulate(cfg)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            simulate(cfg)
            times.append(time.perf_counter() - t0)
    return statistics.median(times)


def distinct_run(config: Path, key: str, lo: float, hi: float, repeats: int = 5) -> float:
    """Median wall time of ``simulate`` of points never run before in this (warm) process
    [s]: each builds its own model and controller design (a rest-to-rest plan for the
    composite case), as every point of a sweep over ``key`` must; one BLAS thread, as in
    :func:`single_run`."""
    from threadpoolctl import threadpool_limits

    from flexrun.config import load_config
    from flexrun.run.simulate import simulate

    with threadpool_limits(1):
        simulate(load_config(config, [f"{key}={lo + 0.123 * (hi - lo)!r}"]))
        times = []
        for k in range(repeats):
            cfg = load_config(config,
                              [f"{key}={lo + (k + 0.37) / (repeats + 1) * (hi - lo)!r}"])
            t0 = time.perf_counter()
            simulate(cfg)
            times.append(time.perf_counter() - t0)
    return statistics.median(times)


def verdict(value: float, goal: float) -> str:
    return "met" if value <= goal else "missed"


def small(tmp: Path, dask: bool, roots: dict[str, Path] | None = None) -> None:
    roots = roots or {"this": ROOT}
    print(f"\n## Sweeps against the ideal (n x warm single run / 2 cores); {load()}\n")
    open_cfg = tmp / "open.toml"
    open_cfg.write_text(OPEN)
    comp = ROOT / "experiments/paper/model4_composite.toml"
    cases = [("256 Model III open loop (5 s)", open_cfg, "payload.mass", (0.0, 0.5), 256,
              1.0),
             ("32 Model IV composite-sp (plan)", comp, "payload.mass", (0.05, 0.2), 32, 2.0)]
    local_open = None
    for name, cfg, key, (lo, hi), n, plus in cases:
        t1 = single_run(cfg, f"{key}={(lo + hi) / 2}")
        ideal = n * t1 / 2
        t_new = distinct_run(cfg, key, lo, hi)
        ideal_new = n * t_new / 2
        param = f"{key}=linspace({lo},{hi},{n})"
        for label, root in roots.items():   # alternating checkouts, side by side
            tag = f" [{label}]" if len(roots) > 1 else ""
            run(["sweep", str(cfg), "--param", f"{key}=linspace({lo},{hi},2)", "-j", "2",
                 "--store", str(tmp / f"warm-{n}-{label}"), "-q"], root=root)   # numba's cache
            r = run(["sweep", str(cfg), "--param", param, "-j", "2", "--store",
                     str(tmp / f"s-{n}-{label}")], first_line=True, root=root)
            goal = 1.3 * ideal + plus
            row(f"{name}, -j 2 [s]{tag}", f"{r['wall']:.2f} ({r['wall'] / ideal:.1f}x)",
                f"1.3 x {ideal:.2f} + {plus:g} = {goal:.2f}", verdict(r["wall"], goal))
            row(f"  CPU of all its processes / 2 [s]; warm single run [s]{tag}",
                f"{r['cpu'] / 2:.2f}; {t1:.4f}", "", "")
            row(f"  against n x a warm run of a new point / 2 = {ideal_new:.2f} s "
                f"({t_new:.4f} s a point){tag}", f"{r['wall'] / ideal_new:.1f}x",
                f"1.3 x {ideal_new:.2f} + {plus:g} = {1.3 * ideal_new + plus:.2f}",
                verdict(r["wall"], 1.3 * ideal_new + plus))
            row(f"  first progress line [s]{tag}", f"{r['first']:.2f}", "2",
                verdict(r["first"], 2.0))
            print(f"  ({load()})", flush=True)
            if local_open is None:
                local_open = r["wall"]
    if dask:
        r = run(["sweep", str(open_cfg), "--param", "payload.mass=linspace(0.0,0.5,256)",
                 "-j", "2", "--executor", "dask", "--store", str(tmp / "dask-256"), "-q"])
        row("256 Model III open loop on Dask LocalCluster (2) [s]",
            f"{r['wall']:.2f} ({r['wall'] / local_open:.2f}x local)",
            f"1.5 x {local_open:.2f} = {1.5 * local_open:.2f}",
            verdict(r["wall"], 1.5 * local_open))
    print(f"\n({load()})")


def _linked_copy(src: Path, dst: Path) -> None:
    """A store at ``dst`` with the result files of ``src`` (hard links: the same files,
    inodes and stamps) and copies of its manifests and index (each checkout keeps its
    own: an index of another version would be rebuilt)."""
    import shutil

    (dst / "sweeps").mkdir(parents=True)
    for p in src.glob("*.h5"):
        os.link(p, dst / p.name)
    for p in (src / "sweeps").glob("*.json"):
        shutil.copy2(p, dst / "sweeps" / p.name)
    shutil.copy2(src / ".index.sqlite", dst / ".index.sqlite")


def large(tmp: Path, n: int, roots: dict[str, Path], report: bool = True,
          stores: Path | None = None, repeat: int = 1) -> None:
    """The 10,000-point sweep and the figures on its store (see the module docstring).
    With ``stores``: the stores live there (``big-<checkout>``), made by the first run (the
    sweep figure is measured then) and reused after; a baseline's store is a hard-linked
    copy of this one's. Each store figure is the median of ``repeat`` runs per checkout,
    the checkouts one after the other."""
    import h5py

    print(f"\n## {n} open-loop Model III points of 0.05 s, -j 2; {load()}\n")
    cfg = tmp / "open.toml"
    cfg.write_text(OPEN)
    home = stores if stores is not None else tmp

    def each(label, fn):   # alternating checkouts, each figure side by side
        for name, root in roots.items():
            fn(f"{label} [{name}]" if len(roots) > 1 else label, name, root)

    def store_of(name):
        return home / f"big-{name}"

    def args(name, sweep_id="big"):
        return ["sweep", str(cfg), "--param", f"payload.mass=linspace(0,0.5,{n})", "--set",
                "solver.t_end=0.05", "-j", "2", "--store", str(store_of(name)),
                "--sweep-id", sweep_id]

    def timed(label, fn, goal):   # median of `repeat` fresh processes, CPU beside wall
        rs = []
        for _ in range(repeat):
            try:
                rs.append(fn())
            except SystemExit as exc:   # a timeout: not run again
                row(f"{label} [s]", f"not finished: {str(exc)[-40:]}", f"{goal:g}", "missed")
                return
        wall = statistics.median(r["wall"] for r in rs)
        cpu = statistics.median(r["cpu"] for r in rs)
        row(f"{label} [s]", f"{wall:.2f} (CPU {cpu:.2f})", f"{goal:g}", verdict(wall, goal))

    def sweep(label, name, root):
        if store_of(name).exists():
            row(f"{label}, -j 2 [s]", f"(store reused: {store_of(name)})", "40", "")
            return
        first = next(iter(roots))
        if stores is not None and name != first and store_of(first).exists():
            _linked_copy(store_of(first), store_of(name))
            row(f"{label}, -j 2 [s]", f"(linked copy of {store_of(first)})", "40", "")
            return
        r = run(args(name), first_line=True, root=root)
        whole = 0
        for p in sorted(store_of(name).glob("*.h5")):
            with h5py.File(p, "r") as f:
                whole += f.attrs["status"] == "ok" and f["states/theta"].shape[0] == 51
        row(f"{label}, -j 2 [s]", f"{r['wall']:.1f} (CPU/2 {r['cpu'] / 2:.1f})", "40",
            verdict(r["wall"], 40))
        row("  driver peak memory [MB]", f"{r['rss_mb']:.0f}", "1024",
            verdict(r["rss_mb"], 1024))
        row("  whole ok files", f"{whole} of {n}", str(n), "met" if whole == n else "missed")
        row("  first progress line [s]", f"{r['first']:.2f}", "2", verdict(r["first"], 2.0))

    def ls(label, name, root):
        timed(label, lambda: run(["runs", "ls", "--sweep", "big", "--store",
                                  str(store_of(name))], root=root), 3)

    def rerun(label, name, root):
        timed(label, lambda: run([*args(name), "-q"], root=root), 5)

    def cube(label, name, root):
        code = ("import flexrun, sys; "
                f"ds = flexrun.open_sweep('big', store={str(store_of(name))!r}).to_xarray()")
        timed(f"{label}, imports included", lambda: _python(code, root), 10)

    def pdf(label, name, root):
        timed(label, lambda: run(["report", "big", "--store", str(store_of(name)), "-o",
                                  str(tmp / f"big-{name}.pdf")], timeout=180, root=root), 60)

    def compare(label, name, root):
        if not (store_of(name) / "sweeps" / "big2.json").exists():   # the same points
            run([*args(name, "big2"), "-q"], root=root)
        timed(label, lambda: run(["compare", "big", "big2", "--store", str(store_of(name)),
                                  "-q"], timeout=120, root=root), 10)

    each(f"{n} points", sweep)
    each("runs ls --sweep, fresh process", ls)
    each("re-run, every point stored", rerun)
    each("open_sweep(...).to_xarray()", cube)
    if report:
        each("flexrun report of the sweep", pdf)
    each("compare of two sweeps of the same points", compare)
    print(f"\n({load()})")


def _python(code: str, root: Path) -> dict:
    """``python -c CODE`` with the flexrun of checkout ``root``: wall and CPU time."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                   cwd=root, env={**os.environ, "PYTHONPATH": str(root)})
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return {"wall": time.perf_counter() - t0,
            "cpu": (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)}


def point(n: int) -> None:
    """CPU time per stage of one point in one process (median over ``n`` points)."""
    from flexrun.io import writer
    from flexrun.io.store import Store
    from flexrun.io.validity import inspect_result
    from flexrun.run.simulate import preflight, simulate
    from flexrun.sweeps import build_sweep

    data = {"name": "point", "preset": "III",
            "input": {"type": "bang-bang", "amplitude": 0.2}, "solver": {"t_end": 5.0},
            "sweep": {"params": {"payload.mass": f"linspace(0, 0.5, {n})"}}}
    simulate(build_sweep({**data, "sweep": {"params": {"payload.mass": [0.77]}}},
                         "warm").points[0].config)          # kernels loaded
    writer._SEEN.clear()
    writer._TEMPLATES.clear()
    stages: dict[str, list[float]] = {k: [] for k in (
        "build the sweep (per point)", "pre-check (model, controller, RK4 step)",
        "simulate", "write the file", "check it whole", "status from the index")}
    first_write = 0.0
    with tempfile.TemporaryDirectory(prefix="flexrun-point-") as tmp:
        store = Store(tmp)
        c = time.process_time()
        sweep = build_sweep(data, "point.toml")
        stages["build the sweep (per point)"].append((time.process_time() - c) / n)
        for k, p in enumerate(sweep.points):
            times = []
            for fn in (preflight, simulate):
                c = time.process_time()
                out = fn(p.config, allow_large=True)
                times.append(time.process_time() - c)
            c = time.process_time()
            _, entry = store.write(out, with_entry=True)
            w = time.process_time() - c
            c = time.process_time()
            v = inspect_result(store.path(p.run_id), p.run_id)
            check = time.process_time() - c
            assert v.ok, v.reason
            store.index.put([entry])
            c = time.process_time()
            store.status(p.run_id)
            status = time.process_time() - c
            if k == 0:
                first_write = w
            else:
                for key, t in zip(list(stages)[1:], [*times, w, check, status], strict=True):
                    stages[key].append(t)
    print(f"\n## One point in one process, CPU time [ms], median of {n - 1} Model III "
          f"points of 5 s; {load()}\n")
    for key, ts in stages.items():
        row(key, f"{1e3 * statistics.median(ts):.2f}")
    row("write the first file of a structure", f"{1e3 * first_write:.2f}")


#: ``file``: run in a fresh process with a checkout's flexrun; prints the two medians [ms].
_FILE = """
import statistics, sys, tempfile, time
from pathlib import Path
from flexrun.io.hdf5 import stage_result, write_result
from flexrun.run.simulate import simulate
from flexrun.sweeps import build_sweep
n = int(sys.argv[1])
data = {"name": "point", "preset": "III", "input": {"type": "bang-bang", "amplitude": 0.2},
        "solver": {"t_end": 0.05},
        "sweep": {"params": {"payload.mass": f"linspace(0, 0.5, {n})"}}}
results = [simulate(p.config, allow_large=True) for p in build_sweep(data, "p.toml").points]
tmp = Path(tempfile.mkdtemp(prefix="flexrun-file-"))
staged, single = [], []
for k, r in enumerate(results):
    c = time.process_time()
    s = stage_result(r, tmp / f"{r.run_id}.h5")
    s.commit()
    staged.append(time.process_time() - c)
    c = time.process_time()
    write_result(r, tmp / f"w{k}.h5", with_entry=True)
    single.append(time.process_time() - c)
print(1e3 * statistics.median(staged[2:]), 1e3 * statistics.median(single[2:]))
"""


def file_cost(n: int, roots: dict[str, Path], repeat: int) -> None:
    """CPU time per result file of a short sweep point (see the module docstring)."""
    print(f"\n## The result file of a 0.05 s Model III point, CPU per file [ms], median of "
          f"{n - 2} files, {repeat} process(es) per checkout, alternating; {load()}\n")
    got: dict[str, list] = {name: [] for name in roots}
    for _ in range(repeat):
        for name, root in roots.items():
            out = subprocess.run([sys.executable, "-c", _FILE, str(n)], capture_output=True,
                                 text=True, check=True, cwd=root,
                                 env={**os.environ, "PYTHONPATH": str(root)})
            got[name].append([float(x) for x in out.stdout.split()[-2:]])
    for name, runs in got.items():
        staged = statistics.median(r[0] for r in runs)
        single = statistics.median(r[1] for r in runs)
        row(f"as a sweep's group writes it (stage, commit, entry) [{name}]", f"{staged:.2f}")
        row(f"as one run writes it (write_result, two fsyncs, entry) [{name}]",
            f"{single:.2f}")
    print(f"\n({load()})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=("small", "large", "point", "file"))
    ap.add_argument("--n", type=int, default=None,
                    help="points of the large sweep (10,000), of point (32) or file (300)")
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--no-report", action="store_true", help="large: no flexrun report")
    ap.add_argument("--root", type=Path,
                    help="small, large: also with this checkout's flexrun (alternating)")
    ap.add_argument("--stores", type=Path,
                    help="large: keep the stores in this directory and reuse them")
    ap.add_argument("--repeat", type=int, default=1,
                    help="large, file: runs of each figure per checkout (median)")
    args = ap.parse_args()
    roots = {"this": ROOT, **({"baseline": args.root.resolve()} if args.root else {})}
    with tempfile.TemporaryDirectory(prefix="flexrun-sweeps-") as tmp:
        if args.only == "point":
            point(args.n or 32)
        if args.only == "file":
            file_cost(args.n or 300, roots, args.repeat)
        if args.only in (None, "small"):
            small(Path(tmp), dask=not args.no_dask, roots=roots)
        if args.only in (None, "large"):
            large(Path(tmp), args.n or 10_000, roots, report=not args.no_report,
                  stores=args.stores, repeat=args.repeat)


if __name__ == "__main__":
    main()
