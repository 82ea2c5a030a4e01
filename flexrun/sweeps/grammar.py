"""The value grammar of a swept key: ``1,2,3``, ``range(...)``, ``linspace(...)``, ...

Values of a swept key (a TOML string in ``[sweep.params]``, or the text after ``key=`` of a
``--param``):

=====================  ===================================================================
``1,2,3``              the listed values (each a TOML literal; bare words are strings)
``range(a, b, step)``  ``a, a+step, ...`` below ``b`` (Python/Hydra semantics, ``b`` excluded)
``linspace(a, b, n)``  ``n`` values from ``a`` to ``b`` inclusive
``logspace(a, b, n)``  ``n`` values from ``10**a`` to ``10**b`` (numpy semantics)
``geomspace(a, b, n)`` ``n`` log-spaced values from ``a`` to ``b`` inclusive
``choice(x, y, ...)``  the listed values (Hydra's spelling of a list)
``interval(a, b)``     uniform on ``[a, b)``, for ``random`` and ``lhs`` only
``loginterval(a, b)``  log-uniform on ``[a, b)``, for ``random`` and ``lhs`` only
=====================  ===================================================================

Nothing is evaluated: function arguments must be plain numbers, list elements TOML literals
(:func:`flexrun.util.tomlvalues.parse_literal`). Generated values (range, linspace, ...) are
rounded to 12 significant digits so that ``linspace(0, 0.5, 11)`` and
``[0.0, 0.05, ..., 0.5]`` give the same run ids.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

from flexrun.errors import ConfigError
from flexrun.util.tomlvalues import parse_literal

__all__ = ["Axis", "parse_values", "parse_param", "format_value", "params_text", "KEY"]

#: A swept key: a dotted config path (``joints.0.ks``).
KEY = re.compile(r"[A-Za-z_][\w-]*(\.[\w-]+)*")
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_FUNC = re.compile(r"([A-Za-z_]\w*)\s*\((.*)\)", re.S)
_SIGNIFICANT = 12
_MAX_AXIS = 1_000_000  # generated values of one axis


@dataclass(frozen=True, kw_only=True)
class Axis:
    """The values of one swept key.

    Attributes
    ----------
    key : str
        Dotted config path, e.g. ``"joints.0.ks"``.
    values : tuple or None
        The discrete values; ``None`` for a continuous interval.
    interval : tuple of float or None
        ``(low, high)`` for ``interval``/``loginterval`` (random and lhs sampling only).
    log : bool
        The interval is sampled log-uniformly.
    text : str
        The definition as written.
    """

    key: str
    values: tuple | None
    interval: tuple[float, float] | None = None
    log: bool = False
    text: str = ""

    @property
    def discrete(self) -> bool:
        return self.values is not None

    def __len__(self) -> int:
        return len(self.values) if self.values is not None else 0

    def definition(self) -> Any:
        """JSON-able canonical form (what the sweep's identity compares)."""
        if self.values is not None:
            return list(self.values)
        return {"loginterval" if self.log else "interval": list(self.interval)}

    def sample(self, u: float) -> Any:
        """The value at quantile ``u`` in [0, 1) (stratified index for discrete axes)."""
        if self.values is not None:
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        lo, hi = self.interval
        if self.log:
            return _round(math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))))
        return _round(lo + u * (hi - lo))


def _round(v: float) -> float:
    return float(f"{v:.{_SIGNIFICANT}g}")


def _split_top(text: str) -> list[str]:
    """Split at commas outside quotes and brackets."""
    parts, depth, quote, cur = [], 0, None, []
    for ch in text:
        if quote:
            cur.append(ch)
            if ch == quote:
                quote = None
            continue
        if ch in "\"'":
            quote = ch
        elif ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append("".join(cur).strip())
            cur = []
            continue
        cur.append(ch)
    parts.append("".join(cur).strip())
    return parts


def _number(text: str, where: str) -> int | float:
    text = text.strip()
    if not _NUMBER.fullmatch(text):
        raise ConfigError(f"argument {text!r} is not a number", source=where)
    return int(text) if re.fullmatch(r"[+-]?\d+", text) else float(text)


def _count(v: int | float, name: str, where: str) -> int:
    if not isinstance(v, int) or v < 1:
        raise ConfigError(f"{name}(): the number of values must be a whole number >= 1",
                          source=where)
    return v


def _spaced(a: float, b: float, n: int) -> list[float]:
    return [_round(a + (b - a) * i / (n - 1)) if n > 1 else _round(a) for i in range(n)]


