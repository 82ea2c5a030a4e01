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
# sizes
_X_N, _X_NM, _X_ND, _X_NK, _X_NX, _X_NNZ = 0, 1, 2, 3, 4, 5
# offsets into prm
_X_LEN, _X_PHI, _X_DPHI, _X_GRAM, _X_HUB, _X_MP, _X_M0, _X_KV, _X_D, _X_B = (
    6, 7, 8, 9, 10, 11, 12, 13, 14, 15)
# offsets into ix itself
_X_PERM, _X_KPTR, _X_KCOL, _X_START = 16, 17, 18, 19
# offsets into wf, and its size
_X_WM, _X_WH, _X_WF, _X_WIDG, _X_WGQ, _X_WA, _X_WGA, _X_WJ, _X_WSTAGE, _X_WTAU = (
    20, 21, 22, 23, 24, 25, 26, 27, 28, 29)
_X_WZERO, _X_WSIZE = 30, 31
_X_HEADER = 32
# flat input signal: [n, width, knots (n*width), left (n*width), right (n*width), counts (n)]
_S_HEADER = 2


def compact(P):
    """Flat model arrays ``(prm, ix)`` from the parameter tuple P, in internal order.

    Internal coordinate order: the kinematic coordinates link-major
    ``(theta_1, q_11..q_1nm, theta_2, ...)`` then the rotor angles of the flexible joints.
    ``perm[u]`` is the index in Q of internal coordinate u.

    Returns
    -------
    prm : ndarray of float64
        ``length (n), phi_l (n, nm), dphi_l (n, nm), gram (n, k, k), hub (n + 1),
        payload mass (1), M0 (nd, nd), K values (nnz), D (nd), B (nd, n)``, row-major,
        matrices in internal order, at the offsets ``ix[_X_LEN]``, ... (k = 2 + nm).
    ix : ndarray of int64
        Sizes and offsets (the ``_X_*`` header slots), then ``perm (nd)``, K in compressed
        rows (``kptr (nd + 1)``, ``kcol (nnz)``) and the first non-zero column of each row of
        M's lower triangle (``start (nd)``, for the envelope Cholesky). Models of the same
        structure (n, n_m, which joints are flexible, where K and M0 are non-zero) share ix.
    """
    n, nm, i_th, i_q, length, phi_l, dphi_l, gram, hub, mp, M0, K, D, B = P
    nd = M0.shape[0]
    s1 = 1 + nm
    nk = n * s1
    k = 2 + nm
    nx = 2 * nd + 2
    perm = np.empty(nd, dtype=np.int64)
    for i in range(n):
        perm[i * s1] = i_th[i]
        for j in range(nm):
            perm[i * s1 + 1 + j] = i_q[i] + j
    for a in range(nd - nk):
        perm[nk + a] = a            # the alphas come first in Q
    nnz = 0
    for a in range(nd):
        for b in range(nd):
            if K[perm[a], perm[b]] != 0.0:
                nnz += 1
    ix = np.empty(_X_HEADER + nd + (nd + 1) + nnz + nd, dtype=np.int64)
    ix[_X_N] = n
    ix[_X_NM] = nm
    ix[_X_ND] = nd
    ix[_X_NK] = nk
    ix[_X_NX] = nx
    ix[_X_NNZ] = nnz
    o = 0
    for slot, size in ((_X_LEN, n), (_X_PHI, n * nm), (_X_DPHI, n * nm), (_X_GRAM, n * k * k),
                       (_X_HUB, n + 1), (_X_MP, 1), (_X_M0, nd * nd), (_X_KV, nnz),
                       (_X_D, nd), (_X_B, nd * n)):
        ix[slot] = o
        o += size
    prm = np.empty(o)
    o = _X_HEADER
    for slot, size in ((_X_PERM, nd), (_X_KPTR, nd + 1), (_X_KCOL, nnz), (_X_START, nd)):
        ix[slot] = o
        o += size
    o = 0
    for slot, size in ((_X_WM, nd * nd), (_X_WH, nd), (_X_WF, nd), (_X_WIDG, nd), (_X_WGQ, nm),
                       (_X_WA, 2 * nm), (_X_WGA, 2 * k), (_X_WJ, 6 * nk), (_X_WSTAGE, 6 * nx),
                       (_X_WTAU, n), (_X_WZERO, nd)):
        ix[slot] = o
        o += size
    ix[_X_WSIZE] = o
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
    p = 0
    for a in range(nd):
        ga = perm[a]
        ix[ix[_X_PERM] + a] = ga
        prm[ix[_X_D] + a] = D[ga]
        ix[ix[_X_KPTR] + a] = p
        for b in range(nd):
            prm[ix[_X_M0] + a * nd + b] = M0[ga, perm[b]]
            if K[ga, perm[b]] != 0.0:
                ix[ix[_X_KCOL] + p] = b
                prm[ix[_X_KV] + p] = K[ga, perm[b]]
                p += 1
        for j in range(n):
            prm[ix[_X_B] + a * n + j] = B[ga, j]
        # envelope: kinematic rows are dense; other rows of M are those of M0
        st = 0
        if a >= nk:
            st = a
            for b in range(a):
                if M0[ga, perm[b]] != 0.0:
                    st = b
                    break
        ix[ix[_X_START] + a] = st
    ix[ix[_X_KPTR] + nd] = p
    return prm, ix


