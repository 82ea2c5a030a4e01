"""The checks ``flexrun simulate`` makes before it integrates, for every point of a sweep.

A sweep runs them on the points it is about to compute before any job starts, so that a
point the model or controller refuses (an RK4 step refused with ``check_step = "refuse"``, a
controller option the controller rejects, a plan that does not converge, a missing
``[reference]``) is exit code 2 naming the point and the field, with nothing written, as
``flexrun validate`` would say for that point alone. Points with the same model data share
one built model.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence

from flexrun.errors import ConfigError
from flexrun.sweeps.build import Point
from flexrun.sweeps.grammar import params_text

__all__ = ["check_points", "MODEL_KEYS"]

#: The config entries a model is built from (points equal in these share one model).
MODEL_KEYS = ("model", "preset", "links", "joints", "payload", "n_modes", "basis")


def check_points(points: Sequence[Point]) -> float:
    """:func:`flexrun.runner.preflight` for each point.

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
    from flexrun.runner import build_model, preflight

    start = time.perf_counter()
    models: dict[str, object] = {}
    for p in points:
        data = p.config.resolved()
        key = json.dumps({k: data.get(k) for k in MODEL_KEYS}, sort_keys=True)
        try:
            model = models.get(key)
            if model is None:
                model = models[key] = build_model(p.config)
            preflight(p.config, allow_large=True, model=model)  # the planner checked limits
        except ConfigError as exc:
            where = f"point {p.index}" + (f" ({params_text(p.params)})" if p.params else "")
            raise ConfigError(f"{where}: {exc.message}", source=exc.source,
                              field=exc.field) from None
    return time.perf_counter() - start
