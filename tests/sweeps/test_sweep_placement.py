"""Each point runs on the worker that pre-checked it, which holds its model: however many
points a worker checked, the model is built once (the driver gives a worker with room its
own next job, and a worker whose queue is empty takes the last job of another's)."""

from __future__ import annotations

import os

import pytest
from test_sweep_executors import make_jobs

import flexrun.run.build as build
import flexrun.run.simulate as runner
from flexrun.sweeps.executors import LocalPool, execute
from flexrun.sweeps.executors.driver import _Pending
from flexrun.sweeps.executors.jobs import CheckJob, Job, check_job, run_job


def _job(index: int, worker: str = "") -> Job:
    return Job(index=index, run_id=f"r{index}", config=None, store="", worker=worker)


def test_a_worker_gets_its_own_jobs_then_common_ones_then_the_last_of_another():
    pending = _Pending([_job(0, "a"), _job(1, "b"), _job(2, "a"), _job(3, ""), _job(4, "b"),
                        _job(5, "b")])
    assert len(pending) == 6 and sorted(j.index for j in pending) == list(range(6))
    assert [pending.pop("a").index for _ in range(2)] == [0, 2]
    assert pending.pop("a").index == 3                  # the common queue
    assert pending.pop("a").index == 5                  # b's last
    pending.appendleft(_job(6, "b"))                    # handed back: first, to anyone
    assert pending.pop("b").index == 1
    assert pending.pop(None).index == 6
    assert pending.pop(None).index == 4 and not pending
    with pytest.raises(IndexError):
        pending.pop("a")


def test_a_sweep_point_builds_its_model_once_however_many_a_worker_checked(tmp_path,
                                                                           monkeypatch):
    monkeypatch.setattr(build, "_MODELS_MAX", 2)     # the workers fork with it
    built = tmp_path / "built"
    built.mkdir()
    jobs = make_jobs(tmp_path, [0.01 * k for k in range(24)])
    cls = type(build.build_model(jobs[0].config))
    real_build, real_check = cls.from_data.__func__, runner.preflight
    checking = []

    def counting(c, data):    # what each worker built, in its check or in a run
        with open(built / str(os.getpid()), "a") as f:
            f.write(f"{'check' if checking else 'run'} {data['payload']['mass']!r}\n")
        return real_build(c, data)

    def check(*a, **kw):
        checking.append(1)
        try:
            return real_check(*a, **kw)
        finally:
            checking.pop()

    monkeypatch.setattr(cls, "from_data", classmethod(counting))
    monkeypatch.setattr(runner, "preflight", check)
    monkeypatch.setattr(build, "_MODELS", {})       # nothing built before the fork
    monkeypatch.setattr(build, "_MEMOS", {})
    ex = execute(jobs, LocalPool(2, warm=False, start_method="fork"), precheck=True)
    assert len(ex.outcomes) == 24 and all(o.ok for o in ex.outcomes) and not ex.refused
    lines = {p.name: [ln.split() for ln in p.read_text().splitlines()] for p in built.iterdir()}
    assert len(lines) == 2
    checked = {w: {float(m) for kind, m in ls if kind == "check"} for w, ls in lines.items()}
    rebuilt = {w: [float(m) for kind, m in ls if kind == "run"] for w, ls in lines.items()}
    ran = {w: {o.index * 0.01 for o in ex.outcomes if o.worker.endswith(f":{w}")}
           for w in lines}
    a, b = checked.values()
    assert not a & b and len(a | b) == 24            # each point checked once
    for w in lines:
        # a worker builds again only the points it did not check (taken at the end), once
        assert sorted(rebuilt[w]) == sorted(ran[w] - checked[w]), w
        assert len(ran[w] & checked[w]) > 0


def test_a_check_holds_its_models_for_its_worker_only_when_it_runs_there(tmp_path,
                                                                          monkeypatch):
    monkeypatch.setattr(build, "_HELD", {})
    monkeypatch.setattr(build, "_held", {"holder": None, "bytes": 0})
    jobs = tuple(make_jobs(tmp_path, [0.11, 0.12]))
    check_job(CheckJob(jobs=jobs, holder=""))      # the driver's own check: holds nothing
    assert not build._HELD
    out = check_job(CheckJob(jobs=jobs, holder="sweep-1"))
    assert not out.errors and len(build._HELD) == 2
    run_job(jobs[0])                                # its run releases it
    assert len(build._HELD) == 1
