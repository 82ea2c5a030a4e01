"""``lqr-tracking``: full-state LQR about the final configuration, with feedforward.

    tau = tau_ff(t) - K (x - x_ref(t)),   x = (Q, Q_dot)

``K`` is the LQR gain (:func:`~flexrun.controllers.linear.lqr_gain`) of the complete
linearisation (:func:`~flexrun.controllers.linear.full_linearization`: rotor and link
angles, modes and their rates) about the reference's final configuration, with weights ``Q`` (size
``2 n_dof``, in the state order ``(alpha_flex, theta, q, alpha_dot_flex, theta_dot,
q_dot)``) and ``R`` (size n). The reference state contains the quasi-static deflection
the trajectory needs (``deflection = true``): ``q = q_bar``, ``alpha = theta_d +
delta_bar`` and their rates (:class:`~flexrun.controllers.reference.Reference`). The
feedforward is the computed torque of the rigid arm along the reference,
``M_r(theta_d) theta_dd_d + f1(theta_d, theta_dot_d)``, plus ``J delta_bar_dd`` (the
rotors' share of the deflection) when the deflection is in the reference.
``deflection = false`` gives the plain version (rigid reference, rigid feedforward).

Under gravity (docs/model.md, section 14) the feedforward holds the weight of the design
model's rigid arm: ``f1`` above is the chain's velocity terms, which include the gravity
torque ``g(theta_d)`` (also with ``velocity_terms = false``, which drops the rates alone);
the reference state includes the static sag at rest before and after the move too
(``deflection = true``), and the gain is designed on the linearisation about the static
equilibrium at the final configuration
(:func:`~flexrun.controllers.linear.equilibrium_linearization`). The plain version does not
know the sag: the LQR then pulls the links against it and holds with an offset.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from flexrun.controllers._kernels import kernels as ck
from flexrun.controllers.compiled import LawPacker
from flexrun.controllers.linear import equilibrium_linearization, lqr_gain, max_real
from flexrun.controllers.options import (
    Gain,
    OptionsModel,
    as_bool,
    as_weight,
    option,
    option_defaults,
)
from flexrun.controllers.tracking import TrackingController
from flexrun.registry import controller_registry

__all__ = ["LQRTracking", "default_tracking_weights"]


def default_tracking_weights(chain) -> np.ndarray:
    """Default diagonal of ``Q`` on ``(Q, Q_dot)``: link angles 1000, modes 200, link rates
    0.8, modal rates 6, rotor angles and rates 0 (they follow from the links and the joint
    deflection). Tuned on the paper's case (docs/controllers.md), with ``R = 0.1``."""
    nd = chain.n_dof
    w = np.zeros(2 * nd)
    w[chain.i_theta] = 1000.0
    w[chain.n_flex + chain.n:nd] = 200.0
    w[nd + chain.i_theta] = 0.8
    w[nd + chain.n_flex + chain.n:] = 6.0
    return w


class LQRTrackingOptions(OptionsModel):
    """Options of ``lqr-tracking``."""

    Q: Gain | None = option(None, "LQR state weight on (alpha_flex, theta, q, alpha_dot_flex, "
                            "theta_dot, q_dot), size 2 n_dof (default: "
                            "default_tracking_weights)", "(state units)^-2")
    R: Gain = option(0.1, "LQR torque weight, size n", "1/(N m)^2")
    deflection: bool = option(True, "put the quasi-static deflection the trajectory needs "
                              "into the reference state and the feedforward")
    velocity_terms: bool = option(True, "add the rigid-arm velocity terms f1 to the "
                                  "feedforward")


