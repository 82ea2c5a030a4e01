"""Many runs at once: those that can share one compiled call are integrated together
(:mod:`flexrun.simulation.batch`), each member's result exactly :func:`simulate`'s."""

from __future__ import annotations

import time

import numpy as np

from flexrun.errors import RunTimeout
from flexrun.models.compilation import structure_label
from flexrun.models.compilation import watch as watch_compilation
from flexrun.run.build import build_model
from flexrun.run.limits import check_run
from flexrun.run.simulate import _finish, _integrate, _prepare, _Run, _substeps
from flexrun.simulation.batch import integrate_batch, integrate_closed_loop_batch, structure_key

__all__ = ["simulate_batch"]


def simulate_batch(configs, *, allow_large: bool = False, compiled: bool = True,
                   analyze: bool = False, n_threads: int | None = 1) -> list:
    """Run many configurations; those that can share one compiled call are integrated
    together (:mod:`flexrun.simulation.batch`).

    Runs share a call when they have the chain structure, the RK4 step, horizon and output
    times, and either no controller or a compiled law with the same sampling (open loop and
    each controller kind apart). Every member's result is exactly :func:`simulate`'s for
    its config (the batched kernels run the same arithmetic), except ``wall_time_s``: its
    own preparation and outputs plus its share of the batch. The rest run one by one.

    Parameters
    ----------
    configs : sequence of Config
    allow_large, compiled, analyze
        As :func:`simulate`.
    n_threads : int, optional
        Threads for a batch (default 1: a sweep worker is one process per core).

    Returns
    -------
    list
        Per config, its :class:`RunResult`, or the exception :func:`simulate` raises for it
        (a ConfigError, a LimitError, ...): one bad member fails alone.
    """
    out: list = [None] * len(configs)
    groups = _prepare_members(configs, out, allow_large, compiled, analyze)
    for members in groups.values():
        _run_members(members, out, analyze, n_threads)
    return out


#: A member of a batch: its index in the configs, its prepared run and the seconds numba
#: spent compiling while it was prepared.
_Member = tuple[int, _Run, float]


def _prepare_members(configs, out: list, allow_large: bool, compiled: bool, analyze: bool
                     ) -> dict[tuple, list[_Member]]:
    """Build and prepare every config; those that can share a batched call by their key.

    A config that cannot share one is run at once (``out[i]`` its result), one that
    raises gets its exception (``out[i]``)."""
    groups: dict[tuple, list[_Member]] = {}
    for i, config in enumerate(configs):
        t0 = time.perf_counter()
        try:
            check_run(config, allow_large)
            model = build_model(config)
            with watch_compilation(structure_label(model)) as compiling:
                run = _prepare(config, model, t0, compiled)
                key = _batch_key(run, structure_key(model))
                if key is not None:
                    run.substeps = _substeps(run)
                    key = key + (run.substeps.count,)
                if key is None:
                    integ, error = _integrate(run)
                    out[i] = _finish(run, integ, error, compiling.seconds, analyze=analyze)
                    continue
            run.busy_s = time.perf_counter() - t0 - compiling.seconds
            groups.setdefault(key, []).append((i, run, compiling.seconds))
        except RunTimeout:
            raise
        except Exception as exc:  # noqa: BLE001 - the member's own failure, as simulate's
            out[i] = exc
    return groups


def _integrate_members(runs: list[_Run], label: str, n_threads: int | None):
    """One batched compiled call for ``runs``: ``(batch, share, shared_compile)``, the
    batch ``None`` when it cannot be made (the members then run one by one)."""
    first = runs[0]
    s = first.config.solver
    try:
        with watch_compilation(label) as compiling:
            t0 = time.perf_counter()
            common = dict(dt=s.dt, t_out=s.output_times(),
                          signals=[r.signal for r in runs], check_step=False,
                          n_threads=n_threads, n_sub=first.substeps.count)
            chains, x0 = [r.model for r in runs], np.stack([r.x0 for r in runs])
            if first.law is None:
                batch = integrate_batch(chains, x0, s.t_end, **common)
            else:
                batch = integrate_closed_loop_batch(
                    chains, x0, s.t_end, [r.law for r in runs],
                    hold=first.config.controller.sampling == "zoh",
                    saturation=[r.config.controller.saturation for r in runs], **common)
            share = (time.perf_counter() - t0 - compiling.seconds) / len(runs)
        return batch, share, compiling.seconds / len(runs)
    except RunTimeout:
        raise
    except Exception:  # noqa: BLE001 - e.g. a horizon not a whole number of steps
        return None, 0.0, 0.0


def _run_members(members: list[_Member], out: list, analyze: bool,
                 n_threads: int | None) -> None:
    """Integrate one group of members together and finish each as :func:`simulate` does
    (``out[i]`` its result or its exception)."""
    label = structure_label(members[0][1].model)
    batch, share, shared_compile = _integrate_members([r for _, r, _ in members], label,
                                                      n_threads)
    for b, (i, run, compile_s) in enumerate(members):
        t0 = time.perf_counter()
        try:
            if batch is None:          # one by one, as simulate does
                with watch_compilation(label) as compiling:
                    integ, error = _integrate(run)
                out[i] = _finish(run, integ, error, compile_s + compiling.seconds,
                                 analyze=analyze)
                continue
            integ = batch.member(b)
            integ.wall_time_s = share
            integ.extra["substeps"] = run.substeps
            error = None if integ.success else integ.message
            with watch_compilation(label) as compiling:
                res = _finish(run, integ, error, 0.0, 0.0, analyze=analyze)
            res.info["compile_time_s"] = compile_s + shared_compile + compiling.seconds
            res.info["wall_time_s"] = (run.busy_s + share + time.perf_counter() - t0
                                       - compiling.seconds)
            out[i] = res
        except RunTimeout:
            raise
        except Exception as exc:  # noqa: BLE001
            out[i] = exc


def _batch_key(run: _Run, structure: tuple) -> tuple | None:
    """What runs must share to be integrated in one batched call; None: run it alone."""
    s = run.config.solver
    if s.method != "rk4" or (run.feedback is not None and run.law is None):
        return None
    if run.config.disturbance is not None or any(j.friction for j in run.config.joints):
        return None     # applied torques: integrated alone (simulate's path)
    if run.motion is not None:
        return None     # prescribed motion: integrated alone (simulate's path)
    kind = "open-loop" if run.law is None else (run.law.kind, run.law.sizes)
    sampling = run.config.controller.sampling if run.law is not None else ""
    return (structure, kind, sampling, float(s.dt), float(s.t_end),
            np.asarray(s.output_times(), float).tobytes())
