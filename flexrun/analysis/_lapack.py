"""The LAPACK calls of the linear analysis, without the wrappers' per-call cost.

``numpy.linalg.svd`` and ``scipy.linalg.lu_factor`` / ``lu_solve`` check and convert their
arguments, and scipy's go through a batching decorator: on the 16 x 16 matrices of a
two-link loop that is 3-6 times the LAPACK work (docs/performance.md, "A composite-sp
point, session 4"). These functions make the very calls the wrappers make (numpy's
``svd_s`` / ``svd`` gufuncs, scipy's ``?getrf`` / ``?getrs``), so every number is the
wrappers' own, bit for bit; anything the fast path does not cover (non-finite values, a
singular factorisation, an older numpy) goes through the wrappers, which then warn or
raise as before (``tests/analysis/test_lapack.py``).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from scipy.linalg import lapack

try:  # numpy >= 2: the gufuncs behind numpy.linalg.svd
    from numpy.linalg import _umath_linalg

    _SVD_S = _umath_linalg.svd_s
    _SVD_VALUES = _umath_linalg.svd
except (ImportError, AttributeError):  # pragma: no cover - numpy 1.x
    _SVD_S = _SVD_VALUES = None

__all__ = ["orth_columns", "norm2", "lu_factor", "lu_solve"]


def orth_columns(W: np.ndarray, tol: float) -> np.ndarray:
    """Left singular vectors of the real ``W`` (m, k) whose singular values exceed ``tol``:
    ``U[:, s > tol]`` of ``numpy.linalg.svd(W, full_matrices=False)``."""
    if _SVD_S is None or W.dtype != np.float64 or not np.isfinite(W).all():
        U, s, _ = np.linalg.svd(W, full_matrices=False)
        return U[:, s > tol]
    U, s, _ = _SVD_S(W, signature="d->ddd")
    if not np.isfinite(s[0]):           # pragma: no cover - not converged: numpy's error
        U, s, _ = np.linalg.svd(W, full_matrices=False)
    return U[:, s > tol]


def norm2(A: np.ndarray) -> float:
    """``numpy.linalg.norm(A, 2)`` of a real 2-D array: its largest singular value."""
    if (_SVD_VALUES is None or A.dtype != np.float64 or A.ndim != 2 or A.size == 0
            or not np.isfinite(A).all()):
        return float(np.linalg.norm(A, 2))
    s = _SVD_VALUES(A, signature="d->d")
    if not np.isfinite(s[0]):           # pragma: no cover - not converged: numpy's error
        return float(np.linalg.norm(A, 2))
    return float(s.max())


def lu_factor(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``scipy.linalg.lu_factor(M, check_finite=False)`` of a complex square matrix."""
    lu, piv, info = lapack.zgetrf(M)
    if info != 0:                       # singular (scipy warns) or a bad argument
        return scipy.linalg.lu_factor(M, check_finite=False)
    return lu, piv


def lu_solve(lu: tuple[np.ndarray, np.ndarray], b: np.ndarray) -> np.ndarray:
    """``scipy.linalg.lu_solve(lu, b, check_finite=False)`` for a complex right-hand side
    of matching length."""
    x, info = lapack.zgetrs(lu[0], lu[1], b)
    if info != 0:                       # pragma: no cover - a bad argument: scipy's error
        return scipy.linalg.lu_solve(lu, b, check_finite=False)
    return x
