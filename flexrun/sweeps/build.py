"""Building a sweep: the base config and one validated config per point.

A sweep is a base config plus a set of swept keys (:mod:`flexrun.sweeps.spec`). Every point
is one resolved :class:`~flexrun.config.Config` built by :func:`flexrun.config.parse_config`
with the point's values as overrides, so all points are validated (and their model and
controller looked up) before a single job starts.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flexrun.config import Config, parse_config, read_config_data, run_id
from flexrun.config.load import apply_overrides, expand_preset
from flexrun.errors import ConfigError, StoreError, UnknownPlugin
from flexrun.io.store import check_sweep_id
from flexrun.registry import controller_registry, model_registry
from flexrun.run.limits import check_run, check_sweep_points
from flexrun.sweeps.grammar import params_text
from flexrun.sweeps.spec import SweepSpec, parse_spec
from flexrun.util.dotted import diff_flat, flatten
from flexrun.util.jsonsafe import json_safe
from flexrun.util.tomlvalues import format_literal
from flexrun.version import MODEL_VERSION

__all__ = ["Point", "Sweep", "build_sweep", "load_sweep", "sweep_size", "describe_point"]


class Point:
    """One point of a sweep: a resolved, validated config.

    Attributes
    ----------
    index : int
        Position in the sweep (stable for a given definition).
    params : dict
        The swept keys and their values here.
    config : Config
        Built on first use for a point known from the sweep's manifest
        (:func:`build_sweep` with ``known``): a re-run of a sweep builds only the configs
        of the points that run.
    run_id : str
    delta : dict
        The point's resolved config against the sweep's base, flattened:
        ``{dotted key: value}``, ``None`` for keys the point removes.
    """

    __slots__ = ("index", "params", "run_id", "delta", "_config", "_make")

    def __init__(self, *, index: int, params: dict[str, Any], run_id: str,
                 delta: dict[str, Any], config: Config | None = None, make=None):
        self.index, self.params, self.run_id, self.delta = index, params, run_id, delta
        self._config, self._make = config, make

    @property
    def config(self) -> Config:
        if self._config is None:
            self._config = self._make()
            self._make = None
        return self._config

    @property
    def built(self) -> bool:
        """Whether the config has been built (else it is built on first use)."""
        return self._config is not None

    def __eq__(self, other) -> bool:
        if not isinstance(other, Point):
            return NotImplemented
        return (self.index, self.params, self.run_id, self.delta) == (
            other.index, other.params, other.run_id, other.delta)

    __hash__ = None

    def __repr__(self) -> str:
        return f"Point(index={self.index}, params={self.params!r}, run_id={self.run_id!r})"

    def label(self) -> str:
        return params_text(self.params)


@dataclass(kw_only=True)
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
    sid = re.sub(r"[^\w.-]+", "_", base).strip("._") or "sweep"
    return re.sub(r"\.\.+", ".", sid)[:128].rstrip("._") or "sweep"  # the rule of check_sweep_id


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
                allow_large: bool = False, known=None) -> Sweep:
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
        Skip the limits of :mod:`flexrun.run.limits` (sweep points, and each point's size).
    known : Manifest, optional
        The sweep's manifest in the store. When it records this very definition (same
        identity and points), the points take their run ids and deltas from it and build
        their configs on first use (a re-run builds only the points that run); three of
        them are built at once to check the record (any difference: all are built).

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
    base_top = {k: v for k, v in base_data.items() if k != "name"}
    sid = check_sweep_id(sweep_id) if sweep_id is not None else sweep_id_for(source, spec)

    # the preset expanded and the base's overrides applied once: parsing this with a
    # point's own overrides gives the config of the data with all of them (the same bits)
    expanded = apply_overrides(expand_preset(data, source), list(overrides))

    def make(i: int, combo: dict) -> Config:
        text = params_text(combo)
        ov = [f"{k}={format_literal(v)}" for k, v in combo.items()]
        cfg = parse_config(expanded, source=f"{source} (sweep point {i}: {text})",
                           overrides=ov)
        cfg.name = f"{label} [{text}]"
        cfg.sweep = None  # each point is a single run
        check_run(cfg, allow_large)
        return cfg

    def built(i: int, combo: dict) -> Point:
        cfg = make(i, combo)
        resolved = cfg.resolved()
        resolved.pop("sweep", None)
        resolved.pop("name", None)
        delta = _delta(base_top, resolved)
        return Point(index=i, params=dict(combo), config=cfg, run_id=run_id(cfg), delta=delta)

    sweep = Sweep(id=sid, source=source, spec=spec, base=base, overrides=list(overrides),
                  points=[])
    varied = {"model", "preset", "controller.name"} & set(spec.params)
    recorded = None if varied else _recorded_points(known, sweep, combos)
    if recorded is not None:
        # the manifest of this very definition: its run ids and deltas, each config built
        # when the point runs; a few points are built now to check the record
        points = [Point(index=i, params=dict(c), run_id=rid, delta=delta,
                        make=functools.partial(make, i, c))
                  for i, (c, (rid, delta)) in enumerate(zip(combos, recorded, strict=True))]
        sample = sorted({0, len(points) // 2, len(points) - 1})
        for i in sample:
            check = built(i, combos[i])
            if (check.run_id, json_safe(check.delta)) != (points[i].run_id,
                                                          json_safe(points[i].delta)):
                points = None   # another flexrun resolves these configs differently
                break
            points[i] = check
        if points is not None:
            _check_plugins([points[i] for i in sample], source)   # one model, one controller
            sweep.points = points
            return sweep
    sweep.points = [built(i, combo) for i, combo in enumerate(combos)]
    _check_plugins(sweep.points, source)
    return sweep


def _delta(base: dict, data: dict) -> dict[str, Any]:
    """The entries of ``data`` that differ from ``base`` (both resolved configs), flattened
    and sorted, ``None`` for one ``data`` lacks: ``diff_flat(flatten(base),
    flatten(data))``'s new values, the tables equal at the top left out unflattened."""
    old: dict[str, Any] = {}
    new: dict[str, Any] = {}
    for k in base.keys() | data.keys():
        a, b = base.get(k, _ABSENT), data.get(k, _ABSENT)
        if a != b:
            old.update(flatten({k: a}) if a is not _ABSENT else {})
            new.update(flatten({k: b}) if b is not _ABSENT else {})
    return {k: b for k, (_, b) in diff_flat(old, new).items()}


