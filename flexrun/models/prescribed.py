"""Prescribed joint motion: the partitioned equations of motion (docs/model.md, section 17).

Some rigid joints follow given angles ``theta_k(t)`` with known rates and accelerations.
Their rows of ``M Q_dd = B tau - K Q - D Q_dot - h`` are dropped and the others become

    M_ff Q_dd_f = F_f - M_fk theta_dd_k,        F = B tau - K Q - D Q_dot - h (- dU_el/dQ),

and the dropped rows' residual is the torque that drives the motion (inverse dynamics):

    tau_k = M_kf Q_dd_f + M_kk theta_dd_k - F_k.

The kernels work in the chain kernels' internal order (:mod:`flexrun.models._kernels`):
the free kinematic block is gathered and solved by Cholesky, the rotors of the flexible
joints (never prescribed, never coupled in M) by one division each. The augmented state's
input work integrates ``tau . rate`` with the driving torques included, so the energy
balance of section 8 holds with W_in from the stored torque.

The prescription is passed as an int64 array ``pi`` (:func:`prescription`): ``[m, the
internal index of each prescribed theta (m), its joint index (m), the internal indices of
the free kinematic coordinates (nk - m)]``, and the values ``pv = (theta (m), theta_dot
(m), theta_dd (m))``.

numba's disk cache keys a function on its own file only, so the compiled clones here are
named after a hash of :mod:`flexrun.models._kernels` too (``_TAG``), as in
:mod:`flexrun.simulation.closed_loop`.
"""

from __future__ import annotations

import hashlib
import math
import sys
from pathlib import Path

import numpy as np

from flexrun.models import _kernels as _model_source
from flexrun.models._compile import compile_marked, interface, kernel
from flexrun.models._jit import kernels as _mk
from flexrun.models._kernels import (
    _lay,
    chol_solve_into,
    fill_rows,
    first_rows,
    forces_into,
    from_internal,
    hermite_into,
    input_into,
    to_internal,
    work,
)

__all__ = ["prescription", "prescribed_rhs", "prescribed_rk4", "drive_rows", "kernels"]


@kernel
def m_entry(wf, oM, nd, a, b):
    """``M[a, b]`` from the lower triangle of M in ``wf`` at ``oM`` (row width nd)."""
    return wf[oM + a * nd + b] if b <= a else wf[oM + b * nd + a]


@kernel
def prescribed_rhs_into(x, tau, pi, pv, prm, ix, wf, sz, S, drive, dx):
    """Derivative of the augmented internal-order state x with the joints of ``pi``
    prescribed at ``pv``, into dx; the driving torques go to ``drive`` (m,) [N m].

    The prescribed entries of x are overwritten with ``pv`` (the motion is a known
    function of time, not integrated) and their entries of ``tau`` (n,) set to 0 (a
    prescribed joint takes no input). ``S`` (``mf^2 + 3 mf`` with mf the free kinematic
    coordinates) is scratch. x and dx may not alias.
    """
    L = _lay(sz)
    nk, nd, oM, oF = L.nk, L.nd, L.w_m, L.w_f
    m = pi[0]
    mf = nk - m
    for c in range(m):
        a = pi[1 + c]
        x[a] = pv[c]
        x[nd + a] = pv[m + c]
        tau[pi[1 + m + c]] = 0.0
    power, dissipated = forces_into(x, tau, prm, ix, wf, sz, dx)
    # the free kinematic block: M_ff y = F_f - M_fk theta_dd_k
    ob = mf * mf
    for r in range(mf):
        a = pi[1 + 2 * m + r]
        s = wf[oF + a]
        for c in range(m):
            s -= m_entry(wf, oM, nd, a, pi[1 + c]) * pv[2 * m + c]
        S[ob + mf + r] = s
        for c in range(r + 1):
            S[r * mf + c] = m_entry(wf, oM, nd, a, pi[1 + 2 * m + c])
    y = S[ob + 2 * mf:ob + 3 * mf]
    ok = chol_solve_into(S, 0, mf, mf, ob, ob + mf, y)
    for r in range(mf):
        dx[nd + pi[1 + 2 * m + r]] = y[r]
    for c in range(m):
        dx[nd + pi[1 + c]] = pv[2 * m + c]
    for a in range(nk, nd):         # the rotors: diagonal rows of M
        dx[nd + a] = wf[oF + a] / wf[oM + a * nd + a] if ok else np.nan
    # the dropped rows' residual: the driving torques
    for c in range(m):
        a = pi[1 + c]
        s = -wf[oF + a]
        for b in range(nk):
            s += m_entry(wf, oM, nd, a, b) * dx[nd + b]
        drive[c] = s
        power += s * pv[m + c]
    dx[2 * nd] = power
    dx[2 * nd + 1] = dissipated


