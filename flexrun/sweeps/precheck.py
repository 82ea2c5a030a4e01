"""The checks ``flexrun simulate`` makes before it integrates, for every point of a sweep.

A sweep runs them on the points it is about to compute before any job starts, so that a
point the model or controller refuses (an RK4 step refused with ``check_step = "refuse"``, a
controller option the controller rejects, a plan that does not converge, a missing
``[reference]``) is exit code 2 naming the point and the field, with nothing written, as
``flexrun validate`` would say for that point alone. Points with the same model data share
one built model, and the local workers, forked after the checks, inherit the built models
and their RK4 step checks (:func:`flexrun.run.build.build_model`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from flexrun.errors import ConfigError
from flexrun.sweeps.build import Point
from flexrun.sweeps.grammar import params_text

__all__ = ["check_points"]


def check_points(points: Sequence[Point]) -> float:
    """:func:`flexrun.run.simulate.preflight` for each point.

    Parameters
    ----------
    points : sequence of Point

    Returns
    -------
    float
        The wall time the checks took [s].

    Raises
    ------
    ConfigError
        The first point that would be refused: ``point N (param=value, ...): <reason>``,
        with the field of the reason.
    """
    from flexrun.run.simulate import preflight  # deferred: a sweep's first line first

    start = time.perf_counter()
    for p in points:
        try:   # points with equal model data share one model (build_model's cache)
            preflight(p.config, allow_large=True)  # the planner checked the limits
        except ConfigError as exc:
            where = f"point {p.index}" + (f" ({params_text(p.params)})" if p.params else "")
            raise ConfigError(f"{where}: {exc.message}", source=exc.source,
                              field=exc.field) from None
    return time.perf_counter() - start