@controller_registry.register("lqr-tracking")
class LQRTracking(TrackingController):
    """Full-state LQR tracking (see the module docstring). Options: ``Q``, ``R`` (a number,
    the diagonal or a matrix), ``deflection`` (default true), ``velocity_terms`` (f1 in the
    feedforward, default true)."""

    Options: ClassVar[type[OptionsModel]] = LQRTrackingOptions
    OPTIONS: ClassVar[dict[str, Any]] = option_defaults(LQRTrackingOptions)

    def __init__(self, model, reference=None, **options: Any):
        super().__init__(model, reference, **options)
        nd = self.nd
        Q = self.opts["Q"]
        self.Q = as_weight(default_tracking_weights(model) if Q is None else Q, 2 * nd, "Q",
                           definite=False)
        self.R = as_weight(self.opts["R"], self.n, "R", definite=True)
        self.deflection = as_bool(self.opts["deflection"], "deflection")
        self.velocity_terms = as_bool(self.opts["velocity_terms"], "velocity_terms")
        A, B, self.Q0 = equilibrium_linearization(model, self.ref.theta_final)
        self.K, self.eigs = lqr_gain(A, B, self.Q, self.R, q_field="controller.Q")
        # x_ref and tau_ff depend on t alone: tabulated on the reference's grid
        self._table = np.hstack(self._reference_rows(self.ref.t_grid))  # (n_grid + 1, 2 nd + n)
        self._initial = np.concatenate(self._reference_row(-1.0))
        self._final = np.concatenate(self._reference_row(self.ref.t_d + 1.0))

    def _reference_row(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        nd, c = self.nd, self.coords
        ne = c.n_e
        pos, vel, acc = self.ref.theta(t)
        x = np.concatenate([c.T_theta @ pos, c.T_theta @ vel])
        M, h = self.slow.mass_bias(pos, vel if self.velocity_terms else None)
        Mr, f1 = self.slow.rigid_part(M, h)
        tau = Mr @ acc + f1
        if self.deflection and (self.slow.gravity or 0.0 <= t < self.ref.t_d):
            e = self.ref.elastic(t)          # at rest under gravity: the static sag
            x[:nd] += c.T_e @ e[:ne]
            x[nd:] += c.T_e @ e[ne:2 * ne]
            tau[self.flex] += self.slow.J_flex[self.flex] * e[2 * ne + c.n_q:]
        return x, tau

    def _reference_rows(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_reference_row` at many times (N,): (N, 2 n_dof) and (N, n)."""
        nd, c = self.nd, self.coords
        ne = c.n_e
        pos, vel, acc = self.ref.theta_rows(t)
        x = np.hstack([pos @ c.T_theta.T, vel @ c.T_theta.T])
        M, h = self.slow.mass_bias_rows(pos, vel if self.velocity_terms else None)
        th = self.slow.theta_slice
        Mr = M[:, th, th] + self.slow._J_diag
        tau = np.einsum("kij,kj->ki", Mr, acc) + h[:, th]
        inside = (t >= 0.0) & (t < self.ref.t_d)
        if self.deflection and np.any(inside):
            e = self.ref.interpolate_rows(self.ref._packed, t[inside])
            x[inside, :nd] += e[:, :ne] @ c.T_e.T
            x[inside, nd:] += e[:, ne:2 * ne] @ c.T_e.T
            tau[np.ix_(inside, self.flex)] += (self.slow.J_flex[self.flex]
                                               * e[:, 2 * ne + c.n_q:])
        rest = ~inside
        if self.deflection and self.slow.gravity and np.any(rest):   # the static sag
            e = np.where((t[rest] < 0.0)[:, None], self.ref.rest_before, self.ref.rest_after)
            x[rest, :nd] += e[:, :ne] @ c.T_e.T
        return x, tau

    def reference_state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``x_ref = (Q_ref, Q_dot_ref)`` (2 n_dof,) and ``tau_ff`` (n,) at time t."""
        if 0.0 <= t < self.ref.t_d:
            row = self.ref.interpolate(self._table, t)
        else:
            row = self._initial if t < 0.0 else self._final
        return row[:2 * self.nd], row[2 * self.nd:]

    def feedback(self, t: float, x: np.ndarray) -> np.ndarray:
        x_ref, tau_ff = self.reference_state(t)
        return ck.lqr_torque(self.K, x, x_ref, tau_ff)

    def compiled_law(self):
        if not self._inherits(LQRTracking, ("feedback", "reference_state")):
            return None
        p = LawPacker("lqr", self.model, self.coords.n_e)
        p.table(self.ref.t_d, self.ref.h, self._table, self._final, self._initial)
        return p.reals("o_k", self.K).law()

    def metrics(self, outputs: dict[str, np.ndarray]) -> dict[str, Any]:
        return {"closed_loop_max_real_eig": max_real(self.eigs)}