def work(ix):
    """Work array ``wf`` (float64) for the ``*_into`` kernels."""
    return np.zeros(ix[_X_WSIZE])


def mass_bias_into(Q, Qd, prm, ix, wf):
    """Lower triangle of ``M(Q)`` and ``h(Q, Q_dot)`` into ``wf``, all in internal order.

    Q and Qd are in internal order (see :func:`compact`); M goes to ``wf[ix[_X_WM]:]``
    (row-major, only ``M[a, b]`` with b <= a written), h to ``wf[ix[_X_WH]:]``.

    Per link, with ``u_j = i q_j``, the rows of C are ``(Jp, Jc, u_j Jc + i c e_qj)``: the
    position and frame Jacobians and, for each mode, a multiple of Jc plus the link's own
    modal column ``e_qj``. So ``Re(C^H G C)`` splits into a 2x2 core
    ``H = [[G_00, G_01 + i sum_j G_0j q_j], [., G_11 + q^T G_qq q]]`` acting on ``(Jp, Jc)``,
    the cross terms with the columns ``e_qj`` and their block ``|c|^2 G_qq``; ``h`` likewise
    with ``G A``. Complex numbers are kept as (real, imaginary) pairs of floats, since
    numba's mixed real-complex products cost full complex multiplications.
    """
    n, nm, nd, nk = ix[_X_N], ix[_X_NM], ix[_X_ND], ix[_X_NK]
    s1 = 1 + nm
    k = 2 + nm
    o_len, o_phi, o_dphi, o_gram = ix[_X_LEN], ix[_X_PHI], ix[_X_DPHI], ix[_X_GRAM]
    o_hub, mp, o_m0 = ix[_X_HUB], prm[ix[_X_MP]], ix[_X_M0]
    oM, oh, ogq, oA, oGA = ix[_X_WM], ix[_X_WH], ix[_X_WGQ], ix[_X_WA], ix[_X_WGA]
    # Jacobians of the link origin (p) and frame (c), and Y = H01 Jc: real, imaginary parts
    oJ = ix[_X_WJ]
    opr, opi, ocr, oci, oyr, oyi = oJ, oJ + nk, oJ + 2 * nk, oJ + 3 * nk, oJ + 4 * nk, oJ + 5 * nk
    for a in range(nd):
        wf[oh + a] = 0.0
        for b in range(a + 1):
            wf[oM + a * nd + b] = prm[o_m0 + a * nd + b]
    for u in range(nk):
        wf[opr + u] = 0.0
        wf[opi + u] = 0.0
        wf[ocr + u] = 0.0
        wf[oci + u] = 0.0
    cr, ci = 1.0, 0.0           # frame c of the current link
    cdr, cdi = 0.0, 0.0         # its rate
    car, cai = 0.0, 0.0         # velocity-product part of its acceleration
    par, pai = 0.0, 0.0         # the same for the origin of the current link
    for i in range(n):
        ut = i * s1             # index of theta_i; columns < ut belong to links < i
        mb = ut + 1             # columns where (Jp, Jc) can be non-zero
        q0 = ut + 1             # first modal coordinate of link i
        og = o_gram + i * k * k     # G[r, t] = prm[og + r * k + t]
        # rigid rotation f = exp(i theta_i): c' = c f, c'_dot = f (c_dot + i w c),
        # c'_acc = f (c_acc + 2 i w c_dot - w^2 c)
        fr = math.cos(Q[ut])
        fi = math.sin(Q[ut])
        w = Qd[ut]
        tr = car - 2.0 * w * cdi - w * w * cr
        ti = cai + 2.0 * w * cdr - w * w * ci
        car, cai = fr * tr - fi * ti, fr * ti + fi * tr
        tr = cdr - w * ci
        ti = cdi + w * cr
        cdr, cdi = fr * tr - fi * ti, fr * ti + fi * tr
        for u in range(ut):
            xr = wf[ocr + u]
            xi = wf[oci + u]
            wf[ocr + u] = fr * xr - fi * xi
            wf[oci + u] = fr * xi + fi * xr
        cr, ci = fr * cr - fi * ci, fr * ci + fi * cr
        wf[ocr + ut] = -ci          # d c / d theta_i = i c
        wf[oci + ut] = cr
        # the 2x2 core H of the link body (basis 1, x, phi_j)
        h00 = prm[og]
        h01r = prm[og + 1]
        h01i = 0.0
        h11 = prm[og + k + 1]
        for j in range(nm):
            acc = 0.0
            for jj in range(nm):
                acc += prm[og + (2 + j) * k + 2 + jj] * Q[q0 + jj]
            wf[ogq + j] = acc           # (G_qq q)_j
            h01i += prm[og + 2 + j] * Q[q0 + j]
            h11 += Q[q0 + j] * acc
        # A_j = i (q_j c_acc + 2 qd_j c_dot), then GA = G (p_acc, c_acc, A_1..A_nm)
        for j in range(nm):
            qj = Q[q0 + j]
            qdj = Qd[q0 + j]
            wf[oA + j] = -(qj * cai + 2.0 * qdj * cdi)
            wf[oA + nm + j] = qj * car + 2.0 * qdj * cdr
        for r in range(k):
            gr = og + r * k
            accr = prm[gr] * par + prm[gr + 1] * car
            acci = prm[gr] * pai + prm[gr + 1] * cai
            for j in range(nm):
                accr += prm[gr + 2 + j] * wf[oA + j]
                acci += prm[gr + 2 + j] * wf[oA + nm + j]
            wf[oGA + r] = accr
            wf[oGA + k + r] = acci
        # h on (Jp, Jc): Re(conj(Jp) GA_0 + conj(Jc) (GA_1 - i sum_j q_j GA_j))
        g0r = wf[oGA]
        g0i = wf[oGA + k]
        g1r = wf[oGA + 1]
        g1i = wf[oGA + k + 1]
        for j in range(nm):
            g1r += Q[q0 + j] * wf[oGA + k + 2 + j]
            g1i -= Q[q0 + j] * wf[oGA + 2 + j]
        for u in range(mb):
            xr = wf[ocr + u]
            xi = wf[oci + u]
            wf[oyr + u] = h01r * xr - h01i * xi
            wf[oyi + u] = h01r * xi + h01i * xr
        # core block on columns < mb (into the lower triangle, row b >= column a), and h
        for a in range(mb):
            pra = wf[opr + a]
            pia = wf[opi + a]
            cra = wf[ocr + a]
            cia = wf[oci + a]
            yra = wf[oyr + a]
            yia = wf[oyi + a]
            wf[oh + a] += pra * g0r + pia * g0i + cra * g1r + cia * g1i
            for b in range(a, mb):
                prb = wf[opr + b]
                pib = wf[opi + b]
                wf[oM + b * nd + a] += (h00 * (pra * prb + pia * pib)
                                        + (pra * wf[oyr + b] + pia * wf[oyi + b])
                                        + (prb * yra + pib * yia)
                                        + h11 * (cra * wf[ocr + b] + cia * wf[oci + b]))
        # the link's own modal columns: cross terms, the block |c|^2 G_qq, and h
        zr = -ci                    # z = i c
        zi = cr
        cc = cr * cr + ci * ci
        for j in range(nm):
            uj = q0 + j
            g0 = prm[og + 2 + j]
            g1 = prm[og + k + 2 + j]
            zwr = g1 * zr + wf[ogq + j] * zi      # (G_1j - i (G_qq q)_j) z
            zwi = g1 * zi - wf[ogq + j] * zr
            row = oM + uj * nd
            for a in range(mb):
                wf[row + a] += (g0 * (wf[opr + a] * zr + wf[opi + a] * zi)
                                + wf[ocr + a] * zwr + wf[oci + a] * zwi)
            for jj in range(j + 1):
                wf[row + q0 + jj] += cc * prm[og + (2 + j) * k + 2 + jj]
            wf[oh + uj] += zr * wf[oGA + 2 + j] + zi * wf[oGA + k + 2 + j]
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
        ln = prm[o_len + i]
        par += car * ln - cai * v - 2.0 * cdi * vd
        pai += car * v + cai * ln + 2.0 * cdr * vd
        for u in range(mb):
            xr = wf[ocr + u]
            xi = wf[oci + u]
            wf[opr + u] += xr * ln - xi * v
            wf[opi + u] += xr * v + xi * ln
        for j in range(nm):
            wf[opr + q0 + j] = -ci * prm[o_phi + i * nm + j]
            wf[opi + q0 + j] = cr * prm[o_phi + i * nm + j]
        # point mass at the tip (the next hub or the payload): columns < ut + s1
        m_tip = prm[o_hub + i + 1] if i + 1 < n else mp
        if m_tip != 0.0:
            for a in range(ut + s1):
                pra = wf[opr + a]
                pia = wf[opi + a]
                wf[oh + a] += m_tip * (pra * par + pia * pai)
                for b in range(a, ut + s1):
                    wf[oM + b * nd + a] += m_tip * (pra * wf[opr + b] + pia * wf[opi + b])
        # elastic factor f = 1 + i s_i, f' = i dphi_l on q_i, f'' = 0
        car, cai = car - cai * s - 2.0 * cdi * sd, car * s + cai + 2.0 * cdr * sd
        cdr, cdi = cdr - cdi * s - ci * sd, cdr * s + cdi + cr * sd
        for u in range(mb):
            xr = wf[ocr + u]
            xi = wf[oci + u]
            wf[ocr + u] = xr - xi * s
            wf[oci + u] = xr * s + xi
        for j in range(nm):
            wf[ocr + q0 + j] = -ci * prm[o_dphi + i * nm + j]
            wf[oci + q0 + j] = cr * prm[o_dphi + i * nm + j]
        cr, ci = cr - ci * s, cr * s + ci


