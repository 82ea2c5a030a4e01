"""TOML values outside a TOML file: command-line literals and the stored ``config_toml``.

A ``--set KEY=VALUE`` or ``--param KEY=V1,V2`` value is a TOML literal (``1e-3``, ``true``,
``"text"``, ``[1, 2]``, ``{mass = 0.1}``); a bare word such as ``Radau`` or ``model-1`` is
taken as a string. Nothing is evaluated as code.
"""

from __future__ import annotations

import re
import tomllib
from typing import Any

from flexrun.errors import ConfigError, StoreError

__all__ = ["parse_literal", "format_literal", "parse_stored_config", "too_deep", "MAX_DEPTH"]

#: A bare word that is taken as a string when it is not a TOML literal.
BARE_WORD = re.compile(r"[\w.+-]+")
#: Deepest nesting of tables and arrays accepted anywhere (a config's layout needs 3).
MAX_DEPTH = 32


def too_deep(data: Any, limit: int = MAX_DEPTH) -> bool:
    """Whether ``data`` nests tables/arrays deeper than ``limit`` (checked without recursion)."""
    stack = [(data, 0)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, dict | list):
            if depth >= limit:
                return True
            stack.extend((v, depth + 1) for v in (node.values() if isinstance(node, dict)
                                                   else node))
    return False


def parse_literal(text: str, source: str, field: str | None = None) -> Any:
    """The value of a TOML literal; a bare word (letters, digits, ``_ . + -``) is a string.

    Parameters
    ----------
    text : str
        The literal, stripped of surrounding blanks.
    source, field : str
        Where the text comes from (``"--set a.b=1"``) and the dotted key, for the message.

    Raises
    ------
    ConfigError
        Empty text, or neither a TOML literal nor a bare word.
    """
    if not text:
        raise ConfigError("empty value", source=source, field=field)
    if re.search(r"[\x00-\x1f\x7f]", text):  # TOML would drop what follows a newline
        raise ConfigError("a value is one line without control characters (newline, tab, "
                          "escape)", source=re.sub(r"[\x00-\x1f\x7f]", "?", source),
                          field=field)
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except RecursionError:
        value = None
    except tomllib.TOMLDecodeError:
        if BARE_WORD.fullmatch(text):
            return text
        raise ConfigError(f"value {text!r} is not a TOML literal", source=source,
                          field=field) from None
    if value is None or too_deep(value):  # None: the parser itself ran out of stack
        raise ConfigError(f"value is nested too deeply (more than {MAX_DEPTH} levels)",
                          source=source, field=field)
    return value


def format_literal(value: Any) -> str:
    """The TOML literal of ``value`` (the inverse of :func:`parse_literal`).

    Tables, also inside arrays, are written inline (``{mass = 0.1}``), so that the literal
    fits on one ``KEY=VALUE`` line.
    """
    if isinstance(value, dict):
        items = ", ".join(f"{_key(k)} = {format_literal(v)}" for k, v in value.items())
        return "{" + items + "}" if items else "{}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(format_literal(v) for v in value) + "]"
    import tomli_w  # only writers need it

    return tomli_w.dumps({"v": value}).split("=", 1)[1].strip()


def _key(key: Any) -> str:
    key = str(key)
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else format_literal(key)


def parse_stored_config(text: Any, where: str = "result") -> dict:
    """The resolved config stored as ``config_toml`` in a result file, as a dict.

    Parameters
    ----------
    text : str or bytes
        The attribute's value (an empty or missing attribute is an empty config).
    where : str
        The file, for the message.

    Raises
    ------
    StoreError
        The stored text is not valid TOML (a corrupt or foreign file).
    """
    if isinstance(text, bytes):
        text = text.decode(errors="replace")
    try:
        data = tomllib.loads(str(text or ""))
    except RecursionError:
        data = None
    except tomllib.TOMLDecodeError as exc:
        raise StoreError(f"{where}: config_toml is not valid TOML ({exc})") from None
    if data is None or too_deep(data):  # None: the parser itself ran out of stack
        raise StoreError(f"{where}: config_toml is nested too deeply (more than {MAX_DEPTH} "
                         "levels)")
    return data
