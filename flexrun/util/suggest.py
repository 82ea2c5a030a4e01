""""Did you mean" for a misspelt name: the closest known names, for error messages."""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = ["close_matches", "did_you_mean"]


def close_matches(word: str, choices: Iterable[str], n: int = 3) -> list[str]:
    """The known names closest to ``word``, best first (case differences count as close).

    Parameters
    ----------
    word : str
        What the user wrote.
    choices : iterable of str
        The names that exist.
    n : int
        At most this many.
    """
    choices = [str(c) for c in choices]
    by_lower = {c.lower(): c for c in choices}
    if str(word).lower() in by_lower:
        return [by_lower[str(word).lower()]]
    found = difflib.get_close_matches(str(word).lower(), list(by_lower), n=n, cutoff=0.6)
    return [by_lower[f] for f in found]


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """``"; did you mean 'inertia'?"`` (or ``"'a' or 'b'"``), or ``""`` when nothing is close."""
    found = close_matches(word, choices)
    if not found:
        return ""
    return "; did you mean " + " or ".join(repr(f) for f in found) + "?"