@kernel
def scratch_size(pi, sz):
    """Length of the scratch ``S`` of :func:`prescribed_rhs_into`."""
    mf = _lay(sz).nk - pi[0]
    return mf * mf + 3 * mf


@kernel
def drive_rows_into(X, TAU, PV, pi, prm, ix, wf, sz, D):
    """Driving torques ``D`` (N, m) at the Q-order states X (N, nx) under the inputs TAU
    (N, n) with the prescription ``PV`` (N, 3m) of each row."""
    nx = X.shape[1]
    xi = np.empty(nx)
    dx = np.empty(nx)
    tau = np.empty(TAU.shape[1])
    S = np.empty(scratch_size(pi, sz))
    for r in range(X.shape[0]):
        to_internal(X[r], ix, xi)
        for j in range(tau.shape[0]):
            tau[j] = TAU[r, j]
        prescribed_rhs_into(xi, tau, pi, PV[r], prm, ix, wf, sz, S, D[r], dx)


@kernel
def prescribed_rk4_into(x0, h, n_steps, t_out, prm, ix, sig, pi, PV, sz, X, D, last):
    """Fixed-step RK4 of the partitioned equations from t = 0 over n_steps of h, sampled at
    ``t_out`` into X (rows NaN on entry), Q order in and out.

    ``D`` (N, m) gets the driving torques of the output rows on the step grid (those of
    the first stage of the step they start, the same state, prescription and one-sided
    input); the other rows stay as they are (NaN on entry).

    ``PV`` (2 n_steps + 1, 3m) holds the prescription at the half steps ``k h / 2`` (the
    RK4 stages). The open-loop input ``sig`` (:func:`~flexrun.models._kernels.compact_input`)
    is sampled one-sidedly as in :func:`~flexrun.models._kernels.rk4_step_into`. After each
    step the prescribed angles and rates are set to their values at the step's end. Output
    rows on the step grid take the state, others the cubic Hermite interpolant of the step.
    Stops at the first non-finite state (``last`` gets the state before it).

    Returns
    -------
    n_filled, steps, nfev : int
    """
    n = len(sz[0])
    L = _lay(sz)
    nx, nd = L.nx, L.nd
    m = pi[0]
    nout = t_out.shape[0]
    tol = 1e-6 * h
    x = np.empty(nx)
    xn = np.empty(nx)
    xs = np.empty(nx)
    xo = np.empty(nx)
    k1 = np.empty(nx)
    k2 = np.empty(nx)
    k3 = np.empty(nx)
    k4 = np.empty(nx)
    f1 = np.empty(nx)
    tau = np.empty(n)
    drive = np.empty(m)
    S = np.empty(scratch_size(pi, sz))
    wf = work(sz)
    pending = np.empty(nout, dtype=np.int64)
    to_internal(x0, ix, x)
    jo = npend = first_rows(x0, 0.0, tol, t_out, X, pending)
    nfev = 0
    for step in range(n_steps):
        t = step * h
        t1 = (step + 1) * h
        j = 2 * step
        input_into(sig, t, 1.0, tol, tau)
        prescribed_rhs_into(x, tau, pi, PV[j], prm, ix, wf, sz, S, drive, k1)
        fill_rows(D, pending, npend, drive)
        npend = 0
        for a in range(nx):
            xs[a] = x[a] + 0.5 * h * k1[a]
        input_into(sig, t + 0.5 * h, 1.0, 0.0, tau)
        prescribed_rhs_into(xs, tau, pi, PV[j + 1], prm, ix, wf, sz, S, drive, k2)
        for a in range(nx):
            xs[a] = x[a] + 0.5 * h * k2[a]
        input_into(sig, t + 0.5 * h, 1.0, 0.0, tau)
        prescribed_rhs_into(xs, tau, pi, PV[j + 1], prm, ix, wf, sz, S, drive, k3)
        for a in range(nx):
            xs[a] = x[a] + h * k3[a]
        input_into(sig, t1, -1.0, tol, tau)
        prescribed_rhs_into(xs, tau, pi, PV[j + 2], prm, ix, wf, sz, S, drive, k4)
        for a in range(nx):
            xn[a] = x[a] + (h / 6.0) * (k1[a] + 2.0 * k2[a] + 2.0 * k3[a] + k4[a])
        for c in range(m):
            xn[pi[1 + c]] = PV[j + 2, c]
            xn[nd + pi[1 + c]] = PV[j + 2, m + c]
        nfev += 4
        for a in range(nx):
            if not math.isfinite(xn[a]):
                from_internal(x, ix, last)
                return jo, step, nfev
        have_f1 = False
        while jo < nout and t_out[jo] <= t1 + tol:
            if abs(t_out[jo] - t1) <= tol:
                from_internal(xn, ix, X[jo])
                pending[npend] = jo
                npend += 1
            else:
                if not have_f1:
                    input_into(sig, t1, -1.0, tol, tau)
                    prescribed_rhs_into(xn, tau, pi, PV[j + 2], prm, ix, wf, sz, S, drive,
                                        f1)
                    nfev += 1
                    have_f1 = True
                hermite_into((t_out[jo] - t) / h, h, x, k1, xn, f1, xo)
                from_internal(xo, ix, X[jo])
            jo += 1
        x, xn = xn, x
    if npend:
        input_into(sig, n_steps * h, 1.0, tol, tau)
        prescribed_rhs_into(x, tau, pi, PV[2 * n_steps], prm, ix, wf, sz, S, drive, k1)
        fill_rows(D, pending, npend, drive)
    return jo, n_steps, nfev


