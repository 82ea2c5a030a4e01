"""The reference seen by a tracking controller: link angles and the deflection they need.

:class:`Reference` wraps the run's reference trajectory (the quintic of eq 112, or any
object with ``t_d`` and ``__call__(t) -> (theta_d, theta_dot_d, theta_dd_d)``) and
precomputes, on a uniform grid over ``[0, t_d]``, the quasi-steady elastic coordinates
``e_bar(t)`` of :meth:`SlowModel.quasi_static` along it, with their first and second time
derivatives (central differences). :meth:`Reference.at` then costs a few microseconds, so
controllers can call it at every 1 ms step. After ``t_d`` the reference is at rest and
``e_bar = 0``.
"""

from __future__ import annotations

import math

import numpy as np

from flexrun.controllers.slow import SlowModel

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
        e = np.array([slow.quasi_static(p, v, a) for p, v, a in zip(pos, vel, acc,
                                                                    strict=True)])
        e[-1] = 0.0   # at rest at t_d (the quintic's rate and acceleration vanish there)
        self.e_bar = e
        self.e_bar_dot = np.gradient(e, self.h, axis=0, edge_order=2)
        self.e_bar_ddot = np.gradient(self.e_bar_dot, self.h, axis=0, edge_order=2)
        self.t_grid = t
        self._n_grid = n_grid
        self._packed = np.hstack([self.e_bar, self.e_bar_dot, self.e_bar_ddot])
        self.n_e = e.shape[1]
        self._zero = np.zeros(3 * self.n_e)

    def theta(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(theta_d, theta_dot_d, theta_dd_d)`` at time t, each shape (n,).

        The arrays may be shared between calls: do not modify them in place.
        """
        if not self._quintic:
            pos, vel, acc = self.source(np.array([t]))
            return pos[0], vel[0], acc[0]
        if not 0.0 < t < self.t_d:
            return (self._theta0 if t <= 0.0 else self._theta_f), self._zn, self._zn
        s = t / self.t_d
        s2 = s * s
        p = self._theta0 + (s2 * s * (10.0 - 15.0 * s + 6.0 * s2)) * self._span
        v = (30.0 * s2 * (1.0 - 2.0 * s + s2) / self.t_d) * self._span
        a = (60.0 * s * (1.0 - 3.0 * s + 2.0 * s2) / self.t_d**2) * self._span
        return p, v, a

    def jerk(self, t: float) -> np.ndarray:
        """``d theta_dd_d / dt`` at time t [rad/s^3], shape (n,) (zero outside (0, t_d))."""
        if not 0.0 < t < self.t_d:
            return np.zeros_like(self.theta_final)
        if not self._quintic:
            eps = 1e-6 * self.t_d
            return (self.theta(t + eps)[2] - self.theta(t - eps)[2]) / (2 * eps)
        s = t / self.t_d
        return (60.0 * (1.0 - 6.0 * s + 6.0 * s * s) / self.t_d**3) * self._span

    def elastic(self, t: float) -> np.ndarray:
        """``(e_bar, e_bar_dot, e_bar_ddot)`` packed, shape (3 n_e,), linear in t.

        Zero outside ``[0, t_d)``; at ``t = 0`` the right limit (the quintic's jerk does
        not vanish there, so ``e_bar_dot`` jumps).
        """
        if t < 0.0 or t >= self.t_d:
            return self._zero
        return self.interpolate(self._packed, t)

    def interpolate(self, table: np.ndarray, t: float) -> np.ndarray:
        """Row of ``table`` (one row per grid time, shape (n_grid + 1, k)) at t in
        [0, t_d], linear between grid times."""
        x = t / self.h
        i = min(int(x), self._n_grid - 1)
        f = x - i
        return (1.0 - f) * table[i] + f * table[i + 1]
