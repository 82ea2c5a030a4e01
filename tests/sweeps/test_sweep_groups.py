"""Sweeps through the batch: points of one structure and controller kind run in groups on a
worker (JobGroup, flexrun.run.batch.simulate_batch); every point still writes its own result
file, with the same results, caching, resume and failure isolation as single jobs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from test_sweep_backend_protocol import InlineBackend

from flexrun.io.hdf5 import read_result
from flexrun.io.store import Store
from flexrun.sweeps import build_sweep, run_sweep
from flexrun.sweeps.executors import (
    BackendEvent,
    Job,
    JobEvent,
    JobGroup,
    LocalPool,
    Outcome,
    execute,
    group_jobs,
)

PAPER = Path(__file__).resolve().parents[2] / "experiments" / "paper"


def _jobs(tmp_path, configs):
    return [Job(index=i, run_id=f"{i:016x}", config=c, store=str(tmp_path))
            for i, c in enumerate(configs)]


def test_jobs_are_grouped_by_structure_controller_and_solver(tmp_path):
    from flexrun.config import parse_config

    open3 = [parse_config({"preset": "III", "payload": {"mass": 0.1 * k}}) for k in range(10)]
    pd4 = [parse_config({"preset": "IV", "reference": {"theta0": [0.0, 0.0], "t_d": 1.0,
                                                      "thetaf": [1.0, 0.5]},
                         "controller": {"name": "pd", "Kp": 5.0 + k}}) for k in range(3)]
    lone = [parse_config({"preset": "III", "solver": {"dt": 5e-4}})]
    groups = group_jobs(_jobs(tmp_path, open3 + pd4 + lone), slots=2)
    sizes = [len(g.jobs) if isinstance(g, JobGroup) else 1 for g in groups]
    # ceil(10 / 4) = 3 per group; 3 jobs for 2 slots: too few to group
    assert sizes == [3, 3, 3, 1, 1, 1, 1, 1]
    assert isinstance(groups[-1], Job) and groups[-1].index == 13
    assert [j.index for g in groups[:4] for j in (g.jobs if isinstance(g, JobGroup) else [g])
            ] == list(range(10))
    assert all(len(g.jobs) <= 32 for g in group_jobs(_jobs(tmp_path, open3 * 40), 1)
               if isinstance(g, JobGroup))


class GroupBackend(InlineBackend):
    """InlineBackend that answers a group with one outcome per member."""

    def submit(self, job):
        if not isinstance(job, JobGroup):
            return super().submit(job)
        self._next += 1
        self.submitted.append(("group", tuple(j.index for j in job.jobs), job.attempt))
        kind = self.script.get(("group", job.index, job.attempt), BackendEvent.DONE)
        payload = ([Outcome(index=j.index, run_id=j.run_id, status="ok") for j in job.jobs]
                   if kind == BackendEvent.DONE else "worker process died (test)")
        self.queue.append((self._next, kind, payload))
        return self._next


def test_a_group_counts_as_its_members_and_is_retried_as_single_jobs(tmp_path):
    jobs = _jobs(tmp_path, [None] * 5)
    work = [JobGroup(jobs=tuple(jobs[:3])), JobGroup(jobs=tuple(jobs[3:]))]
    events = []
    backend = GroupBackend({("group", 3, 0): BackendEvent.DIED})
    ex = execute(work, backend, on_event=lambda k, j, p: events.append((k, j.index)))
    assert sorted(o.index for o in ex.outcomes) == [0, 1, 2, 3, 4]
    assert backend.submitted == [("group", (0, 1, 2), 0), ("group", (3, 4), 0), (3, 1),
                                 (4, 1)]
    assert (JobEvent.RETRY, 3) in events and (JobEvent.RETRY, 4) in events
    assert [i for k, i in events if k == JobEvent.DONE] == [0, 1, 2, 3, 4]


def _sweep(params, base):
    data = {"sweep": {"params": params}, **base}
    return build_sweep(data, "groups.toml")


def _files(store: Path) -> dict[str, dict]:
    return {p.name: read_result(p).data for p in sorted(store.glob("*.h5"))}


def test_grouped_sweep_equals_single_jobs_and_a_bad_point_fails_alone(tmp_path):
    from flexrun.config import load_config

    pd = load_config(PAPER / "model4_pd.toml").resolved()
    pd["solver"]["t_end"] = 0.4
    kps = [10.0, 1e9, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0]
    sweep = _sweep({"controller.Kp": kps}, pd)
    stores = {}
    for batch in (True, False):
        store = tmp_path / f"batch-{batch}"
        report = run_sweep(sweep, Store(store), LocalPool(1, warm=False), batch=batch)
        assert [report.outcomes[i].status for i in range(8)] == ["ok", "failed"] + ["ok"] * 6
        assert "non-finite" in report.outcomes[1].error
        stores[batch] = _files(store)
        # 8 points, 2 slots: groups of 2, whose members share the group's job time
        shared = [report.outcomes[i].job_time_s == report.outcomes[i + 1].job_time_s
                  for i in range(0, 8, 2)]
        assert all(shared) if batch else not any(shared)
    assert stores[True].keys() == stores[False].keys() and len(stores[True]) == 8
    for name, data in stores[True].items():
        for key, arr in data.items():
            np.testing.assert_array_equal(arr, stores[False][name][key], err_msg=key)
    # resume: nothing to compute again, the failed point runs again (and fails again)
    again = run_sweep(sweep, Store(tmp_path / "batch-True"), LocalPool(2, warm=False))
    assert sorted(i for i, o in again.outcomes.items() if o.computed) == [1]


def test_a_group_holds_no_run_lock_while_it_computes(tmp_path, monkeypatch):
    """A group's members span many lock stripes: holding them all while the batch computes
    made two workers wait for each other's whole groups. Each member's lock is held only
    while it is checked again and written."""
    import contextlib

    import flexrun.sweeps.executors.jobs as jobs
    from flexrun.config import parse_config

    held: list[str] = []
    seen: list[tuple[str, tuple]] = []

    @contextlib.contextmanager
    def run_lock(self, run_id, timeout=-1):
        held.append(run_id)
        seen.append(("lock", tuple(held)))
        try:
            yield
        finally:
            held.remove(run_id)

    real = jobs.simulate_batch

    def simulate_batch(configs, **kw):
        seen.append(("compute", tuple(held)))
        return real(configs, **kw)

    monkeypatch.setattr(Store, "run_lock", run_lock)
    monkeypatch.setattr(jobs, "simulate_batch", simulate_batch)
    configs = [parse_config({"preset": "I", "payload": {"mass": 0.1 * k},
                             "solver": {"t_end": 0.05}}) for k in range(3)]
    outcomes = jobs.run_group(JobGroup(jobs=tuple(_jobs(tmp_path, configs))))
    assert [o.status for o in outcomes] == ["ok"] * 3 and len(list(tmp_path.glob("*.h5"))) == 3
    assert seen[0] == ("compute", ())
    assert [s for s in seen[1:]] == [("lock", (f"{i:016x}",)) for i in range(3)]


def test_a_groups_files_are_synced_together_and_one_written_meanwhile_is_kept(
        tmp_path, monkeypatch):
    """The members' files are written under temporaries, made durable with one flush for
    the group, then renamed under each run lock; a member another sweep wrote meanwhile is
    kept as that sweep wrote it (``computed=False``), and no temporary is left."""
    import flexrun.io.hdf5 as hdf5
    import flexrun.sweeps.executors.jobs as jobs
    from flexrun.config import parse_config, run_id
    from flexrun.io import atomic

    configs = [parse_config({"preset": "I", "payload": {"mass": 0.1 * k},
                             "solver": {"t_end": 0.05}}) for k in range(4)]
    group = JobGroup(jobs=tuple(Job(index=i, run_id=run_id(c), config=c,
                                    store=str(tmp_path)) for i, c in enumerate(configs)))
    synced: list[int] = []
    real_sync = atomic.sync_staged
    monkeypatch.setattr(atomic, "sync_staged",
                        lambda staged: (synced.append(len(staged)), real_sync(staged))[1])
    monkeypatch.setattr(hdf5, "sync_staged", atomic.sync_staged)
    store = Store(tmp_path)
    real_status = Store.status
    other = run_id(configs[2])

    def status(self, run_id):   # another sweep writes member 2 after this group computed it
        if run_id == other and not self.path(other).exists() and synced:
            store.write(jobs.simulate(configs[2]))
        return real_status(self, run_id)

    monkeypatch.setattr(Store, "status", status)
    outcomes = jobs.run_group(group)
    assert [o.status for o in outcomes] == ["ok"] * 4
    assert [o.computed for o in outcomes] == [True, True, False, True]
    assert synced == [4]   # one flush for the group's four files
    assert not list(tmp_path.glob(".*.tmp")) and len(list(tmp_path.glob("*.h5"))) == 4
    for c in configs:
        assert store.status(run_id(c)).ok
