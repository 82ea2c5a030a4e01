"""Poles, zeros and DC gain of single-input single-output transfer functions.

The chain's linear model is not minimal for most input/output pairs (a single torque
controls one rigid-body motion of ``n``; a tip deflection does not see the rigid motions),
so each pair is first reduced to its minimal realisation by orthogonal staircase
(block-Arnoldi) steps: the controllable subspace of ``(A, b)``, then the observable
subspace of the result. The poles are the eigenvalues of the minimal ``A``; the zeros the
finite generalized eigenvalues of the Rosenbrock pencil

    [[A, b], [c, d]] - s [[I, 0], [0, 0]]

of the minimal realisation (its invariant zeros are then the transmission zeros). The DC
gain ``d - c A^-1 b`` exists when no pole is at zero. A zero with a positive real part
makes the pair non-minimum phase.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from flexrun.analysis._lapack import norm2, orth_columns

__all__ = ["TransferAnalysis", "minimal_realization", "invariant_zeros", "analyze_pair",
           "mechanical_pair", "relative_degree", "transfer",
           "sort_complex", "RANK_TOL", "NMP_TOL"]

#: Relative tolerance of the rank decisions of the staircase.
RANK_TOL = 1e-9
#: A zero is in the right half plane when ``Re z > NMP_TOL |z|``.
NMP_TOL = 1e-6


@dataclass(frozen=True)
class TransferAnalysis:
    """One input/output pair.

    Attributes
    ----------
    input, output : str
    poles, zeros : ndarray of complex
        [1/s], sorted by imaginary then real part.
    dc_gain : float or None
        Output units per N m; ``None`` with a pole at zero.
    nonminimum_phase : bool
        A zero lies in the open right half plane.
    order : int
        Order of the minimal realisation.
    """

    input: str
    output: str
    poles: np.ndarray
    zeros: np.ndarray
    dc_gain: float | None
    nonminimum_phase: bool
    order: int


def sort_complex(z: np.ndarray) -> np.ndarray:
    """``z`` sorted by imaginary part, then real part."""
    z = np.asarray(z, dtype=complex)
    return z[np.lexsort((z.real, z.imag))]


def _orth(W: np.ndarray, tol: float) -> np.ndarray:
    if W.size == 0:
        return W
    return orth_columns(W, tol)


def _controllable(A: np.ndarray, B: np.ndarray, C: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Restriction of ``(A, B, C)`` to the controllable subspace (orthonormal basis)."""
    n = A.shape[0]
    scale = max(norm2(A), 1e-300)
    U = _orth(B, RANK_TOL * max(norm2(B), 1e-300))
    last = U
    while U.shape[1] < n and last.shape[1]:
        W = A @ last
        for _ in range(2):                       # re-orthogonalise once for accuracy
            W = W - U @ (U.T @ W)
        last = _orth(W, RANK_TOL * scale)
        U = np.concatenate([U, last], axis=1)
    return U.T @ A @ U, U.T @ B, C @ U


