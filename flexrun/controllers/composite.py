"""``composite-sp``: the composite singular-perturbation controller (docs/model.md, section 7).

    tau   = tau_s + tau_f
    tau_s = eq 106 (:class:`~flexrun.controllers.computed_torque.ComputedTorque`)
    tau_f = -K_f (e - e_bar, e_dot - e_bar_dot)

with ``e = (q, delta)`` the elastic coordinates (``q`` alone for rigid joints) and
``e_bar`` their quasi-steady-state values (eqs 101-102, :meth:`SlowModel.deflection`).
``K_f`` is the LQR gain (:func:`~flexrun.controllers.linear.lqr_gain`) of the complete fast
subsystem (:func:`~flexrun.controllers.linear.fast_subsystem`) with the config's weights ``Q`` (on
``(e, e_dot)``, size ``2 n_e``) and ``R`` (on tau, size n), computed at the reference's
final configuration (``schedule = "final"``) or at ``schedule_points`` configurations
along the reference and interpolated linearly in time (``schedule = "trajectory"``).

The quasi-steady state (option ``quasi_static``; the defaults are docs/model.md section 7,
``quasi_static = "reference"`` without rates, the shipped paper case uses
``"commanded"`` with rates):

- ``"reference"`` (default): along the reference (the reference acceleration,
  precomputed), with ``quasi_static_rates`` (default false) the reference's
  ``e_bar_dot`` subtracted from the rates too;
- ``"commanded"``: eq 101 read with the slow control itself, i.e. for the
  acceleration ``v = theta_dd_d + Kps (theta_d - theta) + Kvs (theta_dot_d - theta_dot)``
  that tau_s commands, at the measured (theta, theta_dot). This is the slow manifold of the
  closed slow loop, so the fast part does not resist the slow part's corrections.
  With ``quasi_static_rates`` its rate ``e_bar_dot`` is subtracted too, from ``v_dot``
  on the slow manifold (where theta_dd = v);
- ``"none"``: ``e_bar = 0``.

The path (option ``path``):

- ``"reference"`` (default): the slow part tracks the run's reference, as in eq 106.
- ``"rest-to-rest"``: the slow part tracks a planned path ``theta*`` instead
  (:func:`~flexrun.controllers.planning.plan_rest_to_rest`): from the same start to the
  same end, ``path_extend`` seconds longer (default 0.5), the closest to the reference that
  leaves the ``path_modes`` slowest clamped-hub modes at rest at its end (default one per
  link), built from ``path_basis`` functions per link (default 8); ``path_accel_weight``
  [s^4] (default 0) adds the accelerations to the deviation measure, which lowers the
  torques for a larger angle deviation. The fast part then
  acts about the planned elastic motion ``e*`` (plus, with ``"commanded"``, the
  quasi-steady response to the slow part's corrections), and the planned torque is fed
  forward: ``tau = tau_s + (tau* - M_r theta*_dd [- f1]) + tau_f``. This is what meets
  the 1 mrad and 5x targets of the paper's case (docs/controllers.md).

Diagnostics (in ``/metrics``): the spectrum of the designed fast loop, and of the
linearised *composite* loop (slow and fast parts together, about the final configuration),
which is what the weak time-scale separation of the
paper's Model IV puts at risk; ``k_c`` and ``mu = 1 / k_c``. The numbers and the reasons for
the defaults are in ``docs/controllers.md``.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import numpy as np

from flexrun.controllers._kernels import kernels as ck
from flexrun.controllers.computed_torque import ComputedTorque, ComputedTorqueOptions
from flexrun.controllers.linear import (
    controller_gain,
    equilibrium_linearization,
    fast_subsystem,
    full_linearization,
    lqr_gain,
    max_real,
    rest_configuration,
)
from flexrun.controllers.options import (
    Gain,
    OptionsModel,
    as_bool,
    as_choice,
    as_nonnegative,
    as_positive_int,
    as_weight,
    field,
    option,
    option_defaults,
)
from flexrun.controllers.planning import PlannedPath, plan_rest_to_rest
from flexrun.controllers.reference import PlannedReference
from flexrun.errors import ConfigError
from flexrun.registry import controller_registry

__all__ = ["CompositeSP", "default_fast_weights"]


def default_fast_weights(n_q: int, n_flex: int) -> list[float]:
    """Default diagonal of ``Q`` on ``(q, delta, q_dot, delta_dot)``: 60, 1.4, 6, 0.12
    (with ``R = 4``), tuned on the paper's case (docs/controllers.md)."""
    return [60.0] * n_q + [1.4] * n_flex + [6.0] * n_q + [0.12] * n_flex


