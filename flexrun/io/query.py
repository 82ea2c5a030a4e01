"""The ``--where`` filter of ``flexrun runs``: comparisons joined by and/or, nothing evaluated.

Grammar (a small recursive-descent parser; user text never reaches ``eval`` or
``DataFrame.query``)::

    expr       := term ("or" term)*
    term       := factor ("and" factor)*
    factor     := "not" factor | "(" expr ")" | comparison
    comparison := value OP value | value ["not"] "in" "[" value ("," value)* "]"
    OP         := == | != | < | <= | > | >=
    value      := column | number | "string" | 'string' | true | false

A column is a dotted name as in the result table (``status``, ``payload.mass``,
``joints.0.ks``, ``max_tip_deflection.1``). Comparing a column with a number compares it
numerically (non-numeric cells are false); with a string, as text. Missing values never
match (``!=`` included).

Example::

    mask = where(df, 'status == "ok" and payload.mass > 0.1')
"""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass
from typing import Any

from flexrun.errors import ConfigError

__all__ = ["parse_where", "where", "Column"]

_TOKEN = re.compile(r"""
    \s*(?:
      (?P<num>[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)(?![\w.])
    | (?P<str>"[^"]*"|'[^']*')
    | (?P<op>==|!=|<=|>=|<|>)
    | (?P<punct>[()\[\],])
    | (?P<name>[A-Za-z_][\w-]*(?:\.[\w-]+)*)
    )""", re.X)
_KEYWORDS = {"and", "or", "not", "in", "true", "false"}


@dataclass(frozen=True)
class Column:
    """A column reference in a parsed expression."""

    name: str


def _error(text: str, msg: str) -> ConfigError:
    shown = text if len(text) <= 80 else text[:77] + "..."
    return ConfigError(f"{msg} in {shown!r}", source="--where")


def _tokenize(text: str) -> list[tuple[str, Any]]:
    out, pos = [], 0
    text_r = text.rstrip()
    while pos < len(text_r):
        m = _TOKEN.match(text_r, pos)
        if not m or m.end() == pos:
            bad = text_r[pos:].strip()[:12]
            raise _error(text, f"unexpected {bad!r}" + (" (use == to compare)"
                                                           if bad.startswith("=") else ""))
        pos = m.end()
        kind = m.lastgroup
        val = m.group(kind)
        if kind == "num":
            out.append(("lit", float(val) if re.search(r"[.eE]", val) else int(val)))
        elif kind == "str":
            out.append(("lit", val[1:-1]))
        elif kind == "name" and val in _KEYWORDS:
            out.append(("lit", val == "true") if val in ("true", "false") else ("kw", val))
        elif kind == "name":
            out.append(("col", Column(val)))
        else:
            out.append((kind, val))
    return out


#: Deepest nesting of parentheses and ``not``, and most comparisons, in one expression.
MAX_NESTING, MAX_TERMS, MAX_LENGTH = 32, 256, 10_000


