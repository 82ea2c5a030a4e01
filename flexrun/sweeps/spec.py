"""The ``[sweep]`` table: how the swept keys combine into points.

::

    [sweep]
    method = "grid"                  # grid (default) | zip | random | lhs
    # samples = 20                   # random / lhs: number of points
    # seed = 0                       # random / lhs
    # zip = [["joints.0.ks", "joints.1.ks"]]   # grid: these keys vary together
    [sweep.params]
    "payload.mass" = "linspace(0, 0.5, 11)"
    "joints.0.ks" = [50.0, 100.0, 200.0]

A ``--param KEY=VALUES`` replaces a key of the table (keeping its place) or adds one at the
end. The values of a key are read by :mod:`flexrun.sweeps.grammar`.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any

from flexrun.errors import ConfigError
from flexrun.sweeps.grammar import KEY, Axis, parse_param, parse_values
from flexrun.util.dotted import flatten

__all__ = ["SweepSpec", "parse_spec", "SAMPLERS"]

#: Sampling methods of a sweep (``[sweep] method``); the solvers are
#: :data:`flexrun.simulation.integrate.METHODS`.
SAMPLERS = ("grid", "zip", "random", "lhs")
_SPEC_KEYS = {"method", "params", "zip", "samples", "seed", "name"}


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
    if method not in SAMPLERS:
        raise ConfigError(f"unknown method {method!r}; expected one of {list(SAMPLERS)}",
                          source=where, field="sweep.method")
    spec = SweepSpec(method=method)
    raw = table.get("params", {})
    if not isinstance(raw, dict):
        raise ConfigError("must be a table of KEY = VALUES", source=where, field="sweep.params")
    for key, value in flatten(raw, stop_at_lists=True).items():
        if not KEY.fullmatch(key):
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


def _axis_from_toml(key: str, value: Any, where: str) -> Axis:
    if isinstance(value, str):
        return parse_values(value, key, where)
    if isinstance(value, list):
        if not value:
            raise ConfigError("empty list of values", source=where, field=f"sweep.params.{key}")
        return Axis(key=key, values=tuple(value), text=repr(value))
    return Axis(key=key, values=(value,), text=repr(value))