class PathOptions(ComputedTorqueOptions):
    """Options of the composite controllers besides the fast gains: quasi-steady state and
    planned path (see the module docstring)."""

    quasi_static: Literal["reference", "commanded", "none"] = option(
        "reference", "quasi-steady state e_bar: along the reference, for the commanded slow "
        "acceleration, or zero")
    quasi_static_rates: bool = option(False, "subtract the rate of e_bar from the elastic "
                                      "rates too")
    path: Literal["reference", "rest-to-rest"] = option(
        "reference", "slow part tracks the reference, or a planned rest-to-rest path")
    path_extend: float = option(0.5, "how much longer the planned path is than the "
                                "reference", "s", ge=0)
    path_basis: int = option(8, "basis functions per link of the planned path", "-", ge=1)
    path_modes: int | None = option(None, "slowest clamped-hub modes left at rest by the "
                                    "path (default: one per link)", "-", ge=1)
    path_accel_weight: float = option(0.0, "weight of the accelerations in the path's "
                                      "deviation measure", "s^4", ge=0)


class CompositeOptions(PathOptions):
    """Options of ``composite-sp``."""

    Q: Gain | None = option(None, "fast LQR weight on (e - e_bar, e_dot - e_bar_dot), size "
                            "2 n_e (default: default_fast_weights)", "(state units)^-2")
    R: Gain = option(4.0, "fast LQR torque weight, size n", "1/(N m)^2")
    schedule: Literal["final", "trajectory"] = option(
        "final", "fast gain at the final configuration, or scheduled along the reference")
    schedule_points: int = option(11, "configurations of the trajectory schedule", "-", ge=2)


