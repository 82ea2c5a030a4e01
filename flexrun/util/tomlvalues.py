"""TOML values outside a TOML file: command-line literals and the stored ``config_toml``.

A ``--set KEY=VALUE`` or ``--param KEY=V1,V2`` value is a TOML literal (``1e-3``, ``true``,
``"text"``, ``[1, 2]``, ``{mass = 0.1}``); a bare word such as ``Radau`` or ``model-1`` is
taken as a string. Nothing is evaluated as code.
"""

from __future__ import annotations

import math
import re
import tomllib
from typing import Any

from flexrun.errors import ConfigError, StoreError

__all__ = ["parse_literal", "format_literal", "parse_stored_config", "too_deep", "MAX_DEPTH",
           "dumps_parsed"]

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


# ---------------------------------------------------------------------------- dumps_parsed
# tomli_w (1.2) as it writes a config, and what tomllib reads back from that text, in one
# pass: a sweep's worker writes a config's TOML into every result file and its index entry
# needs the parsed form; parsing the text back cost twice the writing.
#: Characters tomli_w escapes in a basic string (its ``ILLEGAL_BASIC_STR_CHARS``).
_ESCAPED = re.compile(r'[\x00-\x08\x0a-\x1f\x7f"\\]')
_COMPACT = {"\b": "\\b", "\n": "\\n", "\f": "\\f", "\r": "\\r", '"': '\\"',
            "\\": "\\\\"}
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_INDENT = "    "
#: Why :func:`dumps_parsed` leaves a value to tomli_w and tomllib (dates, other types):
#: raised as a ``TypeError`` (whose fallback gives the same text, so nothing is lost).
_UNSUPPORTED = "a value dumps_parsed leaves to tomli_w"

#: tomli_w's ``MAX_LINE_LENGTH``: an array of tables is written inline when each table fits.
_LINE = 100


def _string(s: str) -> str:
    """tomli_w's ``format_string`` (single line)."""
    if _ESCAPED.search(s) is None:
        return f'"{s}"'
    return '"' + _ESCAPED.sub(lambda m: _COMPACT.get(m.group()) or
                              "\\u" + hex(ord(m.group()))[2:].rjust(4, "0"), s) + '"'


def _key(k: Any) -> str:
    if type(k) is not str:
        raise TypeError(_UNSUPPORTED)
    return k if _BARE_KEY.fullmatch(k) else _string(k)


def _literal(v: Any, nest: int) -> tuple[str, Any]:
    """tomli_w's ``format_literal`` of ``v`` and tomllib's value of that text."""
    t = type(v)
    if t is str:
        return _string(v), v
    if t is bool:
        return ("true" if v else "false"), v
    if t is int:
        return str(v), v
    if t is float:   # str(): what tomli_w writes; a NaN reads back as tomllib's own NaN
        return str(v), (v if not math.isnan(v) else math.nan)
    if t is list or t is tuple:
        if not v:
            return "[]", []
        items = [_literal(x, nest + 1) for x in v]
        inner = _INDENT * (1 + nest)
        text = ("[\n" + ",\n".join(inner + x for x, _ in items) + f",\n{_INDENT * nest}]")
        return text, [y for _, y in items]
    if t is dict:
        return _inline_table(v)
    raise TypeError(_UNSUPPORTED)


def _inline_table(d: dict) -> tuple[str, dict]:
    """tomli_w's ``format_inline_table`` (arrays in it at nesting level 0, as tomli_w)."""
    if not d:
        return "{}", {}
    parts = []
    parsed = {}
    for k, v in d.items():
        text, value = _literal(v, 0)
        parts.append(f"{_key(k)} = {text}")
        parsed[k] = value
    return "{ " + ", ".join(parts) + " }", parsed


def _table(table: dict, name: str, inside_aot: bool, out: list[str]) -> dict:
    """tomli_w's ``gen_table_chunks``: the text into ``out``, the parsed table returned."""
    literals = []
    tables = []
    for k, v in table.items():
        t = type(v)
        if t is dict:
            tables.append((k, v, False))
        elif (t is list or t is tuple) and v and all(type(x) is dict for x in v):
            inline = [_inline_table(x) for x in v]   # rendered once: to decide, and to write
            if all(len(text) + len(_INDENT) + 1 <= _LINE and "\n" not in text
                   for text, _ in inline):
                literals.append((k, None, ("[\n" + ",\n".join(_INDENT + x for x, _ in inline)
                                           + ",\n]", [y for _, y in inline])))
            else:
                tables.extend((k, x, True) for x in v)
        else:
            literals.append((k, v, None))
    parsed: dict = {}
    yielded = False
    if inside_aot or name and (literals or not tables):
        yielded = True
        out.append(f"[[{name}]]\n" if inside_aot else f"[{name}]\n")
    if literals:
        yielded = True
        for k, v, done in literals:
            text, value = _literal(v, 0) if done is None else done
            out.append(f"{_key(k)} = {text}\n")
            parsed[k] = value
    for k, v, in_aot in tables:
        if yielded:
            out.append("\n")
        else:
            yielded = True
        part = _key(k)
        sub = _table(v, f"{name}.{part}" if name else part, in_aot, out)
        if in_aot:
            parsed.setdefault(k, []).append(sub)
        else:
            parsed[k] = sub
    return parsed


def dumps_parsed(data: dict) -> tuple[str, dict]:
    """``tomli_w.dumps(data)`` and ``tomllib.loads`` of that text, without parsing it.

    Parameters
    ----------
    data : dict
        Tables of strings, booleans, ints, floats, lists and tuples (a config's resolved
        form); any other value is written by tomli_w and the text parsed by tomllib.

    Returns
    -------
    text : str
        What ``tomli_w.dumps(data)`` returns (tomli_w 1.2's layout: each table's plain
        values first, then its tables; an array of tables inline when each fits a line).
    parsed : dict
        What ``tomllib.loads(text)`` returns: the same keys in the text's order, tuples as
        lists, a NaN as tomllib's NaN (``tests/util/test_tomlvalues_dumps.py`` compares
        both with tomli_w and tomllib, types and order included, on every shipped config).
    """
    if type(data) is dict:
        out: list[str] = []
        try:
            parsed = _table(data, "", False, out)
        except (TypeError, RecursionError):  # left to tomli_w and tomllib
            pass
        else:
            return "".join(out), parsed
    import tomli_w

    text = tomli_w.dumps(data)
    return text, tomllib.loads(text)
