"""Per-step arithmetic of the tracking controllers, compiled with numba when available.

A controller is called from Python at every 1 ms step; with numpy each of its dozens of
operations on 2-vectors costs about a microsecond. These plain-Python functions do the
same work in one call; each is marked ``@kernel`` and :data:`kernels` holds their
numba-compiled versions (:func:`flexrun.models._compile.compile_marked`, like
:mod:`flexrun.models._jit`) or, with ``FLEXRUN_JIT=0`` or without numba, the functions
themselves. They call no other compiled function, so their on-disk cache cannot go stale
when :mod:`flexrun.models._kernels` changes.

The compiled closed loop (:mod:`flexrun.simulation.closed_loop`) calls the same
functions, so both paths of a law do the same arithmetic in the same order.

Shapes: n links, ``n_dof`` coordinates, ``n_e`` elastic coordinates, x the augmented state.
"""

from __future__ import annotations

import sys

import numpy as np

from flexrun.models._compile import compile_marked, kernel

__all__ = ["kernels", "rest_state", "slow_control", "pd_torque", "state_feedback",
           "lqr_torque"]


@kernel
def rest_state(x, nd, q0):
    """``(Q, Q_dot)`` of x with the modal coordinates and rates set to zero (each (n_dof,))."""
    Q = x[:nd].copy()
    Qd = x[nd:2 * nd].copy()
    for i in range(q0, nd):
        Q[i] = 0.0
        Qd[i] = 0.0
    return Q, Qd


@kernel
def slow_control(x, M, h, g, pos, vel, acc, jerk, Kps, Kvs, J_flex, S_def, th0, nd, use_f1,
                 use_g):
    """Slow control of eq 106 and the quasi-steady state of the commanded acceleration.

    Parameters
    ----------
    x : (n_state,)
    M, h : (n_dof, n_dof), (n_dof,)
        Mass matrix and velocity terms at the measured (theta, theta_dot), q = 0; ``h``
        includes the gravity force ``dU_g/dQ`` there (zero without gravity).
    g : (n_dof,)
        The gravity force alone at the same configuration (``h`` at rest), read when
        ``use_g``.
    pos, vel, acc, jerk : (n,)
        Reference and its derivatives at this time.
    Kps, Kvs : (n, n)
    J_flex : (n,)
        Rotor inertia of the flexible joints (0 for rigid ones).
    S_def : (n_e, n_dof)
        Quasi-steady map: ``e_bar = S_def (M[:, theta] theta_dd + h)``.
    th0 : int
        Index of theta_1 in Q (the link angles are contiguous).
    use_f1 : bool
        Add the velocity terms f1 to the slow torque (``h``'s theta rows: f1 plus the
        gravity torque).
    use_g : bool
        Add the gravity torque ``g(theta)`` (``g``'s theta rows) when f1 is not added
        (with f1 it is in ``h`` already).

    Returns
    -------
    tau : (n,)
        ``M_r v + g(theta) [+ f1]`` with ``v = acc + Kps (pos - theta) + Kvs (vel -
        theta_dot)`` (``g`` only with ``use_f1`` or ``use_g``).
    e_bar : (n_e,)
        Quasi-steady elastic coordinates for the acceleration v.
    e_bar_dot : (n_e,)
        Their rate on the slow manifold (theta_dd = v):
        ``v_dot = jerk + Kps (vel - theta_dot) + Kvs (acc - v)``.
    """
    n = pos.shape[0]
    ne = S_def.shape[0]
    ep = np.empty(n)
    ev = np.empty(n)
    for i in range(n):
        ep[i] = pos[i] - x[th0 + i]
        ev[i] = vel[i] - x[nd + th0 + i]
    v = acc.copy()
    for i in range(n):
        for j in range(n):
            v[i] += Kps[i, j] * ep[j] + Kvs[i, j] * ev[j]
    v_dot = jerk.copy()
    for i in range(n):
        for j in range(n):
            v_dot[i] += Kps[i, j] * ev[j] + Kvs[i, j] * (acc[j] - v[j])
    tau = np.zeros(n)
    for i in range(n):
        s = J_flex[i] * v[i]
        for j in range(n):
            s += M[th0 + i, th0 + j] * v[j]
        if use_f1:
            tau[i] = s + h[th0 + i]
        elif use_g:
            tau[i] = s + g[th0 + i]
        else:
            tau[i] = s
    gen = h.copy()          # generalised force of the motion: M[:, theta] v + h
    gen_dot = np.zeros(nd)
    for a in range(nd):
        for j in range(n):
            gen[a] += M[a, th0 + j] * v[j]
            gen_dot[a] += M[a, th0 + j] * v_dot[j]
    e_bar = np.zeros(ne)
    e_dot = np.zeros(ne)
    for k in range(ne):
        for a in range(nd):
            e_bar[k] += S_def[k, a] * gen[a]
            e_dot[k] += S_def[k, a] * gen_dot[a]
    return tau, e_bar, e_dot


@kernel
def pd_torque(Kp, Kd, pos, vel, x, iy, nd):
    """``Kp (pos - x[iy]) + Kd (vel - x[nd + iy])`` [N m], shape (n,)."""
    n = pos.shape[0]
    tau = np.empty(n)
    for i in range(n):
        a = 0.0
        b = 0.0
        for j in range(n):
            a += Kp[i, j] * (pos[j] - x[iy[j]])
            b += Kd[i, j] * (vel[j] - x[nd + iy[j]])
        tau[i] = a + b
    return tau


@kernel
def state_feedback(K, z):
    """``-K z``, shape (K.shape[0],)."""
    out = np.empty(K.shape[0])
    for i in range(K.shape[0]):
        s = 0.0
        for c in range(K.shape[1]):
            s += K[i, c] * z[c]
        out[i] = -s
    return out


@kernel
def lqr_torque(K, x, x_ref, tau_ff):
    """``tau_ff - K (x[:m] - x_ref)`` with m = len(x_ref), shape (n,)."""
    out = np.empty(K.shape[0])
    for i in range(K.shape[0]):
        s = 0.0
        for c in range(x_ref.shape[0]):
            s += K[i, c] * (x[c] - x_ref[c])
        out[i] = tau_ff[i] - s
    return out


_compiled = compile_marked(sys.modules[__name__])
#: The functions in use: compiled when numba is available, else the Python ones above.
kernels = _compiled if _compiled is not None else sys.modules[__name__]