def chol_solve_into(M, o, nd, start, os, idg, b, x):
    """Solve ``M x = b`` by Cholesky for the SPD matrix ``M[a, c] = M[o + a * nd + c]``.

    Only the lower triangle is read, within the envelope: row a has no non-zero left of
    column ``start[os + a]``. It is overwritten by the factor; ``idg`` (nd,) receives the
    inverse diagonal. x may not alias b. Returns False (and fills x with NaN) when M is
    not positive definite.
    """
    for i in range(nd):
        ri = o + i * nd
        si = start[os + i]
        for j in range(si, i + 1):
            rj = o + j * nd
            s = M[ri + j]
            for k in range(max(si, start[os + j]), j):
                s -= M[ri + k] * M[rj + k]
            if j < i:
                M[ri + j] = s * idg[j]
            elif s > 0.0:
                d = math.sqrt(s)
                M[ri + i] = d
                idg[i] = 1.0 / d
            else:
                for a in range(nd):
                    x[a] = np.nan
                return False
    for i in range(nd):
        ri = o + i * nd
        s = b[i]
        for k in range(start[os + i], i):
            s -= M[ri + k] * x[k]
        x[i] = s * idg[i]
    for i in range(nd - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, nd):
            if start[os + k] <= i:
                s -= M[o + k * nd + i] * x[k]
        x[i] = s * idg[i]
    return True


