"""The same sweep through a real Dask LocalCluster (loopback, two worker processes)."""

from __future__ import annotations

import pytest

distributed = pytest.importorskip("distributed")

pytestmark = pytest.mark.dask

from flexrun.io.hdf5 import read_result  # noqa: E402
from flexrun.io.store import Store  # noqa: E402
from flexrun.sweeps import DaskPool, SweepEvent, build_sweep, run_sweep  # noqa: E402

DATA = {"preset": "III", "input": {"type": "bang-bang", "amplitude": 0.2, "duration": 0.1},
        "solver": {"t_end": 0.2, "output_dt": 0.04, "check_step": False},
        "sweep": {"params": {"payload.mass": "0.0, 0.1, 0.2", "solver.dt": "0.001, 0.04"}}}


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address=None)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def test_sweep_on_a_local_cluster(client, tmp_path):
    sweep = build_sweep(DATA, "dask.toml")
    seen = []
    report = run_sweep(sweep, tmp_path, DaskPool(client=client),
                       on_event=lambda kind, payload: seen.append(kind))
    assert report.execution and not report.execution.interrupted
    by_point = report.outcomes
    assert len(by_point) == 6
    workers = {o.worker for o in by_point.values()}
    assert len(workers) == 2  # both worker processes took jobs
    for p in sweep.points:
        o = by_point[p.index]
        r = read_result(tmp_path / f"{p.run_id}.h5")
        assert r.run_id == p.run_id and r.status == o.status
        # dt = 40 ms with the step check off goes non-finite: failed, with its reason
        assert o.ok == (p.params["solver.dt"] == 0.001)
        if not o.ok:
            assert "non-finite" in o.error
    assert seen.count(SweepEvent.DONE) == 6
    m = Store(tmp_path).load_manifest("dask")
    assert m.state == "failed" and m.counts() == {"ok": 3, "failed": 3}
    # the cluster is left running for its owner; a second run redoes only the failed points
    again = run_sweep(build_sweep(DATA, "dask.toml"), tmp_path, DaskPool(client=client))
    assert sorted(again.outcomes) == [p.index for p in sweep.points
                                      if p.params["solver.dt"] != 0.001]
    assert again.count("cached") == 3
    assert client.status == "running"


def test_a_job_over_the_timeout_is_stopped_on_the_cluster(client, tmp_path):
    # point 1 would take minutes; a Dask task cannot be interrupted, so its worker restarts
    data = {**DATA, "solver": {"t_end": 0.2, "output_dt": 0.1},
            "sweep": {"params": {"solver.t_end": "0.2, 5000.0"}}}
    sweep = build_sweep(data, "slow.toml")
    report = run_sweep(sweep, tmp_path, DaskPool(client=client), timeout=1.0)
    slow = report.outcomes[1]
    assert report.outcomes[0].ok
    assert not slow.ok and "timed out after 1 s" in slow.error
    assert Store(tmp_path).status(slow.run_id).state == "failed"
    client.wait_for_workers(2, timeout=60)  # the restarted worker is back


def test_points_checked_on_a_dask_worker_are_submitted_there(client, tmp_path):
    data = {**DATA, "solver": {"t_end": 0.05, "output_dt": 0.01},
            "sweep": {"params": {"payload.mass": "linspace(0, 0.4, 20)"}}}
    pool = DaskPool(client=client)
    asked = []
    submit = client.submit

    def recording(fn, job, **kw):
        asked.append((type(job).__name__, kw.get("workers"), kw.get("allow_other_workers")))
        return submit(fn, job, **kw)

    client.submit = recording
    try:   # more than 16 points: the pre-check runs on the workers
        report = run_sweep(build_sweep(data, "placed.toml"), tmp_path, pool, batch=False)
    finally:
        del client.submit
    assert len(report.outcomes) == 20 and all(o.ok for o in report.outcomes.values())
    runs = [(w, loose) for kind, w, loose in asked if kind == "Job"]
    addresses = set(client.scheduler_info()["workers"])
    assert len(runs) == 20 and all(loose and w[0] in addresses for w, loose in runs)
    assert any(kind == "CheckJob" and w is None for kind, w, _ in asked)
