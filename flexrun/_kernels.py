"""Numerical kernels of the chain model: mass matrix, velocity terms, right-hand side, RK4.

These are plain Python functions over numpy arrays and scalars, written so that numba can
compile them (``flexrun._jit`` does, with an on-disk cache). The uncompiled functions are the
reference path the tests compare the compiled ones against.

Method (one derivation among several possible, see ``docs/model.md``). In the plane a 2x2
matrix ``[[a, -b], [b, a]]`` is the complex number ``a + i b``, so the rigid rotation
``A(theta)`` is ``exp(i theta)`` and the paper's elastic transformation ``E(s)`` is ``1 + i s``.
The frame of link i is the complex number ``c_i = prod_{k<i} (1 + i s_k) exp(i Theta_i)`` and
a point of link i is ``r_i(x) = p_i + c_i (x + i v_i(x))``. Its Jacobian column for each
coordinate is a linear combination of the basis ``(1, x, phi_1(x), ..., phi_nm(x))`` with
complex coefficients ``C`` (shape (2 + n_m, n_dof)), and the velocity-product part of its
acceleration has coefficients ``A``. With the rho-weighted Gram matrix ``G`` of the basis,

    M     += Re(C^H G C)            (link mass matrix)
    h     += Re(C^H G A)            (all Coriolis/centrifugal terms, Kane's form)

which is exactly Lagrange's equations with the Christoffel terms of M (for T = 1/2 int |r_dot|^2
the identity d r_dot / d Q_dot = d r / d Q holds). Point masses (hubs, payload) add the same
with ``G = m``; rotors and the payload's rotational inertia add a constant matrix ``M0``.
The equations solved are ``M(Q) Q_dd = B tau - K Q - D Q_dot - h(Q, Q_dot)``.

The parameter tuple ``P`` (built by :meth:`flexrun.chain.Chain.kernel_params`) holds
``(n, nm, i_theta, i_q, length, phi_l, dphi_l, gram, hub, payload_mass, M0, K, D, B)``.
"""

from __future__ import annotations

import math

import numpy as np


def mass_bias(Q, Qd, P):
    """Mass matrix ``M(Q)`` (n_dof, n_dof) and velocity terms ``h(Q, Q_dot)`` (n_dof,)."""
    n, nm, i_th, i_q, length, phi_l, dphi_l, gram, hub, mp, M0, K, D, B = P
    nd = Q.shape[0]
    k = 2 + nm
    M = M0.copy()
    h = np.zeros(nd)
    c = 1.0 + 0.0j          # frame of the current link
    cd = 0.0 + 0.0j         # its rate
    ca = 0.0 + 0.0j         # velocity-product part of its acceleration
    Jc = np.zeros(nd, dtype=np.complex128)
    p = 0.0 + 0.0j          # origin of the current link
    pd = 0.0 + 0.0j
    pa = 0.0 + 0.0j
    Jp = np.zeros(nd, dtype=np.complex128)
    C = np.zeros((k, nd), dtype=np.complex128)
    A = np.zeros(k, dtype=np.complex128)
    CR = np.zeros((k, nd))
    CI = np.zeros((k, nd))
    for i in range(n):
        # rigid rotation exp(i theta_i): f' = i f, f'' = -f
        it = i_th[i]
        f = complex(math.cos(Q[it]), math.sin(Q[it]))
        w = Qd[it]
        ca = ca * f + 2.0j * cd * f * w - c * f * w * w
        cd = cd * f + 1.0j * c * f * w
        for a in range(nd):
            Jc[a] = Jc[a] * f
        c = c * f
        Jc[it] += 1.0j * c
        # link body: basis (1, x, phi_j)
        q0 = i_q[i]
        for a in range(nd):
            C[0, a] = Jp[a]
            C[1, a] = Jc[a]
        A[0] = pa
        A[1] = ca
        for j in range(nm):
            qj = Q[q0 + j]
            for a in range(nd):
                C[2 + j, a] = 1.0j * qj * Jc[a]
            C[2 + j, q0 + j] += 1.0j * c
            A[2 + j] = 1.0j * (qj * ca + 2.0 * cd * Qd[q0 + j])
        _add_gram(M, h, C, A, gram[i], CR, CI)
        # tip of link i: p_{i+1} = p_i + c_i (l_i + i v_i(l_i))
        v = 0.0
        vd = 0.0
        s = 0.0
        sd = 0.0
        for j in range(nm):
            v += phi_l[i, j] * Q[q0 + j]
            vd += phi_l[i, j] * Qd[q0 + j]
            s += dphi_l[i, j] * Q[q0 + j]
            sd += dphi_l[i, j] * Qd[q0 + j]
        z = complex(length[i], v)
        pa = pa + ca * z + 2.0j * cd * vd
        pd = pd + cd * z + 1.0j * c * vd
        p = p + c * z
        for a in range(nd):
            Jp[a] = Jp[a] + Jc[a] * z
        for j in range(nm):
            Jp[q0 + j] += 1.0j * c * phi_l[i, j]
        # point mass at the tip: the next hub or the payload
        m_tip = hub[i + 1] if i + 1 < n else mp
        if m_tip != 0.0:
            _add_point(M, h, Jp, pa, m_tip)
        # elastic factor (1 + i s_i): f' = i dphi_l on q_i, f'' = 0
        f = complex(1.0, s)
        ca = ca * f + 2.0j * cd * sd
        cd = cd * f + 1.0j * c * sd
        for a in range(nd):
            Jc[a] = Jc[a] * f
        for j in range(nm):
            Jc[q0 + j] += 1.0j * c * dphi_l[i, j]
        c = c * f
    return M, h


