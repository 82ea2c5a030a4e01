"""Prescribed joint motion: the motion profiles and the integration (docs/model.md,
section 17).

A :class:`Motion` gives the angles of some rigid joints as functions of time, with their
exact rates and accelerations: the spin-up of Kane, Ryan and Banerjee (:func:`spin_up`),
the quintic rest-to-rest move of the paper's eq 112 (:func:`quintic`) and a table
interpolated by a cubic spline with zero end rates (:func:`spline_table`).
:func:`integrate_prescribed` integrates the other coordinates under it (the partitioned
equations of :mod:`flexrun.models.prescribed`, RK4 compiled or any ``solve_ivp`` method) and
stores the driving torque (inverse dynamics) as the prescribed joints' applied torque.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from flexrun.errors import InputError, ModelError
from flexrun.models._jit import kernels as _mk
from flexrun.models.chain import Chain
from flexrun.models.prescribed import kernels as _pk
from flexrun.models.prescribed import prescription
from flexrun.simulation.inputs import InputSignal, Quintic
from flexrun.simulation.integrate import (
    ADAPTIVE_METHODS,
    IntegrationResult,
    _adaptive,
    _failure_message,
    _whole_steps,
    signal_and_grid,
)
from flexrun.simulation.stability import rk4_substeps

__all__ = ["Motion", "spin_up", "quintic", "spline_table", "integrate_prescribed"]

#: One joint's profile: times (N,) -> (theta, theta_dot, theta_dd), each (N,).
Profile = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Motion:
    """The prescribed motion of some rigid joints.

    Attributes
    ----------
    joints : tuple of int
        The prescribed joints, 0-based, increasing.
    profiles : tuple of callables
        Per joint, ``profile(t) -> (theta [rad], theta_dot [rad/s], theta_dd [rad/s^2])``
        for times t of shape (N,), each (N,).
    breaks : tuple of float
        Times [s] where an acceleration or its derivative is not smooth (the adaptive
        solvers integrate piecewise between them).
    """

    joints: tuple[int, ...]
    profiles: tuple[Profile, ...]
    breaks: tuple[float, ...] = ()

    def __post_init__(self):
        if len(self.joints) != len(self.profiles) or not self.joints:
            raise InputError("a motion needs one profile per prescribed joint")
        if len(set(self.joints)) != len(self.joints):
            raise InputError("a joint is prescribed twice")

    @property
    def m(self) -> int:
        """Number of prescribed joints."""
        return len(self.joints)

    def __call__(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(theta, theta_dot, theta_dd)`` of the prescribed joints at times t (N,), each
        (N, m) [rad, rad/s, rad/s^2]."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        parts = [p(t) for p in self.profiles]
        return tuple(np.stack([np.asarray(p[k], float) for p in parts], axis=-1)
                     for k in range(3))

    def values(self, t) -> np.ndarray:
        """The rows ``(theta (m), theta_dot (m), theta_dd (m))`` at times t (N,): (N, 3m),
        the prescription values the kernels take."""
        return np.ascontiguousarray(np.concatenate(self(t), axis=-1))

    def start(self, chain: Chain, x0: np.ndarray) -> np.ndarray:
        """``x0`` (n_state,) with the prescribed angles and rates at their values at t = 0."""
        x = np.array(x0, dtype=float)
        th, thd, _ = self(np.zeros(1))
        x[chain.i_theta[list(self.joints)]] = th[0]
        x[chain.n_dof + chain.i_theta[list(self.joints)]] = thd[0]
        return x

    def impose(self, chain: Chain, t: np.ndarray, X: np.ndarray) -> np.ndarray:
        """States X (N, n_state) at times t with the prescribed angles and rates set to the
        profile's exact values (in place; returned)."""
        th, thd, _ = self(t)
        idx = chain.i_theta[list(self.joints)]
        X[:, idx] = th
        X[:, chain.n_dof + idx] = thd
        return X


def _per_joint(value, m: int, name: str) -> np.ndarray:
    v = np.atleast_1d(np.asarray(value, dtype=float))
    if v.shape == (1,):
        v = np.full(m, v[0])
    if v.shape != (m,):
        raise InputError(f"{name} has {v.size} values for {m} prescribed joints")
    return v


