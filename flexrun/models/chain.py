"""The general planar chain with flexible links and flexible or rigid joints.

The model is defined in docs/model.md, sections 1-4.

:class:`ChainParams` is the physical description (links, joints, payload, basis, modes);
:class:`Chain` is the assembled model: mode shapes, the constant matrices and the kernel
parameters, with the equations of motion as methods. No I/O here.

Coordinates, in this order (docs/model.md, section 2)::

    Q = (alpha of the flexible joints, theta_1..theta_n, q_11..q_1nm, q_21.., ...)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from flexrun.errors import ModelError, SlopeError
from flexrun.models import _kernels
from flexrun.models._jit import kernels
from flexrun.models.modes import LinkModes, TipBody, link_modes

__all__ = ["Link", "Joint", "Payload", "ChainParams", "Chain", "BASES", "KINEMATICS",
           "exact_quadrature_size"]

BASES = ("paper", "clamped-mass", "clamped-free")
#: The kinematics of docs/model.md, section 12 (``"linear"`` is the paper's).
KINEMATICS = ("linear", "second", "exact")
_KIN_CODE = {k: i for i, k in enumerate(KINEMATICS)}


def exact_quadrature_size(n_modes: int) -> tuple[int, int]:
    """``(elements, points per element)`` of the "exact" quadrature for n_modes per link.

    Chosen so that doubling the points changes no output by more than 1e-10 of its range:
    14-point Gauss-Legendre elements, one per five modes. Measured on the Model I
    bang-bang case over 5 s (docs/performance.md): doubling changes the tip deflection by
    4.6e-14 of its range with 3 modes and 1.5e-11 with 5 (``tests/models/
    test_kinematics_exact.py`` holds it below 1e-10).
    """
    return -(-n_modes // 5), 14


@dataclass(frozen=True)
class Link:
    """One uniform Euler-Bernoulli link.

    Attributes
    ----------
    length : float
        [m]
    rho : float
        Linear mass density [kg/m].
    EI : float
        Flexural rigidity [N m^2].
    damping : tuple of float
        Modal damping ``d_ij`` [N m s] per mode; the last value repeats for further modes.
    """

    length: float
    rho: float
    EI: float
    damping: tuple[float, ...] = (0.0,)

    @property
    def mass(self) -> float:
        return self.rho * self.length

    def damping_for(self, n_modes: int) -> np.ndarray:
        d = list(self.damping) or [0.0]
        return np.array([d[min(j, len(d) - 1)] for j in range(n_modes)], dtype=float)


@dataclass(frozen=True)
class Joint:
    """One joint with its rotor.

    Attributes
    ----------
    flexible : bool
        Flexible (torsional spring ``ks`` between rotor and link) or rigid.
    Ir : float
        Rotor inertia [kg m^2] on the motor side.
    G : float
        Gear ratio; the link-side rotor inertia is ``J = G^2 Ir``.
    ks : float
        Joint stiffness [N m/rad] (flexible joints only).
    hub_mass : float
        Point mass at the joint [kg] (ignored for joint 1, which does not move).
    """

    flexible: bool = False
    Ir: float = 0.0
    G: float = 1.0
    ks: float = 0.0
    hub_mass: float = 0.0

    @property
    def J(self) -> float:
        return self.G**2 * self.Ir


@dataclass(frozen=True)
class Payload:
    """Tip payload at the tip of the last link.

    Attributes
    ----------
    mass : float
        ``M_P`` [kg].
    inertia : float
        ``I_P``, rotational inertia about its own centre [kg m^2].
    """

    mass: float = 0.0
    inertia: float = 0.0


@dataclass(frozen=True)
class ChainParams:
    """Physical description of an n-link chain.

    Attributes
    ----------
    links : tuple of Link, length n
    joints : tuple of Joint, length n
    payload : Payload
    n_modes : int
        Modes per link (the same for every link), >= 1.
    basis : str
        ``"paper"`` (tip body = distal chain, default), ``"clamped-mass"`` (St = 0) or
        ``"clamped-free"``.
    gravity : tuple of float, length 2
        ``(g_x, g_y)`` [m/s^2] in the base frame (docs/model.md, section 11), default 0.
    kinematics : str
        ``"linear"`` (the paper's, default), ``"second"`` or ``"exact"`` (section 12).
    """

    links: tuple[Link, ...]
    joints: tuple[Joint, ...]
    payload: Payload = field(default_factory=Payload)
    n_modes: int = 2
    basis: str = "paper"
    gravity: tuple[float, float] = (0.0, 0.0)
    kinematics: str = "linear"

    def __post_init__(self):
        if len(self.links) < 1:
            raise ModelError("a chain needs at least one link")
        if len(self.joints) != len(self.links):
            raise ModelError(f"{len(self.links)} links but {len(self.joints)} joints")
        if self.n_modes < 1:
            raise ModelError("n_modes must be >= 1")
        if self.basis not in BASES:
            raise ModelError(f"unknown basis {self.basis!r}; expected one of {BASES}")
        if len(self.gravity) != 2:
            raise ModelError(f"gravity must be [g_x, g_y], got {len(self.gravity)} values")
        if self.kinematics not in KINEMATICS:
            raise ModelError(f"unknown kinematics {self.kinematics!r}; expected one of "
                             f"{KINEMATICS}")

    @property
    def n(self) -> int:
        return len(self.links)

    def tip_body(self, i: int) -> TipBody:
        """Tip body of link i (0-based) for the configured basis (docs/model.md, section 4)."""
        if self.basis == "clamped-free":
            return TipBody()
        P = self.payload
        if i == self.n - 1:
            Mt, St, It = P.mass, 0.0, P.inertia
        else:
            Mt = St = It = 0.0
            d = 0.0  # distance from the tip of link i along its axis
            for k in range(i + 1, self.n):
                lk, mk, mh = self.links[k].length, self.links[k].mass, self.joints[k].hub_mass
                Mt += mk + mh
                St += mk * (d + lk / 2) + mh * d
                It += mk * lk**2 / 12 + mk * (d + lk / 2) ** 2 + mh * d**2
                d += lk
            Mt += P.mass
            St += P.mass * d
            It += P.mass * d**2 + P.inertia + self.joints[i + 1].J
        if self.basis == "clamped-mass":
            St = 0.0
        return TipBody(Mt, St, It)


class Chain:
    """Assembled chain model: modes, constant matrices, equations of motion.

    Parameters
    ----------
    params : ChainParams

    Notes
    -----
    The state used by the integrators is ``x = (Q, Q_dot, W_in, W_d)``, shape
    ``(2 n_dof + 2,)``, where the last two entries integrate the input power and the
    dissipated power, so that the energy balance holds to the integrator's accuracy.
    """

    def __init__(self, params: ChainParams):
        self.params = params
        n, nm = params.n, params.n_modes
        self.n, self.n_modes = n, nm
        self.modes: tuple[LinkModes, ...] = tuple(
            link_modes(lk.length, lk.rho, lk.EI, nm, params.tip_body(i))
            for i, lk in enumerate(params.links))
        flex = np.array([j.flexible for j in params.joints], dtype=bool)
        self.flexible = flex
        self.n_flex = int(flex.sum())
        self.n_dof = self.n_flex + n + n * nm
        # coordinate indices
        ia = -np.ones(n, dtype=np.int64)
        ia[flex] = np.arange(self.n_flex)
        self.i_alpha = ia
        self.i_theta = self.n_flex + np.arange(n, dtype=np.int64)
        self.i_q = self.n_flex + n + nm * np.arange(n, dtype=np.int64)
        self.i_actuated = np.where(flex, ia, self.i_theta)
        tips = [m.tip_values() for m in self.modes]
        self.phi_tip = np.array([t[0] for t in tips])
        self.phi_tip_slope = np.array([t[1] for t in tips])
        self.beta = np.array([m.beta for m in self.modes])
        self.omega = np.array([m.omega for m in self.modes])
        self.gram = np.array([m.gram() for m in self.modes])
        self._build_constant_matrices()

    # ------------------------------------------------------------------ assembly
    def _build_constant_matrices(self) -> None:
        p, n, nm, nd = self.params, self.n, self.n_modes, self.n_dof
        M0 = np.zeros((nd, nd))
        K = np.zeros((nd, nd))
        D = np.zeros(nd)
        B = np.zeros((nd, n))
        for i, (lk, jt) in enumerate(zip(p.links, p.joints, strict=True)):
            a = self.i_actuated[i]
            M0[a, a] += jt.J
            B[a, i] = 1.0
            if jt.flexible:
                ai, ti = self.i_alpha[i], self.i_theta[i]
                K[ai, ai] += jt.ks
                K[ti, ti] += jt.ks
                K[ai, ti] -= jt.ks
                K[ti, ai] -= jt.ks
            qs = slice(self.i_q[i], self.i_q[i] + nm)
            K[qs, qs] += np.diag(self.omega[i] ** 2 * lk.mass)
            D[qs] = lk.damping_for(nm)
        # payload rotation: w_P = sum theta_dot + sum phi'_ij(l) q_dot_ij (constant coefficients)
        a = np.zeros(nd)
        a[self.i_theta] = 1.0
        for i in range(n):
            a[self.i_q[i]:self.i_q[i] + nm] = self.phi_tip_slope[i]
        if p.kinematics != "exact":     # "exact": w_P turns with asin(s), in the kernels
            M0 += p.payload.inertia * np.outer(a, a)
        self.M0, self.K, self.D, self.B = M0, K, D, B
        self.K_w = np.diag(K)[self.n_flex + n:]
        # the kernels' K: under "exact" the links' elastic force is their own (quadrature)
        Kk = K.copy()
        if p.kinematics == "exact":
            Kk[self.n_flex + n:, :] = 0.0
            Kk[:, self.n_flex + n:] = 0.0
        self._K_kernel = Kk

    @cached_property
    def kernel_params(self) -> _kernels.KernelParams:
        """The parameter tuple ``P`` of :mod:`flexrun.models._kernels` (a namedtuple)."""
        p = self.params
        hub = np.array([j.hub_mass for j in p.joints] + [0.0])
        hub[0] = 0.0
        length = np.array([lk.length for lk in p.links])
        kin = _KIN_CODE[p.kinematics]
        n, nm = self.n, self.n_modes
        ne, npe = exact_quadrature_size(nm) if kin == 2 else (0, 0)
        second = (np.array([m.shortening_integrals().ravel() for m in self.modes])
                  if kin == 1 else np.zeros((n, 0)))
        quad = (np.array([m.exact_quadrature(ne, npe) for m in self.modes])
                if kin == 2 else np.zeros((n, 0)))
        # gravity is an acceleration -g of the base; 0.0 - g keeps +0.0 for g = 0
        gacc = np.array([0.0 - float(p.gravity[0]), 0.0 - float(p.gravity[1])])
        return _kernels.KernelParams(
            n=np.int64(n), nm=np.int64(nm), i_theta=self.i_theta, i_q=self.i_q,
            length=length, phi_l=np.ascontiguousarray(self.phi_tip),
            dphi_l=np.ascontiguousarray(self.phi_tip_slope),
            gram=np.ascontiguousarray(self.gram), hub=hub,
            payload_mass=float(p.payload.mass), M0=self.M0, K=self._K_kernel, D=self.D,
            B=self.B, gacc=gacc, kin=np.int64(kin), ne=np.int64(ne), npe=np.int64(npe),
            second=np.ascontiguousarray(second), quad=np.ascontiguousarray(quad),
            payload_inertia=float(p.payload.inertia))

    @property
    def has_gravity(self) -> bool:
        """Whether the gravity vector is non-zero."""
        return any(float(g) != 0.0 for g in self.params.gravity)

    # ------------------------------------------------------------------ state helpers
    @property
    def n_state(self) -> int:
        return 2 * self.n_dof + 2

    def pack(self, theta=None, alpha=None, q=None, theta_dot=None, alpha_dot=None,
             q_dot=None) -> np.ndarray:
        """Build an augmented state from named parts (zeros where omitted).

        ``alpha`` defaults to ``theta`` (no initial joint deflection); it is ignored for
        rigid joints. ``q`` has shape (n, n_m).
        """
        n, nm, nd = self.n, self.n_modes, self.n_dof
        th = np.zeros(n) if theta is None else np.asarray(theta, float).reshape(n)
        thd = np.zeros(n) if theta_dot is None else np.asarray(theta_dot, float).reshape(n)
        al = th if alpha is None else np.asarray(alpha, float).reshape(n)
        ald = thd if alpha_dot is None else np.asarray(alpha_dot, float).reshape(n)
        x = np.zeros(2 * nd + 2)
        x[self.i_theta] = th
        x[nd + self.i_theta] = thd
        f = self.flexible
        x[self.i_alpha[f]] = al[f]
        x[nd + self.i_alpha[f]] = ald[f]
        if q is not None:
            x[self.n_flex + n:nd] = np.asarray(q, float).reshape(n * nm)
        if q_dot is not None:
            x[nd + self.n_flex + n:2 * nd] = np.asarray(q_dot, float).reshape(n * nm)
        return x

    def unpack(self, X: np.ndarray) -> dict[str, np.ndarray]:
        """Split states of shape (N, n_state) into named arrays (alpha = theta if rigid)."""
        X = np.atleast_2d(X)
        n, nm, nd = self.n, self.n_modes, self.n_dof
        N = X.shape[0]
        theta = X[:, self.i_theta]
        theta_dot = X[:, nd + self.i_theta]
        alpha = theta.copy()
        alpha_dot = theta_dot.copy()
        f = self.flexible
        alpha[:, f] = X[:, self.i_alpha[f]]
        alpha_dot[:, f] = X[:, nd + self.i_alpha[f]]
        q = X[:, self.n_flex + n:nd].reshape(N, n, nm)
        q_dot = X[:, nd + self.n_flex + n:2 * nd].reshape(N, n, nm)
        return dict(theta=theta, theta_dot=theta_dot, alpha=alpha, alpha_dot=alpha_dot,
                    q=q, q_dot=q_dot, input_work=X[:, 2 * nd], dissipated=X[:, 2 * nd + 1])

    # ------------------------------------------------------------------ equations
    def mass_matrix(self, Q: np.ndarray) -> np.ndarray:
        """``M(Q)``, shape (n_dof, n_dof) [SI]."""
        Q = np.ascontiguousarray(Q, dtype=float)
        return kernels.mass_bias(Q, np.zeros_like(Q), self.kernel_params)[0]

    def bias(self, Q: np.ndarray, Qd: np.ndarray) -> np.ndarray:
        """Velocity terms ``h(Q, Q_dot)`` (Coriolis and centrifugal), shape (n_dof,)."""
        Q = np.ascontiguousarray(Q, dtype=float)
        Qd = np.ascontiguousarray(Qd, dtype=float)
        return kernels.mass_bias(Q, Qd, self.kernel_params)[1]

    def rhs(self, x: np.ndarray, tau: np.ndarray, reference: bool = False) -> np.ndarray:
        """Derivative of the augmented state for torques ``tau`` (n,).

        ``reference=True`` uses the uncompiled Python kernels.
        """
        k = _kernels if reference else kernels
        x = np.ascontiguousarray(x, dtype=float)
        return k.rhs(x, np.asarray(tau, float), self.kernel_params)

    def potential_energy(self, Q: np.ndarray) -> np.ndarray:
        """``U`` for one (n_dof,) or many (N, n_dof) configurations [J], shape (N,).

        ``1/2 Q^T K Q`` (links and joint springs) with the v1 defaults; with gravity plus
        the gravity energy U_g, and under "exact" with the links' elastic energy
        ``1/2 int EI kappa^2`` in place of ``1/2 q^T K_w q`` (docs/model.md, 11-12).
        """
        Q = np.atleast_2d(Q)
        if self.params.kinematics == "linear" and not self.has_gravity:
            return 0.5 * np.einsum("ni,ij,nj->n", Q, self.K, Q)
        g = kernels.geometry(Q, self.kernel_params)
        return 0.5 * np.einsum("ni,ij,nj->n", Q, self._K_kernel, Q) + g[:, 1] + g[:, 0]

    def gravity_energy(self, Q: np.ndarray) -> np.ndarray:
        """``U_g`` (docs/model.md, section 11) for (n_dof,) or (N, n_dof) configurations,
        shape (N,) [J], with the kinematics in force."""
        return kernels.geometry(np.atleast_2d(Q), self.kernel_params)[:, 0]

    def gravity_force(self, Q: np.ndarray) -> np.ndarray:
        """``dU_g/dQ`` at one configuration, shape (n_dof,) [N m or N]: the bias at rest."""
        Q = np.ascontiguousarray(Q, dtype=float)
        return kernels.mass_bias(Q, np.zeros_like(Q), self.kernel_params)[1]

    def gravity_torque(self, theta: np.ndarray) -> np.ndarray:
        """The rigid model's gravity torque ``g(theta) = dU_g/dtheta`` at ``q = 0``, shape
        (n,) [N m], for joint angles ``theta`` (n,) (docs/model.md, section 11).

        This is what the model-based controllers compensate; it is the same for every
        kinematics (the shortening is of second order in q) and zero without gravity.
        """
        Q = np.zeros(self.n_dof)
        th = np.asarray(theta, float).reshape(self.n)
        Q[self.i_theta] = th
        Q[self.i_alpha[self.flexible]] = th[self.flexible]
        return self.gravity_force(Q)[self.i_theta]

    def elastic_force(self, Q: np.ndarray) -> np.ndarray:
        """The conservative internal force ``dU/dQ`` without gravity, (n_dof,): ``K Q``,
        under "exact" with the links' force from ``1/2 int EI kappa^2``."""
        Q = np.asarray(Q, float)
        return self._K_kernel @ Q + kernels.elastic_force(Q, self.kernel_params)

    def static_equilibrium(self, theta: np.ndarray, tol: float = 1e-13,
                           max_iter: int = 50) -> tuple[np.ndarray, np.ndarray]:
        """The static equilibrium at joint angles ``theta`` (docs/model.md, section 11).

        The modal coordinates solve ``dU_el/dq + dU_g/dq = 0`` (``K_qq q* = -dU_g/dq`` for
        the linear elastic energy; Newton's method, since U_g depends on q beyond first
        order for n >= 2 or a nonlinear kinematics), the rotors are turned by
        ``tau*/ks`` against their springs, and the holding torques are
        ``tau* = dU/d(theta, alpha)``.

        Parameters
        ----------
        theta : array_like, shape (n,)
            Joint angles [rad].

        Returns
        -------
        Q_star : ndarray, shape (n_dof,)
        tau_star : ndarray, shape (n,)
            [N m] on the actuated coordinates.
        """
        n, nd = self.n, self.n_dof
        th = np.asarray(theta, float).reshape(n)
        Q = np.zeros(nd)
        Q[self.i_theta] = th
        Q[self.i_alpha[self.flexible]] = th[self.flexible]
        iq = np.arange(self.n_flex + n, nd)

        def resid(Qc):
            return (self.elastic_force(Qc) + self.gravity_force(Qc))[iq]

        scale = max(1.0, float(np.abs(self.K_w).max()))
        for _ in range(max_iter):
            r = resid(Q)
            if not np.all(np.isfinite(r)):
                raise ModelError("no static equilibrium: the deflection left the model's range")
            if np.abs(r).max() <= tol * scale * max(1.0, np.abs(Q[iq]).max()):
                break
            J = np.empty((len(iq), len(iq)))
            h = 1e-7
            for c, a in enumerate(iq):
                Qp, Qm = Q.copy(), Q.copy()
                Qp[a] += h
                Qm[a] -= h
                J[:, c] = (resid(Qp) - resid(Qm)) / (2 * h)
            Q[iq] -= np.linalg.solve(J, r)
        grad = self.elastic_force(Q) + self.gravity_force(Q)
        tau = grad[self.i_theta].copy()         # the joint's total holding torque
        f = self.flexible
        ks = np.array([j.ks for j in self.params.joints])
        # flexible: the spring carries tau, so alpha - theta = tau / ks
        Q[self.i_alpha[f]] = th[f] + tau[f] / ks[f]
        grad = self.elastic_force(Q) + self.gravity_force(Q)
        tau_star = grad[self.i_actuated]
        return Q, tau_star

    def validity(self, X: np.ndarray) -> dict[str, np.ndarray]:
        """The validity indicators of docs/model.md, section 14, per link, over states X.

        Parameters
        ----------
        X : ndarray, shape (N, n_state)

        Returns
        -------
        dict
            ``max_tip_slope`` = max |v_i'(l_i)|, ``max_deflection_ratio`` = max |w_i| / l_i,
            ``max_rate_ratio`` = max |absolute rate of link i's base frame| / omega_c1,i
            (the first clamped-free frequency of link i alone), each (n,).
        """
        u = self.unpack(np.atleast_2d(X))
        q, qd = u["q"], u["q_dot"]
        s = np.einsum("Nij,ij->Ni", q, self.phi_tip_slope)
        sd = np.einsum("Nij,ij->Ni", qd, self.phi_tip_slope)
        if self.params.kinematics == "exact":
            sd = sd / np.sqrt(np.clip(1.0 - s * s, 1e-300, None))
        rate = np.cumsum(u["theta_dot"], axis=1)
        rate[:, 1:] += np.cumsum(sd, axis=1)[:, :-1]
        lk = self.params.links
        length = np.array([k.length for k in lk])
        wc = np.array([1.87510406871196**2 * np.sqrt(k.EI / (k.rho * k.length**4)) for k in lk])
        w = np.einsum("Nij,ij->Ni", q, self.phi_tip)
        return {"max_tip_slope": np.abs(s).max(axis=0),
                "max_deflection_ratio": np.abs(w).max(axis=0) / length,
                "max_rate_ratio": np.abs(rate).max(axis=0) / wc}

    def max_slope(self, Q: np.ndarray) -> np.ndarray:
        """``max_x |v_i'(x)|`` of each link at configuration Q (n,), on a fine grid."""
        Q = np.asarray(Q, float)
        out = np.empty(self.n)
        for i, m in enumerate(self.modes):
            q = Q[self.i_q[i]:self.i_q[i] + self.n_modes]
            x = np.linspace(0.0, m.length, 257)
            out[i] = np.abs(m.shapes(x, 1) @ q).max()
        return out

    def slope_failure(self, Q: np.ndarray) -> int | None:
        """Under "exact": the first link (1-based) where ``|v'| >= 1`` in configuration Q,
        else None (also for the other kinematics)."""
        if self.params.kinematics != "exact":
            return None
        bad = np.flatnonzero(~(self.max_slope(Q) < 1.0))
        return int(bad[0]) + 1 if bad.size else None

    def failure_message(self, X: np.ndarray) -> str | None:
        """Why a run of this model that stopped at a non-finite state failed, when the
        model knows: under "exact", the link whose slope ran to 1 (the steepest link of the
        last finite state X[-1] of shape (N, n_state)), else None."""
        if self.params.kinematics != "exact" or len(X) == 0:
            return None
        last = np.asarray(X[-1][:self.n_dof], float)
        if not np.all(np.isfinite(last)):
            return None
        slopes = self.max_slope(last)
        i = int(np.argmax(slopes))
        shown = np.floor(slopes[i] * 1e4) / 1e4   # truncated: a stored state is below 1
        return (f"{SlopeError(i + 1)}; last stored max |v'| = {shown:.4f}; the exact "
                "kinematics of a link holds only while |v'| < 1")

    def kinetic_energy(self, Q: np.ndarray, Qd: np.ndarray) -> float:
        M = self.mass_matrix(Q)
        return 0.5 * float(Qd @ M @ Qd)

    def tip_deflection(self, q: np.ndarray) -> np.ndarray:
        """``w_i = v_i(l_i)`` from modal coordinates of shape (N, n, n_m) -> (N, n) [m]."""
        return np.einsum("Nij,ij->Ni", q, self.phi_tip)

    def sample(self, X: np.ndarray) -> dict[str, np.ndarray]:
        """Every output of docs/model.md, section 9, that depends on the state alone.

        Parameters
        ----------
        X : ndarray, shape (N, n_state)
        """
        X = np.ascontiguousarray(X, dtype=float)
        out = self.unpack(X)
        kin, ee = kernels.sample_outputs(X, self.kernel_params)
        out["kinetic"] = kin
        out["end_effector"] = ee
        if self.params.kinematics == "linear" and not self.has_gravity:
            out["potential"] = self.potential_energy(X[:, :self.n_dof])
            out["gravity"] = np.zeros(X.shape[0])
            out["tip_axial"] = np.zeros((X.shape[0], self.n))
        else:
            Q = X[:, :self.n_dof]
            g = kernels.geometry(Q, self.kernel_params)
            out["potential"] = (0.5 * np.einsum("ni,ij,nj->n", Q, self._K_kernel, Q)
                                + g[:, 1] + g[:, 0])
            out["gravity"] = g[:, 0]
            out["tip_axial"] = g[:, 4:]
            if self.params.kinematics != "linear":
                out["end_effector"] = np.ascontiguousarray(g[:, 2:4])
        out["tip_deflection"] = self.tip_deflection(out["q"])
        out["joint_deflection"] = out["alpha"] - out["theta"]
        return out

    def stiffness(self, Q: np.ndarray | None = None) -> np.ndarray:
        """Tangent stiffness ``d(dU/dQ)/dQ`` at Q, (n_dof, n_dof) [SI].

        The constant K with the v1 defaults (gravity 0, linear kinematics); otherwise the
        derivative of the elastic, spring and gravity forces (central differences of the
        kernels, relative error about 1e-9), symmetrised.
        """
        if self.params.kinematics == "linear" and not self.has_gravity:
            return self.K
        nd = self.n_dof
        Q = np.zeros(nd) if Q is None else np.asarray(Q, float)
        Kt = np.empty((nd, nd))
        for a in range(nd):
            h = 1e-6 * max(1.0, abs(Q[a]))
            Qp, Qm = Q.copy(), Q.copy()
            Qp[a] += h
            Qm[a] -= h
            Kt[:, a] = ((self.elastic_force(Qp) + self.gravity_force(Qp))
                        - (self.elastic_force(Qm) + self.gravity_force(Qm))) / (2 * h)
        return 0.5 * (Kt + Kt.T)

    def linearize(self, Q: np.ndarray | None = None, clamp: np.ndarray | None = None,
                  ) -> np.ndarray:
        """State matrix of the linearisation about rest at configuration Q.

        At rest the velocity terms vanish to first order, so ``A = [[0, I], [-M^-1 K, -M^-1 D]]``
        with K the :meth:`stiffness` at Q (the constant K with the v1 defaults; with gravity
        or another kinematics it includes the gravity and geometric stiffness, and Q should
        be a static equilibrium, see :meth:`static_equilibrium`). ``clamp`` lists coordinate
        indices held fixed (removed).

        Returns
        -------
        ndarray, shape (2 k, 2 k) with k the number of free coordinates.
        """
        nd = self.n_dof
        Q = np.zeros(nd) if Q is None else np.asarray(Q, float)
        free = np.setdiff1d(np.arange(nd), [] if clamp is None else clamp)
        M = self.mass_matrix(Q)[np.ix_(free, free)]
        K = self.stiffness(Q)[np.ix_(free, free)]
        D = np.diag(self.D)[np.ix_(free, free)]
        k = len(free)
        A = np.zeros((2 * k, 2 * k))
        A[:k, k:] = np.eye(k)
        A[k:, :k] = -np.linalg.solve(M, K)
        A[k:, k:] = -np.linalg.solve(M, D)
        return A
