"""Sweep definitions: parse them, expand them into points, plan them against a store.

A sweep is a base config plus a set of swept keys. It is written in the config's ``[sweep]``
table (every swept key keeps its ordinary default elsewhere in the file, so the file also runs
as one run) and extended on the command line with Hydra's override grammar::

    [sweep]
    method = "grid"                  # grid (default) | zip | random | lhs
    # samples = 20                   # random / lhs: number of points
    # seed = 0                       # random / lhs
    # zip = [["joints.0.ks", "joints.1.ks"]]   # grid: these keys vary together
    [sweep.params]
    "payload.mass" = "linspace(0, 0.5, 11)"
    "joints.0.ks" = [50.0, 100.0, 200.0]

    flexrun sweep cfg.toml --param payload.mass=range(0,0.5,0.05) --param joints.0.ks=50,100

Values of a swept key (a TOML string, or the text after ``key=`` on the command line):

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

Nothing is evaluated: function arguments must be plain numbers, list elements TOML literals.
Generated values (range, linspace, ...) are rounded to 12 significant digits so that
``linspace(0, 0.5, 11)`` and ``[0.0, 0.05, ..., 0.5]`` give the same run ids.

Every point is one resolved :class:`~flexrun.config.Config` built by
:func:`flexrun.config.parse_config` with the point's values as overrides, so all points are
validated before a single job starts.
"""

from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from flexrun.config import Config, parse_config, read_config_data, run_id
from flexrun.errors import ConfigError
from flexrun.limits import check_run, check_sweep_points
from flexrun.util.dotted import diff_flat, flatten
from flexrun.util.tomlvalues import format_literal, parse_literal
from flexrun.version import MODEL_VERSION

__all__ = ["Axis", "SweepSpec", "Point", "Sweep", "parse_values", "parse_param",
           "parse_spec", "build_sweep", "load_sweep", "flatten", "diff_flat",
           "definition_diff", "format_value", "params_text", "METHODS"]

#: Sampling methods of a sweep.
METHODS = ("grid", "zip", "random", "lhs")
_SPEC_KEYS = {"method", "params", "zip", "samples", "seed", "name"}
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_FUNC = re.compile(r"([A-Za-z_]\w*)\s*\((.*)\)", re.S)
_KEY = re.compile(r"[A-Za-z_][\w-]*(\.[\w-]+)*")
_SIGNIFICANT = 12
_MAX_AXIS = 1_000_000  # generated values of one axis


# ---------------------------------------------------------------------------- values grammar
@dataclass(frozen=True)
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
        return Axis(key, tuple(vals), text=text)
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
        return Axis(key, tuple(vals), text=text)
    if name in ("interval", "loginterval"):
        need((2,))
        lo, hi = float(args[0]), float(args[1])
        if not hi > lo:
            raise ConfigError(f"{name}(a, b) needs a < b", source=where, field=key)
        if name == "loginterval" and lo <= 0:
            raise ConfigError("loginterval() needs positive ends", source=where, field=key)
        return Axis(key, None, (lo, hi), log=name == "loginterval", text=text)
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
    return Axis(key, values, text=text)


def parse_param(text: str) -> Axis:
    """``key=values`` from the command line (``--param``)."""
    where = f"--param {text}"
    if "=" not in text:
        raise ConfigError("expected KEY=VALUES", source=where)
    key, raw = (s.strip() for s in text.split("=", 1))
    if not _KEY.fullmatch(key):
        raise ConfigError(f"bad key {key!r}", source=where)
    return parse_values(raw, key, where)


def _axis_from_toml(key: str, value: Any, where: str) -> Axis:
    if isinstance(value, str):
        return parse_values(value, key, where)
    if isinstance(value, list):
        if not value:
            raise ConfigError("empty list of values", source=where, field=f"sweep.params.{key}")
        return Axis(key, tuple(value), text=repr(value))
    return Axis(key, (value,), text=repr(value))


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