@interface
def prescription(P, joints):
    """The int64 array ``pi`` of the rigid joints ``joints`` (0-based) of the chain with
    kernel parameters P (see the module docstring).

    Parameters
    ----------
    P : KernelParams
    joints : sequence of int
        Prescribed joints, 0-based, each rigid.

    Returns
    -------
    ndarray of int64, shape (1 + nk + m,)
    """
    _, ix, sz = _mk.prepare(P)
    L = _lay(sz)
    nd, nk = L.nd, L.nk
    where = np.empty(nd, dtype=np.int64)        # internal index of each Q index
    where[ix[:nd]] = np.arange(nd)
    joints = [int(j) for j in joints]
    k_int = [int(where[P.i_theta[j]]) for j in joints]
    free = [a for a in range(nk) if a not in k_int]
    return np.array([len(joints), *k_int, *joints, *free], dtype=np.int64)


@interface
def prescribed_rhs(x, tau, P, pi, pv):
    """:func:`prescribed_rhs_into` in Q order: ``(dx, drive)`` for the state x (nx,), the
    inputs tau (n,) and the prescription values pv (3m,).

    Parameters
    ----------
    x : ndarray, shape (2 n_dof + 2,)
    tau : ndarray, shape (n,)
        Input torques [N m] (the prescribed joints' entries are ignored).
    P : KernelParams
    pi : ndarray of int64
        From :func:`prescription`.
    pv : ndarray, shape (3 m,)
        theta [rad], theta_dot [rad/s], theta_dd [rad/s^2] of the prescribed joints.

    Returns
    -------
    dx : ndarray, shape (2 n_dof + 2,)
    drive : ndarray, shape (m,)
        The driving torques [N m].
    """
    prm, ix, sz = _mk.prepare(P)
    nx = x.shape[0]
    xi = np.empty(nx)
    di = np.empty(nx)
    to_internal(np.ascontiguousarray(x, dtype=float), ix, xi)
    drive = np.empty(int(pi[0]))
    prescribed_rhs_into(xi, np.array(tau, dtype=float), pi, np.ascontiguousarray(pv, float),
                        prm, ix, work(sz), sz, np.empty(scratch_size(pi, sz)), drive, di)
    dx = np.empty(nx)
    from_internal(di, ix, dx)
    return dx, drive


