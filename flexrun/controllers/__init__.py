"""Controllers: feedback laws registered in :data:`flexrun.registry.controller_registry`.

Importing this package registers the built-in controllers: ``open-loop``, ``pd``,
``computed-torque``, ``composite-sp``, ``paper-gains`` and ``lqr-tracking`` (see
``docs/controllers.md``).
"""

from flexrun.controllers.base import Controller, OpenLoop
from flexrun.controllers.composite import CompositeSP
from flexrun.controllers.computed_torque import ComputedTorque
from flexrun.controllers.lqr_tracking import LQRTracking
from flexrun.controllers.paper_gains import PaperGains
from flexrun.controllers.pd import PD

__all__ = ["Controller", "OpenLoop", "PD", "ComputedTorque", "CompositeSP", "PaperGains",
           "LQRTracking"]