def _add_gram(M, h, C, A, G, CR, CI):
    """``M += Re(C^H G C)``, ``h += Re(C^H G A)`` for a real symmetric G."""
    k, nd = C.shape
    for r in range(k):
        for a in range(nd):
            CR[r, a] = C[r, a].real
            CI[r, a] = C[r, a].imag
    GR = G @ CR
    GI = G @ CI
    M += CR.T @ GR + CI.T @ GI
    AR = np.empty(k)
    AI = np.empty(k)
    for r in range(k):
        AR[r] = A[r].real
        AI[r] = A[r].imag
    h += GR.T @ AR + GI.T @ AI


def _add_point(M, h, Jp, pa, m):
    nd = Jp.shape[0]
    for a in range(nd):
        ja = Jp[a]
        h[a] += m * (ja.real * pa.real + ja.imag * pa.imag)
        for b in range(nd):
            jb = Jp[b]
            M[a, b] += m * (ja.real * jb.real + ja.imag * jb.imag)


def tip_position(Q, P):
    """End-effector position ``p_{n+1}`` as a complex number ``x + i y`` [m]."""
    n, nm, i_th, i_q, length, phi_l, dphi_l = P[:7]
    c = 1.0 + 0.0j
    p = 0.0 + 0.0j
    for i in range(n):
        c = c * complex(math.cos(Q[i_th[i]]), math.sin(Q[i_th[i]]))
        v = 0.0
        s = 0.0
        for j in range(nm):
            v += phi_l[i, j] * Q[i_q[i] + j]
            s += dphi_l[i, j] * Q[i_q[i] + j]
        p = p + c * complex(length[i], v)
        c = c * complex(1.0, s)
    return p


def chol_solve(M, b):
    """Solve ``M x = b`` for symmetric positive definite M by Cholesky (M is overwritten)."""
    nd = M.shape[0]
    for j in range(nd):
        s = M[j, j]
        for k in range(j):
            s -= M[j, k] * M[j, k]
        if s <= 0.0:
            return np.full(nd, np.nan)
        d = math.sqrt(s)
        M[j, j] = d
        for i in range(j + 1, nd):
            s = M[i, j]
            for k in range(j):
                s -= M[i, k] * M[j, k]
            M[i, j] = s / d
    x = b.copy()
    for i in range(nd):
        s = x[i]
        for k in range(i):
            s -= M[i, k] * x[k]
        x[i] = s / M[i, i]
    for i in range(nd - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, nd):
            s -= M[k, i] * x[k]
        x[i] = s / M[i, i]
    return x


def rhs(x, tau, P):
    """Time derivative of the augmented state ``x = (Q, Q_dot, W_in, W_d)``.

    Parameters
    ----------
    x : ndarray, shape (2 n_dof + 2,)
    tau : ndarray, shape (n,)
        Joint torques [N m].
    P : tuple
        Kernel parameters.

    Returns
    -------
    ndarray, shape (2 n_dof + 2,)
    """
    K, D, B = P[11], P[12], P[13]
    nd = K.shape[0]
    Q = x[:nd]
    Qd = x[nd:2 * nd]
    M, h = mass_bias(Q, Qd, P)
    Btau = B @ tau
    F = Btau - K @ Q - D * Qd - h
    dx = np.empty_like(x)
    dx[:nd] = Qd
    dx[nd:2 * nd] = chol_solve(M, F)
    dx[2 * nd] = Btau @ Qd
    dx[2 * nd + 1] = Qd @ (D * Qd)
    return dx


