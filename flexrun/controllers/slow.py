"""The slow (rigid-arm) model of a chain and its quasi-steady-state deflection.

With the elastic coordinates frozen at zero the chain is a rigid arm whose rotors turn with
their links: inertia ``M_r(theta) = M_theta,theta(theta, q = 0) + J_flex`` (the rotor
inertia of the flexible joints sits on alpha, that of rigid joints is already in
``M_theta,theta``) and velocity terms ``f1(theta, theta_dot)`` (the paper's f1). These give
the slow control of eq 106.

Quasi-steady state (paper eqs 101-102, the boundary layer at mu = 0): while the links follow
``theta(t)`` with acceleration ``theta_dd``, the elastic coordinates that hold the
equations of motion with ``q_dd = delta_dd = 0`` and ``q_dot = 0`` are

    K_w q_bar        = -(M_q,theta theta_dd + f2)        (q rows)
    k_s,j delta_bar_j =  (M_theta,theta theta_dd + f1)_j  (theta row of flexible joint j)

with M and the velocity terms at ``(theta, q = 0)``. This is eqs 101-102 written without H:
with the block inverse identity ``H22^-1 H21 = -M21 M11^-1`` they are the same.

Gravity (docs/model.md, section 14): the chain's ``h`` includes the gravity force
``dU_g/dQ``, so ``f1`` above (``h``'s theta rows) carries the rigid arm's gravity torque
``g(theta)`` and the quasi-steady state the static sag under the weight. At rest
(:meth:`SlowModel.gravity_torque`, :meth:`SlowModel.static_deflection`) they are the
gravity parts alone; without gravity both are zero.
"""

from __future__ import annotations

import numpy as np

from flexrun.models._jit import kernels

__all__ = ["SlowModel"]


