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
The functions taking ``P`` (:func:`mass_bias`, :func:`rhs`, :func:`rk4_integrate`, ...) are
the interface the rest of flexrun calls.

Performance layout (see ``docs/performance.md``):

- *Flat arrays.* Every array a compiled function receives costs a reference-count increment
  and decrement per call, which at these sizes outweighs the arithmetic. So the hot kernels
  (the ``*_into`` functions) take the model as two flat arrays made once by
  :func:`compact`: ``prm`` (float64: link data, Gram matrices, M0, K, D, B) and ``ix``
  (int64: sizes, offsets, index maps; the header slots are the ``_X_*`` constants), and
  their work memory as two flat arrays made by :func:`work`: ``wf`` (float64) and ``wc``
  (complex128). The offset of each block is read from ``ix``; a matrix ``A`` of width w
  at offset o has ``A[r, c] = arr[o + r * w + c]``.
- *Only upstream columns.* The rotor angles alpha never enter the kinematics, so the link
  and point-mass terms live on the ``n_k = n (1 + n_m)`` kinematic coordinates, taken in
  link-major order ``(theta_1, q_11..q_1nm, theta_2, q_21, ...)``: the Jacobian of link i is
  then non-zero only in its first ``(i + 1)(1 + n_m)`` columns and every loop stops there.
- *Structured products.* Per link the product ``Re(C^H G C)`` reduces to a 2x2 core acting
  on the position and frame Jacobians plus the link's own modal columns
  (:func:`mass_bias_into`), O(m^2) for m active columns.
- Hand loops (no BLAS on matrices of size 3..40), no allocation per call, the hand-written
  Cholesky solve.