def _spin_up_profile(theta0: float, omega: float, T: float) -> Profile:
    a = 2 * np.pi / T

    def profile(t):
        inside = t <= T
        th = np.where(inside, (omega / T) * (t**2 / 2 + (np.cos(a * t) - 1) / a**2),
                      omega * (t - T / 2))
        thd = np.where(inside, (omega / T) * (t - np.sin(a * t) / a), omega)
        thdd = np.where(inside, (omega / T) * (1 - np.cos(a * t)), 0.0)
        before = t < 0
        return (theta0 + np.where(before, 0.0, th), np.where(before, 0.0, thd),
                np.where(before, 0.0, thdd))

    return profile


def spin_up(joints: Sequence[int], theta0, omega, T) -> Motion:
    """The spin-up of Kane, Ryan and Banerjee (docs/model.md, sections 15 and 17):
    ``theta(t) = theta0 + (Omega/T)(t^2/2 + (T/(2 pi))^2 (cos(2 pi t/T) - 1))`` for
    ``0 <= t <= T``, then ``theta0 + Omega (t - T/2)``.

    Parameters
    ----------
    joints : sequence of int
        Prescribed joints, 0-based.
    theta0, omega, T : float or array_like, shape (m,)
        Initial angles [rad], final rates Omega [rad/s], spin-up times T [s] (> 0).

    Returns
    -------
    Motion
    """
    m = len(joints)
    th0, om, TT = (_per_joint(v, m, k) for v, k in ((theta0, "theta0"), (omega, "Omega"),
                                                     (T, "T")))
    if np.any(TT <= 0):
        raise InputError("T must be > 0")
    return Motion(tuple(int(j) for j in joints),
                  tuple(_spin_up_profile(*v) for v in zip(th0, om, TT, strict=True)),
                  tuple(sorted(set(TT.tolist()))))


def _quintic_profile(theta0: float, thetaf: float, t_d: float) -> Profile:
    q = Quintic([theta0], [thetaf], t_d)

    def profile(t):
        pos, vel, acc = q(t)
        return pos[..., 0], vel[..., 0], acc[..., 0]

    return profile


def quintic(joints: Sequence[int], theta0, thetaf, t_d) -> Motion:
    """The quintic rest-to-rest move of the paper's eq 112 (docs/model.md, section 5)
    from ``theta0`` to ``thetaf`` in ``t_d``, then held.

    Parameters
    ----------
    joints : sequence of int
        Prescribed joints, 0-based.
    theta0, thetaf : float or array_like, shape (m,)
        Start and end angles [rad].
    t_d : float or array_like, shape (m,)
        Durations [s] (> 0).

    Returns
    -------
    Motion
    """
    m = len(joints)
    th0, thf, td = (_per_joint(v, m, k) for v, k in ((theta0, "theta0"), (thetaf, "thetaf"),
                                                      (t_d, "t_d")))
    if np.any(td <= 0):
        raise InputError("t_d must be > 0")
    return Motion(tuple(int(j) for j in joints),
                  tuple(_quintic_profile(*v) for v in zip(th0, thf, td, strict=True)),
                  tuple(sorted(set(td.tolist()))))


def _spline_profile(spline, t0: float, t1: float) -> Profile:
    d1, d2 = spline.derivative(1), spline.derivative(2)
    first, final = float(spline(t0)), float(spline(t1))

    def profile(t):
        inside = (t >= t0) & (t <= t1)
        tc = np.clip(t, t0, t1)
        th = np.where(inside, spline(tc), np.where(t < t0, first, final))
        return th, np.where(inside, d1(tc), 0.0), np.where(inside, d2(tc), 0.0)

    return profile


def spline_table(joints: Sequence[int], t, theta) -> Motion:
    """Angles from a table, interpolated by a cubic spline with zero rates at its ends,
    held before the first and after the last time.

    Parameters
    ----------
    joints : sequence of int
        Prescribed joints, 0-based.
    t : array_like, shape (k,)
        Strictly increasing times [s], k >= 2.
    theta : array_like, shape (k,) or (k, m)
        Angles [rad] (one column for every prescribed joint, or one per joint).

    Returns
    -------
    Motion
    """
    from scipy.interpolate import CubicSpline  # scipy stays out of `import flexrun`

    m = len(joints)
    tt = np.asarray(t, dtype=float)
    th = np.asarray(theta, dtype=float)
    if th.ndim == 1:
        th = np.repeat(th[:, None], m, axis=1)
    if tt.ndim != 1 or len(tt) < 2 or np.any(np.diff(tt) <= 0):
        raise InputError("t must be at least two strictly increasing times")
    if th.shape != (len(tt), m):
        raise InputError(f"theta has shape {th.shape}; expected ({len(tt)}, {m})")
    profiles = tuple(_spline_profile(CubicSpline(tt, th[:, c], bc_type="clamped"),
                                     float(tt[0]), float(tt[-1])) for c in range(m))
    return Motion(tuple(int(j) for j in joints), profiles, tuple(tt.tolist()))