class SlowModel:
    """Rigid-arm inertia, velocity terms and quasi-static deflection of a chain.

    Parameters
    ----------
    chain : Chain
    """

    def __init__(self, chain):
        self.chain = chain
        self.P = chain.kernel_params
        n, nd = chain.n, chain.n_dof
        self.n = n
        self.i_theta = np.asarray(chain.i_theta)
        self.i_q = np.arange(chain.n_flex + n, nd)
        self.flex = np.nonzero(chain.flexible)[0]
        self.i_alpha_flex = np.asarray(chain.i_alpha)[self.flex]
        self.J_flex = np.array([j.J if j.flexible else 0.0 for j in chain.params.joints])
        self.ks_flex = np.array([chain.params.joints[j].ks for j in self.flex])
        self.K_w = np.asarray(chain.K_w, float)
        # Q = T theta: a rest configuration with the rotors aligned with their links
        T = np.zeros((nd, n))
        T[self.i_theta, np.arange(n)] = 1.0
        T[self.i_alpha_flex, self.flex] = 1.0
        self._T = T
        self._zero = np.zeros(nd)
        #: Whether the model has gravity: the model-based controllers then add its torque.
        self.gravity = bool(getattr(chain, "has_gravity", False))
        self.theta_slice = slice(chain.n_flex, chain.n_flex + n)   # i_theta is contiguous
        self._J_diag = np.diag(self.J_flex)
        # e_bar = S_def (M_:,theta theta_dd + h): modal rows over -K_w, joint rows over k_s
        S_def = np.zeros((len(self.i_q) + len(self.flex), nd))
        S_def[np.arange(len(self.i_q)), self.i_q] = -1.0 / self.K_w
        S_def[len(self.i_q) + np.arange(len(self.flex)), self.i_theta[self.flex]] = (
            1.0 / self.ks_flex)
        self.S_def = S_def

    def mass_bias(self, theta: np.ndarray, theta_dot: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
        """``M`` (n_dof, n_dof) and velocity terms ``h`` (n_dof,) at ``(theta, q = 0)``, the
        rotors aligned with their links; ``h = 0`` when ``theta_dot`` is None."""
        Qd = self._zero if theta_dot is None else self._T @ theta_dot
        return kernels.mass_bias(self._T @ theta, Qd, self.P)

    def mass_bias_rows(self, theta: np.ndarray, theta_dot: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`mass_bias` at many link configurations in one compiled call.

        Parameters
        ----------
        theta : ndarray, shape (N, n)
        theta_dot : ndarray, shape (N, n), optional

        Returns
        -------
        M : ndarray, shape (N, n_dof, n_dof)
        h : ndarray, shape (N, n_dof)
        """
        theta = np.asarray(theta, float)
        Q = theta @ self._T.T          # one non-zero per row of T: exact
        Qd = np.zeros_like(Q) if theta_dot is None else np.asarray(theta_dot, float) @ self._T.T
        return kernels.mass_bias_rows(Q, Qd, self.P)

    def deflection_rows(self, M: np.ndarray, h: np.ndarray, theta_dd: np.ndarray
                        ) -> np.ndarray:
        """:meth:`deflection` for rows: M (N, n_dof, n_dof), h (N, n_dof), theta_dd (N, n);
        returns (N, n_e)."""
        th = self.theta_slice
        return (np.einsum("kab,kb->ka", M[:, :, th], theta_dd) + h) @ self.S_def.T

    def rigid_part(self, M: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``M_r`` (n, n) [kg m^2] and ``f1`` (n,) [N m] from :meth:`mass_bias`'s output."""
        th = self.theta_slice
        return M[th, th] + self._J_diag, h[th]

    def deflection(self, M: np.ndarray, h: np.ndarray, theta_dd: np.ndarray) -> np.ndarray:
        """Quasi-steady ``e_bar = (q_bar, delta_bar)`` for link accelerations ``theta_dd``,
        from :meth:`mass_bias`'s output; shape (n * n_m + n_flex,)."""
        return self.S_def @ (M[:, self.theta_slice] @ theta_dd + h)

    def gravity_force(self, theta: np.ndarray) -> np.ndarray:
        """The gravity force ``dU_g/dQ`` (n_dof,) [N m or N] at ``(theta, q = 0)`` at rest, the
        rotors aligned with their links (``h`` of :meth:`mass_bias` without rates)."""
        return self.mass_bias(theta)[1]

    def gravity_torque(self, theta: np.ndarray) -> np.ndarray:
        """The rigid arm's gravity torque ``g(theta) = dU_g/dtheta`` at ``q = 0``, shape (n,)
        [N m] (:meth:`flexrun.models.chain.Chain.gravity_torque` of this model)."""
        return self.gravity_force(theta)[self.theta_slice]

    def static_deflection(self, theta: np.ndarray) -> np.ndarray:
        """The quasi-steady ``e_bar`` at rest at ``theta`` (n,): the sag of the elastic
        coordinates under the weight, ``K_w q_bar = -dU_g/dq``, ``k_s delta_bar =
        g(theta)``, at ``q = 0``; shape (n_e,), zero without gravity."""
        return self.S_def @ self.gravity_force(theta)

    def inertia(self, theta: np.ndarray, theta_dot: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
        """``M_r(theta)`` (n, n) [kg m^2] and ``f1(theta, theta_dot)`` (n,) [N m].

        ``f1`` is zero when ``theta_dot`` is None.
        """
        return self.rigid_part(*self.mass_bias(theta, theta_dot))

    def quasi_static(self, theta: np.ndarray, theta_dot: np.ndarray, theta_dd: np.ndarray
                     ) -> np.ndarray:
        """Quasi-steady elastic coordinates ``e_bar = (q_bar, delta_bar)``.

        Parameters
        ----------
        theta, theta_dot, theta_dd : ndarray, shape (n,)
            Slow motion [rad, rad/s, rad/s^2].

        Returns
        -------
        ndarray, shape (n * n_m + n_flex,)
            ``q_bar`` (modal, link-major) then ``delta_bar`` [rad] of the flexible joints.
        """
        M, h = self.mass_bias(theta, theta_dot)
        return self.deflection(M, h, theta_dd)
