"""``computed-torque``: the slow control of eq 106 alone.

    tau_s = M_r(theta) (theta_dd_d + Kps (theta_d - theta) + Kvs (theta_dot_d - theta_dot))
            [+ f1(theta, theta_dot)]

with ``M_r = M11(theta, q = 0) + J`` the rigid-arm inertia (rotors included) and ``f1`` the
rigid-arm velocity terms, both at the measured link angles (see
:class:`~flexrun.controllers.slow.SlowModel`). ``velocity_terms = true`` adds f1 (the
paper's eq 106 leaves it out).

Under gravity (docs/model.md, section 14) the slow torque also holds the weight of the
controller's own (design) model: ``+ g(theta)``, the rigid arm's gravity torque at the
measured link angles (:meth:`SlowModel.gravity_torque`); with ``velocity_terms`` it is part
of the chain's velocity terms h already, without them it is added. Without gravity nothing
changes.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from flexrun.controllers._kernels import kernels as ck
from flexrun.controllers.options import (
    Gain,
    OptionsModel,
    as_bool,
    as_matrix,
    option,
    option_defaults,
)
from flexrun.controllers.tracking import TrackingController
from flexrun.models._jit import kernels
from flexrun.registry import controller_registry

__all__ = ["ComputedTorque", "PAPER_KPS", "PAPER_KVS"]

#: Slow gains of the paper's section 9 (diagonal) [1/s^2], [1/s].
PAPER_KPS = 5.0
PAPER_KVS = 2.0


class ComputedTorqueOptions(OptionsModel):
    """Options of ``computed-torque`` (and of the controllers built on it)."""

    Kps: Gain = option(PAPER_KPS, "slow proportional gain of eq 106 (a number, n values or "
                       "an n x n matrix)", "1/s^2")
    Kvs: Gain = option(PAPER_KVS, "slow derivative gain of eq 106 (a number, n values or an "
                       "n x n matrix)", "1/s")
    velocity_terms: bool = option(False, "add the rigid-arm velocity terms f1 (eq 106 as "
                                  "printed leaves them out)")


@controller_registry.register("computed-torque")
class ComputedTorque(TrackingController):
    """Computed-torque slow control (eq 106). Options: ``Kps`` [1/s^2] (default 5),
    ``Kvs`` [1/s] (default 2), ``velocity_terms`` (default false)."""

    Options: ClassVar[type[OptionsModel]] = ComputedTorqueOptions
    OPTIONS: ClassVar[dict[str, Any]] = option_defaults(ComputedTorqueOptions)

    def __init__(self, model, reference=None, **options: Any):
        super().__init__(model, reference, **options)
        n = self.n
        self.Kps = as_matrix(self.opts["Kps"], (n, n), "Kps")
        self.Kvs = as_matrix(self.opts["Kvs"], (n, n), "Kvs")
        self.velocity_terms = as_bool(self.opts["velocity_terms"], "velocity_terms")
        self._th0 = int(model.n_flex)             # theta_1 in Q
        self._q0 = int(model.n_flex + model.n)    # q_11 in Q
        #: add g(theta) to the slow torque (with f1 it is in h already)
        self.use_gravity = self.slow.gravity and not self.velocity_terms

    def slow_parts(self, t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``tau_s`` of eq 106 [N m] (n,) (with the gravity torque under gravity), and the
        quasi-steady state of the acceleration it commands with its rate on the slow
        manifold (each (n_e,), see :func:`flexrun.controllers._kernels.slow_control`)."""
        ref, slow = self.ref, self.slow
        pos, vel, acc = ref.theta(t)
        Q, Qd = ck.rest_state(x, self.nd, self._q0)
        # the gravity force at rest (h without rates), when the torque adds it
        g = kernels.mass_bias(Q, slow._zero, slow.P)[1] if self.use_gravity else slow._zero
        M, h = kernels.mass_bias(Q, Qd, slow.P)
        return ck.slow_control(x, M, h, g, pos, vel, acc, ref.jerk(t), self.Kps, self.Kvs,
                               slow.J_flex, slow.S_def, self._th0, self.nd,
                               self.velocity_terms, self.use_gravity)

    def feedback(self, t: float, x: np.ndarray) -> np.ndarray:
        return self.slow_parts(t, x)[0]

    def compiled_law(self):
        if not self._inherits(ComputedTorque, ("feedback", "slow_parts")):
            return None
        p = self._law_packer("slow")
        return None if p is None else p.slow(self).law()
