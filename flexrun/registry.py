"""Plugin registries for models, controllers and inputs.

A registry maps names to classes. Built-in entries register themselves at import; other
installed packages extend a registry through entry points in the groups
``flexrun.models``, ``flexrun.controllers`` and ``flexrun.inputs``::

    [project.entry-points."flexrun.controllers"]
    my-controller = "mypkg.control:MyController"

Like ``scipy.integrate.solve_ivp``'s ``method``, :meth:`Registry.get` also accepts a class.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib.metadata import entry_points
from typing import Any

from flexrun.errors import UnknownPlugin

__all__ = ["Registry", "model_registry", "controller_registry", "input_registry", "UnknownPlugin"]


class Registry:
    """Names to classes, filled by :meth:`register` and by entry points.

    Parameters
    ----------
    group : str
        Entry-point group, e.g. ``"flexrun.models"``.
    kind : str
        What the entries are, for messages (``"model"``).
    """

    def __init__(self, group: str, kind: str):
        self.group, self.kind = group, kind
        self._entries: dict[str, Any] = {}
        self._sources: dict[str, str] = {}
        self._loaded = False

    def register(self, name: str, obj: Any = None, *, source: str = "flexrun"
                 ) -> Callable | Any:
        """Register ``obj`` under ``name``; usable as a decorator ``@registry.register(name)``."""
        def deco(o):
            self._entries[name] = o
            self._sources[name] = source
            return o
        return deco if obj is None else deco(obj)

    def _load_entry_points(self) -> None:
        if self._loaded:
            return
        self._loaded = True
        for ep in entry_points(group=self.group):
            if ep.name in self._entries and self._sources.get(ep.name) == "flexrun":
                continue
            self._entries.setdefault(ep.name, ep)
            self._sources.setdefault(ep.name, ep.value)

    def get(self, name_or_class: str | type) -> Any:
        """The class registered as ``name`` (loading its entry point), or the class itself."""
        if not isinstance(name_or_class, str):
            return name_or_class
        self._load_entry_points()
        try:
            obj = self._entries[name_or_class]
        except KeyError:
            raise UnknownPlugin(f"unknown {self.kind} {name_or_class!r}; registered: "
                                f"{', '.join(self.names())}") from None
        if hasattr(obj, "load") and hasattr(obj, "group"):  # an EntryPoint
            obj = obj.load()
            self._entries[name_or_class] = obj
        return obj

    def names(self) -> list[str]:
        self._load_entry_points()
        return sorted(self._entries)

    def items(self) -> list[tuple[str, str]]:
        """``(name, where it comes from)`` for every entry."""
        self._load_entry_points()
        return [(n, self._sources.get(n, "?")) for n in sorted(self._entries)]

    def __contains__(self, name: str) -> bool:
        self._load_entry_points()
        return name in self._entries


model_registry = Registry("flexrun.models", "model")
controller_registry = Registry("flexrun.controllers", "controller")
input_registry = Registry("flexrun.inputs", "input")
