"""Linear models for control design: the fast subsystem, the full linearisation, LQR.

About a configuration at rest (without gravity any configuration is an equilibrium) the chain
``M(Q) Q_dd = B tau - K Q - D Q_dot - h`` linearises to ``M0 Q_dd + D Q_dot + K Q = B tau``
with ``M0 = M(Q0)``. The stiffness acts only on the *elastic coordinates*

    e = (q_11 .. q_n,nm,  delta_j = alpha_j - theta_j for each flexible joint j),

so the dynamics of ``(e, e_dot)`` form a closed subsystem: the rigid angles theta enter
neither the stiffness nor the damping. This is the *complete fast subsystem* of
docs/model.md, section 7 (for all-flexible joints it equals ``q_dd = -H22 K_w q + H21 K_s
delta - H22 D q_dot``, ``delta_dd = H12 K_w q - (J^-1 + H11) K_s delta + H12 D q_dot +
J^-1 tau``, with ``H = M(theta, q)^-1`` on the link coordinates); with rigid joints e is
``q`` alone.

It is formed here without partitioning H: with ``Q = T_theta theta + T_e e`` and
``e = S Q``, ``e_dd = S M0^-1 (B tau - K T_e e - D T_e e_dot)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexrun.errors import ConfigError

__all__ = ["ElasticCoordinates", "elastic_coordinates", "fast_subsystem", "full_linearization",
           "equilibrium_linearization", "lqr_gain", "rest_configuration", "max_real",
           "controller_gain"]


@dataclass(frozen=True)
class ElasticCoordinates:
    """Maps between the chain's coordinates Q and (theta, e).

    Attributes
    ----------
    S : ndarray, shape (n_e, n_dof)
        ``e = S Q``.
    T_e : ndarray, shape (n_dof, n_e)
        Columns of Q along e (theta fixed).
    T_theta : ndarray, shape (n_dof, n)
        Columns of Q along theta (e fixed): a flexible joint's rotor turns with its link.
    n_q : int
        Number of modal coordinates (the first ``n_q`` entries of e); the rest are the
        joint deflections of the flexible joints, in joint order.
    """

    S: np.ndarray
    T_e: np.ndarray
    T_theta: np.ndarray
    n_q: int

    @property
    def n_e(self) -> int:
        return self.S.shape[0]


def elastic_coordinates(chain) -> ElasticCoordinates:
    """The elastic coordinates ``e = (q, delta_flex)`` of ``chain``."""
    n, nd = chain.n, chain.n_dof
    n_q = n * chain.n_modes
    q0 = chain.n_flex + n
    flex = np.nonzero(chain.flexible)[0]
    n_e = n_q + len(flex)
    S = np.zeros((n_e, nd))
    T_e = np.zeros((nd, n_e))
    T_theta = np.zeros((nd, n))
    S[np.arange(n_q), q0 + np.arange(n_q)] = 1.0
    T_e[q0 + np.arange(n_q), np.arange(n_q)] = 1.0
    for k, j in enumerate(flex):
        S[n_q + k, chain.i_alpha[j]] = 1.0
        S[n_q + k, chain.i_theta[j]] = -1.0
        T_e[chain.i_alpha[j], n_q + k] = 1.0
    T_theta[chain.i_theta, np.arange(n)] = 1.0
    T_theta[chain.i_alpha[flex], flex] = 1.0
    return ElasticCoordinates(S, T_e, T_theta, n_q)


def rest_configuration(chain, theta: np.ndarray) -> np.ndarray:
    """Q with link angles ``theta``, rotors aligned (no joint deflection) and q = 0."""
    Q = np.zeros(chain.n_dof)
    Q[chain.i_theta] = theta
    f = chain.flexible
    Q[chain.i_alpha[f]] = np.asarray(theta, float)[f]
    return Q


def fast_subsystem(chain, Q0: np.ndarray, coords: ElasticCoordinates | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The complete fast subsystem about ``Q0``.

    Parameters
    ----------
    chain : Chain
    Q0 : ndarray, shape (n_dof,)
        Configuration (its rates are taken as zero).

    Returns
    -------
    A : ndarray, shape (2 n_e, 2 n_e)
        State matrix of ``z = (e, e_dot)``.
    B : ndarray, shape (2 n_e, n)
        Input matrix for the joint torques [N m].
    """
    c = coords or elastic_coordinates(chain)
    Minv = np.linalg.inv(chain.mass_matrix(Q0))
    SM = c.S @ Minv
    ne = c.n_e
    A = np.zeros((2 * ne, 2 * ne))
    A[:ne, ne:] = np.eye(ne)
    A[ne:, :ne] = -SM @ chain.K @ c.T_e
    A[ne:, ne:] = -SM @ (chain.D[:, None] * c.T_e)
    B = np.zeros((2 * ne, chain.n))
    B[ne:] = SM @ chain.B
    return A, B