class _Parser:
    def __init__(self, text: str):
        if len(text) > MAX_LENGTH:
            raise _error(text, f"longer than {MAX_LENGTH} characters")
        self.text = text
        self.toks = _tokenize(text)
        self.i = 0
        self.depth = self.terms = 0

    def peek(self, kind=None, val=None):
        if self.i >= len(self.toks):
            return None
        k, v = self.toks[self.i]
        if (kind is None or k == kind) and (val is None or v == val):
            return self.toks[self.i]
        return None

    def take(self, kind=None, val=None, what="a value"):
        t = self.peek(kind, val)
        if t is None:
            got = "the end" if self.i >= len(self.toks) else repr(self.toks[self.i][1])
            raise _error(self.text, f"expected {what}, got {got}")
        self.i += 1
        return t

    def parse(self):
        if not self.toks:
            raise _error(self.text, "empty expression")
        node = self.expr()
        if self.i < len(self.toks):
            raise _error(self.text, f"unexpected {self.toks[self.i][1]!r}")
        return node

    def expr(self):
        node = self.term()
        while self.peek("kw", "or"):
            self.i += 1
            node = ("or", node, self.term())
        return node

    def term(self):
        node = self.factor()
        while self.peek("kw", "and"):
            self.i += 1
            node = ("and", node, self.factor())
        return node

    def factor(self):
        if self.peek("kw", "not") or self.peek("punct", "("):
            self.depth += 1
            if self.depth > MAX_NESTING:
                raise _error(self.text, f"nested more than {MAX_NESTING} levels deep")
            try:
                if self.peek("kw", "not"):
                    self.i += 1
                    return ("not", self.factor())
                self.i += 1
                node = self.expr()
                self.take("punct", ")", what="')'")
                return node
            finally:
                self.depth -= 1
        self.terms += 1
        if self.terms > MAX_TERMS:
            raise _error(self.text, f"more than {MAX_TERMS} comparisons")
        return self.comparison()

    def value(self):
        t = self.peek("col") or self.peek("lit")
        if t is None:
            self.take("col", what="a column or a value")
        self.i += 1
        return t[1]

    def comparison(self):
        left = self.value()
        if self.peek("kw", "not"):
            self.i += 1
            self.take("kw", "in", what="'in' after 'not'")
            return ("not", ("in", left, self.listing()))
        if self.peek("kw", "in"):
            self.i += 1
            return ("in", left, self.listing())
        op = self.take("op", what="a comparison (== != < <= > >=)")[1]
        return ("cmp", op, left, self.value())

    def listing(self):
        self.take("punct", "[", what="'['")
        items = [self.take("lit", what="a literal")[1]]
        while self.peek("punct", ","):
            self.i += 1
            items.append(self.take("lit", what="a literal")[1])
        self.take("punct", "]", what="']'")
        return items


def parse_where(text: str):
    """Parse a ``--where`` expression into a small tree (tuples); raises ConfigError."""
    return _Parser(text).parse()


def _series(df, v, text):
    import pandas as pd

    if isinstance(v, Column):
        if v.name not in df.columns:
            close = difflib.get_close_matches(v.name, [str(c) for c in df.columns], n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise _error(text, f"unknown column {v.name!r}{hint}")
        return df[v.name]
    return pd.Series([v] * len(df), index=df.index, dtype=object)


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


_OPS = {"==": lambda a, b: a == b, "!=": lambda a, b: a != b, "<": lambda a, b: a < b,
        "<=": lambda a, b: a <= b, ">": lambda a, b: a > b, ">=": lambda a, b: a >= b}


def _compare(df, op, left, right, text):
    import pandas as pd

    a, b = _series(df, left, text), _series(df, right, text)
    lits = [v for v in (left, right) if not isinstance(v, Column)]
    if any(_is_number(v) for v in lits) or (
            not lits and pd.api.types.is_numeric_dtype(a) and pd.api.types.is_numeric_dtype(b)):
        x = pd.to_numeric(a, errors="coerce")
        y = pd.to_numeric(b, errors="coerce")
        if a.dtype == bool or b.dtype == bool:
            x, y = x.astype(float), y.astype(float)
        return (_OPS[op](x, y) & x.notna() & y.notna()).astype(bool)
    fn = _OPS[op]

    def cell(u, w):
        if u is None or w is None or (isinstance(u, float) and u != u) or (
                isinstance(w, float) and w != w):
            return False
        if isinstance(u, bool) != isinstance(w, bool) and op in ("==", "!="):
            return op == "!="
        try:
            return bool(fn(str(u), str(w)) if not isinstance(u, bool) else fn(u, w))
        except TypeError:
            return False

    return pd.Series([cell(u, w) for u, w in zip(a.tolist(), b.tolist(), strict=True)],
                     index=df.index, dtype=bool)


def _evaluate(df, node, text):
    import pandas as pd

    kind = node[0]
    if kind == "or":
        return _evaluate(df, node[1], text) | _evaluate(df, node[2], text)
    if kind == "and":
        return _evaluate(df, node[1], text) & _evaluate(df, node[2], text)
    if kind == "not":
        return ~_evaluate(df, node[1], text)
    if kind == "in":
        _, left, items = node
        mask = pd.Series(False, index=df.index)
        for item in items:
            mask |= _compare(df, "==", left, item, text)
        return mask
    _, op, left, right = node
    return _compare(df, op, left, right, text)


def where(df, text: str):
    """Boolean mask (pandas Series) of the rows of ``df`` matching expression ``text``.

    Raises
    ------
    ConfigError
        A malformed expression or an unknown column (with close matches).
    """
    return _evaluate(df, parse_where(text), text).astype(bool)