def rhs_into(x, tau, prm, ix, wf, dx):
    """Derivative of the augmented state ``x = (Q, Q_dot, W_in, W_d)`` into ``dx``.

    x and dx are in internal order (see :func:`compact`) and may not alias. tau has shape
    (n,) [N m].
    """
    n, nd = ix[_X_N], ix[_X_ND]
    o_kv, o_kp, o_kc, o_d, o_b = ix[_X_KV], ix[_X_KPTR], ix[_X_KCOL], ix[_X_D], ix[_X_B]
    oF, oh = ix[_X_WF], ix[_X_WH]
    Q = x[:nd]
    Qd = x[nd:2 * nd]
    mass_bias_into(Q, Qd, prm, ix, wf)
    power = 0.0
    dissipated = 0.0
    for a in range(nd):
        bt = 0.0
        for j in range(n):
            bt += prm[o_b + a * n + j] * tau[j]
        kq = 0.0
        for p in range(ix[o_kp + a], ix[o_kp + a + 1]):
            kq += prm[o_kv + p] * Q[ix[o_kc + p]]
        da = prm[o_d + a]
        wf[oF + a] = bt - kq - da * Qd[a] - wf[oh + a]
        power += bt * Qd[a]
        dissipated += Qd[a] * (da * Qd[a])
        dx[a] = Qd[a]
    oi = ix[_X_WIDG]
    chol_solve_into(wf, ix[_X_WM], nd, ix, ix[_X_START], wf[oi:oi + nd], wf[oF:oF + nd],
                    dx[nd:2 * nd])
    dx[2 * nd] = power
    dx[2 * nd + 1] = dissipated


