"""Moved to :mod:`flexrun.models.chain`; this alias stays for one release."""

from flexrun.models.chain import *  # noqa: F401,F403
from flexrun.models.chain import __all__  # noqa: F401
