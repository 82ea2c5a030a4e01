"""The local process pool: results, exceptions, a worker that dies, a job that hangs.

The job functions below stand in for :func:`flexrun.sweeps.executors.run_job` so that worker deaths
and hangs can be provoked on purpose; one test runs the real job function.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from flexrun.config import parse_config, run_id
from flexrun.io.hdf5 import read_result
from flexrun.io.store import Store
from flexrun.sweeps.executors import Job, JobEvent, LocalPool, Outcome, execute, run_job

BASE = {"preset": "III", "input": {"type": "bang-bang", "amplitude": 0.2, "duration": 0.1},
        "solver": {"t_end": 0.05, "output_dt": 0.01}}


def make_jobs(store: Path, masses) -> list[Job]:
    jobs = []
    for i, m in enumerate(masses):
        cfg = parse_config({**BASE, "payload": {"mass": m}})
        jobs.append(Job(index=i, run_id=run_id(cfg), config=cfg, store=str(store)))
    return jobs


def fake_job(job: Job) -> Outcome:
    """Index 1 kills its worker on the first attempt only; 2 always; 3 hangs; 4 raises."""
    if job.index == 1 and job.attempt == 0:
        os.kill(os.getpid(), signal.SIGKILL)
    if job.index == 2:
        os.kill(os.getpid(), signal.SIGKILL)
    if job.index == 3:
        time.sleep(60)
    if job.index == 4:
        raise RuntimeError("broken job function")
    return Outcome(index=job.index, run_id=job.run_id, status="ok", worker=str(os.getpid()),
                   attempts=job.attempt + 1)


def test_deaths_hangs_and_errors_are_contained(tmp_path):
    jobs = make_jobs(tmp_path, [0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    events = []
    ex = execute(jobs, LocalPool(2, fn=fake_job, warm=False, start_method="fork"), timeout=2.0,
                 on_event=lambda kind, job, payload: events.append((kind, job.index, payload)))
    by = {o.index: o for o in ex.outcomes}
    assert sorted(by) == [0, 1, 2, 3, 4, 5] and not ex.not_run and not ex.interrupted
    assert by[0].ok and by[5].ok
    assert by[1].ok and by[1].attempts == 2                   # died once, retried, fine
    assert not by[2].ok and "killed by SIGKILL" in by[2].error and "2 times" in by[2].error
    assert not by[3].ok and "timed out after 2 s" in by[3].error
    assert not by[4].ok and "broken job function" in by[4].error
    assert all(isinstance(kind, JobEvent) for kind, _, _ in events)
    retries = sorted(i for kind, i, _ in events if kind == JobEvent.RETRY)
    assert retries == [1, 2]
    # the driver recorded the failures it saw in the store, as failed results
    st = Store(tmp_path)
    for i in (2, 3, 4):
        state = st.status(jobs[i].run_id)
        assert state.state == "failed"
    assert "timed out" in st.status(jobs[3].run_id).error


def test_a_job_waiting_behind_a_dead_or_killed_one_is_not_blamed(tmp_path):
    jobs = make_jobs(tmp_path, [0.0, 0.1, 0.2, 0.3])
    # one worker, two jobs at a time: job 0 waits in the pipe behind job 1, which dies
    ex = execute([jobs[1], jobs[0]], LocalPool(1, fn=fake_job, warm=False,
                                               start_method="fork"))
    by = {o.index: o for o in ex.outcomes}
    assert by[1].ok and by[1].attempts == 2 and by[0].ok and by[0].attempts == 1
    # job 0 waits behind job 3, which hangs and is killed at the timeout
    ex = execute([jobs[3], jobs[0]], LocalPool(1, fn=fake_job, warm=False,
                                               start_method="fork"), timeout=1.0)
    by = {o.index: o for o in ex.outcomes}
    assert not by[3].ok and "timed out" in by[3].error
    assert by[0].ok and by[0].attempts == 1


def test_fail_fast_stops_the_rest(tmp_path):
    jobs = make_jobs(tmp_path, [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7])
    jobs = [jobs[0], jobs[4]] + jobs[5:]  # index 4 raises first
    ex = execute(jobs, LocalPool(1, fn=fake_job, warm=False, start_method="fork"),
                 fail_fast=True)
    done = [o.index for o in ex.outcomes]
    # a job already prefetched by the worker may finish in the same breath; no later one
    assert ex.stopped and done[:2] == [0, 4] and len(done) <= 3
    assert sorted(done + [j.index for j in ex.not_run]) == [0, 4, 5, 6, 7]
    assert ex.not_run


@pytest.mark.parametrize("method", ["fork", "forkserver"])
def test_real_jobs_write_results_and_a_second_run_finds_them(tmp_path, method):
    jobs = make_jobs(tmp_path, [0.0, 0.25])
    ex = execute(jobs, LocalPool(2, start_method=method))
    assert len(ex.outcomes) == 2 and all(o.ok and o.computed for o in ex.outcomes), ex
    for j in jobs:
        r = read_result(tmp_path / f"{j.run_id}.h5")
        assert r.status == "ok" and r.run_id == j.run_id
        assert r.config_data()["payload"]["mass"] == j.config.payload.mass
    # run in-process: the run lock and the store check make it a no-op
    again = run_job(jobs[0])
    assert again.ok and not again.computed
    forced = run_job(Job(**{**jobs[0].__dict__, "force": True}))
    assert forced.ok and forced.computed
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.parametrize("override", [
    {"solver": {"t_end": 0.5, "dt": 0.05, "check_step": False}},   # RK4 far too coarse: NaN
    {"solver": {"t_end": 0.1, "dt": 0.02, "check_step": "refuse"}},  # StepTooLarge, raised
])
def test_a_failing_simulation_is_a_failed_result_with_its_reason(tmp_path, override):
    cfg = parse_config({**BASE, **override})
    out = run_job(Job(index=0, run_id=run_id(cfg), config=cfg, store=str(tmp_path)))
    assert not out.ok and out.error
    r = read_result(tmp_path / f"{out.run_id}.h5")
    assert r.status == "failed" and r.attrs["error"].splitlines()[0] == out.error.splitlines()[0]


def churn_weakrefs(job: Job) -> Outcome:
    """Spend most of the time inside weakref callbacks, until stopped."""
    import weakref

    class Value:
        pass

    d = weakref.WeakValueDictionary()
    i = 0
    while True:
        v = Value()
        d[i] = v
        del v  # runs WeakValueDictionary's remove callback
        i += 1


def test_a_stopped_worker_exits_at_once_whatever_it_was_running(tmp_path, capfd):
    # A SIGTERM handler that raises SystemExit inside a weakref callback printed
    # "Exception ignored in: <function WeakValueDictionary...>" and the worker carried on
    # (in about a third of the tries); the handler must end the worker at once, silently.
    (job,) = make_jobs(tmp_path, [0.0])
    for _ in range(8):
        pool = LocalPool(1, fn=churn_weakrefs, warm=False, start_method="fork")
        pool.start()
        ticket = pool.submit(job)
        deadline = time.monotonic() + 10
        while pool.started(ticket, 0.0) is None and time.monotonic() < deadline:
            pool.wait([ticket], 0.05)
        time.sleep(0.05)
        (worker,) = pool.workers
        t0 = time.monotonic()
        pool.close(grace=5.0)
        assert worker.process.exitcode == 128 + signal.SIGTERM
        assert time.monotonic() - t0 < 2.0
    err = capfd.readouterr().err
    assert "Exception ignored" not in err and "Traceback" not in err