@interface
def drive_rows(X, TAU, PV, P, pi):
    """The driving torques (N, m) [N m] at the Q-order states X (N, nx), inputs TAU (N, n)
    and prescription values PV (N, 3m) (:func:`drive_rows_into`).

    Parameters
    ----------
    X : ndarray, shape (N, 2 n_dof + 2)
    TAU : ndarray, shape (N, n)
    PV : ndarray, shape (N, 3 m)
    P : KernelParams
    pi : ndarray of int64

    Returns
    -------
    ndarray, shape (N, m)
    """
    prm, ix, sz = _mk.prepare(P)
    X = np.ascontiguousarray(X, dtype=float)
    D = np.empty((X.shape[0], int(pi[0])))
    drive_rows_into(X, np.ascontiguousarray(TAU, dtype=float),
                    np.ascontiguousarray(PV, dtype=float), pi, prm, ix, work(sz), sz, D)
    return D


@interface
def prescribed_rk4(x0, h, n_steps, t_out, P, sig, pi, PV):
    """:func:`prescribed_rk4_into` for the chain with kernel parameters P.

    Parameters
    ----------
    x0 : ndarray, shape (2 n_dof + 2,)
        Initial state, Q order (the prescribed entries at their values at t = 0).
    h : float
        Step [s].
    n_steps : int
    t_out : ndarray, shape (N,)
        Output times [s].
    P : KernelParams
    sig : ndarray
        Flat open-loop input (:func:`~flexrun.models._kernels.compact_input`).
    pi : ndarray of int64
        From :func:`prescription`.
    PV : ndarray, shape (2 n_steps + 1, 3 m)
        The prescription at the half steps.

    Returns
    -------
    X : ndarray, shape (N, 2 n_dof + 2)
        NaN beyond the rows filled.
    D : ndarray, shape (N, m)
        The driving torques [N m] of the rows on the step grid (NaN elsewhere).
    n_filled, steps, nfev : int
    last : ndarray, shape (2 n_dof + 2,)
        The last finite state when the run stopped early (NaN otherwise).
    """
    prm, ix, sz = _mk.prepare(P)
    x0 = np.ascontiguousarray(x0, dtype=float)
    X = np.full((t_out.shape[0], x0.shape[0]), np.nan)
    D = np.full((t_out.shape[0], int(pi[0])), np.nan)
    last = np.full(x0.shape[0], np.nan)
    filled, steps, nfev = prescribed_rk4_into(
        x0, float(h), int(n_steps), np.ascontiguousarray(t_out, dtype=float), prm, ix, sig,
        pi, np.ascontiguousarray(PV, dtype=float), sz, X, D, last)
    return X, D, int(filled), int(steps), int(nfev), last


_TAG = hashlib.sha1(Path(_model_source.__file__).read_bytes()).hexdigest()[:10]
_compiled = compile_marked(sys.modules[__name__], uses=vars(_mk), salt=_TAG)
#: The functions in use: compiled when numba is available, else the Python ones above.
kernels = _compiled if _compiled is not None else sys.modules[__name__]