# ---------------------------------------------------------------------------- spec
@dataclass
class SweepSpec:
    """A sweep definition: how the swept keys combine into points.

    Attributes
    ----------
    params : dict of str to Axis
        In definition order (the first key varies slowest in a grid).
    method : str
        ``grid`` (product), ``zip`` (all keys paired), ``random`` or ``lhs``.
    zip_groups : list of list of str
        For ``grid``: groups of keys that vary together (equal lengths).
    samples : int or None
        Number of points for ``random`` and ``lhs``.
    seed : int
        Random seed for ``random`` and ``lhs``.
    name : str or None
        The sweep id asked for in the file.
    """

    params: dict[str, Axis] = field(default_factory=dict)
    method: str = "grid"
    zip_groups: list[list[str]] = field(default_factory=list)
    samples: int | None = None
    seed: int = 0
    name: str | None = None

    def definition(self) -> dict:
        """JSON-able canonical definition (compared when a sweep is run again)."""
        d: dict[str, Any] = {"method": self.method,
                             "params": {k: a.definition() for k, a in self.params.items()}}
        if self.zip_groups:
            d["zip"] = [list(g) for g in self.zip_groups]
        if self.method in ("random", "lhs"):
            d["samples"], d["seed"] = self.samples, self.seed
        return d

    def describe(self) -> str:
        """One line, e.g. ``grid: payload.mass[11] x joints.0.ks[3]``."""
        def one(k):
            a = self.params[k]
            return f"{k}[{len(a)}]" if a.discrete else f"{k}~{a.text}"

        groups = self._groups("sweep") if self.method in ("grid", "zip") else [
            [k] for k in self.params]
        parts = [one(g[0]) if len(g) == 1 else
                 f"({', '.join(g)})[{len(self.params[g[0]])}]" for g in groups]
        sep = " x " if self.method in ("grid", "zip") else ", "
        extra = f" ({self.samples} samples, seed {self.seed})" if self.method in (
            "random", "lhs") else ""
        return f"{self.method}: {sep.join(parts)}{extra}"

    # ------------------------------------------------------------------ expansion
    def _groups(self, where: str) -> list[list[str]]:
        keys = list(self.params)
        if self.method == "zip":
            return [keys] if keys else []
        grouped: dict[str, list[str]] = {}
        for g in self.zip_groups:
            for k in g:
                if k not in self.params:
                    raise ConfigError(f"zip names {k!r}, which is not a swept key", source=where,
                                      field="sweep.zip")
                if k in grouped:
                    raise ConfigError(f"{k!r} is in two zip groups", source=where,
                                      field="sweep.zip")
                grouped[k] = g
        out, seen = [], set()
        for k in keys:
            g = grouped.get(k, [k])
            if g[0] not in seen:
                seen.add(g[0])
                out.append(list(g))
        return out

    def size(self, where: str = "sweep") -> int:
        """Number of points, counted from the axes without building any."""
        if self.method in ("grid", "zip"):
            groups = self._groups(where)
            return math.prod(len(self.params[g[0]]) for g in groups) if groups else 0
        return self.samples or 0

    def expand(self, where: str = "sweep") -> list[dict[str, Any]]:
        """The points as ``{key: value}`` dicts, in a deterministic order.

        Raises
        ------
        ConfigError
            Unequal lengths in a zip, intervals in a grid, missing ``samples``.
        """
        groups = self._groups(where)
        for g in groups:
            axes = [self.params[k] for k in g]
            if self.method in ("grid", "zip") and not all(a.discrete for a in axes):
                bad = next(a for a in axes if not a.discrete)
                raise ConfigError(f"{bad.text} is continuous; it needs method = \"random\" or "
                                  "\"lhs\" with samples = N", source=where,
                                  field=f"sweep.params.{bad.key}")
            if len(g) > 1 and all(a.discrete for a in axes) and len({len(a) for a in axes}) > 1:
                sizes = ", ".join(f"{a.key}: {len(a)}" for a in axes)
                raise ConfigError(f"zipped keys need equal numbers of values ({sizes})",
                                  source=where, field="sweep.zip")
        if self.method in ("grid", "zip"):
            dims = [[{k: self.params[k].values[i] for k in g}
                     for i in range(len(self.params[g[0]]))] for g in groups]
            return [_merge(combo) for combo in itertools.product(*dims)] if dims else []
        if not self.samples or self.samples < 1:
            raise ConfigError(f"method {self.method!r} needs samples = N (>= 1)", source=where,
                              field="sweep.samples")
        import numpy as np

        if self.method == "random":
            u = np.random.default_rng(self.seed).random((self.samples, len(groups)))
        else:
            from scipy.stats import qmc

            u = qmc.LatinHypercube(d=max(len(groups), 1), seed=self.seed).random(self.samples)
        points = []
        for row in u:
            p: dict[str, Any] = {}
            for g, q in zip(groups, row, strict=False):
                for k in g:
                    p[k] = self.params[k].sample(float(q))
            points.append({k: p[k] for k in self.params})
        return points