def integrate_prescribed(chain: Chain, x0: np.ndarray, t_end: float, motion: Motion, *,
                         method: str = "rk4", dt: float = 1e-3,
                         t_out: np.ndarray | None = None, signal: InputSignal | None = None,
                         rtol: float = 1e-8, atol: float = 1e-10,
                         check_step: str | bool = "substep") -> IntegrationResult:
    """Integrate the chain over ``[0, t_end]`` with the joints of ``motion`` prescribed.

    The prescribed angles and rates follow the profile exactly (``x0``'s are replaced by
    their values at t = 0); the other coordinates obey the partitioned equations of
    :mod:`flexrun.models.prescribed`. ``tau`` of the result holds the open-loop input on the
    free joints and the driving torque on the prescribed ones, and the state's input work
    integrates both.

    Parameters
    ----------
    chain : Chain
    x0 : ndarray, shape (n_state,)
    t_end : float
        Horizon [s].
    motion : Motion
    method : str
        ``"rk4"`` (fixed step, compiled) or a :func:`scipy.integrate.solve_ivp` method.
    dt : float
        RK4 step [s].
    t_out : ndarray, optional
        Output times (default every ``dt``).
    signal : InputSignal, optional
        Open-loop torques of the free joints (zero on the prescribed ones).
    rtol, atol : float
        Tolerances of the adaptive methods.
    check_step : {"substep", "refuse", "off"} or bool
        As :func:`flexrun.simulation.integrate.integrate` (the step is checked on the
        chain's linearisation at ``x0``, which holding joints only makes less stiff).

    Returns
    -------
    IntegrationResult
    """
    if method != "rk4" and method not in ADAPTIVE_METHODS:
        raise ModelError(f"unknown solver method {method!r}")
    n = chain.n
    signal, t_out = signal_and_grid(n, signal, t_end, dt, t_out)
    P = chain.kernel_params
    pi = prescription(P, motion.joints)
    x0 = motion.start(chain, x0)
    start = time.perf_counter()
    if method == "rk4":
        sub = rk4_substeps(chain, x0, dt, check_step)
        h = dt / sub.count
        n_steps = _whole_steps(t_end, dt) * sub.count
        packed = signal.packed()
        sig = _mk.compact_input(packed, packed[0].shape[1])
        PV = motion.values(np.arange(2 * n_steps + 1) * (0.5 * h))
        X, D, filled, steps, nfev, last = _pk.prescribed_rk4(x0, h, n_steps, t_out, P, sig,
                                                             pi, PV)
        ok = filled == len(t_out)
        msg = "finished" if ok else _failure_message((steps + 1) * h, last)
        X, D = X[:filled], D[:filled]
        extra = {"substeps": sub}
    else:
        def rhs(t, x, tau):
            return _pk.prescribed_rhs(x, tau, P, pi, motion.values(np.array([t]))[0])[0]

        res = _adaptive(chain, x0, t_end, method, t_out, signal, None, rtol, atol, rhs=rhs,
                        breaks=motion.breaks)
        X, ok, msg, nfev, steps = res.x, res.success, res.message, res.nfev, res.n_steps
        D = np.full((len(X), motion.m), np.nan)
        extra = {}
    t = t_out[:len(X)]
    motion.impose(chain, t, X)
    tau = signal(t, side=1)
    off = np.flatnonzero(np.isnan(D).any(axis=1))      # rows between steps, adaptive rows
    if off.size:
        D[off] = _pk.drive_rows(X[off], tau[off], motion.values(t[off]), P, pi)
    tau[:, list(motion.joints)] = D
    res = IntegrationResult(t, X, tau, ok, 0 if ok else -1, msg, nfev, steps, extra=extra)
    res.wall_time_s = time.perf_counter() - start
    return res
