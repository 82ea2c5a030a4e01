"""Nested tables and arrays as flat ``{"a.b.0.c": leaf}`` dicts.

The dotted paths are those of ``--set`` overrides and ``[sweep]`` keys: table keys and
array indices joined by dots.
"""

from __future__ import annotations

from typing import Any

__all__ = ["flatten", "diff_flat"]


def flatten(data: Any, prefix: str = "", stop_at_lists: bool = False) -> dict[str, Any]:
    """Nested tables and arrays to ``{"a.b.0.c": leaf}``.

    Parameters
    ----------
    data : dict, list or scalar
        Nested data (a config as parsed from TOML).
    prefix : str
        Prepended to every key (with its trailing dot), e.g. ``"metrics."``.
    stop_at_lists : bool
        Keep arrays as leaves instead of descending into them by index.

    Returns
    -------
    dict
        Dotted path to leaf. An empty array is a leaf (``[]``); an empty table has none.
    """
    out: dict[str, Any] = {}
    _flatten_into(out, data, prefix, stop_at_lists)
    return out


def _flatten_into(out: dict[str, Any], data: Any, prefix: str, stop_at_lists: bool) -> None:
    """:func:`flatten` into ``out`` (one dict for the whole walk, not one per level)."""
    if isinstance(data, dict):
        for k, v in data.items():
            _flatten_into(out, v, f"{prefix}{k}.", stop_at_lists)
    elif isinstance(data, list) and not stop_at_lists and data:
        for i, v in enumerate(data):
            _flatten_into(out, v, f"{prefix}{i}.", stop_at_lists)
    else:
        out[prefix[:-1]] = data


def diff_flat(old: dict[str, Any], new: dict[str, Any]) -> dict[str, tuple[Any, Any]]:
    """Keys whose values differ, sorted: ``{key: (old, new)}`` (``None`` for absent)."""
    return {k: (old.get(k), new.get(k)) for k in sorted(set(old) | set(new))
            if old.get(k) != new.get(k)}
