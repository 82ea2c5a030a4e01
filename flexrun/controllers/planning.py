"""Rest-to-rest path planning: a link path that leaves the elastic motion at rest.

A flexible chain whose link angles follow a point-to-point reference ``theta_d(t)``
exactly is left ringing when the reference stops at ``t_d``: the hubs are then held, so
only the modal damping removes that energy, and any feedback that removes it faster moves
the hubs away from the reference, from which a slow loop recovers slowly.
:func:`plan_rest_to_rest` shapes the path instead (feedforward, like input shaping):

    theta*(t) = B(t) + sum_k a_k phi_k(t / T),        T = t_d + extend
    B(t)      = theta_0 + (theta_f - theta_0) S(t / T),
    S(s)      = 126 s^5 - 420 s^6 + 540 s^7 - 315 s^8 + 70 s^9
    phi_k(s)  = s^5 (1 - s)^5 P_k(2 s - 1)             (P_k Legendre, k < m, per link)

so ``theta*`` goes from ``theta_0`` to ``theta_f`` in ``T`` with its first four
derivatives zero at both ends (so the planned torque, which involves the fourth, starts
and ends at zero and is continuous), with the coefficients ``a`` chosen so that the
slowest elastic modes it drives are at rest at ``T``, and among those paths the one of
least deviation from the reference,

    int |theta* - theta_d|^2 + w_a |theta*_dd - theta_d_dd|^2 dt

(``w_a`` [s^4], default 0, trades deviation for smaller accelerations, and so torques).
``extend`` gives the plan time beyond ``t_d``: as with input shaping, arriving without
vibration takes about half a period of the softest mode more, and without it the path has
to deviate much further (measured in docs/controllers.md).

Elastic motion along a prescribed path (the rotor inertia sits on the rotor angles alone,
so they enter neither row below):

    M_qq q_dd = -(M_q,theta theta_dd + h_q + K_w q + D q_dot)      modal rows
    k_s,j delta_j = (M Q_dd + h)_theta_j                           link row, flexible joint j
    tau = (M Q_dd + h + K Q + D Q_dot)_actuated                     the torque that does it

with ``M``, ``h`` the chain's mass matrix and velocity terms at the planned state. The modal
rows are integrated with RK4 (compiled: :func:`flexrun.models._kernels.path_motion`); "at rest"
means zero energy in the ``rest_modes`` slowest normal modes of the modal rows with the
hubs clamped at ``theta_f``. The conditions are met by a minimum-norm Newton iteration that
starts from the Jacobian of that linearisation (exact for its linear part) and improves it
by Broyden updates, with backtracking.

Pure functions on a :class:`~flexrun.models.chain.Chain`; no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import Polynomial
from numpy.polynomial.legendre import Legendre

from flexrun.controllers._plan_kernels import COMPILED as PLAN_KERNELS_COMPILED
from flexrun.controllers._plan_kernels import kernels as plan_kernels
from flexrun.models._jit import kernels

__all__ = ["PlannedPath", "plan_rest_to_rest", "path_basis", "elastic_motion"]


@dataclass(frozen=True)
class PlannedPath:
    """A planned path and the motion along it, on a uniform grid over ``[0, T]``.

    Attributes
    ----------
    t : ndarray, shape (N + 1,)
        Grid times [s].
    theta, theta_dot, theta_dd, theta_ddd : ndarray, shape (N + 1, n)
        Planned link angles and their first three derivatives [rad, /s, /s^2, /s^3].
    q, q_dot, q_dd : ndarray, shape (N + 1, n * n_m)
        Modal coordinates along the path and their rates.
    delta, delta_dot : ndarray, shape (N + 1, n_flex)
        Joint deflections of the flexible joints [rad] and their rates.
    tau : ndarray, shape (N + 1, n)
        Joint torques that drive the chain along the path [N m].
    coefficients : ndarray, shape (n, m)
        ``a`` of the correction to the base path B [rad].
    iterations : int
        Newton iterations taken.
    residual : float
        Energy left in the planned modes at T, relative to what the base path B leaves.
    converged : bool
        ``residual`` below the requested tolerance.
    max_deviation : ndarray, shape (n,)
        ``max_t |theta* - theta_d|`` per link [rad].
    rest_frequencies : ndarray, shape (rest_modes,)
        Clamped-hub frequencies of the modes brought to rest [rad/s].
    """

    t: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    theta_dd: np.ndarray
    theta_ddd: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    q_dd: np.ndarray
    delta: np.ndarray
    delta_dot: np.ndarray
    tau: np.ndarray
    coefficients: np.ndarray
    iterations: int
    residual: float
    converged: bool
    max_deviation: np.ndarray
    rest_frequencies: np.ndarray

    @property
    def e(self) -> np.ndarray:
        """Elastic coordinates ``(q, delta)`` along the path, shape (N + 1, n_e)."""
        return np.hstack([self.q, self.delta])

    @property
    def e_dot(self) -> np.ndarray:
        """Their rates, shape (N + 1, n_e)."""
        return np.hstack([self.q_dot, self.delta_dot])


#: Bases already evaluated, by (m, order, the points).
_BASES: dict[tuple, np.ndarray] = {}


def path_basis(m: int, s: np.ndarray, order: int = 3) -> np.ndarray:
    """The correction basis ``phi_k(s) = s^5 (1 - s)^5 P_k(2 s - 1)``, k < m, and its
    derivatives in s up to ``order``, at the points s in [0, 1].

    Evaluated as the product of the window and the Legendre polynomial (Leibniz rule): the
    expanded monomials have coefficients of 1e7 at m = 8 and lose digits to cancellation.
    Each function is scaled to a maximum of about 1 on [0, 1].

    Returns
    -------
    ndarray, shape (order + 1, len(s), m)
    """
    s = np.asarray(s, float)
    key = (int(m), int(order), s.tobytes())
    hit = _BASES.get(key)
    if hit is not None:
        return hit.copy()
    window = Polynomial([0, 0, 0, 0, 0, 1]) * Polynomial([1, -1]) ** 5
    w = [window.deriv(j)(s) if j else window(s) for j in range(order + 1)]
    out = np.zeros((order + 1, len(s), m))
    grid = np.linspace(0.0, 1.0, 201)
    for k in range(m):
        leg = Legendre.basis(k, domain=[0, 1])
        scale = 1.0 / np.max(np.abs(window(grid) * leg(grid)))
        p = [leg.deriv(j)(s) if j else leg(s) for j in range(order + 1)]
        for d in range(order + 1):
            out[d, :, k] = scale * sum(math.comb(d, j) * w[j] * p[d - j] for j in range(d + 1))
    if len(_BASES) >= 8:                  # the plans of a sweep share their grid
        _BASES.pop(next(iter(_BASES)))
    _BASES[key] = out
    return out.copy()


#: The base path's S(s) and its derivatives, by the points.
_NONICS: dict[bytes, tuple[np.ndarray, ...]] = {}


def _nonic(s: np.ndarray) -> tuple[np.ndarray, ...]:
    """``S(s) = 126 s^5 - 420 s^6 + 540 s^7 - 315 s^8 + 70 s^9`` and its first three
    derivatives in s at the points s (the base path's shape; kept for the last 8 grids, which
    the plans of a sweep share). Read-only arrays."""
    key = s.tobytes()
    hit = _NONICS.get(key)
    if hit is not None:
        return hit
    nonic = Polynomial([0, 0, 0, 0, 0, 126, -420, 540, -315, 70])
    out = tuple(nonic.deriv(d)(s) for d in range(4))
    for a in out:
        a.flags.writeable = False
    if len(_NONICS) >= 8:
        _NONICS.pop(next(iter(_NONICS)))
    _NONICS[key] = out
    return out


class _Layout:
    """Index arrays of the chain's coordinates used by the planner."""

    def __init__(self, chain):
        n, nd = chain.n, chain.n_dof
        self.n, self.nd = n, nd
        self.i_theta = np.asarray(chain.i_theta)
        self.i_q = np.arange(chain.n_flex + n, nd)
        self.flex = np.nonzero(chain.flexible)[0]
        self.i_alpha_flex = np.asarray(chain.i_alpha)[self.flex]
        self.i_act = np.asarray(chain.i_actuated)
        self.K_w = np.asarray(chain.K_w, float)
        self.D_q = np.asarray(chain.D, float)[self.i_q]
        self.ks = np.array([chain.params.joints[j].ks for j in self.flex])
        self.P = chain.kernel_params

    def state(self, theta, theta_dot, q, q_dot):
        """``(Q, Q_dot)`` with the rotors turning with their links."""
        Q = np.zeros(self.nd)
        Qd = np.zeros(self.nd)
        Q[self.i_theta] = theta
        Qd[self.i_theta] = theta_dot
        Q[self.i_alpha_flex] = theta[self.flex]
        Qd[self.i_alpha_flex] = theta_dot[self.flex]
        Q[self.i_q] = q
        Qd[self.i_q] = q_dot
        return Q, Qd


