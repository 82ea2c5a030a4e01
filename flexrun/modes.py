"""Moved to :mod:`flexrun.models.modes`; this alias stays for one release."""

from flexrun.models.modes import *  # noqa: F401,F403
from flexrun.models.modes import __all__  # noqa: F401
