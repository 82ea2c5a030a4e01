"""Compiled versions of :mod:`flexrun.models._kernels`.

The kernels are compiled with numba: ``cache=True`` keeps the compiled code on disk next to
the package, so only the first run of a structure (number of links and modes, which joints
are flexible) on a machine pays for compilation; ``nogil=True`` lets several threads
integrate at once (:mod:`flexrun.batch`). The compiled functions see each other, not the
Python originals, so a whole RK4 run executes without returning to the interpreter.
Compilation is lazy (on a kernel's first call), so importing this module costs only the
numba import.

The interface functions of :mod:`flexrun.models._kernels` (``mass_bias``, ``rhs``,
``rk4_integrate``, ...) stay Python; here they are bound to the compiled kernels.

``FLEXRUN_JIT=0`` in the environment, or a missing numba, falls back to the pure-Python
kernels (the reference path, several thousand times slower).
"""

from __future__ import annotations

import os
import types

from flexrun.models import _kernels

__all__ = ["kernels", "JIT_ENABLED", "KERNEL_NAMES", "INTERFACE_NAMES", "numba_or_none"]

#: Functions of :mod:`flexrun.models._kernels` that numba compiles.
KERNEL_NAMES = ("_layout", "compact", "work", "mass_bias_into", "chol_solve_into",
                "_solve_blocks", "rhs_into", "to_internal", "from_internal", "kinetic_into",
                "compact_input", "input_value", "input_into", "rk4_step_into",
                "rk4_integrate_into", "rk4_integrate_batch", "tip_position", "sample_into",
                "path_accel_into", "path_motion_into")
#: Python functions of :mod:`flexrun.models._kernels` that call the kernels.
INTERFACE_NAMES = ("sizes", "prepare", "mass_bias", "chol_solve", "rhs", "input_vector",
                   "_step", "rk4_step", "rk4_step_held", "rk4_integrate", "sample_outputs",
                   "path_motion")


def _clone(fn, g):
    clone = types.FunctionType(fn.__code__, g, fn.__name__, fn.__defaults__, fn.__closure__)
    clone.__qualname__ = fn.__qualname__
    clone.__module__ = fn.__module__
    clone.__doc__ = fn.__doc__
    return clone


def numba_or_none():
    """The numba module, or None when ``FLEXRUN_JIT=0`` or numba is not installed.

    Every compiled part of flexrun (these kernels, the controllers' per-step kernels)
    decides through this one function whether to compile.
    """
    if os.environ.get("FLEXRUN_JIT", "1") == "0":
        return None
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a declared dependency
        return None
    return numba


def _compile() -> types.SimpleNamespace | None:
    numba = numba_or_none()
    if numba is None:
        return None
    # Clones of the Python functions whose globals resolve to the compiled kernels.
    g = dict(vars(_kernels))
    g["_prepared"] = {}
    out = {}
    for name in KERNEL_NAMES:
        out[name] = g[name] = numba.njit(cache=True, nogil=True)(_clone(getattr(_kernels, name),
                                                                       g))
    for name in INTERFACE_NAMES:
        out[name] = g[name] = _clone(getattr(_kernels, name), g)
    return types.SimpleNamespace(**out)


_compiled = _compile()
JIT_ENABLED = _compiled is not None
#: The kernels in use: compiled when numba is available, else the Python reference.
kernels = _compiled if _compiled is not None else _kernels
