"""Time of a 300-run report (issue 14's target: under 15 s), next to a 1-run report as
the baseline measured in the same run.

The runs are synthetic (tests/report/synthetic.py: one real 0.6 s Model IV tracking run
copied into 300 result files with sampled payload mass and EI, written through
flexrun.io.hdf5.write_result). Prints the median over ``--repeat`` builds of
(a) build_figures (reading the files included) and (b) writing the PDF, as wall time and
as the process's CPU time (on a machine shared with other jobs the wall time can be
several times the CPU time; the CPU time is what the report costs).

Usage::

    python benchmarks/report_bench.py [--runs 300] [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "report"))

from synthetic import base_run, samples, write_sweep  # noqa: E402

from flexrun.report import build_figures, write_pdf  # noqa: E402


def _time(inputs, out: Path, repeat: int) -> tuple[float, float, float, float, int]:
    build, write, cpu_b, cpu_w = [], [], [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        pages = build_figures(inputs)
        t1, c1 = time.perf_counter(), time.process_time()
        write_pdf(pages, out)
        t2, c2 = time.perf_counter(), time.process_time()
        build.append(t1 - t0)
        write.append(t2 - t1)
        cpu_b.append(c1 - c0)
        cpu_w.append(c2 - c1)
    med = statistics.median
    return med(build), med(write), med(cpu_b), med(cpu_w), len(pages)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=300)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    base = base_run()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        many = write_sweep(base, root / "many", samples(args.runs), "random")
        one = write_sweep(base, root / "one", samples(1), "random")
        print(f"{'report':<10}{'pages':>6}{'build [s]':>11}{'PDF [s]':>9}{'wall [s]':>10}"
              f"{'CPU build':>11}{'CPU PDF':>9}{'CPU [s]':>9}")
        for name, d in (("1 run", one), (f"{args.runs} runs", many)):
            b, w, cb, cw, n = _time([d], root / f"{name}.pdf", args.repeat)
            print(f"{name:<10}{n:>6}{b:>11.2f}{w:>9.2f}{b + w:>10.2f}{cb:>11.2f}{cw:>9.2f}"
                  f"{cb + cw:>9.2f}", flush=True)


if __name__ == "__main__":
    main()
