"""A report of more runs than ``SAMPLE_RUNS``: the runs come from the store's index (no file
read for them), the pages of time series draw an evenly spaced sample and say so, name
their extreme runs by their row on the runs page, and the metric pages use every run."""

from __future__ import annotations

import re

import matplotlib
import pytest
from synthetic import base_run, grid, write_sweep

import flexrun.report.runs as report_runs
from flexrun.io.hdf5 import ResultFile
from flexrun.io.store import Store
from flexrun.report.document import build_figures
from flexrun.report.runs import sample_runs

matplotlib.use("Agg")


@pytest.fixture(scope="module")
def indexed(tmp_path_factory):
    folder = write_sweep(base_run(), tmp_path_factory.mktemp("large") / "set", grid(5, 3),
                         "grid")
    Store(folder).records()              # the index knows every file
    return folder


def test_sample_runs_is_evenly_spaced_with_both_ends_and_bounded():
    runs = list(range(1000))
    picked = sample_runs(runs, 200)
    assert len(picked) == 200 and picked[0] == 0 and picked[-1] == 999
    gaps = {b - a for a, b in zip(picked, picked[1:], strict=False)}
    assert gaps <= {5, 6}
    assert sample_runs(runs[:7], 200) == runs[:7]
    assert sample_runs(runs[:7], 3) == [0, 3, 6]


def test_a_large_set_reads_only_the_sampled_files(indexed, monkeypatch):
    monkeypatch.setattr(report_runs, "SAMPLE_RUNS", 4)
    reads = []
    real = ResultFile._read_datasets
    monkeypatch.setattr(ResultFile, "_read_datasets",
                        lambda self: reads.append(self.path) or real(self))
    pages = build_figures([indexed])
    runs_pages = [p for p in pages if p.kind == "runs"]
    every = runs_pages[0].runs
    assert len(every) == 15
    drawn = [p for p in pages if p.kind == "response"]
    assert drawn and all(len(p.runs) == 4 for p in drawn)
    sample = drawn[0].runs
    # the sample, and one run per structure (its datasets say which group it is in)
    assert len(set(reads)) <= 4 + 1
    assert {r.result.path for r in sample} <= set(reads)
    texts = [t.get_text() for t in drawn[0].figure.texts]
    assert any("time series of 4 of the 15 runs" in t for t in texts)
    metric = [p for p in pages if p.kind == "sweep"]
    assert metric and all(len(p.runs) == 15 for p in metric)
    assert not any("time series of" in t.get_text() for p in metric for t in p.figure.texts)


def test_named_runs_are_numbered_by_their_row_on_the_runs_page(indexed, monkeypatch):
    monkeypatch.setattr(report_runs, "SAMPLE_RUNS", 12)   # 15 runs: bands of 12 (> 12 lines)
    monkeypatch.setattr("flexrun.report.style.MAX_LINES", 3)
    pages = build_figures([indexed])
    every = next(p for p in pages if p.kind == "runs").runs
    page = next(p for p in pages if p.kind == "response")
    named = page.figure.__dict__.get("flexrun_named")
    assert named
    for k, label in named.items():
        assert every[k - 1].label == label and every[k - 1] in page.runs
    legends = [t.get_text() for ax in page.figure.axes if ax.get_legend()
               for t in ax.get_legend().get_texts()]
    numbers = {int(m) for t in legends for m in re.findall(r"run #(\d+)", t)}
    assert numbers and numbers <= set(named)