def minimal_realization(A: np.ndarray, b: np.ndarray, c: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Controllable and observable part of ``(A, b, c)``.

    The state matrix is balanced first (a diagonal similarity, ``scipy.linalg
    .matrix_balance``) so that the rank decisions see entries of comparable size.

    Parameters
    ----------
    A : ndarray, shape (n_x, n_x)
    b : ndarray, shape (n_x,) or (n_x, m)
    c : ndarray, shape (n_x,) or (p, n_x)

    Returns
    -------
    A, b, c of the minimal realisation, shapes (r, r), (r, m), (p, r).
    """
    B = np.atleast_2d(np.asarray(b, float).T).T if np.ndim(b) == 1 else np.asarray(b, float)
    C = np.atleast_2d(np.asarray(c, float))
    _, (sc, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    Ab = A * (1.0 / sc)[:, None] * sc[None, :]
    Bb, Cb = B / sc[:, None], C * sc[None, :]
    Ac, Bc, Cc = _controllable(Ab, Bb, Cb)
    Ao, Co, Bo = _controllable(Ac.T, Cc.T, Bc.T)
    return Ao.T, Bo.T, Co.T


def relative_degree(A: np.ndarray, b: np.ndarray, c: np.ndarray) -> int | None:
    """The smallest ``k >= 1`` with ``c A^(k-1) b != 0`` (relative to the sizes of the
    factors), or ``None`` for a zero transfer function."""
    n = A.shape[0]
    v = np.ravel(b).astype(float)
    cn = np.linalg.norm(c)
    for k in range(1, n + 1):
        if abs(c @ v) > RANK_TOL * cn * np.linalg.norm(v):
            return k
        v = A @ v
    return None


def invariant_zeros(A: np.ndarray, b: np.ndarray, c: np.ndarray, d: float = 0.0
                    ) -> np.ndarray:
    """Zeros of a minimal SISO system: the eigenvalues of its zero dynamics.

    With ``d != 0`` they are the eigenvalues of ``A - b c / d``. Otherwise, with relative
    degree ``k`` (``c A^j b = 0`` for ``j < k - 1``), the output and its first ``k - 1``
    derivatives vanish on the kernel ``N`` of ``[c; c A; ...; c A^(k-1)]`` (dimension
    ``n - k``), which the zeroing feedback ``P = I - b (c A^(k-1) b)^-1 c A^(k-1)`` leaves
    invariant: the zeros are the eigenvalues of ``N^T P A N``. This has no infinite
    eigenvalues to sort out, unlike the Rosenbrock pencil.
    """
    b = np.ravel(b).astype(float)
    c = np.ravel(c).astype(float)
    n = A.shape[0]
    if n == 0:
        return np.empty(0, dtype=complex)
    if d != 0.0:
        return np.linalg.eigvals(A - np.outer(b, c) / d).astype(complex)
    k = relative_degree(A, b, c)
    if k is None:
        return np.empty(0, dtype=complex)
    rows = [c]
    for _ in range(k - 1):
        rows.append(rows[-1] @ A)
    O = np.array(rows)
    cak = rows[-1]
    P = np.eye(n) - np.outer(b, cak) / (cak @ b)
    N = scipy.linalg.null_space(O) if k < n else np.zeros((n, 0))
    if N.shape[1] == 0:
        return np.empty(0, dtype=complex)
    return np.linalg.eigvals(N.T @ P @ A @ N).astype(complex)


def _result(Am, bm, cm, d, poles, input, output, dc) -> TransferAnalysis:
    zeros = invariant_zeros(Am, bm, cm, d)
    nmp = bool(np.any(zeros.real > NMP_TOL * np.abs(zeros)))
    return TransferAnalysis(input, output, sort_complex(poles), sort_complex(zeros), dc, nmp,
                            Am.shape[0])


def analyze_pair(A: np.ndarray, b: np.ndarray, c: np.ndarray, d: float = 0.0,
                 input: str = "u", output: str = "y") -> TransferAnalysis:
    """Poles, zeros, DC gain and minimum-phase flag of ``c (s I - A)^-1 b + d`` (any
    first-order system; the DC gain is taken to exist when no pole is within
    ``sqrt(eps)`` of zero relative to the largest)."""
    Am, bm, cm = minimal_realization(A, b, c)
    poles = np.linalg.eigvals(Am) if Am.size else np.empty(0, dtype=complex)
    scale = float(np.max(np.abs(poles))) if len(poles) else 1.0
    if len(poles) == 0:
        dc = float(d)
    elif np.min(np.abs(poles)) > 1e-7 * scale:
        dc = float(d - cm[0] @ np.linalg.solve(Am, bm[:, 0]))
    else:
        dc = None
    return _result(Am, bm[:, 0], cm[0], d, poles, input, output, dc)


def mechanical_pair(M: np.ndarray, Dq: np.ndarray, K: np.ndarray, b: np.ndarray,
                    c: np.ndarray, input: str = "u", output: str = "y") -> TransferAnalysis:
    """Poles, zeros and DC gain of ``c^T (M s^2 + Dq s + K)^-1 b`` (a position output).

    The rigid-body motions (the null space ``R`` of ``K``, with ``Dq R = 0``) are split off
    exactly: in the coordinates ``Q = R a + E e`` with ``E`` spanning the M-orthogonal
    complement of ``R`` the two parts decouple, so

        G(s) = g_r / s^2 + c_E^T (M_E s^2 + D_E s + K_E)^-1 b_E,
        g_r = c^T R (R^T M R)^-1 R^T b.

    The pair has a double pole at zero when ``g_r != 0``; otherwise its DC gain is that of
    the elastic part, ``c_E^T K_E^-1 b_E``. The elastic part (no pole at zero) is reduced
    by the staircase of :func:`minimal_realization`.

    Parameters
    ----------
    M, Dq, K : ndarray, shape (m, m)
        Mass, damping and stiffness of the second-order form (symmetric; M positive
        definite, K and Dq positive semi-definite).
    b : ndarray, shape (m,)
        Generalized forces per unit input.
    c : ndarray, shape (m,)
        Output per unit coordinate.
    """
    b = np.ravel(b).astype(float)
    c = np.ravel(c).astype(float)
    w2, V = scipy.linalg.eigh(K, M)           # M-orthonormal: V^T M V = I
    rigid = w2 <= 1e-9 * max(float(np.max(np.abs(w2))), 1e-300)
    R, E = V[:, rigid], V[:, ~rigid]
    g_r = float((c @ R) @ (R.T @ b))          # R^T M R = I
    size = np.linalg.norm(c @ V) * np.linalg.norm(V.T @ b)
    has_rigid = abs(g_r) > RANK_TOL * max(size, 1e-300)
    k = E.shape[1]
    KE = E.T @ K @ E
    DE = E.T @ Dq @ E
    A = np.zeros((2 * k, 2 * k))
    A[:k, k:] = np.eye(k)
    A[k:, :k] = -KE                            # E^T M E = I
    A[k:, k:] = -DE
    bf = np.concatenate([np.zeros(k), E.T @ b])
    cf = np.concatenate([E.T @ c, np.zeros(k)])
    Am, bm, cm = minimal_realization(A, bf, cf) if k else (A, bf[:, None], cf[None, :])
    poles = np.linalg.eigvals(Am) if Am.size else np.empty(0, dtype=complex)
    if has_rigid:
        r = Am.shape[0]
        Ar = np.zeros((r + 2, r + 2))
        Ar[:r, :r] = Am
        Ar[r, r + 1] = 1.0
        Am = Ar
        bm = np.concatenate([bm[:, 0], [0.0, 1.0]])[:, None]
        cm = np.concatenate([cm[0], [g_r, 0.0]])[None, :]
        dc = None
        poles = np.concatenate([poles, [0.0, 0.0]])   # the double integrator, exactly
    else:
        dc = float((E.T @ c) @ np.linalg.solve(KE, E.T @ b)) if k else 0.0
    return _result(Am, bm[:, 0], cm[0], 0.0, poles, input, output, dc)


def transfer(model, inp: str, out: str) -> TransferAnalysis:
    """:func:`mechanical_pair` for one named input/output pair of a
    :class:`~flexrun.analysis.linearize.LinearModel`."""
    s = model.select([inp], [out])
    return mechanical_pair(s.M, s.Dq, s.K, s.B_Q[:, 0], s.C_Q[0], inp, out)