def to_internal(x, ix, out):
    """Augmented state (or derivative) from Q order to internal order."""
    nd = ix[_X_ND]
    op = ix[_X_PERM]
    for u in range(nd):
        g = ix[op + u]
        out[u] = x[g]
        out[nd + u] = x[nd + g]
    out[2 * nd] = x[2 * nd]
    out[2 * nd + 1] = x[2 * nd + 1]


def from_internal(x, ix, out):
    """Augmented state (or derivative) from internal order to Q order."""
    nd = ix[_X_ND]
    op = ix[_X_PERM]
    for u in range(nd):
        g = ix[op + u]
        out[g] = x[u]
        out[nd + g] = x[nd + u]
    out[2 * nd] = x[2 * nd]
    out[2 * nd + 1] = x[2 * nd + 1]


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
def rk4_step_into(x, t, dt, prm, ix, sig, tol, wf, xn):
    """One classical RK4 step with one-sided input sampling (spec section 6) into ``xn``.

    x and xn are in internal order. The stage derivatives k1..k4 stay in ``wf`` at
    ``ix[_X_WSTAGE]`` (k1 first).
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
    rhs_into(x, tau, prm, ix, wf, k1)
    for a in range(nx):
        xs[a] = x[a] + 0.5 * dt * k1[a]
    input_into(sig, t + 0.5 * dt, 1.0, 0.0, tau)
    rhs_into(xs, tau, prm, ix, wf, k2)
    for a in range(nx):
        xs[a] = x[a] + 0.5 * dt * k2[a]
    rhs_into(xs, tau, prm, ix, wf, k3)
    for a in range(nx):
        xs[a] = x[a] + dt * k3[a]
    input_into(sig, t + dt, -1.0, tol, tau)
    rhs_into(xs, tau, prm, ix, wf, k4)
    for a in range(nx):
        xn[a] = x[a] + (dt / 6.0) * (k1[a] + 2.0 * k2[a] + 2.0 * k3[a] + k4[a])


def rk4_integrate_into(x0, t0, dt, n_steps, t_out, prm, ix, sig, wf, X):
    """Fixed-step RK4 from t0 over n_steps, sampled at ``t_out`` into X (rows must be NaN).

    x0 and the rows of X are in Q order (the integration itself runs in internal order).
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
    x = np.empty(nx)
    xn = np.empty(nx)
    to_internal(x0, ix, x)
    o = ix[_X_WSTAGE]
    k1 = wf[o:o + nx]
    f1 = wf[o + 3 * nx:o + 4 * nx]      # k4 is free once the step is combined
    xo = wf[o + 5 * nx:o + 6 * nx]      # an output row in internal order
    tau = wf[ix[_X_WTAU]:ix[_X_WTAU] + ix[_X_N]]
    jo = 0
    while jo < nout and t_out[jo] <= t0 + tol:
        X[jo] = x0
        jo += 1
    nfev = 0
    for step in range(n_steps):
        t = t0 + step * dt
        t1 = t0 + (step + 1) * dt
        rk4_step_into(x, t, dt, prm, ix, sig, tol, wf, xn)
        nfev += 4
        for a in range(nx):
            if not math.isfinite(xn[a]):
                return jo, step, nfev
        have_f1 = False
        while jo < nout and t_out[jo] <= t1 + tol:
            if abs(t_out[jo] - t1) <= tol:
                from_internal(xn, ix, X[jo])
            else:
                if not have_f1:
                    input_into(sig, t1, -1.0, tol, tau)
                    rhs_into(xn, tau, prm, ix, wf, f1)
                    nfev += 1
                    have_f1 = True
                s = (t_out[jo] - t) / dt
                h00 = 2 * s**3 - 3 * s**2 + 1
                h10 = s**3 - 2 * s**2 + s
                h01 = -2 * s**3 + 3 * s**2
                h11 = s**3 - s**2
                for a in range(nx):
                    xo[a] = h00 * x[a] + h10 * dt * k1[a] + h01 * xn[a] + h11 * dt * f1[a]
                from_internal(xo, ix, X[jo])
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
    wf = work(ix)
    for b in range(X0.shape[0]):
        filled, steps, nfev = rk4_integrate_into(X0[b], t0, dt, n_steps, t_out, prm[b], ix,
                                                 sig[b], wf, X[b])
        info[b, 0] = filled
        info[b, 1] = steps
        info[b, 2] = nfev