def input_value(knots, left, right, t, side, tol):
    """Piecewise-linear input with jumps at ``knots``, evaluated one-sidedly.

    ``left[k]``/``right[k]`` are the limits at ``knots[k]`` from below/above; between knots
    the value is linear from ``right[k]`` to ``left[k+1]``; before the first knot it is
    ``left[0]``, after the last ``right[-1]``. ``side`` +1 takes the right limit at t, -1 the
    left limit; a knot within ``tol`` of t counts as at t.
    """
    nk = knots.shape[0]
    ts = t + side * tol
    if ts < knots[0]:
        return left[0]
    if ts >= knots[nk - 1]:
        return right[nk - 1]
    lo = 0
    hi = nk - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if knots[mid] <= ts:
            lo = mid
        else:
            hi = mid
    t0 = knots[lo]
    t1 = knots[hi]
    u = (t - t0) / (t1 - t0)
    u = min(max(u, 0.0), 1.0)
    return right[lo] + u * (left[hi] - right[lo])


def input_vector(inp, t, side, tol):
    """All joint torques at t. ``inp = (knots, left, right, counts)`` with rows per joint."""
    knots, left, right, counts = inp
    n = counts.shape[0]
    tau = np.empty(n)
    for j in range(n):
        c = counts[j]
        tau[j] = input_value(knots[j, :c], left[j, :c], right[j, :c], t, side, tol)
    return tau


def rk4_step(x, t, dt, P, inp, tol):
    """One classical RK4 step with one-sided input sampling (spec section 6).

    Returns ``(x_next, k1)``.
    """
    tau1 = input_vector(inp, t, 1.0, tol)
    k1 = rhs(x, tau1, P)
    taum = input_vector(inp, t + 0.5 * dt, 1.0, 0.0)
    k2 = rhs(x + 0.5 * dt * k1, taum, P)
    k3 = rhs(x + 0.5 * dt * k2, taum, P)
    tau4 = input_vector(inp, t + dt, -1.0, tol)
    k4 = rhs(x + dt * k3, tau4, P)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4), k1


def rk4_step_held(x, dt, tau, P):
    """One RK4 step with the torque held constant over the step (zero-order hold)."""
    k1 = rhs(x, tau, P)
    k2 = rhs(x + 0.5 * dt * k1, tau, P)
    k3 = rhs(x + 0.5 * dt * k2, tau, P)
    k4 = rhs(x + dt * k3, tau, P)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def rk4_integrate(x0, t0, dt, n_steps, t_out, P, inp):
    """Fixed-step RK4 from t0 over n_steps, sampled at the times ``t_out``.

    Output points on the step grid take the state itself; others a cubic Hermite
    interpolant of the step (O(dt^4), like RK4). Stops at the first non-finite state.

    Returns
    -------
    X : ndarray, shape (len(t_out), len(x0))
    n_filled : int
        Number of output rows written (less than len(t_out) when stopped early).
    steps : int
        Steps taken.
    nfev : int
    """
    nx = x0.shape[0]
    nout = t_out.shape[0]
    X = np.full((nout, nx), np.nan)
    tol = 1e-6 * dt
    x = x0.copy()
    jo = 0
    while jo < nout and t_out[jo] <= t0 + tol:
        X[jo] = x0
        jo += 1
    nfev = 0
    step = 0
    for step in range(n_steps):
        t = t0 + step * dt
        t1 = t0 + (step + 1) * dt
        xn, k1 = rk4_step(x, t, dt, P, inp, tol)
        nfev += 4
        ok = True
        for a in range(nx):
            if not math.isfinite(xn[a]):
                ok = False
                break
        if not ok:
            return X, jo, step, nfev
        have_f1 = False
        f1 = k1
        while jo < nout and t_out[jo] <= t1 + tol:
            if abs(t_out[jo] - t1) <= tol:
                X[jo] = xn
            else:
                if not have_f1:
                    f1 = rhs(xn, input_vector(inp, t1, -1.0, tol), P)
                    nfev += 1
                    have_f1 = True
                s = (t_out[jo] - t) / dt
                h00 = 2 * s**3 - 3 * s**2 + 1
                h10 = s**3 - 2 * s**2 + s
                h01 = -2 * s**3 + 3 * s**2
                h11 = s**3 - s**2
                X[jo] = h00 * x + h10 * dt * k1 + h01 * xn + h11 * dt * f1
            jo += 1
        x = xn
    return X, jo, n_steps, nfev


def sample_outputs(X, P):
    """Kinetic energy and end effector at each stored state.

    Parameters
    ----------
    X : ndarray, shape (N, 2 n_dof + 2)

    Returns
    -------
    kinetic : ndarray, shape (N,)
    ee : ndarray, shape (N, 2)
    """
    nd = P[11].shape[0]
    N = X.shape[0]
    kin = np.empty(N)
    ee = np.empty((N, 2))
    for r in range(N):
        Q = X[r, :nd].copy()
        Qd = X[r, nd:2 * nd].copy()
        M, _ = mass_bias(Q, Qd, P)
        kin[r] = 0.5 * Qd @ (M @ Qd)
        p = tip_position(Q, P)
        ee[r, 0] = p.real
        ee[r, 1] = p.imag
    return kin, ee
