"""The ``flexrun`` command line: a thin layer over the Python API.

Each command (or command group) lives in its own module of this package and registers
itself on :data:`flexrun.cli.common.main`; every module here is imported, so adding a
command is adding a file.
"""

import importlib
import pkgutil

from flexrun.cli.common import main

for _mod in pkgutil.iter_modules(__path__):
    if _mod.name != "common":
        importlib.import_module(f"{__name__}.{_mod.name}")

__all__ = ["main"]