_ABSENT = object()


def _recorded_points(known, sweep: Sweep, combos: list[dict]) -> list | None:
    """``[(run_id, delta)]`` per point from ``known`` (the sweep's manifest) when it
    records this very definition (same identity, same points in the same order), else
    None."""
    if known is None or len(known.points) != len(combos):
        return None
    if json_safe(sweep.identity()) != known.identity:
        return None
    out = []
    for combo, p in zip(combos, known.points, strict=True):
        if p.get("params") != json_safe(combo) or not isinstance(p.get("delta"), dict):
            return None
        out.append((p["run_id"], p["delta"]))
    return out


def _check_plugins(points: list[Point], source: str) -> None:
    """Every point names a registered model and controller (cheap, before anything runs)."""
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
               sweep_id: str | None = None, *, allow_large: bool = False,
               store=None) -> Sweep:
    """Read a TOML config and expand its sweep (see :func:`build_sweep`).

    With ``store`` (a :class:`~flexrun.io.store.Store`), the sweep's manifest there, if
    any, is ``known`` to :func:`build_sweep` (an unreadable one is ignored here: running
    the sweep reports it)."""
    path = Path(path)
    data = read_config_data(path)
    known = None
    if store is not None:
        base, spec, _ = sweep_size(data, str(path), params, overrides)
        sid = check_sweep_id(sweep_id) if sweep_id is not None else sweep_id_for(str(path),
                                                                               spec)
        try:
            known = store.load_manifest(sid)
        except StoreError:
            known = None
    return build_sweep(data, str(path), params, overrides, sweep_id, allow_large=allow_large,
                       known=known)


def describe_point(point: Point) -> str:
    """``point 3 (payload.mass=0.15)``."""
    return f"point {point.index} ({point.label()})"