def full_linearization(chain, Q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of the complete linearisation about rest at ``Q0``: state
    ``(Q, Q_dot)`` of size ``2 n_dof``, input tau (n,)."""
    nd = chain.n_dof
    Minv = np.linalg.inv(chain.mass_matrix(Q0))
    A = np.zeros((2 * nd, 2 * nd))
    A[:nd, nd:] = np.eye(nd)
    A[nd:, :nd] = -Minv @ chain.K
    A[nd:, nd:] = -Minv * chain.D[None, :]
    B = np.zeros((2 * nd, chain.n))
    B[nd:] = Minv @ chain.B
    return A, B


def equilibrium_linearization(chain, theta: np.ndarray
                              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The complete linearisation at link angles ``theta`` (n,) [rad], about its equilibrium.

    Without gravity :func:`full_linearization` about rest at :func:`rest_configuration`;
    with gravity (docs/model.md, section 14) about the static equilibrium ``Q*`` of
    :meth:`Chain.static_equilibrium` (links sagging, rotors turned against their springs),
    with the tangent stiffness there (elastic, spring and gravity), i.e. the model in
    deviations from ``(Q*, tau*)``.

    Parameters
    ----------
    chain : Chain
    theta : ndarray, shape (n,)
        Link angles [rad].

    Returns
    -------
    A : ndarray, shape (2 n_dof, 2 n_dof)
    B : ndarray, shape (2 n_dof, n)
    Q0 : ndarray, shape (n_dof,)
        The configuration linearised about.
    """
    if not getattr(chain, "has_gravity", False):
        Q0 = rest_configuration(chain, theta)
        A, B = full_linearization(chain, Q0)
        return A, B, Q0
    Q0, _ = chain.static_equilibrium(np.asarray(theta, float))
    A, B = full_linearization(chain, Q0)
    nd = chain.n_dof
    A[nd:, :nd] = -np.linalg.solve(chain.mass_matrix(Q0), chain.stiffness(Q0))
    return A, B, Q0


def controller_gain(controller, chain, x0: np.ndarray, t: float, h: float = 1e-6
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Central differences of ``controller.feedback(t, x)`` about the augmented state ``x0``.

    Parameters
    ----------
    controller : Controller
        A built controller (its ``feedback(t, x)`` is differentiated).
    chain : Chain
        The plant model the state belongs to.
    x0 : ndarray, shape (2 n_dof + 2,)
        The augmented state to differentiate about (its last two entries, the energy
        accumulators, are not differentiated).
    t : float
        Time [s].
    h : float
        Step of the central differences [state units].

    Returns
    -------
    F : ndarray, shape (n, 2 n_dof)
        ``d tau / d x`` [N m per state unit].
    tau0 : ndarray, shape (n,)
        The torque at ``x0`` [N m].
    """
    nd = chain.n_dof
    x0 = np.asarray(x0, dtype=float)
    F = np.zeros((chain.n, 2 * nd))
    for j in range(2 * nd):
        xp, xm = x0.copy(), x0.copy()
        xp[j] += h
        xm[j] -= h
        F[:, j] = (np.asarray(controller.feedback(t, xp), float)
                   - np.asarray(controller.feedback(t, xm), float)) / (2 * h)
    return F, np.asarray(controller.feedback(t, x0.copy()), float)


def max_real(eigs: np.ndarray) -> float:
    """Largest real part of a spectrum (the stability margin, negative when stable)."""
    return float(np.max(np.real(eigs))) if len(eigs) else float("-inf")


#: Gains already designed, keyed by the bytes of (A, B, Q, R): points of a sweep, or the
#: designs of one controller, that share a linearisation solve its Riccati equation once.
_LQR_CACHE: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
_LQR_CACHE_MAX = 256


def lqr_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
             q_field: str = "controller.Q") -> tuple[np.ndarray, np.ndarray]:
    """State-feedback gain ``K`` (u = -K x) of the continuous-time LQR.

    The computation of python-control's ``lqr`` without slycot (scipy's
    ``solve_continuous_are``, then ``K = R^-1 B^T X``), called directly: importing
    python-control costs 1-2 s of a cold start. Results are kept per distinct
    ``(A, B, Q, R)`` (the last 256).

    Returns
    -------
    K : ndarray, shape (m, n_x)
    eigs : ndarray, shape (n_x,)
        Closed-loop eigenvalues of ``A - B K``.

    Raises
    ------
    ConfigError
        With ``field = q_field`` when the Riccati equation has no stabilising solution
        (an unstabilisable pair, or a weight that leaves a mode on the imaginary axis
        unobserved), or when the result is not stable.
    """
    from scipy.linalg import solve_continuous_are  # lazy: scipy.linalg is a cold-start cost

    arrays = [np.ascontiguousarray(a, dtype=float) for a in (A, B, Q, R)]
    key = b"|".join(a.tobytes() + repr(a.shape).encode() for a in arrays)
    hit = _LQR_CACHE.get(key)
    if hit is not None:
        return hit[0].copy(), hit[1].copy()
    A, B, Q, R = arrays
    try:
        X = solve_continuous_are(A, B, Q, R)
        K = np.linalg.solve(R, B.T @ X)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        raise ConfigError(f"the LQR problem cannot be solved with these weights "
                          f"({type(exc).__name__}: {exc})", field=q_field) from None
    eigs = np.linalg.eigvals(A - B @ K)
    if not np.all(np.isfinite(K)) or max_real(eigs) >= 0:
        raise ConfigError(f"the LQR design is not stabilising (max real part of the closed "
                          f"loop {max_real(eigs):.3g} 1/s); weight every mode on the "
                          f"imaginary axis", field=q_field)
    while len(_LQR_CACHE) >= _LQR_CACHE_MAX:
        _LQR_CACHE.pop(next(iter(_LQR_CACHE)))
    _LQR_CACHE[key] = (K, eigs)
    return K.copy(), eigs.copy()
