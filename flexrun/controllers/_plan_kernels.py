"""Compiled sums of the rest-to-rest planner (:mod:`flexrun.controllers.planning`).

The planner's first Jacobian needs, for every normal mode ``m`` of the clamped modal rows,
link ``i`` and correction function ``j``, the quadrature

    P[m, i m_b + j] = sum_s (kern[s, m] VB[m, i]) phi_j''(s)

over the ``2 N + 1`` points of the half grid. Written as ``numpy.einsum("sm,mn,snk->mk",
kern, VB, inputs)`` over the block-structured ``inputs`` (each link's accelerations are
the basis on its own columns, zero on the others'), numpy adds every term to the output in
ascending ``s``, the products formed as ``(kern VB) (phi + 0 i)`` in complex arithmetic,
the zero blocks included: 17 ms at a two-link point, most of the planner's time besides
the path-motion integrations. :func:`final_sums` makes the same sums in the same order
without the zero blocks. Leaving them out changes nothing: a zero term adds a signed zero
to a sum that starts at ``+0`` and so is never ``-0``, which leaves it as it is. With
finite ``kern`` and ``VB`` (the caller checks) the result is numpy's, bit for bit
(``tests/controllers/test_ctrl_plan_kernels.py`` compares them over many shapes).

Marked ``@kernel`` and compiled with :func:`flexrun.models._compile.compile_marked` (with
``FLEXRUN_JIT=0`` or without numba the planner takes the einsum, whose numbers these are;
the Python function is the same loops, for the tests). It calls
no other compiled function, so its on-disk cache cannot go stale when another module
changes.
"""

from __future__ import annotations

import sys

import numpy as np

from flexrun.models._compile import compile_marked, kernel

__all__ = ["kernels", "final_sums", "COMPILED"]


@kernel
def final_sums(kern, vb, phi2, out):
    """``out[m, i nb + j] = sum_s (kern[s, m] vb[m, i]) phi2[s, j]`` in ascending s.

    Parameters
    ----------
    kern : ndarray of complex, shape (S, M)
    vb : ndarray of complex, shape (M, n)
    phi2 : ndarray of float, shape (S, nb)
    out : ndarray of complex, shape (M, n nb)
        Written.
    """
    S, M = kern.shape
    n = vb.shape[1]
    nb = phi2.shape[1]
    accr = np.zeros((M, n * nb))
    acci = np.zeros((M, n * nb))
    for s in range(S):
        for m in range(M):
            ar = kern[s, m].real
            ai = kern[s, m].imag
            for i in range(n):
                br = vb[m, i].real
                bi = vb[m, i].imag
                re = ar * br - ai * bi
                im = ar * bi + ai * br
                for j in range(nb):
                    c = phi2[s, j]
                    accr[m, i * nb + j] += re * c
                    acci[m, i * nb + j] += im * c
    for m in range(M):
        for k in range(n * nb):
            out[m, k] = complex(accr[m, k], acci[m, k])


_compiled = compile_marked(sys.modules[__name__])
#: The functions in use: compiled when numba is available, else the Python ones above.
kernels = _compiled if _compiled is not None else sys.modules[__name__]
#: Whether :data:`kernels` is compiled (the Python loops are for tests: the planner takes
#: numpy's einsum instead, the same numbers).
COMPILED = _compiled is not None