# ---------------------------------------------------------------- interface taking P (Q order)
def mass_bias(Q, Qd, P):
    """Mass matrix ``M(Q)`` (n_dof, n_dof) and velocity terms ``h(Q, Q_dot)`` (n_dof,)."""
    prm, ix = compact(P)
    wf = work(ix)
    nd = ix[_X_ND]
    x = np.zeros(2 * nd + 2)
    xi = np.empty(2 * nd + 2)
    x[:nd] = Q
    x[nd:2 * nd] = Qd
    to_internal(x, ix, xi)
    mass_bias_into(xi[:nd], xi[nd:2 * nd], prm, ix, wf)
    oM, oh, op = ix[_X_WM], ix[_X_WH], ix[_X_PERM]
    M = np.empty((nd, nd))
    h = np.empty(nd)
    for a in range(nd):
        ga = ix[op + a]
        h[ga] = wf[oh + a]
        for b in range(a + 1):
            gb = ix[op + b]
            M[ga, gb] = wf[oM + a * nd + b]
            M[gb, ga] = wf[oM + a * nd + b]
    return M, h


def chol_solve(M, b):
    """Solve ``M x = b`` for symmetric positive definite M (n, n) by Cholesky.

    Returns NaN everywhere when M is not positive definite.
    """
    nd = M.shape[0]
    x = np.empty(nd)
    chol_solve_into(M.copy().reshape(nd * nd), 0, nd, np.zeros(nd, dtype=np.int64), 0,
                    np.empty(nd), b, x)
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
    wf = work(ix)
    nx = x.shape[0]
    xi = np.empty(nx)
    di = np.empty(nx)
    dx = np.empty(nx)
    to_internal(x, ix, xi)
    rhs_into(xi, tau, prm, ix, wf, di)
    from_internal(di, ix, dx)
    return dx


