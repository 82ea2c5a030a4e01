"""Compiled versions of :mod:`flexrun._kernels`.

Each kernel is compiled with numba (``cache=True``: compiled code is kept on disk next to the
package, so only the first run on a machine pays for compilation; ``nogil=True``, so several
threads can integrate at once, see :mod:`flexrun.batch`). The compiled functions see each
other, not the Python originals, so a whole RK4 run executes without returning to the
interpreter. Compilation is lazy: a kernel is compiled (or loaded from the cache) on its
first call, so importing this module costs only the numba import.

``FLEXRUN_JIT=0`` in the environment, or a missing numba, falls back to the pure-Python
kernels (the reference path, several thousand times slower).
"""

from __future__ import annotations

import os
import types

from flexrun import _kernels

__all__ = ["kernels", "JIT_ENABLED", "KERNEL_NAMES"]

#: Every function of :mod:`flexrun._kernels` that is compiled, callees before callers.
KERNEL_NAMES = ("compact", "work", "mass_bias_into", "chol_solve_into", "rhs_into",
                "to_internal", "from_internal", "compact_input", "input_value", "input_into",
                "rk4_step_into", "rk4_integrate_into", "rk4_integrate_batch", "mass_bias",
                "chol_solve", "rhs", "input_vector", "_step", "rk4_step", "rk4_step_held",
                "rk4_integrate", "tip_position", "sample_outputs")


def _compile() -> types.SimpleNamespace | None:
    if os.environ.get("FLEXRUN_JIT", "1") == "0":
        return None
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a declared dependency
        return None
    # Clones of the Python functions whose globals resolve to the compiled versions.
    g = dict(vars(_kernels))
    out = {}
    for name in KERNEL_NAMES:
        fn = getattr(_kernels, name)
        clone = types.FunctionType(fn.__code__, g, name, fn.__defaults__, fn.__closure__)
        clone.__qualname__ = fn.__qualname__
        clone.__module__ = fn.__module__
        jitted = numba.njit(cache=True, nogil=True)(clone)
        g[name] = jitted
        out[name] = jitted
    return types.SimpleNamespace(**out)


_compiled = _compile()
JIT_ENABLED = _compiled is not None
#: The kernels in use: compiled when numba is available, else the Python reference.
kernels = _compiled if _compiled is not None else _kernels