def _merge(dicts) -> dict:
    out: dict = {}
    for d in dicts:
        out.update(d)
    return out


def parse_spec(table: dict | None, where: str = "config", params: list[str] = ()) -> SweepSpec:
    """Build a :class:`SweepSpec` from a ``[sweep]`` table and ``--param`` overrides.

    ``--param`` values replace a key of the table (keeping its place) or add one at the end.
    """
    table = dict(table or {})
    unknown = set(table) - _SPEC_KEYS
    if unknown:
        raise ConfigError(f"unknown key {sorted(unknown)[0]!r}; expected one of "
                          f"{sorted(_SPEC_KEYS)}", source=where, field="sweep")
    method = str(table.get("method", "grid")).lower()
    if method not in METHODS:
        raise ConfigError(f"unknown method {method!r}; expected one of {list(METHODS)}",
                          source=where, field="sweep.method")
    spec = SweepSpec(method=method)
    raw = table.get("params", {})
    if not isinstance(raw, dict):
        raise ConfigError("must be a table of KEY = VALUES", source=where, field="sweep.params")
    for key, value in flatten(raw, stop_at_lists=True).items():
        if not _KEY.fullmatch(key):
            raise ConfigError(f"bad key {key!r}", source=where, field="sweep.params")
        spec.params[key] = _axis_from_toml(key, value, f"{where}: sweep.params.{key}")
    for text in params:
        axis = parse_param(text)
        spec.params[axis.key] = axis
    zips = table.get("zip", [])
    if not isinstance(zips, list) or not all(
            isinstance(g, list) and all(isinstance(k, str) for k in g) for g in zips):
        raise ConfigError("must be a list of lists of keys", source=where, field="sweep.zip")
    spec.zip_groups = [list(g) for g in zips if g]
    for name, kind in (("samples", int), ("seed", int)):
        if name in table:
            v = table[name]
            if not isinstance(v, kind) or isinstance(v, bool) or v < 0:
                raise ConfigError("must be a whole number >= 0", source=where,
                                  field=f"sweep.{name}")
            setattr(spec, name, v)
    if "name" in table:
        spec.name = str(table["name"])
    return spec


# ---------------------------------------------------------------------------- flat configs
def _short(v: Any) -> str:
    if v is None:
        return "(absent)"
    if isinstance(v, list) and len(v) > 4 and all(isinstance(x, int | float) for x in v):
        return f"{len(v)} values {format_value(v[0])} .. {format_value(v[-1])}"
    return format_value(v)


def format_diff(diff: dict[str, tuple[Any, Any]], limit: int = 6) -> list[str]:
    """``key: old -> new`` lines (at most ``limit``, then a count)."""
    lines = [f"{k}: {_short(a)} -> {_short(b)}" for k, (a, b) in list(diff.items())[:limit]]
    if len(diff) > limit:
        lines.append(f"... and {len(diff) - limit} more")
    return lines


def definition_diff(old: dict, new: dict) -> dict[str, tuple[Any, Any]]:
    """Differences between two sweep identities (see :meth:`Sweep.identity`)."""
    def strip(flat):
        return {k.removeprefix("base.").removeprefix("definition."): v for k, v in flat.items()}

    return diff_flat(strip(flatten(old, stop_at_lists=True)),
                     strip(flatten(new, stop_at_lists=True)))


# ---------------------------------------------------------------------------- sweep
@dataclass
class Point:
    """One point of a sweep: a resolved, validated config.

    Attributes
    ----------
    index : int
        Position in the sweep (stable for a given definition).
    params : dict
        The swept keys and their values here.
    config : Config
    run_id : str
    delta : dict
        The point's resolved config against the sweep's base, flattened:
        ``{dotted key: value}``, ``None`` for keys the point removes.
    """

    index: int
    params: dict[str, Any]
    config: Config
    run_id: str
    delta: dict[str, Any]

    def label(self) -> str:
        return params_text(self.params)


@dataclass
class Sweep:
    """A sweep expanded into validated points.

    Attributes
    ----------
    id : str
        Sweep id (manifest name in the store).
    source : str
        The config file (for messages and the rerun command).
    spec : SweepSpec
    base : Config
        The config without the sweep (what the file runs as a single run).
    overrides : list of str
        ``--set`` overrides applied to the base.
    points : list of Point
    """

    id: str
    source: str
    spec: SweepSpec
    base: Config
    overrides: list[str]
    points: list[Point]

    def base_flat(self) -> dict[str, Any]:
        data = self.base.resolved()
        data.pop("sweep", None)
        data.pop("name", None)
        return flatten(data)

    def identity(self) -> dict:
        """What must not change for a sweep to be resumed: definition, base, model version."""
        return {"definition": self.spec.definition(), "base": self.base_flat(),
                "model_version": MODEL_VERSION}


