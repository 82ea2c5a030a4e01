"""Plain JSON data from values that hold numpy arrays, numpy scalars and non-finite floats.

The one NaN policy of flexrun: a non-finite float (NaN, +Inf, -Inf) becomes ``None``, JSON's
``null``, so that every JSON file and ``--json`` output flexrun writes is strict JSON
(``json.dumps(..., allow_nan=False)`` succeeds) and reads back as a number or a missing
value, never as a string that a numeric column would have to special-case.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["json_safe"]


def json_safe(value: Any) -> Any:
    """A JSON-safe copy of ``value``.

    Arrays and numpy scalars become lists and Python numbers (``tolist``), tuples become
    lists, dict keys become strings, bytes are decoded (UTF-8, undecodable bytes replaced)
    and non-finite floats become ``None``.
    """
    t = type(value)   # the plain types first: an index entry is thousands of them
    if t is str or t is int or t is bool or value is None:
        return value
    if t is float:
        return value if math.isfinite(value) else None
    if t is dict:
        return {k if type(k) is str else str(k): json_safe(v) for k, v in value.items()}
    if t is list:
        return [json_safe(v) for v in value]
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, bytes):
        return value.decode(errors="replace")
    return value