"""

from __future__ import annotations

import math

import numpy as np

# ---------------------------------------------------------------- flat layout (header of ix)
_X_N, _X_NM, _X_ND, _X_NK, _X_NX = 0, 1, 2, 3, 4
# offsets into prm
_X_LEN, _X_PHI, _X_DPHI, _X_GRAM, _X_HUB, _X_MP, _X_M0, _X_K, _X_D, _X_B = (
    5, 6, 7, 8, 9, 10, 11, 12, 13, 14)
# offsets into wf (float work) and its size
_X_WM, _X_WH, _X_WMK, _X_WHK, _X_WF, _X_WGQ, _X_WSTAGE, _X_WTAU, _X_WZERO, _X_WSIZE = (
    15, 16, 17, 18, 19, 20, 21, 22, 23, 24)
# offsets into wc (complex work) and its size
_X_CJC, _X_CJP, _X_CY, _X_CGA, _X_CSIZE = 25, 26, 27, 28, 29
# offsets into ix itself: perm (nk), i_theta (n), i_q (n)
_X_PERM, _X_ITH, _X_IQ = 30, 31, 32
_X_HEADER = 33
# flat input signal: [n, width, knots (n*width), left (n*width), right (n*width), counts (n)]
_S_HEADER = 2


def compact(P):
    """Flat model arrays ``(prm, ix)`` from the parameter tuple P.

    Returns
    -------
    prm : ndarray of float64
        ``length (n), phi_l (n, nm), dphi_l (n, nm), gram (n, k, k), hub (n + 1),
        payload mass (1), M0 (nd, nd), K (nd, nd), D (nd), B (nd, n)``, each row-major,
        at the offsets ``ix[_X_LEN]``, ... (k = 2 + nm).
    ix : ndarray of int64
        Sizes, offsets (see the ``_X_*`` constants) and the index maps: ``perm[u]`` is the
        index in Q of internal kinematic coordinate u (link-major order), then i_theta, i_q.
        Models of the same structure (n, n_m, which joints are flexible) have equal ix.
    """
    n, nm, i_th, i_q, length, phi_l, dphi_l, gram, hub, mp, M0, K, D, B = P
    nd = M0.shape[0]
    s1 = 1 + nm
    nk = n * s1
    k = 2 + nm
    nx = 2 * nd + 2
    ix = np.empty(_X_HEADER + nk + 2 * n, dtype=np.int64)
    ix[_X_N] = n
    ix[_X_NM] = nm
    ix[_X_ND] = nd
    ix[_X_NK] = nk
    ix[_X_NX] = nx
    o = 0
    for slot, size in ((_X_LEN, n), (_X_PHI, n * nm), (_X_DPHI, n * nm), (_X_GRAM, n * k * k),
                       (_X_HUB, n + 1), (_X_MP, 1), (_X_M0, nd * nd), (_X_K, nd * nd),
                       (_X_D, nd), (_X_B, nd * n)):
        ix[slot] = o
        o += size
    prm = np.empty(o)
    o = 0
    for slot, size in ((_X_WM, nd * nd), (_X_WH, nd), (_X_WMK, nk * nk), (_X_WHK, nk),
                       (_X_WF, nd), (_X_WGQ, nm), (_X_WSTAGE, 5 * nx), (_X_WTAU, n),
                       (_X_WZERO, nd)):
        ix[slot] = o
        o += size
    ix[_X_WSIZE] = o
    o = 0
    for slot, size in ((_X_CJC, nk), (_X_CJP, nk), (_X_CY, nk), (_X_CGA, k)):
        ix[slot] = o
        o += size
    ix[_X_CSIZE] = o
    ix[_X_PERM] = _X_HEADER
    ix[_X_ITH] = _X_HEADER + nk
    ix[_X_IQ] = _X_HEADER + nk + n
    for i in range(n):
        ix[_X_HEADER + i * s1] = i_th[i]
        for j in range(nm):
            ix[_X_HEADER + i * s1 + 1 + j] = i_q[i] + j
        ix[_X_HEADER + nk + i] = i_th[i]
        ix[_X_HEADER + nk + n + i] = i_q[i]
    for i in range(n):
        prm[ix[_X_LEN] + i] = length[i]
        for j in range(nm):
            prm[ix[_X_PHI] + i * nm + j] = phi_l[i, j]
            prm[ix[_X_DPHI] + i * nm + j] = dphi_l[i, j]
        for r in range(k):
            for c in range(k):
                prm[ix[_X_GRAM] + (i * k + r) * k + c] = gram[i, r, c]
    for i in range(n + 1):
        prm[ix[_X_HUB] + i] = hub[i]
    prm[ix[_X_MP]] = mp
    for a in range(nd):
        prm[ix[_X_D] + a] = D[a]
        for b in range(nd):
            prm[ix[_X_M0] + a * nd + b] = M0[a, b]
            prm[ix[_X_K] + a * nd + b] = K[a, b]
        for j in range(n):
            prm[ix[_X_B] + a * n + j] = B[a, j]
    return prm, ix


def work(ix):
    """Work arrays ``(wf, wc)`` (float64, complex128) for the ``*_into`` kernels."""
    return np.zeros(ix[_X_WSIZE]), np.zeros(ix[_X_CSIZE], dtype=np.complex128)


def mass_bias_into(Q, Qd, prm, ix, wf, wc):
    """``M(Q)`` (full, symmetric) and ``h(Q, Q_dot)`` into ``wf`` at ``ix[_X_WM]``, ``ix[_X_WH]``.

    Per link, with ``u_j = i q_j``, the rows of C are ``(Jp, Jc, u_j Jc + i c e_qj)``: the
    position and frame Jacobians and, for each mode, a multiple of Jc plus the link's own
    modal column ``e_qj``. So ``Re(C^H G C)`` splits into a 2x2 core
    ``H = [[G_00, G_01 + i sum_j G_0j q_j], [., G_11 + q^T G_qq q]]`` acting on ``(Jp, Jc)``,
    the cross terms with the columns ``e_qj`` and their block ``|c|^2 G_qq``; ``h`` likewise
    with ``G A``.
    """
    n, nm, nd, nk = ix[_X_N], ix[_X_NM], ix[_X_ND], ix[_X_NK]
    s1 = 1 + nm
    k = 2 + nm
    o_len, o_phi, o_dphi, o_gram = ix[_X_LEN], ix[_X_PHI], ix[_X_DPHI], ix[_X_GRAM]
    o_hub, mp, o_m0 = ix[_X_HUB], prm[ix[_X_MP]], ix[_X_M0]
    o_perm, o_ith, o_iq = ix[_X_PERM], ix[_X_ITH], ix[_X_IQ]
    oM, oh, oMk, ohk, ogq = ix[_X_WM], ix[_X_WH], ix[_X_WMK], ix[_X_WHK], ix[_X_WGQ]
    oJc, oJp, oY, oGA = ix[_X_CJC], ix[_X_CJP], ix[_X_CY], ix[_X_CGA]
    for u in range(nk):
        wc[oJc + u] = 0.0
        wc[oJp + u] = 0.0
        wf[ohk + u] = 0.0
        for v in range(nk):
            wf[oMk + u * nk + v] = 0.0
    c = 1.0 + 0.0j          # frame of the current link
    cd = 0.0 + 0.0j         # its rate
    ca = 0.0 + 0.0j         # velocity-product part of its acceleration
    pa = 0.0 + 0.0j         # the same for the origin of the current link
    for i in range(n):
        ut = i * s1         # internal index of theta_i; columns < ut belong to links < i
        mb = ut + 1         # columns where (Jp, Jc) can be non-zero
        q0 = ix[o_iq + i]
        og = o_gram + i * k * k     # G[r, t] = prm[og + r * k + t]
        # rigid rotation exp(i theta_i): f' = i f, f'' = -f
        it = ix[o_ith + i]
        f = complex(math.cos(Q[it]), math.sin(Q[it]))
        w = Qd[it]
        ca = ca * f + 2.0j * cd * f * w - c * f * w * w
        cd = cd * f + 1.0j * c * f * w
        for u in range(ut):
            wc[oJc + u] = wc[oJc + u] * f
        c = c * f
        wc[oJc + ut] = 1.0j * c
        # the 2x2 core H of the link body (basis 1, x, phi_j)
        h00 = prm[og]
        h01 = complex(prm[og + 1], 0.0)
        h11 = prm[og + k + 1]
        for j in range(nm):
            acc = 0.0
            for jj in range(nm):
                acc += prm[og + (2 + j) * k + 2 + jj] * Q[q0 + jj]
            wf[ogq + j] = acc           # (G_qq q)_j
            h01 += 1.0j * prm[og + 2 + j] * Q[q0 + j]
            h11 += Q[q0 + j] * acc
        # G A with A = (pa, ca, i (q_j ca + 2 cd qd_j))
        for r in range(k):
            acc = prm[og + r * k] * pa + prm[og + r * k + 1] * ca
            for j in range(nm):
                acc += prm[og + r * k + 2 + j] * (1.0j * (Q[q0 + j] * ca
                                                          + 2.0 * cd * Qd[q0 + j]))
            wc[oGA + r] = acc
        ga0 = wc[oGA]
        ga1 = wc[oGA + 1]
        for j in range(nm):
            ga1 += -1.0j * Q[q0 + j] * wc[oGA + 2 + j]
        for u in range(mb):
            wc[oY + u] = h01 * wc[oJc + u]
        # core block on columns < mb, and h there
        for a in range(mb):
            jpa = wc[oJp + a]
            jca = wc[oJc + a]
            ya = wc[oY + a]
            wf[ohk + a] += (jpa.real * ga0.real + jpa.imag * ga0.imag
                            + jca.real * ga1.real + jca.imag * ga1.imag)
            row = oMk + a * nk
            for b in range(a, mb):
                jpb = wc[oJp + b]
                jcb = wc[oJc + b]
                yb = wc[oY + b]
                wf[row + b] += (h00 * (jpa.real * jpb.real + jpa.imag * jpb.imag)
                                + (jpa.real * yb.real + jpa.imag * yb.imag)
                                + (jpb.real * ya.real + jpb.imag * ya.imag)
                                + h11 * (jca.real * jcb.real + jca.imag * jcb.imag))
        # the link's own modal columns: cross terms, the block |c|^2 G_qq, and h
        z = 1.0j * c
        cc = c.real * c.real + c.imag * c.imag
        for j in range(nm):
            uj = ut + 1 + j
            zw = (prm[og + k + 2 + j] - 1.0j * wf[ogq + j]) * z
            g0 = prm[og + 2 + j]
            for a in range(mb):
                jpa = wc[oJp + a]
                jca = wc[oJc + a]
                wf[oMk + a * nk + uj] += (g0 * (jpa.real * z.real + jpa.imag * z.imag)
                                          + jca.real * zw.real + jca.imag * zw.imag)
            for jj in range(j, nm):
                wf[oMk + uj * nk + ut + 1 + jj] += cc * prm[og + (2 + j) * k + 2 + jj]
            gaj = wc[oGA + 2 + j]
            wf[ohk + uj] += z.real * gaj.real + z.imag * gaj.imag
        # tip of link i: p_{i+1} = p_i + c_i (l_i + i v_i(l_i))
        v = 0.0
        vd = 0.0
        s = 0.0
        sd = 0.0
        for j in range(nm):
            v += prm[o_phi + i * nm + j] * Q[q0 + j]
            vd += prm[o_phi + i * nm + j] * Qd[q0 + j]
            s += prm[o_dphi + i * nm + j] * Q[q0 + j]
            sd += prm[o_dphi + i * nm + j] * Qd[q0 + j]
        zt = complex(prm[o_len + i], v)
        pa = pa + ca * zt + 2.0j * cd * vd
        for u in range(mb):
            wc[oJp + u] = wc[oJp + u] + wc[oJc + u] * zt
        for j in range(nm):
            wc[oJp + ut + 1 + j] = 1.0j * c * prm[o_phi + i * nm + j]
        # point mass at the tip (the next hub or the payload): columns < ut + s1
        m_tip = prm[o_hub + i + 1] if i + 1 < n else mp
        if m_tip != 0.0:
            m = ut + s1
            for a in range(m):
                jpa = wc[oJp + a]
                wf[ohk + a] += m_tip * (jpa.real * pa.real + jpa.imag * pa.imag)
                row = oMk + a * nk
                for b in range(a, m):
                    jpb = wc[oJp + b]
                    wf[row + b] += m_tip * (jpa.real * jpb.real + jpa.imag * jpb.imag)
        # elastic factor (1 + i s_i): f' = i dphi_l on q_i, f'' = 0
        f = complex(1.0, s)
        ca = ca * f + 2.0j * cd * sd
        cd = cd * f + 1.0j * c * sd
        for u in range(mb):
            wc[oJc + u] = wc[oJc + u] * f
        for j in range(nm):
            wc[oJc + ut + 1 + j] = 1.0j * c * prm[o_dphi + i * nm + j]
        c = c * f
    # M = M0 + the kinematic block (upper triangle of Mk, scattered symmetric), h
    for a in range(nd):
        wf[oh + a] = 0.0
        for b in range(nd):
            wf[oM + a * nd + b] = prm[o_m0 + a * nd + b]
    for u in range(nk):
        gu = ix[o_perm + u]
        wf[oh + gu] += wf[ohk + u]
        wf[oM + gu * nd + gu] += wf[oMk + u * nk + u]
        for v in range(u + 1, nk):
            gv = ix[o_perm + v]
            val = wf[oMk + u * nk + v]
            wf[oM + gu * nd + gv] += val
            wf[oM + gv * nd + gu] += val


def chol_solve_into(M, o, nd, b, x):
    """Solve ``M x = b`` by Cholesky for the SPD matrix ``M[a, c] = M[o + a * nd + c]``.

    Only the lower triangle is read; it is overwritten by the factor. x may not alias b.
    Returns False (and fills x with NaN) when M is not positive definite.
    """
    for j in range(nd):
        rj = o + j * nd
        s = M[rj + j]
        for k in range(j):
            s -= M[rj + k] * M[rj + k]
        if s <= 0.0:
            for i in range(nd):
                x[i] = np.nan
            return False
        d = math.sqrt(s)
        M[rj + j] = d
        for i in range(j + 1, nd):
            ri = o + i * nd
            s = M[ri + j]
            for k in range(j):
                s -= M[ri + k] * M[rj + k]
            M[ri + j] = s / d
    for i in range(nd):
        ri = o + i * nd
        s = b[i]
        for k in range(i):
            s -= M[ri + k] * x[k]
        x[i] = s / M[ri + i]
    for i in range(nd - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, nd):
            s -= M[o + k * nd + i] * x[k]
        x[i] = s / M[o + i * nd + i]
    return True


def rhs_into(x, tau, prm, ix, wf, wc, dx):
    """Derivative of the augmented state ``x = (Q, Q_dot, W_in, W_d)`` into ``dx``.

    dx may not alias x. tau has shape (n,) [N m].
    """
    n, nd = ix[_X_N], ix[_X_ND]
    o_k, o_d, o_b = ix[_X_K], ix[_X_D], ix[_X_B]
    oF = ix[_X_WF]
    Q = x[:nd]
    Qd = x[nd:2 * nd]
    mass_bias_into(Q, Qd, prm, ix, wf, wc)
    oh = ix[_X_WH]
    power = 0.0
    dissipated = 0.0
    for a in range(nd):
        bt = 0.0
        for j in range(n):
            bt += prm[o_b + a * n + j] * tau[j]
        kq = 0.0
        for b in range(nd):
            kq += prm[o_k + a * nd + b] * Q[b]
        da = prm[o_d + a]
        wf[oF + a] = bt - kq - da * Qd[a] - wf[oh + a]
        power += bt * Qd[a]
        dissipated += Qd[a] * (da * Qd[a])
        dx[a] = Qd[a]
    chol_solve_into(wf, ix[_X_WM], nd, wf[oF:oF + nd], dx[nd:2 * nd])
    dx[2 * nd] = power
    dx[2 * nd + 1] = dissipated


# ---------------------------------------------------------------- inputs
def compact_input(inp, width):
    """Flat input array from ``inp = (knots, left, right, counts)`` (rows per joint).

    ``width`` >= the number of knots of every joint (padding, so that a batch of signals
    has one layout). Layout: ``[n, width, knots, left, right (n * width each), counts (n)]``.
    """
    knots, left, right, counts = inp
    n = counts.shape[0]
    sig = np.zeros(_S_HEADER + 3 * n * width + n)
    sig[0] = n
    sig[1] = width
    for j in range(n):
        for q in range(counts[j]):
            sig[_S_HEADER + j * width + q] = knots[j, q]
            sig[_S_HEADER + (n + j) * width + q] = left[j, q]
            sig[_S_HEADER + (2 * n + j) * width + q] = right[j, q]
        sig[_S_HEADER + 3 * n * width + j] = counts[j]
    return sig


def input_value(sig, j, t, side, tol):
    """Torque of joint j at t from the flat signal, evaluated one-sidedly.

    Each joint is piecewise linear with jumps at its knots: ``left[k]``/``right[k]`` are
    the limits at ``knots[k]`` from below/above; between knots the value is linear from
    ``right[k]`` to ``left[k+1]``; before the first knot it is ``left[0]``, after the last
    ``right[-1]``. ``side`` +1 takes the right limit at t, -1 the left limit; a knot within
    ``tol`` of t counts as at t.
    """
    n = int(sig[0])
    width = int(sig[1])
    ok = _S_HEADER + j * width
    ol = _S_HEADER + (n + j) * width
    orr = _S_HEADER + (2 * n + j) * width
    nk = int(sig[_S_HEADER + 3 * n * width + j])
    ts = t + side * tol
    if ts < sig[ok]:
        return sig[ol]
    if ts >= sig[ok + nk - 1]:
        return sig[orr + nk - 1]
    lo = 0
    hi = nk - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if sig[ok + mid] <= ts:
            lo = mid
        else:
            hi = mid
    t0 = sig[ok + lo]
    t1 = sig[ok + hi]
    u = (t - t0) / (t1 - t0)
    u = min(max(u, 0.0), 1.0)
    return sig[orr + lo] + u * (sig[ol + hi] - sig[orr + lo])


def input_into(sig, t, side, tol, tau):
    """All joint torques at t into ``tau`` (n,)."""
    for j in range(tau.shape[0]):
        tau[j] = input_value(sig, j, t, side, tol)


# ---------------------------------------------------------------- RK4
def rk4_step_into(x, t, dt, prm, ix, sig, tol, wf, wc, xn):
    """One classical RK4 step with one-sided input sampling (spec section 6) into ``xn``.

    The stage derivatives k1..k4 stay in ``wf`` at ``ix[_X_WSTAGE]`` (k1 first).
    """
    nx = ix[_X_NX]
    o = ix[_X_WSTAGE]
    k1 = wf[o:o + nx]
    k2 = wf[o + nx:o + 2 * nx]
    k3 = wf[o + 2 * nx:o + 3 * nx]
    k4 = wf[o + 3 * nx:o + 4 * nx]
    xs = wf[o + 4 * nx:o + 5 * nx]
    tau = wf[ix[_X_WTAU]:ix[_X_WTAU] + ix[_X_N]]
    input_into(sig, t, 1.0, tol, tau)
    rhs_into(x, tau, prm, ix, wf, wc, k1)
    for a in range(nx):
        xs[a] = x[a] + 0.5 * dt * k1[a]
    input_into(sig, t + 0.5 * dt, 1.0, 0.0, tau)
    rhs_into(xs, tau, prm, ix, wf, wc, k2)
    for a in range(nx):
        xs[a] = x[a] + 0.5 * dt * k2[a]
    rhs_into(xs, tau, prm, ix, wf, wc, k3)
    for a in range(nx):
        xs[a] = x[a] + dt * k3[a]
    input_into(sig, t + dt, -1.0, tol, tau)
    rhs_into(xs, tau, prm, ix, wf, wc, k4)
    for a in range(nx):
        xn[a] = x[a] + (dt / 6.0) * (k1[a] + 2.0 * k2[a] + 2.0 * k3[a] + k4[a])


def rk4_integrate_into(x0, t0, dt, n_steps, t_out, prm, ix, sig, wf, wc, X):
    """Fixed-step RK4 from t0 over n_steps, sampled at ``t_out`` into X (rows must be NaN).

    Output points on the step grid take the state itself; others a cubic Hermite
    interpolant of the step (O(dt^4), like RK4). Stops at the first non-finite state.

    Returns
    -------
    n_filled : int
        Number of output rows written (less than len(t_out) when stopped early).
    steps : int
        Steps taken.
    nfev : int
    """
    nx = x0.shape[0]
    nout = t_out.shape[0]
    tol = 1e-6 * dt
    x = x0.copy()
    xn = np.empty(nx)
    o = ix[_X_WSTAGE]
    k1 = wf[o:o + nx]
    f1 = wf[o + 3 * nx:o + 4 * nx]      # k4 is free once the step is combined
    tau = wf[ix[_X_WTAU]:ix[_X_WTAU] + ix[_X_N]]
    jo = 0
    while jo < nout and t_out[jo] <= t0 + tol:
        for a in range(nx):
            X[jo, a] = x0[a]
        jo += 1
    nfev = 0
    for step in range(n_steps):
        t = t0 + step * dt
        t1 = t0 + (step + 1) * dt
        rk4_step_into(x, t, dt, prm, ix, sig, tol, wf, wc, xn)
        nfev += 4
        for a in range(nx):
            if not math.isfinite(xn[a]):
                return jo, step, nfev
        have_f1 = False
        while jo < nout and t_out[jo] <= t1 + tol:
            if abs(t_out[jo] - t1) <= tol:
                for a in range(nx):
                    X[jo, a] = xn[a]
            else:
                if not have_f1:
                    input_into(sig, t1, -1.0, tol, tau)
                    rhs_into(xn, tau, prm, ix, wf, wc, f1)
                    nfev += 1
                    have_f1 = True
                s = (t_out[jo] - t) / dt
                h00 = 2 * s**3 - 3 * s**2 + 1
                h10 = s**3 - 2 * s**2 + s
                h01 = -2 * s**3 + 3 * s**2
                h11 = s**3 - s**2
                for a in range(nx):
                    X[jo, a] = h00 * x[a] + h10 * dt * k1[a] + h01 * xn[a] + h11 * dt * f1[a]
            jo += 1
        x, xn = xn, x
    return jo, n_steps, nfev


def rk4_integrate_batch(X0, t0, dt, n_steps, t_out, prm, ix, sig, X, info):
    """:func:`rk4_integrate_into` for each member of a batch of same-structure models.

    Parameters
    ----------
    X0 : ndarray, shape (batch, nx)
    prm : ndarray, shape (batch, len_prm)
        Rows from :func:`compact` of models sharing one ``ix``.
    sig : ndarray, shape (batch, len_sig)
        Rows from :func:`compact_input` with one width.
    X : ndarray, shape (batch, len(t_out), nx)
        Output, NaN-filled by the caller.
    info : ndarray of int64, shape (batch, 3)
        Output ``(n_filled, steps, nfev)`` per member.
    """
    wf, wc = work(ix)
    for b in range(X0.shape[0]):
        filled, steps, nfev = rk4_integrate_into(X0[b], t0, dt, n_steps, t_out, prm[b], ix,
                                                 sig[b], wf, wc, X[b])
        info[b, 0] = filled
        info[b, 1] = steps
        info[b, 2] = nfev


# ---------------------------------------------------------------- interface taking P
def mass_bias(Q, Qd, P):
    """Mass matrix ``M(Q)`` (n_dof, n_dof) and velocity terms ``h(Q, Q_dot)`` (n_dof,)."""
    prm, ix = compact(P)
    wf, wc = work(ix)
    mass_bias_into(Q, Qd, prm, ix, wf, wc)
    nd = ix[_X_ND]
    oM, oh = ix[_X_WM], ix[_X_WH]
    return wf[oM:oM + nd * nd].copy().reshape((nd, nd)), wf[oh:oh + nd].copy()


def chol_solve(M, b):
    """Solve ``M x = b`` for symmetric positive definite M (n, n) by Cholesky.

    Returns NaN everywhere when M is not positive definite.
    """
    nd = M.shape[0]
    x = np.empty(nd)
    chol_solve_into(M.copy().reshape(nd * nd), 0, nd, b, x)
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
    prm, ix = compact(P)
    wf, wc = work(ix)
    dx = np.empty(x.shape[0])
    rhs_into(x, tau, prm, ix, wf, wc, dx)
    return dx


def input_vector(inp, t, side, tol):
    """All joint torques at t. ``inp = (knots, left, right, counts)`` with rows per joint."""
    tau = np.empty(inp[3].shape[0])
    input_into(compact_input(inp, inp[0].shape[1]), t, side, tol, tau)
    return tau


def rk4_step(x, t, dt, P, inp, tol):
    """One classical RK4 step with one-sided input sampling (spec section 6).

    Returns ``(x_next, k1)``.
    """
    prm, ix = compact(P)
    wf, wc = work(ix)
    xn = np.empty(x.shape[0])
    rk4_step_into(x, t, dt, prm, ix, compact_input(inp, inp[0].shape[1]), tol, wf, wc, xn)
    o = ix[_X_WSTAGE]
    return xn, wf[o:o + x.shape[0]].copy()


def rk4_step_held(x, dt, tau, P):
    """One RK4 step with the torque held constant over the step (zero-order hold)."""
    n = tau.shape[0]
    held = np.empty((n, 1))
    for j in range(n):
        held[j, 0] = tau[j]
    # a constant signal: one knot per joint with equal limits
    sig = compact_input((np.zeros((n, 1)), held, held, np.ones(n, dtype=np.int64)), 1)
    prm, ix = compact(P)
    wf, wc = work(ix)
    xn = np.empty(x.shape[0])
    rk4_step_into(x, 0.0, dt, prm, ix, sig, 0.0, wf, wc, xn)
    return xn


def rk4_integrate(x0, t0, dt, n_steps, t_out, P, inp):
    """Fixed-step RK4 from t0 over n_steps, sampled at the times ``t_out``.

    See :func:`rk4_integrate_into`.

    Returns
    -------
    X : ndarray, shape (len(t_out), len(x0))
    n_filled : int
    steps : int
    nfev : int
    """
    prm, ix = compact(P)
    wf, wc = work(ix)
    X = np.full((t_out.shape[0], x0.shape[0]), np.nan)
    filled, steps, nfev = rk4_integrate_into(x0, t0, dt, n_steps, t_out, prm, ix,
                                             compact_input(inp, inp[0].shape[1]), wf, wc, X)
    return X, filled, steps, nfev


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
    prm, ix = compact(P)
    wf, wc = work(ix)
    nd = ix[_X_ND]
    oM = ix[_X_WM]
    zero = wf[ix[_X_WZERO]:ix[_X_WZERO] + nd]
    N = X.shape[0]
    kin = np.empty(N)
    ee = np.empty((N, 2))
    for r in range(N):
        Q = X[r, :nd]
        Qd = X[r, nd:2 * nd]
        mass_bias_into(Q, zero, prm, ix, wf, wc)
        e = 0.0
        for a in range(nd):
            s = 0.0
            for b in range(nd):
                s += wf[oM + a * nd + b] * Qd[b]
            e += Qd[a] * s
        kin[r] = 0.5 * e
        p = tip_position(Q, P)
        ee[r, 0] = p.real
        ee[r, 1] = p.imag
    return kin, ee
