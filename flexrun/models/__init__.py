"""Model plugins. The built-in general chain registers as ``"chain"``."""

from flexrun.models.base import Model

__all__ = ["Model"]