def sweep_id_for(source: str, spec: SweepSpec) -> str:
    """Default sweep id: ``[sweep] name``, else the config file's stem."""
    if spec.name:
        base = spec.name
    else:
        base = Path(source).stem or "sweep"
    return re.sub(r"[^\w.-]+", "_", base).strip("._") or "sweep"


def sweep_size(data: dict, source: str = "config", params: list[str] = (),
               overrides: list[str] = ()) -> tuple[Config, SweepSpec, int]:
    """The base config, the sweep definition and its number of points, no point built.

    Raises
    ------
    ConfigError
        A bad base config or definition, or nothing to sweep.
    """
    base = parse_config(data, source=source, overrides=list(overrides))
    spec = parse_spec(base.sweep, source, list(params))
    if not spec.params:
        raise ConfigError("nothing to sweep: add a [sweep.params] table or --param KEY=VALUES",
                          source=source, field="sweep")
    return base, spec, spec.size(source)


def build_sweep(data: dict, source: str = "config", params: list[str] = (),
                overrides: list[str] = (), sweep_id: str | None = None, *,
                allow_large: bool = False) -> Sweep:
    """Expand config data with a ``[sweep]`` table into validated points.

    Parameters
    ----------
    data : dict
        Config data as read from TOML.
    source : str
        File name, for messages.
    params : list of str
        ``--param key=values`` texts.
    overrides : list of str
        ``--set key=value`` texts for the base config (``sweep.*`` keys included).
    sweep_id : str, optional
        Defaults to :func:`sweep_id_for`.
    allow_large : bool
        Skip the limits of :mod:`flexrun.limits` (sweep points, and each point's size).

    Raises
    ------
    ConfigError
        A bad definition or any bad point (the message names the point); nothing is run.
        :class:`~flexrun.errors.LimitError` for too many points (counted before any is
        built) or a point over the run limits.
    """
    base, spec, size = sweep_size(data, source, params, overrides)
    check_sweep_points(size, source, allow_large)
    combos = spec.expand(source)
    base_data = base.resolved()
    base_data.pop("sweep", None)
    label = base.label
    base_flat = flatten({k: v for k, v in base_data.items() if k != "name"})
    points = []
    for i, combo in enumerate(combos):
        text = params_text(combo)
        ov = list(overrides) + [f"{k}={format_literal(v)}" for k, v in combo.items()]
        cfg = parse_config(data, source=f"{source} (sweep point {i}: {text})", overrides=ov)
        cfg.name = f"{label} [{text}]"
        cfg.sweep = None  # each point is a single run
        check_run(cfg, allow_large)
        resolved = cfg.resolved()
        resolved.pop("sweep", None)
        resolved.pop("name", None)
        delta = {k: b for k, (_, b) in diff_flat(base_flat, flatten(resolved)).items()}
        points.append(Point(i, dict(combo), cfg, run_id(cfg), delta))
    _check_plugins(points, source)
    sid = sweep_id or sweep_id_for(source, spec)
    return Sweep(sid, source, spec, base, list(overrides), points)


def _check_plugins(points: list[Point], source: str) -> None:
    """Every point names a registered model and controller (cheap, before anything runs)."""
    import flexrun  # noqa: F401  (registers the built-ins)
    from flexrun.registry import UnknownPlugin, controller_registry, model_registry

    seen: set[tuple[str, str]] = set()
    for p in points:
        names = (p.config.model, p.config.controller.name)
        if names in seen:
            continue
        seen.add(names)
        for reg, name, fld in ((model_registry, names[0], "model"),
                               (controller_registry, names[1], "controller.name")):
            try:
                reg.get(name)
            except UnknownPlugin as exc:
                raise ConfigError(str(exc), source=f"{source} (sweep point {p.index})",
                                  field=fld) from None


def load_sweep(path: str | Path, params: list[str] = (), overrides: list[str] = (),
               sweep_id: str | None = None, *, allow_large: bool = False) -> Sweep:
    """Read a TOML config and expand its sweep (see :func:`build_sweep`)."""
    path = Path(path)
    data = read_config_data(path)
    return build_sweep(data, str(path), params, overrides, sweep_id, allow_large=allow_large)