def elastic_motion(chain, t_half: np.ndarray, theta: np.ndarray, theta_dot: np.ndarray,
                   theta_dd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Modal motion driven by a prescribed link path, from rest (RK4).

    Parameters
    ----------
    chain : Chain
    t_half : ndarray, shape (2 N + 1,)
        Uniform grid at half the integration step (the RK4 midpoints).
    theta, theta_dot, theta_dd : ndarray, shape (2 N + 1, n)
        The path on that grid.

    Returns
    -------
    q, q_dot, q_dd : ndarray, shape (N + 1, n * n_m)
        At the full steps (every other point of ``t_half``).
    """
    lay = _Layout(chain)
    idx = np.concatenate([lay.i_theta, lay.i_q, lay.i_alpha_flex, lay.flex])
    return kernels.path_motion(lay.P, theta, theta_dot, theta_dd, 2.0 * (t_half[1] - t_half[0]),
                               lay.K_w, lay.D_q, idx)


def _simpson_weights(t: np.ndarray) -> np.ndarray:
    """Simpson quadrature weights on a uniform grid with an odd number of points."""
    w = np.ones(len(t))
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    return w * (t[1] - t[0]) / 3.0


def _clamped_modes(chain, lay: _Layout, theta_f: np.ndarray):
    """The modal rows linearised with the hubs clamped at rest at ``theta_f``.

    Returns ``M0`` (the chain's mass matrix there), ``A`` (the state matrix of
    ``(q, q_dot)``), and the normal modes ``K_w phi = omega^2 M_qq phi``,
    ``Phi^T M_qq Phi = I``: ``omega`` ascending and ``Phi``.
    """
    zero = np.zeros(lay.n)
    Q0, _ = lay.state(theta_f, zero, np.zeros(len(lay.i_q)), np.zeros(len(lay.i_q)))
    M0 = np.asarray(chain.mass_matrix(Q0))
    Mqq = M0[np.ix_(lay.i_q, lay.i_q)]
    nq = len(lay.i_q)
    A = np.zeros((2 * nq, 2 * nq))
    A[:nq, nq:] = np.eye(nq)
    A[nq:, :nq] = -np.linalg.solve(Mqq, np.diag(lay.K_w))
    A[nq:, nq:] = -np.linalg.solve(Mqq, np.diag(lay.D_q))
    Lc = np.linalg.cholesky(Mqq)
    w2, Y = np.linalg.eigh(np.linalg.solve(Lc, np.linalg.solve(Lc, np.diag(lay.K_w)).T))
    return M0, A, np.sqrt(np.maximum(w2, 0.0)), np.linalg.solve(Lc.T, Y)


def _final_sensitivity(chain, lay: _Layout, theta_f: np.ndarray, t_half: np.ndarray,
                       phi2: np.ndarray, clamped=None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The modal rows linearised with the hubs clamped at ``theta_f``: final states for
    given link-acceleration histories, and the map to normal-mode energy coordinates.

    Parameters
    ----------
    phi2 : ndarray, shape (2 N + 1, m)
        The m correction functions' accelerations on ``t_half`` [rad/s^2]; history
        ``i m + k`` moves link i along function k, the other links not at all.
    clamped : tuple, optional
        :func:`_clamped_modes` at ``theta_f``, when the caller has it.

    Returns
    -------
    X : ndarray, shape (2 n_q, n m)
        ``(q, q_dot)`` at the end of ``t_half`` for each history, from rest.
    L : ndarray, shape (2 n_q, 2 n_q)
        Rows ``(omega_k eta_k, eta_dot_k)`` of the normal modes, slowest first, so that
        ``|L x|^2 / 2`` is the elastic energy of the state x.
    omega : ndarray, shape (n_q,)
        Their frequencies [rad/s], ascending.
    """
    M0, A, om, Phi = clamped if clamped is not None else _clamped_modes(chain, lay, theta_f)
    iq = lay.i_q
    Mqq = M0[np.ix_(iq, iq)]
    nq = len(iq)
    Bu = np.zeros((2 * nq, lay.n))
    Bu[nq:] = -np.linalg.solve(Mqq, M0[np.ix_(iq, lay.i_theta)])
    # x(T) = int_0^T V exp(lam (T - s)) V^-1 B u(s) ds  (Simpson on the half grid)
    lam, V = np.linalg.eig(A)
    Vi_B = np.linalg.solve(V, Bu.astype(complex))
    kern = np.exp(np.outer(t_half[-1] - t_half, lam)) * _simpson_weights(t_half)[:, None]
    X = np.real(V @ _quadrature(kern, Vi_B, phi2))
    to_eta = Phi.T @ Mqq                             # eta = Phi^T M_qq q
    L = np.zeros((2 * nq, 2 * nq))
    L[0::2, :nq] = om[:, None] * to_eta
    L[1::2, nq:] = to_eta
    return X, L, om


def _quadrature(kern: np.ndarray, Vi_B: np.ndarray, phi2: np.ndarray) -> np.ndarray:
    """``einsum("sm,mn,snk->mk", kern, Vi_B, inputs)`` for the block inputs of
    :func:`_final_sensitivity` (link n's histories on its own m columns), shape
    (2 n_q, n m): compiled without the zero blocks, the same sums in the same order
    (:mod:`flexrun.controllers._plan_kernels`); through einsum when a term is not finite
    or nothing is compiled."""
    n, m = Vi_B.shape[1], phi2.shape[1]
    if PLAN_KERNELS_COMPILED and np.isfinite(kern).all() and np.isfinite(Vi_B).all():
        out = np.empty((kern.shape[1], n * m), complex)
        plan_kernels.final_sums(np.ascontiguousarray(kern), np.ascontiguousarray(Vi_B),
                                np.ascontiguousarray(phi2, dtype=float), out)
        return out
    inputs = np.zeros((len(phi2), n, n * m))         # column i m + k: a[i, k]
    for i in range(n):
        inputs[:, i, i * m:(i + 1) * m] = phi2
    return np.einsum("sm,mn,snk->mk", kern, Vi_B, inputs)


def plan_rest_to_rest(chain, reference, *, extend: float = 0.5, n_basis: int = 8,
                      rest_modes: int | None = None, dt: float = 1e-3, tol: float = 1e-8,
                      max_iter: int = 30, rcond: float = 1e-6,
                      accel_weight: float = 0.0) -> PlannedPath:
    """Plan the least-deviation link path that leaves the slowest modes at rest.

    Parameters
    ----------
    chain : Chain
    reference : Quintic or compatible
        ``t_d`` [s] and ``__call__(t) -> (theta_d, theta_dot_d, theta_dd_d)`` (arrays of
        shape ``t.shape + (n,)``), at rest at 0 and after ``t_d``.
    extend : float
        Time the plan may take beyond ``t_d`` [s] (>= 0).
    n_basis : int
        Correction functions per link (m); ``n m >= 2 rest_modes``.
    rest_modes : int, optional
        Number of the slowest clamped-hub normal modes brought to rest (default n, one per
        link; the faster ones are left to feedback).
    dt : float
        Grid step [s].
    tol : float
        Converged when the energy left in those modes at the end is below ``tol`` times
        that left by the base path B.
    max_iter : int
    rcond : float
        Directions of the Jacobian below ``rcond`` of its largest singular value are not
        corrected (they would need huge paths).
    accel_weight : float
        ``w_a`` [s^4] of the deviation measure (module docstring); 0: deviation of the
        angles alone.

    Returns
    -------
    PlannedPath
        On the grid ``0, dt, ..., t_d + extend`` (``dt`` rounded to fit).

    Raises
    ------
    ValueError
        For too few basis functions, more rest modes than the chain has, or a negative
        extension or weight.
    """
    lay = _Layout(chain)
    n, nq = lay.n, len(lay.i_q)
    n_rest = n if rest_modes is None else int(rest_modes)
    if not 1 <= n_rest <= nq:
        raise ValueError(f"rest_modes must be between 1 and {nq}, got {n_rest}")
    if n * n_basis < 2 * n_rest:
        raise ValueError(f"{n_basis} basis functions per link cannot bring {n_rest} modes "
                         f"to rest with {n} links; use at least {-(-2 * n_rest // n)}")
    if extend < 0:
        raise ValueError(f"extend must be >= 0, got {extend}")
    if accel_weight < 0:
        raise ValueError(f"accel_weight must be >= 0, got {accel_weight}")
    T = float(reference.t_d) + float(extend)
    N = max(2, int(np.ceil(T / dt - 1e-9)))
    theta_f = np.asarray(reference(np.array([T]))[0][0], float)
    # RK4 substeps: the clamped modal rows are stiffer than the free chain (and modal
    # damping of light modes gives large real eigenvalues); |lambda| h <= 2 keeps them in
    # RK4's stability region (2.78 on the real axis, 2.83 on the imaginary) with a margin
    clamped = _clamped_modes(chain, lay, theta_f)
    lam_max = float(np.max(np.abs(np.linalg.eigvals(clamped[1]))))
    sub = max(1, int(np.ceil(T / N * lam_max / 2.0 - 1e-9)))
    t_half = np.linspace(0.0, T, 2 * N * sub + 1)    # RK4 midpoints included
    s = t_half / T
    theta_d, _, acc_d = (np.asarray(a, float) for a in reference(t_half))
    key = _plan_key(lay.P, t_half, theta_d, acc_d, n_basis, n_rest, tol, max_iter, rcond,
                    accel_weight)
    hit = _PLANS.get(key)
    if hit is not None:
        return hit
    start, span = theta_d[0], theta_d[-1] - theta_d[0]
    phi = [b / T**d for d, b in enumerate(path_basis(n_basis, s))]   # d-th derivative in t
    base = [start * (d == 0) + np.outer(S_d, span) / T**d for d, S_d in enumerate(_nonic(s))]
    c0 = base[0] - theta_d                           # the base path's deviation
    c0_dd = base[2] - acc_d

    X, L, om = _final_sensitivity(chain, lay, theta_d[-1], t_half, phi[2],
                                  clamped if np.array_equal(theta_d[-1], theta_f) else None)
    L = L[:2 * n_rest]
    G = L @ X                                        # Jacobian of the residual g in a
    w = _simpson_weights(t_half)
    def inner(f, g):                                 # int f g + w_a f'' g'' dt, per column
        return f[0].T @ (w[:, None] * g[0]) + accel_weight * f[1].T @ (w[:, None] * g[1])

    Wb = inner((phi[0], phi[2]), (phi[0], phi[2]))   # Gram matrix of the basis
    W = np.kron(np.eye(n), Wb)
    Lw = np.linalg.cholesky(W)

    def min_norm_step(G):
        """``T`` such that ``-T g`` is the least-W-norm step zeroing the linearised g."""
        U, sv, Vt = np.linalg.svd(np.linalg.solve(Lw, G.T).T, full_matrices=False)
        keep = sv > rcond * sv[0]
        return np.linalg.solve(Lw.T, Vt[keep].T @ ((U[:, keep] / sv[keep]).T))

    def residual(a):
        th, thd, thdd = (base[d] + phi[d] @ a.T for d in range(3))
        q, qd, qdd = elastic_motion(chain, t_half, th, thd, thdd)
        return L @ np.concatenate([q[-1], qd[-1]]), (th, thd, thdd, q, qd, qdd)

    def fd_jacobian(a, g):
        """Forward-difference Jacobian of the residual (one modal run per coefficient)."""
        eps = 1e-6 * max(1.0, float(np.max(np.abs(a))))
        cols = []
        for j in range(a.size):
            da = np.zeros(a.size)
            da[j] = eps
            cols.append((residual(a + da.reshape(a.shape))[0] - g) / eps)
        return np.column_stack(cols)

    # start from the basis' best fit of -c0: from there, steps of least W-norm give the
    # least deviation |c0 + phi a|_W (c0 + phi a0 is W-orthogonal to the basis)
    a = -np.linalg.solve(Wb, inner((phi[0], phi[2]), (c0, c0_dd))).T   # (n, m)
    g, sim = residual(a)
    e0 = float(g @ g)
    rel = 1.0 if e0 > 0 else 0.0                     # a path that excites nothing is done

    fresh = False                       # is G the Jacobian at the current a?
    it = 0
    while it < max_iter and rel >= tol:
        it += 1
        step = -(min_norm_step(G) @ g)
        for _ in range(8):              # backtrack while the residual grows
            g_new, sim_new = residual(a + step.reshape(n, n_basis))
            if g_new @ g_new < g @ g:   # False for NaN too
                break
            step = 0.5 * step
        else:
            if fresh:
                break                   # no descent even along Newton's step: stop
            G, fresh = fd_jacobian(a, g), True
            continue
        Ws = W @ step                   # Broyden update (secant in the W inner product)
        G = G + np.outer(g_new - g - G @ step, Ws) / float(step @ Ws)
        fresh = False
        a = a + step.reshape(n, n_basis)
        g, sim = g_new, sim_new
        rel = float(g @ g) / e0
    out = slice(None, None, 2 * sub)                  # the grid of spacing T / N
    th, thd, thdd = (x[out] for x in sim[:3])
    thddd = (base[3] + phi[3] @ a.T)[out]
    q, qd, qdd = (x[::sub] for x in sim[3:])
    t = t_half[out]
    delta, delta_dot, tau = _joint_motion(chain, lay, t, th, thd, thdd, q, qd, qdd)
    plan = PlannedPath(t=t, theta=th, theta_dot=thd, theta_dd=thdd, theta_ddd=thddd, q=q,
                       q_dot=qd, q_dd=qdd, delta=delta, delta_dot=delta_dot, tau=tau,
                       coefficients=a, iterations=it, residual=rel, converged=rel < tol,
                       max_deviation=np.max(np.abs(c0 + phi[0] @ a.T), axis=0),
                       rest_frequencies=om[:n_rest])
    while len(_PLANS) >= _PLANS_MAX:
        _PLANS.pop(next(iter(_PLANS)))
    _PLANS[key] = plan
    return plan


#: Plans already made, by :func:`_plan_key`: sweep points (or runs in one process) that
#: differ only in what the plan does not depend on (gains, weights of the fast part, the
#: horizon) plan once.
_PLANS: dict[bytes, PlannedPath] = {}
_PLANS_MAX = 32


def _plan_key(P, t_half, theta_d, acc_d, *options) -> bytes:
    """Digest of everything a plan depends on: the chain's model data (the kernels' flat
    arrays, which hold M0, K, D and the mode shapes), the reference on the plan's grid, and
    the planner's options."""
    import hashlib

    prm, ix, _ = kernels.prepare(P)
    d = hashlib.sha1()
    for a in (prm, ix, t_half, theta_d, acc_d):
        d.update(np.ascontiguousarray(a).tobytes())
    d.update(repr(tuple(float(o) for o in options)).encode())
    return d.digest()


def _joint_motion(chain, lay: _Layout, t, th, thd, thdd, q, qd, qdd):
    """Joint deflections, their rates and the torques along a planned path (module
    docstring); ``delta_ddot`` by finite differences on the grid."""
    N1, nf = len(t), len(lay.flex)
    rows = lay.i_theta[lay.flex]
    Q = np.zeros((N1, lay.nd))              # the rotors turning with their links
    Qd = np.zeros((N1, lay.nd))
    Q[:, lay.i_theta], Qd[:, lay.i_theta] = th, thd
    Q[:, lay.i_alpha_flex], Qd[:, lay.i_alpha_flex] = th[:, lay.flex], thd[:, lay.flex]
    Q[:, lay.i_q], Qd[:, lay.i_q] = q, qd
    M, h = kernels.mass_bias_rows(Q, Qd, lay.P)
    Qdd = np.zeros((N1, lay.nd))
    Qdd[:, lay.i_theta], Qdd[:, lay.i_q] = thdd, qdd
    gen = np.einsum("kab,kb->ka", M, Qdd) + h   # M Q_dd + h without the rotor accelerations
    Mal = M[:, :, lay.i_alpha_flex]           # M[:, alpha_flex]
    delta = gen[:, rows] / lay.ks if nf else np.zeros((N1, 0))
    delta_dot = np.gradient(delta, t, axis=0, edge_order=2)
    delta_dd = np.gradient(delta_dot, t, axis=0, edge_order=2)
    # the full equations of motion with the rotors at theta + delta: M Q_dd + h + K Q +
    # D Q_dot, of which the actuated rows are the torques (the others vanish by construction)
    Q = np.zeros((N1, lay.nd))
    Qd = np.zeros((N1, lay.nd))
    Q[:, lay.i_theta], Qd[:, lay.i_theta] = th, thd
    Q[:, lay.i_q], Qd[:, lay.i_q] = q, qd
    Q[:, lay.i_alpha_flex] = th[:, lay.flex] + delta
    Qd[:, lay.i_alpha_flex] = thd[:, lay.flex] + delta_dot
    alpha_dd = thdd[:, lay.flex] + delta_dd
    full = (gen + np.einsum("kan,kn->ka", Mal, alpha_dd) + Q @ np.asarray(chain.K, float).T
            + np.asarray(chain.D, float) * Qd)
    return delta, delta_dot, full[:, lay.i_act]
