"""The reference seen by a tracking controller: link angles and the deflection they need.

:class:`Reference` wraps the run's reference trajectory (the quintic of eq 112, or any
object with ``t_d`` and ``__call__(t) -> (theta_d, theta_dot_d, theta_dd_d)``) and
precomputes, on a uniform grid over ``[0, t_d]``, the quasi-steady elastic coordinates
``e_bar(t)`` of :meth:`SlowModel.quasi_static` along it, with their first and second time
derivatives (central differences). :meth:`Reference.elastic` then costs a few
microseconds, so controllers can call it at every 1 ms step. Before 0 and after ``t_d`` the
reference is at rest and ``e_bar`` is the static sag under gravity
(:meth:`SlowModel.static_deflection`; zero without gravity).
"""

from __future__ import annotations

import math

import numpy as np

from flexrun.controllers.slow import SlowModel
from flexrun.models._kernels import quintic_terms

__all__ = ["Reference"]


class Reference:
    """Precomputed reference for a chain.

    Parameters
    ----------
    reference : Quintic or compatible
        The run's reference (``t_d`` [s]; call returns position, rate, acceleration).
    slow : SlowModel
    grid_dt : float
        Spacing of the precomputed grid [s].

    Attributes
    ----------
    t_d : float
    theta_final : ndarray, shape (n,)
    """

    def __init__(self, reference, slow: SlowModel, grid_dt: float = 1e-3):
        self.source = reference
        self.t_d = float(reference.t_d)
        self._quintic = all(hasattr(reference, a) for a in ("theta0", "thetaf"))
        if self._quintic:
            self._theta0 = np.asarray(reference.theta0, float)
            self._span = np.asarray(reference.thetaf, float) - self._theta0
            self._zn = np.zeros_like(self._span)
            self._theta_f = self._theta0 + self._span
        n_grid = max(2, int(math.ceil(self.t_d / grid_dt)))
        self.h = self.t_d / n_grid
        t = np.arange(n_grid + 1) * self.h
        pos, vel, acc = reference(t)
        self.theta_final = np.asarray(reference(np.array([self.t_d + 1.0]))[0][0], float)
        e = slow.deflection_rows(*slow.mass_bias_rows(pos, vel), acc)
        e[-1] = 0.0   # at rest at t_d (the quintic's rate and acceleration vanish there)
        #: e_bar, its rate and acceleration (3 n_e,) at rest before 0 and after t_d
        self.rest_before = self.rest_after = np.zeros(3 * e.shape[1])
        if slow.gravity:       # at rest under gravity: the static sag, not zero
            zero = np.zeros(e.shape[1])
            e[-1] = slow.static_deflection(self.theta_final)
            self.rest_before = np.concatenate([slow.static_deflection(pos[0]), zero, zero])
            self.rest_after = np.concatenate([e[-1], zero, zero])
        self.e_bar = e
        self.e_bar_dot = np.gradient(e, self.h, axis=0, edge_order=2)
        self.e_bar_ddot = np.gradient(self.e_bar_dot, self.h, axis=0, edge_order=2)
        self.t_grid = t
        self._n_grid = n_grid
        self._packed = np.hstack([self.e_bar, self.e_bar_dot, self.e_bar_ddot])
        self.n_e = e.shape[1]

    def theta(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(theta_d, theta_dot_d, theta_dd_d)`` at time t, each shape (n,).

        The arrays may be shared between calls: do not modify them in place.
        """
        if not self._quintic:
            pos, vel, acc = self.source(np.array([t]))
            return pos[0], vel[0], acc[0]
        if not 0.0 < t < self.t_d:
            return (self._theta0 if t <= 0.0 else self._theta_f), self._zn, self._zn
        disp, v, a, _ = quintic_terms(t / self.t_d, self._span, self.t_d)
        return self._theta0 + disp, v, a

    def theta_rows(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`theta` at many times t (N,): each (N, n), the same numbers."""
        t = np.asarray(t, float)
        if not self._quintic:
            pos, vel, acc = self.source(t)
            return np.asarray(pos, float), np.asarray(vel, float), np.asarray(acc, float)
        inside = (t > 0.0) & (t < self.t_d)
        s = np.where(inside, t / self.t_d, 0.0)[:, None]
        disp, v, a, _ = quintic_terms(s, self._span, self.t_d)
        p = self._theta0 + disp
        rest = np.where((t <= 0.0)[:, None], self._theta0, self._theta_f)
        out = inside[:, None]
        return np.where(out, p, rest), np.where(out, v, 0.0), np.where(out, a, 0.0)

    def jerk(self, t: float) -> np.ndarray:
        """``d theta_dd_d / dt`` at time t [rad/s^3], shape (n,) (zero outside (0, t_d))."""
        if not 0.0 < t < self.t_d:
            return np.zeros_like(self.theta_final)
        if not self._quintic:
            eps = 1e-6 * self.t_d
            return (self.theta(t + eps)[2] - self.theta(t - eps)[2]) / (2 * eps)
        return quintic_terms(t / self.t_d, self._span, self.t_d)[3]

    def elastic(self, t: float) -> np.ndarray:
        """``(e_bar, e_bar_dot, e_bar_ddot)`` packed, shape (3 n_e,), linear in t.

        Outside ``[0, t_d)`` the rest rows ``rest_before`` and ``rest_after`` (zero
        without gravity, the static sag with it); at ``t = 0`` the right limit (the
        quintic's jerk does not vanish there, so ``e_bar_dot`` jumps).
        """
        if t < 0.0:
            return self.rest_before
        if t >= self.t_d:
            return self.rest_after
        return self.interpolate(self._packed, t)

    def interpolate(self, table: np.ndarray, t: float) -> np.ndarray:
        """Row of ``table`` (one row per grid time, shape (n_grid + 1, k)) at t in
        [0, t_d], linear between grid times."""
        x = t / self.h
        i = min(int(x), self._n_grid - 1)
        f = x - i
        return (1.0 - f) * table[i] + f * table[i + 1]

    def interpolate_rows(self, table: np.ndarray, t: np.ndarray) -> np.ndarray:
        """:meth:`interpolate` at many times t (N,) in [0, t_d]: (N, k), the same numbers."""
        x = np.asarray(t, float) / self.h
        i = np.minimum(x.astype(np.int64), self._n_grid - 1)
        f = (x - i)[:, None]
        return (1.0 - f) * table[i] + f * table[i + 1]


class PlannedReference(Reference):
    """A planned path (:func:`~flexrun.controllers.planning.plan_rest_to_rest`) seen as a
    reference: link angles from the plan instead of the run's reference, and ``elastic``
    the planned elastic motion itself (not its quasi-steady part).

    Every table is packed in one array and interpolated once per time (the controller asks
    for several of them at the same t).

    Parameters
    ----------
    plan : PlannedPath
    slow : SlowModel

    Attributes
    ----------
    t_d : float
        End of the plan [s] (the run's t_d plus the plan's extension).
    """

    def __init__(self, plan, slow: SlowModel):
        t = plan.t
        self.source = plan
        self.plan = plan
        self.t_d = float(t[-1])
        self._quintic = False
        self.h = float(t[1] - t[0])
        self._n_grid = len(t) - 1
        self.t_grid = t
        self.theta_final = np.array(plan.theta[-1])
        n = self.n = plan.theta.shape[1]
        ne = self.n_e = plan.e.shape[1]
        self.e_bar = plan.e
        self.e_bar_dot = plan.e_dot
        self.e_bar_ddot = np.gradient(self.e_bar_dot, self.h, axis=0, edge_order=2)
        # quasi-steady state along the plan and its rate as the slow control computes it
        # (S_def M[:, theta] theta_ddd); the rigid-arm part M_r theta*_dd and f1
        th = slow.theta_slice
        M, h = slow.mass_bias_rows(plan.theta, plan.theta_dot)
        qs = np.hstack([slow.deflection_rows(M, h, plan.theta_dd),
                        np.einsum("kab,kb->ka", M[:, :, th], plan.theta_ddd) @ slow.S_def.T])
        Mr = M[:, th, th] + slow._J_diag
        rigid = np.hstack([np.einsum("kij,kj->ki", Mr, plan.theta_dd), h[:, th]])
        # columns: theta, theta_dot, theta_dd, theta_ddd | e, e_dot, e_ddot | qs, qs_dot |
        # tau* - M_r theta*_dd | f1
        self._table = np.hstack([plan.theta, plan.theta_dot, plan.theta_dd, plan.theta_ddd,
                                 self.e_bar, self.e_bar_dot, self.e_bar_ddot, qs,
                                 plan.tau - rigid[:, :n], rigid[:, n:]])
        self._cols = np.cumsum([0, 4 * n, 3 * ne, 2 * ne, n, n])
        self._after = np.zeros(self._table.shape[1])
        self._after[:n] = self.theta_final
        self._t_last, self._row = None, self._after

    def _at(self, t: float) -> np.ndarray:
        if t != self._t_last:
            self._row = (self._after if t >= self.t_d
                         else self.interpolate(self._table, max(t, 0.0)))
            self._t_last = t
        return self._row

    def theta(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r, n = self._at(t), self.n
        return r[:n], r[n:2 * n], r[2 * n:3 * n]

    def jerk(self, t: float) -> np.ndarray:
        return self._at(t)[3 * self.n:4 * self.n]

    def elastic(self, t: float) -> np.ndarray:
        c = self._cols
        return self._at(t)[c[1]:c[2]]

    def quasi_static(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Quasi-steady ``e_bar`` along the plan and the rate the slow control uses for
        it (each (n_e,)); zero after the plan."""
        r, c, ne = self._at(t), self._cols, self.n_e
        return r[c[2]:c[2] + ne], r[c[2] + ne:c[3]]

    def feedforward(self, t: float, velocity_terms: bool) -> np.ndarray:
        """Planned torque minus what eq 106 already gives on the plan (``M_r theta*_dd``,
        plus f1 with ``velocity_terms``), shape (n,) [N m]; zero after the plan."""
        r, c = self._at(t), self._cols
        out = r[c[3]:c[4]]
        return out - r[c[4]:c[5]] if velocity_terms else out
