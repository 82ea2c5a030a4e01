"""``pd``: independent joint PD control on the link angles or on the rotor angles.

    tau = Kp (theta_d - y) + Kd (theta_dot_d - y_dot),   y = theta ("link") or alpha ("rotor")

``Kp`` [N m/rad] and ``Kd`` [N m s/rad] are per joint (a number for every joint, a list, or
an n x n matrix). On the rotor angles the loop is collocated (passive for any positive
gains); on the link angles of a flexible-joint arm it is not, and high gains destabilise it.
For rigid joints alpha is theta, so both choices coincide.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import numpy as np

from flexrun.controllers._kernels import kernels as ck
from flexrun.controllers.options import (
    Gain,
    OptionsModel,
    as_choice,
    as_matrix,
    option,
    option_defaults,
)
from flexrun.controllers.tracking import TrackingController
from flexrun.registry import controller_registry

__all__ = ["PD"]


class PDOptions(OptionsModel):
    """Options of ``pd``."""

    Kp: Gain = option(10.0, "proportional gain per joint (a number, n values or an n x n "
                      "matrix)", "N m/rad")
    Kd: Gain = option(4.0, "derivative gain per joint (a number, n values or an n x n "
                      "matrix)", "N m s/rad")
    on: Literal["link", "rotor"] = option("link", "feedback of the link angles theta "
                                          "(non-collocated) or the rotor angles alpha")


@controller_registry.register("pd")
class PD(TrackingController):
    """Joint PD control. Options: ``Kp`` (default 10), ``Kd`` (default 4), ``on``
    (``"link"``, default, or ``"rotor"``)."""

    Options: ClassVar[type[OptionsModel]] = PDOptions
    OPTIONS: ClassVar[dict[str, Any]] = option_defaults(PDOptions)

    def __init__(self, model, reference=None, **options: Any):
        super().__init__(model, reference, **options)
        n = self.n
        self.Kp = as_matrix(self.opts["Kp"], (n, n), "Kp")
        self.Kd = as_matrix(self.opts["Kd"], (n, n), "Kd")
        self.on = as_choice(self.opts["on"], ("link", "rotor"), "on")
        self._iy = np.asarray(self.i_theta if self.on == "link" else self.i_act, np.int64)

    def feedback(self, t: float, x: np.ndarray) -> np.ndarray:
        pos, vel, _ = self.ref.theta(t)
        return ck.pd_torque(self.Kp, self.Kd, pos, vel, x, self._iy, self.nd)

    def compiled_law(self):
        if not self._inherits(PD, ("feedback",)):
            return None
        p = self._law_packer("pd")
        if p is None:
            return None
        return p.reals("o_kp", self.Kp).reals("o_kd", self.Kd).ints("i_iy", self._iy).law()
