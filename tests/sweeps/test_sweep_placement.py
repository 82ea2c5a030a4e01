"""Each point runs on the worker that pre-checked it, which holds its model: however many
points a worker checked, the model is built once (the driver gives a worker with room its
own next job, and a worker whose queue is empty takes the last job of another's)."""

from __future__ import annotations

import os
from collections import Counter

import pytest
from test_sweep_executors import make_jobs

import flexrun.run.build as build
from flexrun.sweeps.executors import LocalPool, execute
from flexrun.sweeps.executors.driver import _Pending
from flexrun.sweeps.executors.jobs import Job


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
    real = cls.from_data.__func__

    def counting(c, data):
        with open(built / str(os.getpid()), "a") as f:
            f.write(f"{data['payload']['mass']!r}\n")
        return real(c, data)

    monkeypatch.setattr(cls, "from_data", classmethod(counting))
    monkeypatch.setattr(build, "_MODELS", {})       # nothing built before the fork
    monkeypatch.setattr(build, "_MEMOS", {})
    ex = execute(jobs, LocalPool(2, warm=False, start_method="fork"), precheck=True)
    assert len(ex.outcomes) == 24 and all(o.ok for o in ex.outcomes) and not ex.refused
    per_worker = {p.name: p.read_text().split() for p in built.iterdir()}
    masses = Counter(m for ms in per_worker.values() for m in ms)
    assert len(per_worker) == 2 and len(masses) == 24
    # a point built twice was taken by the other worker at the end (at most a few)
    assert sum(masses.values()) <= 24 + 4, masses
    ran_on = {o.index: o.worker.rsplit(":", 1)[1] for o in ex.outcomes}
    assert len(set(ran_on.values())) == 2