def input_vector(inp, t, side, tol):
    """All joint torques at t. ``inp = (knots, left, right, counts)`` with rows per joint."""
    tau = np.empty(inp[3].shape[0])
    input_into(compact_input(inp, inp[0].shape[1]), t, side, tol, tau)
    return tau


def _step(x, t, dt, P, sig, tol):
    prm, ix = compact(P)
    wf = work(ix)
    nx = x.shape[0]
    xi = np.empty(nx)
    xn = np.empty(nx)
    to_internal(x, ix, xi)
    rk4_step_into(xi, t, dt, prm, ix, sig, tol, wf, xn)
    out = np.empty(nx)
    k1 = np.empty(nx)
    from_internal(xn, ix, out)
    o = ix[_X_WSTAGE]
    from_internal(wf[o:o + nx], ix, k1)
    return out, k1


def rk4_step(x, t, dt, P, inp, tol):
    """One classical RK4 step with one-sided input sampling (spec section 6).

    Returns ``(x_next, k1)``.
    """
    return _step(x, t, dt, P, compact_input(inp, inp[0].shape[1]), tol)


def rk4_step_held(x, dt, tau, P):
    """One RK4 step with the torque held constant over the step (zero-order hold)."""
    n = tau.shape[0]
    held = np.empty((n, 1))
    for j in range(n):
        held[j, 0] = tau[j]
    # a constant signal: one knot per joint with equal limits
    sig = compact_input((np.zeros((n, 1)), held, held, np.ones(n, dtype=np.int64)), 1)
    return _step(x, 0.0, dt, P, sig, 0.0)[0]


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
    X = np.full((t_out.shape[0], x0.shape[0]), np.nan)
    filled, steps, nfev = rk4_integrate_into(x0, t0, dt, n_steps, t_out, prm, ix,
                                             compact_input(inp, inp[0].shape[1]), work(ix), X)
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
    wf = work(ix)
    nd = ix[_X_ND]
    oM = ix[_X_WM]
    zero = wf[ix[_X_WZERO]:ix[_X_WZERO] + nd]
    xi = np.empty(2 * nd + 2)
    N = X.shape[0]
    kin = np.empty(N)
    ee = np.empty((N, 2))
    for r in range(N):
        to_internal(X[r], ix, xi)
        mass_bias_into(xi[:nd], zero, prm, ix, wf)
        e = 0.0
        for a in range(nd):
            s = 0.0
            for b in range(a):
                s += wf[oM + a * nd + b] * xi[nd + b]
            e += xi[nd + a] * (2.0 * s + wf[oM + a * nd + a] * xi[nd + a])
        kin[r] = 0.5 * e
        p = tip_position(X[r], P)
        ee[r, 0] = p.real
        ee[r, 1] = p.imag
    return kin, ee
