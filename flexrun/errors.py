"""Typed exceptions of flexrun.

Every error a user can cause derives from :class:`FlexrunError`; the CLI turns
:class:`ConfigError` into exit code 2 and a one-line message, never a traceback.
"""

from __future__ import annotations

__all__ = ["FlexrunError", "ConfigError", "ModelError", "SimulationError", "StoreError"]


class FlexrunError(Exception):
    """Base class of flexrun's errors."""


class ConfigError(FlexrunError, ValueError):
    """A configuration is malformed or not physical.

    Parameters
    ----------
    message : str
        What is wrong.
    source : str, optional
        The file (or ``--set`` override) the problem comes from.
    field : str, optional
        The dotted path of the offending field, e.g. ``links.0.EI``.
    line : int, optional
        The line in the file, where known.
    """

    def __init__(self, message: str, source: str | None = None, field: str | None = None,
                 line: int | None = None):
        self.message, self.source, self.field, self.line = message, source, field, line
        super().__init__(self.__str__())

    def __str__(self) -> str:
        where = self.source or "config"
        if self.line is not None:
            where += f":{self.line}"
        if self.field:
            where += f": {self.field}"
        return f"{where}: {self.message}"


class ModelError(FlexrunError, ValueError):
    """The physical model cannot be built from the given parameters."""


class SimulationError(FlexrunError, RuntimeError):
    """A simulation failed while running (NaN, Inf, solver failure)."""


class StoreError(FlexrunError, OSError):
    """The result store cannot be read or written."""
