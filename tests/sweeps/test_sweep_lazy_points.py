"""A sweep known from its manifest builds only the configs of the points that run: the
manifest's run ids are used once three points built again agree with them, and anything
that differs (definition, base, a record) builds every point."""

from __future__ import annotations

import json

from flexrun.io.store import Store
from flexrun.sweeps import Action, LocalPool, load_sweep, run_sweep


def _stored(make_config, tmp_path, n=6):
    cfg = make_config(params={"payload.mass": f"[{', '.join(str(0.05 * k) for k in range(n))}]"},
                      t_end=0.02)
    store = Store(tmp_path / "store")
    first = load_sweep(cfg, store=store)
    assert all(p.built for p in first.points)   # no manifest yet: every point built
    run_sweep(first, store, LocalPool(1, warm=False))
    return cfg, store, first


def test_a_known_sweep_builds_only_the_points_that_run(make_config, tmp_path):
    cfg, store, first = _stored(make_config, tmp_path)
    store.path(first.points[2].run_id).unlink()      # this one runs again
    again = load_sweep(cfg, store=store)
    assert [p.run_id for p in again.points] == [p.run_id for p in first.points]
    assert [p.delta for p in again.points] == [json.loads(json.dumps(p.delta))
                                               for p in first.points]
    assert sorted(i for i, p in enumerate(again.points) if p.built) == [0, 3, 5]
    report = run_sweep(again, store, LocalPool(1, warm=False))
    assert [e.action for e in report.plan] == [Action.CACHED] * 2 + [Action.RUN] + [
        Action.CACHED] * 3
    assert sorted(i for i, p in enumerate(again.points) if p.built) == [0, 2, 3, 5]
    assert report.outcomes[2].ok and store.status(first.points[2].run_id).ok
    assert again.points[2].config.payload.mass == first.points[2].config.payload.mass


def test_a_changed_definition_or_base_builds_every_point(make_config, tmp_path):
    cfg, store, first = _stored(make_config, tmp_path)
    longer = load_sweep(cfg, overrides=["solver.t_end=0.03"], store=store)
    assert all(p.built for p in longer.points)
    assert {p.run_id for p in longer.points}.isdisjoint(p.run_id for p in first.points)
    other = load_sweep(cfg, params=["payload.mass=0.0,0.1"], store=store)
    assert all(p.built for p in other.points)


def test_a_record_that_disagrees_builds_every_point(make_config, tmp_path):
    cfg, store, first = _stored(make_config, tmp_path)
    path = store.manifest_path(first.id)
    data = json.loads(path.read_text())
    data["points"][3]["run_id"] = "0" * 16            # a sampled point's record is wrong
    path.write_text(json.dumps(data))
    again = load_sweep(cfg, store=store)
    assert all(p.built for p in again.points)
    assert [p.run_id for p in again.points] == [p.run_id for p in first.points]