def _function(name: str, args: list[int | float], key: str, where: str) -> Axis:
    text = f"{name}({', '.join(map(str, args))})"

    def need(k):
        if len(args) not in k:
            raise ConfigError(f"{name}() takes {' or '.join(map(str, k))} arguments, "
                              f"got {len(args)}", source=where, field=key)

    if name == "range":
        need((1, 2, 3))
        start, stop, step = (0, args[0], 1) if len(args) == 1 else (
            args[0], args[1], args[2] if len(args) == 3 else 1)
        if step == 0:
            raise ConfigError("range() step must not be zero", source=where, field=key)
        n = max(0, math.ceil((stop - start) / step - 1e-9))
        if n == 0:
            raise ConfigError(f"{text} is empty", source=where, field=key)
        if n > _MAX_AXIS:
            raise ConfigError(f"{text} has {n} values; at most {_MAX_AXIS:,} per axis",
                              source=where, field=key)
        ints = all(isinstance(a, int) for a in (start, stop, step))
        vals = [start + i * step if ints else _round(start + i * step) for i in range(n)]
        return Axis(key=key, values=tuple(vals), text=text)
    if name in ("linspace", "logspace", "geomspace"):
        need((3,))
        a, b = float(args[0]), float(args[1])
        n = _count(args[2], name, where)
        if n > _MAX_AXIS:
            raise ConfigError(f"{text} has {n} values; at most {_MAX_AXIS:,} per axis",
                              source=where, field=key)
        if name == "linspace":
            vals = _spaced(a, b, n)
        elif name == "logspace":
            if max(a, b) > 300:
                raise ConfigError(f"{text}: logspace takes base-10 exponents (10**a .. 10**b); "
                                  "use geomspace(a, b, n) for end values", source=where,
                                  field=key)
            vals = [_round(10.0 ** e) for e in _spaced(a, b, n)]
        else:
            if a <= 0 or b <= 0:
                raise ConfigError("geomspace() needs positive ends", source=where, field=key)
            vals = [_round(math.exp(e)) for e in _spaced(math.log(a), math.log(b), n)]
            vals[0], vals[-1] = a, b
        return Axis(key=key, values=tuple(vals), text=text)
    if name in ("interval", "loginterval"):
        need((2,))
        lo, hi = float(args[0]), float(args[1])
        if not hi > lo:
            raise ConfigError(f"{name}(a, b) needs a < b", source=where, field=key)
        if name == "loginterval" and lo <= 0:
            raise ConfigError("loginterval() needs positive ends", source=where, field=key)
        return Axis(key=key, values=None, interval=(lo, hi), log=name == "loginterval", text=text)
    raise ConfigError(f"unknown sweep function {name!r}; expected range, linspace, logspace, "
                      "geomspace, choice, interval or loginterval", source=where, field=key)


def parse_values(text: str, key: str = "", where: str = "--param") -> Axis:
    """Parse the values of one swept key from the override grammar (see module docstring).

    Raises
    ------
    ConfigError
        For anything that is not the grammar (nothing is evaluated).
    """
    text = text.strip()
    m = _FUNC.fullmatch(text)
    if m and m.group(1) != "choice" and not text.startswith(("[", "{", '"', "'")):
        args = [_number(a, where) for a in _split_top(m.group(2))] if m.group(2).strip() else []
        return _function(m.group(1), args, key, where)
    if m and m.group(1) == "choice":
        text = m.group(2)
    values = tuple(parse_literal(p, where) for p in _split_top(text))
    return Axis(key=key, values=values, text=text)


def parse_param(text: str) -> Axis:
    """``key=values`` from the command line (``--param``)."""
    where = f"--param {text}"
    if "=" not in text:
        raise ConfigError("expected KEY=VALUES", source=where)
    key, raw = (s.strip() for s in text.split("=", 1))
    if not KEY.fullmatch(key):
        raise ConfigError(f"bad key {key!r}", source=where)
    return parse_values(raw, key, where)


def format_value(v: Any) -> str:
    """Short text of a parameter value for tables and labels."""
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list):
        return "[" + ",".join(format_value(x) for x in v) + "]"
    return str(v)


def params_text(params: dict[str, Any]) -> str:
    """``payload.mass=0.15, joints.0.ks=100`` (labels and messages)."""
    return ", ".join(f"{k}={format_value(v)}" for k, v in params.items())
