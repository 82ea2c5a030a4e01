"""The UTC timestamp flexrun writes into result files, baselines and manifests."""

from __future__ import annotations

import datetime as _dt

__all__ = ["utc_timestamp"]


def utc_timestamp() -> str:
    """Now, in UTC, as ISO 8601 to the second: ``"2026-12-15T04:13:39+00:00"``."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