@controller_registry.register("composite-sp")
class CompositeSP(ComputedTorque):
    """Slow computed torque plus fast LQR state feedback (see the module docstring).

    Options (besides those of ``computed-torque``): ``Q``, ``R`` (LQR weights; a number,
    the diagonal, or a matrix), ``schedule`` (``"final"`` or ``"trajectory"``),
    ``schedule_points`` (default 11), ``quasi_static`` (``"reference"``, default,
    ``"commanded"`` or ``"none"``), ``quasi_static_rates`` (default false), ``path``
    (``"reference"`` or
    ``"rest-to-rest"``), ``path_extend`` [s], ``path_basis``, ``path_modes``,
    ``path_accel_weight`` [s^4].
    """

    Options: ClassVar[type[OptionsModel]] = CompositeOptions
    OPTIONS: ClassVar[dict[str, Any]] = option_defaults(CompositeOptions)

    def __init__(self, model, reference=None, **options: Any):
        super().__init__(model, reference, **options)
        c = self.coords
        self.n_z = 2 * c.n_e
        self.qss = as_choice(self.opts["quasi_static"], ("reference", "commanded", "none"),
                             "quasi_static")
        self.use_qss_rates = as_bool(self.opts["quasi_static_rates"], "quasi_static_rates")
        self.schedule = as_choice(self.opts.get("schedule", "final"), ("final", "trajectory"),
                                  "schedule")
        self.schedule_points = as_positive_int(self.opts.get("schedule_points", 11),
                                               "schedule_points", minimum=2)
        self.path = as_choice(self.opts["path"], ("reference", "rest-to-rest"), "path")
        self.plan = None
        if self.path == "rest-to-rest" and self.slow.gravity:
            raise ConfigError("the rest-to-rest plan starts and ends with the links "
                              "undeflected, which gravity does not allow; use path = "
                              "\"reference\"", field=field("path"))
        if self.path == "rest-to-rest":
            self.plan = self._plan(model, reference)
            self.ref = PlannedReference(self.plan, self.slow)
        if self.schedule == "final":
            times = np.array([self.ref.t_d])
        else:
            times = np.linspace(0.0, self.ref.t_d, self.schedule_points)
        self.gain_times = times
        self.gains = self.design_gains(times)             # (k, n, 2 n_e)
        self.K_f = self.gains[-1]
        self.fast_eigs = np.array([np.linalg.eigvals(A - B @ K) for (A, B), K in zip(
            (fast_subsystem(model, self._design_configuration(t), c) for t in times),
            self.gains, strict=True)])                    # (k, 2 n_e)

    def _tracked_reference(self, reference):
        """None with a planned path (``__init__`` puts the plan's
        :class:`~flexrun.controllers.reference.PlannedReference` in its place: the table
        along the reference would be made for nothing); the reference's table otherwise."""
        if self.opts.get("path") == "rest-to-rest":
            return None
        return super()._tracked_reference(reference)

    # ----------------------------------------------------------------- design
    @property
    def k_c(self) -> float:
        """The paper's common scale factor: the smallest modal or joint stiffness [N m]."""
        k = np.concatenate([np.asarray(self.model.K_w, float),
                            [self.model.params.joints[j].ks for j in self.flex]])
        return float(np.min(k))

    def design_gains(self, times: np.ndarray) -> np.ndarray:
        """Fast gains (k, n, 2 n_e) at the configurations of the reference at ``times``."""
        c = self.coords
        Q = self.opts["Q"]
        if Q is None:
            Q = default_fast_weights(c.n_q, c.n_e - c.n_q)
        self.Q = as_weight(Q, self.n_z, "Q", definite=False)
        self.R = as_weight(self.opts["R"], self.n, "R", definite=True)
        return np.array([self.fast_gain(self._design_configuration(t))[0] for t in times])

    def _plan(self, model, reference) -> PlannedPath:
        """The rest-to-rest path of ``path = "rest-to-rest"`` (flexrun.controllers.planning)."""
        extend = as_nonnegative(self.opts["path_extend"], "path_extend")
        m = as_positive_int(self.opts["path_basis"], "path_basis")
        nq = self.coords.n_q
        modes = self.opts["path_modes"]
        modes = min(self.n, nq) if modes is None else as_positive_int(modes, "path_modes")
        if modes > nq:
            raise ConfigError(f"the chain has {nq} modes", field=field("path_modes"))
        if self.n * m < 2 * modes:
            raise ConfigError(f"{m} functions per link cannot bring {modes} modes to rest "
                              f"with {self.n} links; use at least {-(-2 * modes // self.n)}",
                              field=field("path_basis"))
        weight = as_nonnegative(self.opts["path_accel_weight"], "path_accel_weight")
        plan = plan_rest_to_rest(model, reference, extend=extend, n_basis=m, rest_modes=modes,
                                 accel_weight=weight)
        if not plan.converged:
            raise ConfigError(
                f"the rest-to-rest plan did not converge (energy left {plan.residual:.2g} of "
                f"the unplanned path's after {plan.iterations} iterations); bring fewer modes "
                f"to rest, or give the plan more time (path_extend)",
                field=field("path_modes"))
        return plan

    def _design_configuration(self, t: float) -> np.ndarray:
        return rest_configuration(self.model, self.ref.theta(t)[0])

    def fast_gain(self, Q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """LQR gain (n, 2 n_e) of the fast subsystem at ``Q0`` and its closed-loop spectrum."""
        A, B = fast_subsystem(self.model, Q0, self.coords)
        return lqr_gain(A, B, self.Q, self.R, q_field="controller.Q")

    # ----------------------------------------------------------------- run time
    def gain_at(self, t: float) -> np.ndarray:
        """The fast gain in use at time t (interpolated when scheduled)."""
        times = self.gain_times
        if len(times) == 1 or t >= times[-1]:
            return self.K_f
        if t <= times[0]:
            return self.gains[0]
        k = min(int(np.searchsorted(times, t, side="right")) - 1, len(times) - 2)
        f = (t - times[k]) / (times[k + 1] - times[k])
        return (1.0 - f) * self.gains[k] + f * self.gains[k + 1]

    def fast_torque(self, t: float, x: np.ndarray, e_bar: np.ndarray | None = None,
                    e_bar_dot: np.ndarray | None = None) -> np.ndarray:
        """``tau_f`` [N m], shape (n,), about the quasi-steady ``e_bar`` and ``e_bar_dot``
        (each (n_e,); None: zero)."""
        z = self.elastic_state(x)
        ne = self.coords.n_e
        if e_bar is not None:
            z[:ne] -= e_bar
        if e_bar_dot is not None:
            z[ne:] -= e_bar_dot
        return ck.state_feedback(self.gain_at(t), z)

    def feedback(self, t: float, x: np.ndarray) -> np.ndarray:
        tau_s, e_bar, e_bar_dot = self.slow_parts(t, x)
        if self.plan is not None:
            return self._planned_feedback(t, x, tau_s, e_bar, e_bar_dot)
        if self.qss == "reference":
            ne = self.coords.n_e
            e = self.ref.elastic(t)
            e_bar, e_bar_dot = e[:ne], e[ne:2 * ne]
        elif self.qss == "none":
            e_bar = e_bar_dot = None
        return tau_s + self.fast_torque(t, x, e_bar,
                                        e_bar_dot if self.use_qss_rates else None)

    def _planned_feedback(self, t, x, tau_s, e_bar, e_bar_dot):
        """With a planned path: the fast part about the planned elastic motion (plus, with
        ``quasi_static = "commanded"``, the quasi-steady response to the slow part's
        corrections), and the planned torque as feedforward."""
        ref = self.ref
        ne = self.coords.n_e
        e = ref.elastic(t)
        target, target_dot = e[:ne], e[ne:2 * ne]
        if self.qss == "commanded":
            qs, qs_dot = ref.quasi_static(t)
            target = target + (e_bar - qs)
            if self.use_qss_rates:
                target_dot = target_dot + (e_bar_dot - qs_dot)
        return (tau_s + ref.feedforward(t, self.velocity_terms)
                + self.fast_torque(t, x, target, target_dot))

    def compiled_law(self):
        names = ("feedback", "slow_parts", "fast_torque", "gain_at", "_planned_feedback",
                 "elastic_state")
        if not self._inherits(CompositeSP, names):
            return None
        p = self._law_packer("slow")
        if p is None:
            return None
        p.slow(self).fast(self, self.qss, self.use_qss_rates)
        if self.plan is None and self.qss == "reference":
            ref = self.ref
            p.set(e_grid=ref._n_grid).reals("o_etab", [ref.t_d, ref.h], ref._packed,
                                            ref.rest_before, ref.rest_after)
        return p.law()

    # ----------------------------------------------------------------- diagnostics
    def closed_loop_matrix(self) -> np.ndarray:
        """State matrix of the linearised composite loop about the final configuration,
        state ``(Q, Q_dot)`` deviations, shape (2 n_dof, 2 n_dof).

        Without gravity the loop in closed form about rest at ``theta_f``. Under gravity
        about the static equilibrium ``Q*`` with the tangent stiffness there
        (:func:`equilibrium_linearization`), the law differentiated at ``Q*`` by central
        differences (:func:`controller_gain`): its gravity torque ``g(theta)`` and the
        quasi-steady sag move with the link angles, which the closed form leaves out.
        """
        chain, nd, c = self.model, self.nd, self.coords
        if self.slow.gravity:
            A, B, Q0 = equilibrium_linearization(chain, self.ref.theta_final)
            F, _ = controller_gain(self, chain, np.concatenate([Q0, np.zeros(nd + 2)]),
                                   float(self.ref.t_d))
            return A + B @ F
        Q0 = rest_configuration(chain, self.ref.theta_final)
        A, B = full_linearization(chain, Q0)
        Mr, _ = self.slow.inertia(self.ref.theta_final)
        E = np.zeros((self.n, nd))
        E[np.arange(self.n), self.i_theta] = 1.0
        ne = c.n_e
        Kp, Kv = Mr @ self.Kps @ E, Mr @ self.Kvs @ E
        if self.qss == "commanded":      # e_bar = G v, v = -(Kps dtheta + Kvs dtheta_dot)
            M, h = self.slow.mass_bias(self.ref.theta_final)
            if self.slow.gravity:        # G is the linear part: without the static sag
                h = np.zeros_like(h)
            G = np.column_stack([self.slow.deflection(M, h, u) for u in np.eye(self.n)])
            Kp = Kp + self.K_f[:, :ne] @ G @ self.Kps @ E
            Kv = Kv + self.K_f[:, :ne] @ G @ self.Kvs @ E
            if self.use_qss_rates:   # e_bar_dot = G v_dot, v_dot = -Kps dth_dot - Kvs v
                Kp = Kp - self.K_f[:, ne:] @ G @ self.Kvs @ self.Kps @ E
                Kv = Kv + self.K_f[:, ne:] @ G @ (self.Kps - self.Kvs @ self.Kvs) @ E
        K = np.hstack([Kp + self.K_f[:, :ne] @ c.S, Kv + self.K_f[:, ne:] @ c.S])
        return A - B @ K

    def series(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """With a planned path: the path itself, ``reference/theta_plan`` [rad] and
        ``reference/theta_dot_plan`` [rad/s], each (N, n), at rest at theta_f after it."""
        if self.plan is None:
            return {}
        p = self.plan
        t = np.asarray(t, float)
        pos = np.column_stack([np.interp(t, p.t, p.theta[:, i]) for i in range(self.n)])
        vel = np.column_stack([np.interp(t, p.t, p.theta_dot[:, i], right=0.0)
                               for i in range(self.n)])
        return {"reference/theta_plan": pos, "reference/theta_dot_plan": vel}

    def metrics(self, outputs: dict[str, np.ndarray]) -> dict[str, Any]:
        out = {
            "fast_loop_max_real_eig": max_real(self.fast_eigs.ravel()),
            "closed_loop_max_real_eig": max_real(np.linalg.eigvals(self.closed_loop_matrix())),
            "k_c": self.k_c,
            "mu": 1.0 / self.k_c,
        }
        if self.plan is not None:
            out.update({"path_end_time": float(self.plan.t[-1]),
                        "path_max_deviation": self.plan.max_deviation,
                        "path_residual_energy": self.plan.residual,
                        "path_iterations": self.plan.iterations})
        return out
