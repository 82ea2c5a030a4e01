"""Controllers: feedback laws registered in :data:`flexrun.registry.controllers`."""

from flexrun.controllers.base import Controller, OpenLoop

__all__ = ["Controller", "OpenLoop"]
