"""Numerical kernels of the chain model: mass matrix, velocity terms, right-hand side, RK4.

These are plain Python functions over numpy arrays and scalars, written so that numba can
compile them (``flexrun.models._jit`` does, with an on-disk cache). The uncompiled functions are the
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

Two layers:

- The interface the rest of flexrun calls takes the parameter tuple ``P`` (a
  :data:`KernelParams`, built by :attr:`flexrun.models.chain.Chain.kernel_params`, read by
  field name) and states in Q order: :func:`mass_bias`, :func:`rhs`, :func:`rk4_step`,
  :func:`rk4_step_held`, :func:`rk4_integrate`, :func:`sample_outputs`,
  :func:`tip_position`, :func:`chol_solve`, :func:`input_vector`. These are plain Python
  (they prepare arguments and call the kernels), marked ``@interface``.
- The kernels (the ``*_into`` functions and their helpers), marked ``@kernel``, which numba
  compiles (:mod:`flexrun.models._jit` builds the compiled namespace from the marks). They
  take the model as flat arrays made once by :func:`prepare` (see "Performance layout").

Every function of this module carries one of the two marks (a test checks it).

Performance layout (see ``docs/performance.md``):

- *Sizes as types.* The kernels receive ``sz = ((0,) * n, (0,) * n_m, (0,) * n_flex)``; the
  lengths of these tuples are part of their numba type, so each structure gets its own
  compiled code with constant loop bounds and offsets (LLVM unrolls and folds them). In
  plain Python ``len`` of the tuples is just the size.
- *Flat arrays.* Every array a compiled function receives costs reference counting per call,
  which at these sizes outweighs the arithmetic, so a kernel gets few arrays: ``prm``
  (float64: link data, Gram matrices, M0, D, B, the values of K), ``ix`` (int64: the
  coordinate permutation, K in compressed rows), the work array ``wf``, and the state.
  :func:`_layout` gives every block's offset; a matrix of width w at offset o
  is ``A[r, c] = arr[o + r * w + c]``.
- *Internal order.* The rotor angles alpha never enter the kinematics, so the kernels order
  the coordinates as ``(theta_1, q_11..q_1nm, theta_2, q_21, ..., alphas)``: the Jacobian of
  link i is then non-zero only in its first ``(i + 1)(1 + n_m)`` columns and every loop stops
  there. The alpha rows of M are ``diag(J)`` (the rotor energy is ``1/2 J alpha_dot^2``),
  so M is solved as blockdiag(kinematic block by Cholesky, one division per rotor).
  RK4 runs entirely in internal order; states are permuted only on the way in and out.
- *Structured products.* Per link the product ``Re(C^H G C)`` reduces to a 2x2 core acting
  on the position and frame Jacobians plus the link's own modal columns
  (:func:`mass_bias_into`), O(m^2) for m active columns; complex numbers are kept as
  (real, imaginary) pairs, since numba's mixed real-complex products cost full complex
  multiplications.
"""

from __future__ import annotations

import math
import threading
from collections import namedtuple

import numpy as np

from flexrun.models._compile import interface, kernel

__all__ = ["KernelParams", "Layout"]

#: The parameter tuple ``P`` of the interface functions (a namedtuple, which numba compiles),
#: built by :attr:`flexrun.models.chain.Chain.kernel_params`. Fields: ``n`` (int64, links),
#: ``nm`` (int64, modes per link), ``i_theta`` (n,) and ``i_q`` (n,) (int64: index in Q of
#: theta_i and of q_i1), ``length`` (n,) [m], ``phi_l`` and ``dphi_l`` (n, nm) (mode shapes
#: and slopes at the link tips), ``gram`` (n, 2 + nm, 2 + nm) (rho-weighted Gram matrices
#: of the basis ``1, x, phi_j``), ``hub`` (n + 1,) [kg] (point mass at each link's origin,
#: the first one 0), ``payload_mass`` [kg], ``M0`` (n_dof, n_dof) (constant part of M),
#: ``K`` (n_dof, n_dof), ``D`` (n_dof,) (stiffness, modal damping), ``B`` (n_dof, n)
#: (torque map), all in Q order. The v2 fields (docs/model.md, sections 11-12):
#: ``gacc`` (2,) [m/s^2] (minus the gravity vector: gravity enters as an acceleration of
#: the base), ``kin`` (int64: 0 linear, 1 second, 2 exact), ``ne``, ``npe`` (int64: the
#: "exact" quadrature's elements per link and points per element), ``second`` (n, 3, nm, nm)
#: (the "second" integrals ``G = Psi(l)``, ``int rho Psi``, ``int rho x Psi``; empty
#: otherwise), ``quad`` (n, block) (the "exact" quadrature data of each link, see
#: :func:`_layout`; empty otherwise), ``payload_inertia`` [kg m^2] (used by "exact" only:
#: the payload rotation is then not a constant part of M).
KernelParams = namedtuple("KernelParams", "n nm i_theta i_q length phi_l dphi_l gram hub "
                          "payload_mass M0 K D B gacc kin ne npe second quad payload_inertia")

#: Sizes and offsets of the flat arrays (from :func:`_layout`): ``nk`` (kinematic
#: coordinates), ``nd`` (n_dof), ``nx`` (augmented state); the offsets in ``prm``
#: ``o_len, o_phi, o_dphi, o_gram, o_hub, o_mp, o_m0, o_d, o_b, o_g, o_ip, o_sec, o_ex,
#: o_kv``; in ``ix`` ``i_perm, i_kptr, i_kcol``; in the work array ``wf`` ``w_m, w_h, w_f,
#: w_idg, w_gq, w_a, w_ga, w_j, w_stage, w_tau, w_zero, w_fail, w_el, w_x``, and its size
#: ``w_size``; ``bx`` is the size of one link's "exact" block at ``o_ex``.
Layout = namedtuple("Layout", "nk nd nx o_len o_phi o_dphi o_gram o_hub o_mp o_m0 o_d o_b "
                    "o_g o_ip o_sec o_ex o_kv i_perm i_kptr i_kcol w_m w_h w_f w_idg w_gq w_a "
                    "w_ga w_j w_stage w_tau w_zero w_fail w_el w_x w_size bx")

# flat input signal: [n, width, knots (n*width), left (n*width), right (n*width), counts (n)]
_S_HEADER = 2
#: Models whose flat arrays are kept by :func:`prepare` (keyed by the identity of P).
_PREPARED_MAX = 64
_prepared: dict[int, tuple] = {}
_prepared_lock = threading.Lock()


# ---------------------------------------------------------------- layout
@kernel
def _layout(n, nm, nf, kin, ne, npe):
    """Sizes and offsets of the flat arrays for n links, nm modes, nf flexible joints, the
    kinematics ``kin`` (0 linear, 1 second, 2 exact) and the "exact" quadrature of ne
    elements of npe points per link.

    Returns a :data:`Layout` (read by name: ``L.w_m`` is the offset of M in ``wf``). The
    values of K come last in prm and its column indices last in ix (their number varies).
    The blocks of the v2 kinematics have size 0 unless that kinematics is in force. One
    link's "exact" block (size ``bx``) is ``EI, rho``, then per quadrature point ``w, x,
    phi_j (nm), phi_j' (nm), phi_j'' (nm)``, then the element integration matrix
    (npe, npe): ``S[a, b] = int`` from the element start to its point a of the Lagrange
    polynomial of point b.
    """
    s1 = 1 + nm
    k = 2 + nm
    nk = n * s1
    nd = nk + nf
    nx = 2 * nd + 2
    ng = ne * npe
    o_len = 0
    o_phi = o_len + n
    o_dphi = o_phi + n * nm
    o_gram = o_dphi + n * nm
    o_hub = o_gram + n * k * k
    o_mp = o_hub + n + 1
    o_m0 = o_mp + 1
    o_d = o_m0 + nd * nd
    o_b = o_d + nd
    o_g = o_b + nd * n
    o_ip = o_g + 2
    o_sec = o_ip + 1
    o_ex = o_sec + (n * 3 * nm * nm if kin == 1 else 0)
    bx = 2 + ng * (2 + 3 * nm) + npe * npe if kin == 2 else 0
    o_kv = o_ex + n * bx
    i_perm = 0
    i_kptr = nd
    i_kcol = 2 * nd + 1
    w_m = 0
    w_h = w_m + nd * nd
    w_f = w_h + nd
    w_idg = w_f + nd
    w_gq = w_idg + nd
    w_a = w_gq + nm
    w_ga = w_a + 2 * nm
    w_j = w_ga + 2 * k
    w_stage = w_j + 6 * nk
    w_tau = w_stage + 6 * nx
    w_zero = w_tau + n
    w_fail = w_zero + nd
    w_el = w_fail + 1
    w_x = w_el + nd
    if kin == 1:
        w_size = w_x + 6 * nk + 3 * nm
    elif kin == 2:
        w_size = w_x + 13 * ng + 2 * ng * nm + 9 * nm + nm * nm + nk
    else:
        w_size = w_x
    return Layout(nk, nd, nx, o_len, o_phi, o_dphi, o_gram, o_hub, o_mp, o_m0, o_d, o_b, o_g,
                  o_ip, o_sec, o_ex, o_kv, i_perm, i_kptr, i_kcol, w_m, w_h, w_f, w_idg, w_gq,
                  w_a, w_ga, w_j, w_stage, w_tau, w_zero, w_fail, w_el, w_x, w_size, bx)


@kernel
def _lay(sz):
    """:func:`_layout` of the size tag ``sz`` (see :func:`sizes`)."""
    return _layout(len(sz[0]), len(sz[1]), len(sz[2]), len(sz[3]), len(sz[4]), len(sz[5]))


@kernel
def compact(P):
    """Flat model arrays ``(prm, ix)`` from the parameter tuple P, in internal order.

    Internal coordinate order: the kinematic coordinates link-major
    ``(theta_1, q_11..q_1nm, theta_2, ...)`` then the rotor angles of the flexible joints.

    Returns
    -------
    prm : ndarray of float64
        ``length (n), phi_l (n, nm), dphi_l (n, nm), gram (n, k, k), hub (n + 1),
        payload mass (1), M0 (nd, nd), D (nd), B (nd, n), K values (nnz)``, row-major,
        matrices in internal order (offsets from :func:`_layout`, k = 2 + nm).
    ix : ndarray of int64
        ``perm (nd)``: the index in Q of each internal coordinate; ``kptr (nd + 1)``,
        ``kcol (nnz)``: K in compressed rows. Models of the same structure (links, modes,
        which joints are flexible, where K is non-zero) have equal ix.

    Raises
    ------
    ValueError
        If M0 couples a rotor angle alpha to another coordinate: the kinetic energy of a
        rotor is ``1/2 J alpha_dot^2`` (docs/model.md, section 3), so the alpha rows of M are
        diagonal and the kernels rely on it.
    """
    n, nm, i_th, i_q = P.n, P.nm, P.i_theta, P.i_q
    length, phi_l, dphi_l, gram, hub = P.length, P.phi_l, P.dphi_l, P.gram, P.hub
    mp = P.payload_mass
    M0, K, D, B = P.M0, P.K, P.D, P.B
    nd = M0.shape[0]
    nf = nd - n * (1 + nm)
    L = _layout(n, nm, nf, P.kin, P.ne, P.npe)
    nk, nd, o_len, o_phi, o_dphi, o_gram, o_hub, o_mp, o_m0, o_d, o_b, o_kv = (
        L.nk, L.nd, L.o_len, L.o_phi, L.o_dphi, L.o_gram, L.o_hub, L.o_mp, L.o_m0, L.o_d,
        L.o_b, L.o_kv)
    i_perm, i_kptr, i_kcol = L.i_perm, L.i_kptr, L.i_kcol
    s1 = 1 + nm
    k = 2 + nm
    perm = np.empty(nd, dtype=np.int64)
    for i in range(n):
        perm[i * s1] = i_th[i]
        for j in range(nm):
            perm[i * s1 + 1 + j] = i_q[i] + j
    for a in range(nf):
        perm[nk + a] = a            # the alphas come first in Q
    nnz = 0
    for a in range(nd):
        for b in range(nd):
            if K[perm[a], perm[b]] != 0.0:
                nnz += 1
    prm = np.empty(o_kv + nnz)
    ix = np.empty(i_kcol + nnz, dtype=np.int64)
    for i in range(n):
        prm[o_len + i] = length[i]
        for j in range(nm):
            prm[o_phi + i * nm + j] = phi_l[i, j]
            prm[o_dphi + i * nm + j] = dphi_l[i, j]
        for r in range(k):
            for c in range(k):
                prm[o_gram + (i * k + r) * k + c] = gram[i, r, c]
    for i in range(n + 1):
        prm[o_hub + i] = hub[i]
    prm[o_mp] = mp
    prm[L.o_g] = P.gacc[0]
    prm[L.o_g + 1] = P.gacc[1]
    prm[L.o_ip] = P.payload_inertia
    if P.kin == 1:
        for i in range(n):
            for r in range(3 * nm * nm):
                prm[L.o_sec + i * 3 * nm * nm + r] = P.second[i, r]
    if P.kin == 2:
        for i in range(n):
            for r in range(L.bx):
                prm[L.o_ex + i * L.bx + r] = P.quad[i, r]
    p = 0
    for a in range(nd):
        ga = perm[a]
        ix[i_perm + a] = ga
        prm[o_d + a] = D[ga]
        ix[i_kptr + a] = p
        for b in range(nd):
            prm[o_m0 + a * nd + b] = M0[ga, perm[b]]
            if K[ga, perm[b]] != 0.0:
                ix[i_kcol + p] = b
                prm[o_kv + p] = K[ga, perm[b]]
                p += 1
        for j in range(n):
            prm[o_b + a * n + j] = B[ga, j]
        # the rotors: the kernels solve M as blockdiag(kinematic block, diag(J_alpha))
        for b in range(nd):
            if (a >= nk or b >= nk) and a != b and M0[ga, perm[b]] != 0.0:
                raise ValueError("rotor angles coupled to other coordinates in M0")
    ix[i_kptr + nd] = p
    return prm, ix


@interface
def sizes(n, nm, nf, kin=0, ne=0, npe=0):
    """The size tag ``((0,) * n, (0,) * nm, (0,) * nf, (0,) * kin, (0,) * ne, (0,) * npe)``
    the kernels take (see above): the kinematics and the "exact" quadrature are part of the
    structure, so the linear kernels compile without the branches of the others."""
    return ((0,) * int(n), (0,) * int(nm), (0,) * int(nf), (0,) * int(kin),
            (0,) * int(ne) if int(kin) == 2 else (), (0,) * int(npe) if int(kin) == 2 else ())


@kernel
def work(sz):
    """Work array ``wf`` (float64) for the kernels of structure ``sz``."""
    return np.zeros(_lay(sz).w_size)


@interface
def prepare(P):
    """``(prm, ix, sz)`` for the parameter tuple P (see :func:`compact`, :func:`sizes`).

    Kept for the last few P objects seen (by identity), since the interface functions are
    called many times with the same P (adaptive solvers, controllers).
    """
    hit = _prepared.get(id(P))
    if hit is not None and hit[0] is P:
        return hit[1]
    prm, ix = compact(P)
    nd = P.M0.shape[0]
    out = (prm, ix, sizes(P.n, P.nm, nd - P.n * (1 + P.nm), P.kin, P.ne, P.npe))
    with _prepared_lock:    # threads (flexrun.simulation.batch.sample_batch) share the cache
        while len(_prepared) >= _PREPARED_MAX:
            _prepared.pop(next(iter(_prepared)))
        _prepared[id(P)] = (P, out)
    return out


# ---------------------------------------------------------------- kernels
@kernel
def _rotate(th, w, cr, ci, cdr, cdi, car, cai, wf, ocr, oci, ut):
    """Turn the frame c (rate cd, velocity-product acceleration ca) by the joint angle th
    with rate w, and the frame Jacobian columns ``< ut`` in ``wf`` (real parts at ocr,
    imaginary at oci) with it; column ut becomes ``d c / d theta = i c``.

    Rigid rotation f = exp(i th): c' = c f, c'_dot = f (c_dot + i w c),
    c'_acc = f (c_acc + 2 i w c_dot - w^2 c). Returns ``(cr, ci, cdr, cdi, car, cai)``.
    """
    fr = math.cos(th)
    fi = math.sin(th)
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
    wf[ocr + ut] = -ci
    wf[oci + ut] = cr
    return cr, ci, cdr, cdi, car, cai


@kernel
def _point_mass(wf, oM, oh, nd, opr, opi, ncol, m, par, pai):
    """Add a point mass m with position Jacobian columns ``< ncol`` (wf at opr, opi) and
    velocity-product acceleration ``par + i pai`` to M (lower triangle) and h."""
    for a in range(ncol):
        pra = wf[opr + a]
        pia = wf[opi + a]
        wf[oh + a] += m * (pra * par + pia * pai)
        for b in range(a, ncol):
            wf[oM + b * nd + a] += m * (pra * wf[opr + b] + pia * wf[opi + b])


@kernel
def mass_bias_into(Q, Qd, prm, ix, wf, sz):
    """Lower triangle of ``M(Q)`` and ``h(Q, Q_dot)`` into ``wf``, all in internal order,
    for the kinematics in force (the size tag's fourth entry, a compile-time constant).

    ``h`` holds the velocity terms and the gravity force ``dU_g/dQ`` (docs/model.md,
    section 11: gravity is an acceleration ``-g`` of the base, so it enters wherever the
    base's acceleration does). Under "exact" the elastic force goes to ``wf`` at ``w_el``
    and a state with ``|v'| >= 1`` writes the link's number (1-based) at ``w_fail`` and NaN
    into h.
    """
    kin = len(sz[3])
    if kin == 2:
        exact_into(Q, Qd, prm, ix, wf, sz)
    else:
        linear_mass_bias_into(Q, Qd, prm, ix, wf, sz)
        if kin == 1:
            second_into(Q, Qd, prm, ix, wf, sz)


@kernel
def linear_mass_bias_into(Q, Qd, prm, ix, wf, sz):
    """Lower triangle of ``M(Q)`` and ``h(Q, Q_dot)`` into ``wf``, all in internal order,
    for the v1 kinematics (docs/model.md, section 2).

    Q and Qd are in internal order (see :func:`compact`); M goes to ``wf`` at ``w_m``
    (row-major, only ``M[a, b]`` with b <= a written), h at ``w_h`` (see :func:`_layout`).

    Per link, with ``u_j = i q_j``, the rows of C are ``(Jp, Jc, u_j Jc + i c e_qj)``: the
    position and frame Jacobians and, for each mode, a multiple of Jc plus the link's own
    modal column ``e_qj``. So ``Re(C^H G C)`` splits into a 2x2 core
    ``H = [[G_00, G_01 + i sum_j G_0j q_j], [., G_11 + q^T G_qq q]]`` acting on ``(Jp, Jc)``,
    the cross terms with the columns ``e_qj`` and their block ``|c|^2 G_qq``; ``h`` likewise
    with ``G A``.
    """
    n, nm = len(sz[0]), len(sz[1])
    L = _lay(sz)
    nk, nd = L.nk, L.nd
    o_len, o_phi, o_dphi, o_gram = L.o_len, L.o_phi, L.o_dphi, L.o_gram
    o_hub, o_mp, o_m0 = L.o_hub, L.o_mp, L.o_m0
    oM, oh, ogq, oA, oGA, oJ = L.w_m, L.w_h, L.w_gq, L.w_a, L.w_ga, L.w_j
    s1 = 1 + nm
    k = 2 + nm
    mp = prm[o_mp]
    # Jacobians of the link origin (p) and frame (c), and Y = H01 Jc: real, imaginary parts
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
    par, pai = prm[L.o_g], prm[L.o_g + 1]   # the same for the link origin (base: -g)
    for i in range(n):
        ut = i * s1             # index of theta_i; columns < ut belong to links < i
        mb = ut + 1             # columns where (Jp, Jc) can be non-zero
        q0 = ut + 1             # first modal coordinate of link i
        og = o_gram + i * k * k     # G[r, t] = prm[og + r * k + t]
        cr, ci, cdr, cdi, car, cai = _rotate(Q[ut], Qd[ut], cr, ci, cdr, cdi, car, cai, wf,
                                             ocr, oci, ut)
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
            _point_mass(wf, oM, oh, nd, opr, opi, ut + s1, m_tip, par, pai)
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


@kernel
def second_into(Q, Qd, prm, ix, wf, sz):
    """Add the "second" terms (docs/model.md, section 12.3) to M (lower triangle) and h.

    With the rigid kinematics r0 (q = 0: frames c0, origins p0, Jacobians J0, nonzero on
    the theta columns only) and the shortening dr = D_i + c0_i u_i(x) (D_i = sum over
    earlier links of c0_k u_k(l_k), u quadratic in q), the kept kinetic energy is
    ``T2 = <r0_dot, dr_dot>`` (mass-weighted) and the kept potential ``-<g, dr>``. Its
    Lagrange terms are ``M2 = W + W^T``, ``W_ab = <J0_a, dJ_b>``, and
    ``h2_a = <J0_a, dr_acc> + <r0_acc - g, dJ_a>`` (velocity-product parts of the
    accelerations). The link integrals come from ``int rho {1, x} u`` and ``u(l)``, i.e.
    ``int rho Psi``, ``int rho x Psi`` and ``G = Psi(l)`` (prm at ``o_sec``).
    """
    n, nm = len(sz[0]), len(sz[1])
    L = _lay(sz)
    nk, nd, oM, oh = L.nk, L.nd, L.w_m, L.w_h
    s1 = 1 + nm
    k = 2 + nm
    nn = nm * nm
    o = L.w_x
    jpr, jpi, jcr, jci, jdr, jdi = o, o + nk, o + 2 * nk, o + 3 * nk, o + 4 * nk, o + 5 * nk
    ogq, oaq, obq = o + 6 * nk, o + 6 * nk + nm, o + 6 * nk + 2 * nm
    for u in range(6 * nk):
        wf[o + u] = 0.0
    cr, ci = 1.0, 0.0
    cdr, cdi = 0.0, 0.0
    car, cai = 0.0, 0.0
    par, pai = prm[L.o_g], prm[L.o_g + 1]
    dar, dai = 0.0, 0.0         # velocity-product acceleration of D
    mp = prm[L.o_mp]
    for i in range(n):
        ut = i * s1
        q0 = ut + 1
        nb = ut + s1
        cr, ci, cdr, cdi, car, cai = _rotate(Q[ut], Qd[ut], cr, ci, cdr, cdi, car, cai, wf,
                                             jcr, jci, ut)
        og = L.o_gram + i * k * k
        m = prm[og]
        s_1 = prm[og + 1]
        ln = prm[L.o_len + i]
        os_ = L.o_sec + i * 3 * nn
        ul = 0.0
        iu = 0.0
        ixu = 0.0
        uld = 0.0
        iud = 0.0
        ixud = 0.0
        ulv = 0.0
        iuv = 0.0
        ixuv = 0.0
        for j in range(nm):
            gq = 0.0
            aq = 0.0
            bq = 0.0
            gqd = 0.0
            aqd = 0.0
            bqd = 0.0
            for jj in range(nm):
                qq = Q[q0 + jj]
                qqd = Qd[q0 + jj]
                gq += prm[os_ + j * nm + jj] * qq
                aq += prm[os_ + nn + j * nm + jj] * qq
                bq += prm[os_ + 2 * nn + j * nm + jj] * qq
                gqd += prm[os_ + j * nm + jj] * qqd
                aqd += prm[os_ + nn + j * nm + jj] * qqd
                bqd += prm[os_ + 2 * nn + j * nm + jj] * qqd
            wf[ogq + j] = gq
            wf[oaq + j] = aq
            wf[obq + j] = bq
            qj = Q[q0 + j]
            qdj = Qd[q0 + j]
            ul -= 0.5 * qj * gq
            iu -= 0.5 * qj * aq
            ixu -= 0.5 * qj * bq
            uld -= qdj * gq
            iud -= qdj * aq
            ixud -= qdj * bq
            ulv -= qdj * gqd
            iuv -= qdj * aqd
            ixuv -= qdj * bqd
        # int rho dr_acc and int rho x dr_acc (velocity products)
        pa_r = m * dar + car * iu + 2.0 * cdr * iud + cr * iuv
        pa_i = m * dai + cai * iu + 2.0 * cdi * iud + ci * iuv
        xa_r = s_1 * dar + car * ixu + 2.0 * cdr * ixud + cr * ixuv
        xa_i = s_1 * dai + cai * ixu + 2.0 * cdi * ixud + ci * ixuv
        for b in range(nb):
            iub = 0.0
            ixub = 0.0
            if b >= q0:
                iub = -wf[oaq + b - q0]
                ixub = -wf[obq + b - q0]
            pr_ = m * wf[jdr + b] + wf[jcr + b] * iu + cr * iub
            pi_ = m * wf[jdi + b] + wf[jci + b] * iu + ci * iub
            xr_ = s_1 * wf[jdr + b] + wf[jcr + b] * ixu + cr * ixub
            xi_ = s_1 * wf[jdi + b] + wf[jci + b] * ixu + ci * ixub
            wf[oh + b] += par * pr_ + pai * pi_ + car * xr_ + cai * xi_
            for t in range(i + 1):
                a = t * s1
                _add_sym(wf, oM, nd, a, b, wf[jpr + a] * pr_ + wf[jpi + a] * pi_
                         + wf[jcr + a] * xr_ + wf[jci + a] * xi_)
        for t in range(i + 1):
            a = t * s1
            wf[oh + a] += (wf[jpr + a] * pa_r + wf[jpi + a] * pa_i + wf[jcr + a] * xa_r
                           + wf[jci + a] * xa_i)
        # the tip: D += c0 u(l), p0 += c0 l
        dar += car * ul + 2.0 * cdr * uld + cr * ulv
        dai += cai * ul + 2.0 * cdi * uld + ci * ulv
        for b in range(nb):
            ulb = -wf[ogq + b - q0] if b >= q0 else 0.0
            wf[jdr + b] += wf[jcr + b] * ul + cr * ulb
            wf[jdi + b] += wf[jci + b] * ul + ci * ulb
        for t in range(i + 1):
            a = t * s1
            wf[jpr + a] += wf[jcr + a] * ln
            wf[jpi + a] += wf[jci + a] * ln
        par += car * ln
        pai += cai * ln
        m_tip = prm[L.o_hub + i + 1] if i + 1 < n else mp
        if m_tip != 0.0:
            for b in range(nb):
                wf[oh + b] += m_tip * (par * wf[jdr + b] + pai * wf[jdi + b])
                for t in range(i + 1):
                    a = t * s1
                    _add_sym(wf, oM, nd, a, b, m_tip * (wf[jpr + a] * wf[jdr + b]
                                                        + wf[jpi + a] * wf[jdi + b]))
            for t in range(i + 1):
                a = t * s1
                wf[oh + a] += m_tip * (wf[jpr + a] * dar + wf[jpi + a] * dai)


@kernel
def _add_sym(wf, oM, nd, a, b, w):
    """Add ``w`` at (a, b) and at (b, a) of the lower-triangle matrix at oM (twice on the
    diagonal)."""
    if a == b:
        wf[oM + a * nd + a] += 2.0 * w
    elif a > b:
        wf[oM + a * nd + b] += w
    else:
        wf[oM + b * nd + a] += w


@kernel
def _exact_link(Q, Qd, prm, L, i, q0, nm, ne, npe, wf):
    """Quadrature of link i under "exact" kinematics (docs/model.md, section 12.4).

    At each quadrature point x_g: slope v', ``sq = sqrt(1 - v'^2)``, the shortening
    ``u(x_g) = int_0^x_g (sq - 1)``, its rate and velocity-product acceleration
    ``-int v_dot'^2 / sq^3``, and ``U_gj = du(x_g)/dq_j = -int v' phi_j' / sq`` (composite
    rule: the element integration matrix inside an element, the full weights before it).
    The local position is ``z_g = x_g + u_g + i v_g`` and the own-mode Jacobian
    ``d_gj = U_gj + i phi_j(x_g)``. Writes the per-mode sums ``D0_j = sum w d_j``,
    ``D1_j = sum w conj(z) d_j``, ``Ad_j = sum w conj(d_j) z_dot``, ``Add_j = sum w
    conj(d_j) z_acc``, ``Djk = sum w Re(conj(d_j) d_k)`` (w = rho times the weight) and
    ``du(l)/dq_j`` into the scratch at ``w_x``, and adds the elastic force
    ``dU_el/dq_j = int EI kappa dkappa/dq_j``, ``kappa = v'' / sq``, at ``w_el + q0``.

    Returns
    -------
    tuple
        ``(ok, m, Z1r, Z1i, Z2, zd_r, zd_i, zzd_r, zzd_i, zdd, zzdd_r, zzdd_i, ul, uld, ulv,
        uel)``: ok is False if ``|v'| >= 1`` at a point; ``m = sum w``, ``Z1 = sum w z``,
        ``Z2 = sum w |z|^2``, ``zd = sum w z_dot``, ``zzd = sum w conj(z) z_dot``,
        ``zdd = sum w z_acc`` (real), ``zzdd = sum w conj(z) z_acc``; u(l), its rate and
        velocity-product acceleration; the elastic energy of the link.
    """
    ng = ne * npe
    ps = 2 + 3 * nm
    ob = L.o_ex + i * L.bx
    ei = prm[ob]
    rho = prm[ob + 1]
    pt = ob + 2
    osl = pt + ng * ps
    o = L.w_x
    o_e, o_f, o_ed, o_ev = o + 2 * ng, o + 3 * ng, o + 4 * ng, o + 5 * ng
    o_u, o_ud, o_uv, o_v, o_vd = o + 6 * ng, o + 7 * ng, o + 8 * ng, o + 9 * ng, o + 10 * ng
    o_U = o + 11 * ng
    o_cu = o_U + ng * nm
    o_d0 = o_cu + nm
    o_d1 = o_d0 + 2 * nm
    o_ad = o_d1 + 2 * nm
    o_add = o_ad + 2 * nm
    o_jk = o_add + 2 * nm
    # past exact_into's payload block (nk): e_g phi_j'(x_g) (ng, nm), the elastic factors
    o_E = o_jk + nm * nm + L.nk
    o_c1 = o_E + ng * nm
    o_c2 = o_c1 + ng
    oel = L.w_el + q0
    # Every sum over the points runs in a local accumulator (the scratch and prm are
    # arrays the compiler cannot prove apart, so a sum kept in wf is a load and a store
    # per term).
    uel = 0.0
    for g in range(ng):
        b = pt + g * ps
        v = 0.0
        vd = 0.0
        vp = 0.0
        vpd = 0.0
        vpp = 0.0
        for j in range(nm):
            qj = Q[q0 + j]
            qdj = Qd[q0 + j]
            v += prm[b + 2 + j] * qj
            vd += prm[b + 2 + j] * qdj
            vp += prm[b + 2 + nm + j] * qj
            vpd += prm[b + 2 + nm + j] * qdj
            vpp += prm[b + 2 + 2 * nm + j] * qj
        if not abs(vp) < 1.0:
            return (False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                    0.0, 0.0)
        sq = math.sqrt(1.0 - vp * vp)
        e = -vp / sq
        wf[o_e + g] = e
        wf[o_f + g] = sq - 1.0
        wf[o_ed + g] = e * vpd
        wf[o_ev + g] = -vpd * vpd / (sq * sq * sq)
        wf[o_v + g] = v
        wf[o_vd + g] = vd
        for j in range(nm):
            wf[o_E + g * nm + j] = e * prm[b + 2 + nm + j]
        kap = vpp / sq
        wq = prm[b]
        uel += 0.5 * wq * ei * kap * kap
        c1 = wq * ei * kap / sq
        wf[o_c1 + g] = c1
        wf[o_c2 + g] = c1 * vpp * vp / (sq * sq)
    for j in range(nm):
        acc = 0.0
        for g in range(ng):
            b = pt + g * ps
            acc += wf[o_c1 + g] * prm[b + 2 + 2 * nm + j] + wf[o_c2 + g] * prm[b + 2 + nm + j]
        wf[oel + j] += acc
    # cumulative integrals: u, its rate and acceleration, du/dq_j at every point
    cf = 0.0
    cd = 0.0
    cv = 0.0
    for j in range(nm):
        wf[o_cu + j] = 0.0
    for el in range(ne):
        g0 = el * npe
        for a in range(npe):
            g = g0 + a
            su = 0.0
            sud = 0.0
            suv = 0.0
            for bb in range(npe):
                sab = prm[osl + a * npe + bb]
                su += sab * wf[o_f + g0 + bb]
                sud += sab * wf[o_ed + g0 + bb]
                suv += sab * wf[o_ev + g0 + bb]
            wf[o_u + g] = cf + su
            wf[o_ud + g] = cd + sud
            wf[o_uv + g] = cv + suv
            for j in range(nm):
                acc = 0.0
                for bb in range(npe):
                    acc += prm[osl + a * npe + bb] * wf[o_E + (g0 + bb) * nm + j]
                wf[o_U + g * nm + j] = wf[o_cu + j] + acc
        for bb in range(npe):
            h = g0 + bb
            wq = prm[pt + h * ps]
            cf += wq * wf[o_f + h]
            cd += wq * wf[o_ed + h]
            cv += wq * wf[o_ev + h]
        for j in range(nm):
            acc = 0.0
            for bb in range(npe):
                h = g0 + bb
                acc += prm[pt + h * ps] * wf[o_E + h * nm + j]
            wf[o_cu + j] += acc
    # the mass-weighted sums
    m = 0.0
    z1r = 0.0
    z1i = 0.0
    z2 = 0.0
    zdr = 0.0
    zdi = 0.0
    zzdr = 0.0
    zzdi = 0.0
    zdd = 0.0
    zzddr = 0.0
    zzddi = 0.0
    for g in range(ng):
        b = pt + g * ps
        w = rho * prm[b]
        zr = prm[b + 1] + wf[o_u + g]
        zi = wf[o_v + g]
        tr = wf[o_ud + g]
        ti = wf[o_vd + g]
        ta = wf[o_uv + g]
        m += w
        z1r += w * zr
        z1i += w * zi
        z2 += w * (zr * zr + zi * zi)
        zdr += w * tr
        zdi += w * ti
        zzdr += w * (zr * tr + zi * ti)
        zzdi += w * (zr * ti - zi * tr)
        zdd += w * ta
        zzddr += w * ta * zr
        zzddi -= w * ta * zi
    for j in range(nm):
        d0r = 0.0
        d0i = 0.0
        d1r = 0.0
        d1i = 0.0
        adr = 0.0
        adi = 0.0
        addr = 0.0
        addi = 0.0
        for g in range(ng):
            b = pt + g * ps
            w = rho * prm[b]
            zr = prm[b + 1] + wf[o_u + g]
            zi = wf[o_v + g]
            tr = wf[o_ud + g]
            ti = wf[o_vd + g]
            ta = wf[o_uv + g]
            dr = wf[o_U + g * nm + j]
            di = prm[b + 2 + j]
            d0r += w * dr
            d0i += w * di
            d1r += w * (zr * dr + zi * di)
            d1i += w * (zr * di - zi * dr)
            adr += w * (dr * tr + di * ti)
            adi += w * (dr * ti - di * tr)
            addr += w * ta * dr
            addi -= w * ta * di
        wf[o_d0 + 2 * j] = d0r
        wf[o_d0 + 2 * j + 1] = d0i
        wf[o_d1 + 2 * j] = d1r
        wf[o_d1 + 2 * j + 1] = d1i
        wf[o_ad + 2 * j] = adr
        wf[o_ad + 2 * j + 1] = adi
        wf[o_add + 2 * j] = addr
        wf[o_add + 2 * j + 1] = addi
        for jj in range(j + 1):
            acc = 0.0
            for g in range(ng):
                b = pt + g * ps
                acc += rho * prm[b] * (wf[o_U + g * nm + j] * wf[o_U + g * nm + jj]
                                       + prm[b + 2 + j] * prm[b + 2 + jj])
            wf[o_jk + j * nm + jj] = acc
    return (True, m, z1r, z1i, z2, zdr, zdi, zzdr, zzdi, zdd, zzddr, zzddi, cf, cd, cv, uel)


@kernel
def exact_into(Q, Qd, prm, ix, wf, sz):
    """Lower triangle of ``M(Q)``, h and the elastic force under "exact" kinematics
    (docs/model.md, section 12.4), by d'Alembert over the quadrature points of
    :func:`_exact_link`: a point of link i is ``p_i + c_i z``, the frames turn by the true
    tip slope angle (factor ``sqrt(1 - s^2) + i s``), the payload rotates with
    ``sum theta + sum asin(s_i)``. Same Jacobian bookkeeping as
    :func:`linear_mass_bias_into`.
    """
    n, nm, ne, npe = len(sz[0]), len(sz[1]), len(sz[4]), len(sz[5])
    L = _lay(sz)
    nk, nd, oM, oh, oJ = L.nk, L.nd, L.w_m, L.w_h, L.w_j
    s1 = 1 + nm
    ng = ne * npe
    o_cu = L.w_x + 11 * ng + ng * nm
    o_d0 = o_cu + nm
    o_d1 = o_d0 + 2 * nm
    o_ad = o_d1 + 2 * nm
    o_add = o_ad + 2 * nm
    o_jk = o_add + 2 * nm
    o_pv = o_jk + nm * nm
    opr, opi, ocr, oci = oJ, oJ + nk, oJ + 2 * nk, oJ + 3 * nk
    mp = prm[L.o_mp]
    wf[L.w_fail] = 0.0
    for a in range(nd):
        wf[oh + a] = 0.0
        wf[L.w_el + a] = 0.0
        for b in range(a + 1):
            wf[oM + a * nd + b] = prm[L.o_m0 + a * nd + b]
    for u in range(nk):
        wf[opr + u] = 0.0
        wf[opi + u] = 0.0
        wf[ocr + u] = 0.0
        wf[oci + u] = 0.0
        wf[o_pv + u] = 0.0
    cr, ci = 1.0, 0.0
    cdr, cdi = 0.0, 0.0
    car, cai = 0.0, 0.0
    par, pai = prm[L.o_g], prm[L.o_g + 1]
    psv = 0.0                   # velocity-product part of the payload's angular acceleration
    for i in range(n):
        ut = i * s1
        mb = ut + 1
        q0 = ut + 1
        cr, ci, cdr, cdi, car, cai = _rotate(Q[ut], Qd[ut], cr, ci, cdr, cdi, car, cai, wf,
                                             ocr, oci, ut)
        wf[o_pv + ut] = 1.0
        (ok, m, z1r, z1i, z2, zdr, zdi, zzdr, zzdi, zdd, zzddr, zzddi, ul, uld, ulv,
         _) = _exact_link(Q, Qd, prm, L, i, q0, nm, ne, npe, wf)
        s = 0.0
        sd = 0.0
        v = 0.0
        vd = 0.0
        for j in range(nm):
            v += prm[L.o_phi + i * nm + j] * Q[q0 + j]
            vd += prm[L.o_phi + i * nm + j] * Qd[q0 + j]
            s += prm[L.o_dphi + i * nm + j] * Q[q0 + j]
            sd += prm[L.o_dphi + i * nm + j] * Qd[q0 + j]
        if not (ok and abs(s) < 1.0):
            wf[L.w_fail] = i + 1.0
            for a in range(nd):
                wf[oh + a] = np.nan
            return
        # A0 = sum w a_g, A1 = sum w conj(z_g) a_g, a_g = pa + ca z + 2 cd z_dot + c z_acc
        a0r = m * par + (z1r * car - z1i * cai) + 2.0 * (cdr * zdr - cdi * zdi) + cr * zdd
        a0i = m * pai + (z1r * cai + z1i * car) + 2.0 * (cdr * zdi + cdi * zdr) + ci * zdd
        a1r = (z1r * par + z1i * pai) + z2 * car + 2.0 * (cdr * zzdr - cdi * zzdi) + (
            cr * zzddr - ci * zzddi)
        a1i = (z1r * pai - z1i * par) + z2 * cai + 2.0 * (cdr * zzdi + cdi * zzdr) + (
            cr * zzddi + ci * zzddr)
        for a in range(mb):
            pra = wf[opr + a]
            pia = wf[opi + a]
            cra = wf[ocr + a]
            cia = wf[oci + a]
            wf[oh + a] += pra * a0r + pia * a0i + cra * a1r + cia * a1i
            for b in range(a, mb):
                prb = wf[opr + b]
                pib = wf[opi + b]
                crb = wf[ocr + b]
                cib = wf[oci + b]
                t1r = m * prb + z1r * crb - z1i * cib
                t1i = m * pib + z1r * cib + z1i * crb
                t2r = z1r * prb + z1i * pib + z2 * crb
                t2i = z1r * pib - z1i * prb + z2 * cib
                wf[oM + b * nd + a] += pra * t1r + pia * t1i + cra * t2r + cia * t2i
        cc = cr * cr + ci * ci
        for j in range(nm):
            uj = q0 + j
            d0r, d0i = wf[o_d0 + 2 * j], wf[o_d0 + 2 * j + 1]
            d1r, d1i = wf[o_d1 + 2 * j], wf[o_d1 + 2 * j + 1]
            # A_j = conj(D0) pa + conj(D1) ca + 2 cd Ad_j + c Add_j; h += Re(conj(c) A_j)
            ajr = (d0r * par + d0i * pai) + (d1r * car + d1i * cai) + 2.0 * (
                cdr * wf[o_ad + 2 * j] - cdi * wf[o_ad + 2 * j + 1]) + (
                cr * wf[o_add + 2 * j] - ci * wf[o_add + 2 * j + 1])
            aji = (d0r * pai - d0i * par) + (d1r * cai - d1i * car) + 2.0 * (
                cdr * wf[o_ad + 2 * j + 1] + cdi * wf[o_ad + 2 * j]) + (
                cr * wf[o_add + 2 * j + 1] + ci * wf[o_add + 2 * j])
            wf[oh + uj] += cr * ajr + ci * aji
            row = oM + uj * nd
            for a in range(mb):
                # Re(conj(c) (conj(D0) Jp_a + conj(D1) Jc_a))
                xr = (d0r * wf[opr + a] + d0i * wf[opi + a]) + (d1r * wf[ocr + a]
                                                                 + d1i * wf[oci + a])
                xi = (d0r * wf[opi + a] - d0i * wf[opr + a]) + (d1r * wf[oci + a]
                                                                 - d1i * wf[ocr + a])
                wf[row + a] += cr * xr + ci * xi
            for jj in range(j + 1):
                wf[row + q0 + jj] += cc * wf[o_jk + j * nm + jj]
        # tip of link i: p_{i+1} = p_i + c_i (l + u(l) + i v(l))
        zlr = prm[L.o_len + i] + ul
        par += (car * zlr - cai * v) + 2.0 * (cdr * uld - cdi * vd) + cr * ulv
        pai += (car * v + cai * zlr) + 2.0 * (cdr * vd + cdi * uld) + ci * ulv
        for u in range(mb):
            xr = wf[ocr + u]
            xi = wf[oci + u]
            wf[opr + u] += xr * zlr - xi * v
            wf[opi + u] += xr * v + xi * zlr
        for j in range(nm):
            dr = wf[o_cu + j]
            di = prm[L.o_phi + i * nm + j]
            wf[opr + q0 + j] = cr * dr - ci * di
            wf[opi + q0 + j] = cr * di + ci * dr
        m_tip = prm[L.o_hub + i + 1] if i + 1 < n else mp
        if m_tip != 0.0:
            _point_mass(wf, oM, oh, nd, opr, opi, ut + s1, m_tip, par, pai)
        # the frame turns by the tip slope angle: f = sq + i s
        sq = math.sqrt(1.0 - s * s)
        e = -s / sq
        fdr = e * sd
        fdi = sd
        fv = -sd * sd / (sq * sq * sq)
        car, cai = ((car * sq - cai * s) + 2.0 * (cdr * fdr - cdi * fdi) + cr * fv,
                    (car * s + cai * sq) + 2.0 * (cdr * fdi + cdi * fdr) + ci * fv)
        cdr, cdi = (cdr * sq - cdi * s) + (cr * fdr - ci * fdi), (cdr * s + cdi * sq) + (
            cr * fdi + ci * fdr)
        for u in range(mb):
            xr = wf[ocr + u]
            xi = wf[oci + u]
            wf[ocr + u] = xr * sq - xi * s
            wf[oci + u] = xr * s + xi * sq
        for j in range(nm):
            dp = prm[L.o_dphi + i * nm + j]
            wf[ocr + q0 + j] = (cr * e - ci) * dp
            wf[oci + q0 + j] = (cr + ci * e) * dp
            wf[o_pv + q0 + j] = dp / sq
        cr, ci = cr * sq - ci * s, cr * s + ci * sq
        psv += s * sd * sd / (sq * sq * sq)
    ip = prm[L.o_ip]
    if ip != 0.0:
        for a in range(nk):
            pa_ = wf[o_pv + a]
            wf[oh + a] += ip * pa_ * psv
            for b in range(a + 1):
                wf[oM + a * nd + b] += ip * pa_ * wf[o_pv + b]


@kernel
def geometry_into(Q, prm, ix, wf, sz, out):
    """Position-dependent outputs of the internal-order configuration Q into ``out``:
    ``(U_g, U_el, x, y, u_1(l_1), .., u_n(l_n))``.

    U_g is the gravity energy with the kinematics in force (its gradient is the gravity
    part of h), U_el the elastic energy of the links under "exact" (0 otherwise: it is
    ``1/2 q^T K_w q``), (x, y) the end effector, u_i(l_i) the shortening of each link
    (``/outputs/tip_axial``). Under "exact" a configuration with ``|v'| >= 1`` gives NaN.
    """
    n, nm, ne, npe = len(sz[0]), len(sz[1]), len(sz[4]), len(sz[5])
    kin = len(sz[3])
    L = _lay(sz)
    nd = L.nd
    s1 = 1 + nm
    k = 2 + nm
    nn = nm * nm
    zero = wf[L.w_zero:L.w_zero + nd]
    cr, ci = 1.0, 0.0
    c0r, c0i = 1.0, 0.0
    pr, pi = 0.0, 0.0
    dr, di = 0.0, 0.0           # "second": the shortening's share of the positions (c0 u)
    er, ei = 0.0, 0.0           # "second": the same with the elastic frames (end effector)
    sr, si = 0.0, 0.0           # sum of mass times position
    uel = 0.0
    for i in range(n):
        ut = i * s1
        q0 = ut + 1
        fr = math.cos(Q[ut])
        fi = math.sin(Q[ut])
        cr, ci = fr * cr - fi * ci, fr * ci + fi * cr
        c0r, c0i = fr * c0r - fi * c0i, fr * c0i + fi * c0r
        og = L.o_gram + i * k * k
        m = prm[og]
        ul = 0.0
        if kin == 2:
            wf[L.w_el + q0:L.w_el + q0 + nm] = 0.0
            res = _exact_link(Q, zero, prm, L, i, q0, nm, ne, npe, wf)
            if not res[0]:
                for r in range(out.shape[0]):
                    out[r] = np.nan
                return
            z1r, z1i, ul = res[2], res[3], res[12]
            uel += res[15]
        else:
            z1r = prm[og + 1]
            z1i = 0.0
            for j in range(nm):
                z1i += prm[og + 2 + j] * Q[q0 + j]
            if kin == 1:
                os_ = L.o_sec + i * 3 * nn
                iu = 0.0
                for j in range(nm):
                    for jj in range(nm):
                        qq = Q[q0 + j] * Q[q0 + jj]
                        ul -= 0.5 * prm[os_ + j * nm + jj] * qq
                        iu -= 0.5 * prm[os_ + nn + j * nm + jj] * qq
                sr += m * dr + c0r * iu
                si += m * di + c0i * iu
        sr += m * pr + (cr * z1r - ci * z1i)
        si += m * pi + (cr * z1i + ci * z1r)
        v = 0.0
        s = 0.0
        for j in range(nm):
            v += prm[L.o_phi + i * nm + j] * Q[q0 + j]
            s += prm[L.o_dphi + i * nm + j] * Q[q0 + j]
        zl = prm[L.o_len + i] + (ul if kin == 2 else 0.0)
        pr, pi = pr + (cr * zl - ci * v), pi + (cr * v + ci * zl)
        if kin == 1:
            dr += c0r * ul
            di += c0i * ul
            er += cr * ul
            ei += ci * ul
        out[4 + i] = ul
        m_tip = prm[L.o_hub + i + 1] if i + 1 < n else prm[L.o_mp]
        sr += m_tip * (pr + dr)
        si += m_tip * (pi + di)
        if kin == 2:
            if not abs(s) < 1.0:
                for r in range(out.shape[0]):
                    out[r] = np.nan
                return
            sq = math.sqrt(1.0 - s * s)
            cr, ci = cr * sq - ci * s, cr * s + ci * sq
        else:
            cr, ci = cr - ci * s, cr * s + ci
    out[0] = prm[L.o_g] * sr + prm[L.o_g + 1] * si
    out[1] = uel
    out[2] = pr + er
    out[3] = pi + ei


@kernel
def chol_solve_into(M, o, w, m, idg, ob, x):
    """Solve ``A y = b`` by Cholesky for the SPD matrix ``A[a, c] = M[o + a * w + c]``, (m, m).

    w is the row width (w >= m). The right-hand side is ``b = M[ob:ob + m]`` (the same
    array, elsewhere). Only the lower triangle is read; it is overwritten by the factor, and
    ``M[idg:idg + m]`` receives the inverse diagonal. The solution goes to x. Returns False
    (and fills x with NaN) when A is not positive definite.
    """
    for i in range(m):
        ri = o + i * w
        for j in range(i + 1):
            rj = o + j * w
            s = M[ri + j]
            for kk in range(j):
                s -= M[ri + kk] * M[rj + kk]
            if j < i:
                M[ri + j] = s * M[idg + j]
            elif s > 0.0:
                d = math.sqrt(s)
                M[ri + i] = d
                M[idg + i] = 1.0 / d
            else:
                for a in range(m):
                    x[a] = np.nan
                return False
    for i in range(m):
        ri = o + i * w
        s = M[ob + i]
        for kk in range(i):
            s -= M[ri + kk] * x[kk]
        x[i] = s * M[idg + i]
    for i in range(m - 1, -1, -1):
        s = x[i]
        for kk in range(i + 1, m):
            s -= M[o + kk * w + i] * x[kk]
        x[i] = s * M[idg + i]
    return True


@kernel
def _solve_blocks(M, o, nd, nk, idg, ob, x):
    """Solve ``M y = b`` for ``M = blockdiag(A, diag(J))``, A the leading (nk, nk) block.

    The layout is that of :func:`chol_solve_into` with row width nd; x gets y.
    """
    ok = chol_solve_into(M, o, nd, nk, idg, ob, x[:nk])
    for a in range(nk, nd):
        x[a] = M[ob + a] / M[o + a * nd + a] if ok else np.nan


@kernel
def forces_into(x, tau, prm, ix, wf, sz, dx):
    """M(Q) and h(Q, Q_dot) of the internal-order state x into ``wf`` (at ``w_m``, ``w_h``)
    and the generalised forces ``F = B tau - K Q - D Q_dot - h`` (``- dU_el/dQ`` with the
    exact kinematics) into ``wf`` at ``w_f``; ``dx[:nd]`` gets Q_dot.

    The common part of :func:`rhs_into` and of the prescribed-motion right-hand side
    (:func:`flexrun.models.prescribed.prescribed_rhs_into`). tau has shape (n,) [N m].

    Returns
    -------
    power : float
        Input power ``(B tau) . Q_dot`` [W].
    dissipated : float
        Damping power ``Q_dot . D Q_dot`` [W].
    """
    n = len(sz[0])
    L = _lay(sz)
    nd, o_d, o_b, o_kv, i_kptr, i_kcol = L.nd, L.o_d, L.o_b, L.o_kv, L.i_kptr, L.i_kcol
    oh, oF = L.w_h, L.w_f
    kin = len(sz[3])
    Q = x[:nd]
    Qd = x[nd:2 * nd]
    mass_bias_into(Q, Qd, prm, ix, wf, sz)
    power = 0.0
    dissipated = 0.0
    for a in range(nd):
        bt = 0.0
        for j in range(n):
            bt += prm[o_b + a * n + j] * tau[j]
        kq = 0.0
        for p in range(ix[i_kptr + a], ix[i_kptr + a + 1]):
            kq += prm[o_kv + p] * Q[ix[i_kcol + p]]
        da = prm[o_d + a]
        wf[oF + a] = bt - kq - da * Qd[a] - wf[oh + a]
        if kin == 2:
            wf[oF + a] -= wf[L.w_el + a]
        power += bt * Qd[a]
        dissipated += Qd[a] * (da * Qd[a])
        dx[a] = Qd[a]
    return power, dissipated


@kernel
def rhs_into(x, tau, prm, ix, wf, sz, dx):
    """Derivative of the augmented state ``x = (Q, Q_dot, W_in, W_d)`` into ``dx``.

    x and dx are in internal order (see :func:`compact`) and may not alias. tau has shape
    (n,) [N m].
    """
    L = _lay(sz)
    nd = L.nd
    power, dissipated = forces_into(x, tau, prm, ix, wf, sz, dx)
    _solve_blocks(wf, L.w_m, nd, L.nk, L.w_idg, L.w_f, dx[nd:2 * nd])
    dx[2 * nd] = power
    dx[2 * nd + 1] = dissipated


@kernel
def to_internal(x, ix, out):
    """Augmented state (or derivative) from Q order to internal order (ix starts with perm)."""
    nd = (x.shape[0] - 2) // 2
    for u in range(nd):
        g = ix[u]
        out[u] = x[g]
        out[nd + u] = x[nd + g]
    out[2 * nd] = x[2 * nd]
    out[2 * nd + 1] = x[2 * nd + 1]


@kernel
def from_internal(x, ix, out):
    """Augmented state (or derivative) from internal order to Q order."""
    nd = (x.shape[0] - 2) // 2
    for u in range(nd):
        g = ix[u]
        out[g] = x[u]
        out[nd + g] = x[nd + u]
    out[2 * nd] = x[2 * nd]
    out[2 * nd + 1] = x[2 * nd + 1]


@kernel
def kinetic_into(x, prm, ix, wf, sz):
    """Kinetic energy ``1/2 Q_dot^T M(Q) Q_dot`` [J] of the internal-order state x."""
    L = _lay(sz)
    nd, oM, oz = L.nd, L.w_m, L.w_zero
    mass_bias_into(x[:nd], wf[oz:oz + nd], prm, ix, wf, sz)
    e = 0.0
    for a in range(nd):
        s = 0.0
        for b in range(a):
            s += wf[oM + a * nd + b] * x[nd + b]
        e += x[nd + a] * (2.0 * s + wf[oM + a * nd + a] * x[nd + a])
    return 0.5 * e


# ---------------------------------------------------------------- inputs
@kernel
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


@kernel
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


@kernel
def input_into(sig, t, side, tol, tau):
    """All joint torques at t into ``tau`` (n,)."""
    for j in range(tau.shape[0]):
        tau[j] = input_value(sig, j, t, side, tol)


# ---------------------------------------------------------------- the quintic reference
@kernel
def quintic_terms(s, d, t_d):
    """The quintic of eq 112 at the normalised time ``s = t / t_d`` in [0, 1]: the
    displacement from theta_0 and its first three time derivatives.

    ``theta_d = theta_0 + (6 s^5 - 15 s^4 + 10 s^3) d`` with ``d = theta_f - theta_0``.
    This is the one place the quintic is computed: :class:`flexrun.simulation.inputs.Quintic`,
    :class:`flexrun.controllers.reference.Reference` and the compiled closed loop
    (:func:`flexrun.simulation.closed_loop.reference_into`) call it. Written for numpy
    and numba alike: s and d may be floats or broadcasting arrays. The powers ``s^3..s^5``
    are ``np.power`` (the C library's ``pow`` in numpy, in numba and for Python floats),
    ``s^2`` and the powers of t_d are products, so every caller gets the same numbers.
    The callers handle the rest before 0 and after t_d (angles held, derivatives zero).

    Parameters
    ----------
    s : float or ndarray
        ``t / t_d`` [-], in [0, 1].
    d : float or ndarray
        Span ``theta_f - theta_0`` [rad].
    t_d : float
        Duration [s].

    Returns
    -------
    disp, rate, acc, jerk : float or ndarray
        ``theta_d - theta_0`` [rad] and its first three derivatives [rad/s, rad/s^2,
        rad/s^3], the broadcast shape of s and d.
    """
    s2 = s * s
    s3 = np.power(s, 3.0)
    s4 = np.power(s, 4.0)
    s5 = np.power(s, 5.0)
    disp = (6.0 * s5 - 15.0 * s4 + 10.0 * s3) * d
    rate = (30.0 * s4 - 60.0 * s3 + 30.0 * s2) * d / t_d
    acc = (120.0 * s3 - 180.0 * s2 + 60.0 * s) * d / (t_d * t_d)
    jerk = (360.0 * s2 - 360.0 * s + 60.0) * d / (t_d * t_d * t_d)
    return disp, rate, acc, jerk


# ---------------------------------------------------------------- RK4
@kernel
def rk4_step_into(x, t, dt, prm, ix, sig, tol, wf, sz, xn):
    """One classical RK4 step with one-sided input sampling (docs/model.md, section 6) into ``xn``.

    x and xn are in internal order. The stage derivatives k1..k4 stay in ``wf`` at
    ``w_stage`` (k1 first, see :func:`_layout`).
    """
    n = len(sz[0])
    L = _lay(sz)
    nx, o, ot = L.nx, L.w_stage, L.w_tau
    k1 = wf[o:o + nx]
    k2 = wf[o + nx:o + 2 * nx]
    k3 = wf[o + 2 * nx:o + 3 * nx]
    k4 = wf[o + 3 * nx:o + 4 * nx]
    xs = wf[o + 4 * nx:o + 5 * nx]
    tau = wf[ot:ot + n]
    input_into(sig, t, 1.0, tol, tau)
    rhs_into(x, tau, prm, ix, wf, sz, k1)
    for a in range(nx):
        xs[a] = x[a] + 0.5 * dt * k1[a]
    input_into(sig, t + 0.5 * dt, 1.0, 0.0, tau)
    rhs_into(xs, tau, prm, ix, wf, sz, k2)
    for a in range(nx):
        xs[a] = x[a] + 0.5 * dt * k2[a]
    rhs_into(xs, tau, prm, ix, wf, sz, k3)
    for a in range(nx):
        xs[a] = x[a] + dt * k3[a]
    input_into(sig, t + dt, -1.0, tol, tau)
    rhs_into(xs, tau, prm, ix, wf, sz, k4)
    for a in range(nx):
        xn[a] = x[a] + (dt / 6.0) * (k1[a] + 2.0 * k2[a] + 2.0 * k3[a] + k4[a])


@kernel
def first_rows(x0, t0, tol, t_out, X, pending):
    """The output rows at the start (``t_out <= t0 + tol``) take the initial state x0 (Q
    order); their indices go to ``pending`` (rows whose torque the first step fills in).

    Returns
    -------
    int
        The number of rows written (the index of the next output row).
    """
    jo = 0
    while jo < t_out.shape[0] and t_out[jo] <= t0 + tol:
        X[jo] = x0
        pending[jo] = jo
        jo += 1
    return jo


@kernel
def fill_rows(V, pending, npend, v):
    """``V[pending[p]] = v`` for the first ``npend`` pending rows (a torque known only once
    the step that starts at the rows' time is taken)."""
    for p in range(npend):
        for j in range(v.shape[0]):
            V[pending[p], j] = v[j]


@kernel
def hermite_into(s, h, x, k1, xn, f1, xo):
    """The cubic Hermite interpolant of an RK4 step of length h at ``s = (t - t_step) / h``
    in [0, 1] into ``xo``: from x with derivative k1 to xn with derivative f1 (O(h^4),
    like RK4)."""
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    for a in range(x.shape[0]):
        xo[a] = h00 * x[a] + h10 * h * k1[a] + h01 * xn[a] + h11 * h * f1[a]


@kernel
def rk4_integrate_into(x0, t0, dt, n_steps, t_out, prm, ix, sig, wf, sz, X):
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
    n = len(sz[0])
    L = _lay(sz)
    nx, o, ot = L.nx, L.w_stage, L.w_tau
    nout = t_out.shape[0]
    tol = 1e-6 * dt
    x = np.empty(nx)
    xn = np.empty(nx)
    to_internal(x0, ix, x)
    k1 = wf[o:o + nx]
    f1 = wf[o + 3 * nx:o + 4 * nx]      # k4 is free once the step is combined
    xo = wf[o + 5 * nx:o + 6 * nx]      # an output row in internal order
    tau = wf[ot:ot + n]
    jo = first_rows(x0, t0, tol, t_out, X, np.empty(nout, dtype=np.int64))
    nfev = 0
    for step in range(n_steps):
        t = t0 + step * dt
        t1 = t0 + (step + 1) * dt
        rk4_step_into(x, t, dt, prm, ix, sig, tol, wf, sz, xn)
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
                    rhs_into(xn, tau, prm, ix, wf, sz, f1)
                    nfev += 1
                    have_f1 = True
                hermite_into((t_out[jo] - t) / dt, dt, x, k1, xn, f1, xo)
                from_internal(xo, ix, X[jo])
            jo += 1
        x, xn = xn, x
    return jo, n_steps, nfev


@kernel
def rk4_integrate_batch(X0, t0, dt, n_steps, t_out, prm, ix, sig, sz, X, info):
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
    wf = work(sz)
    for b in range(X0.shape[0]):
        filled, steps, nfev = rk4_integrate_into(X0[b], t0, dt, n_steps, t_out, prm[b], ix,
                                                 sig[b], wf, sz, X[b])
        info[b, 0] = filled
        info[b, 1] = steps
        info[b, 2] = nfev


@kernel
def mass_bias_rows_into(Q, Qd, prm, ix, wf, sz, M, h):
    """``M(Q_r)`` and ``h(Q_r, Q_dot_r)`` for each row r of the Q-order Q, Qd (N, n_dof),
    into M (N, n_dof, n_dof) (both triangles) and h (N, n_dof), Q order."""
    L = _lay(sz)
    nd, oM, oh = L.nd, L.w_m, L.w_h
    qi = np.empty(nd)
    qdi = np.empty(nd)
    for r in range(Q.shape[0]):
        for u in range(nd):
            g = ix[L.i_perm + u]
            qi[u] = Q[r, g]
            qdi[u] = Qd[r, g]
        mass_bias_into(qi, qdi, prm, ix, wf, sz)
        for a in range(nd):
            ga = ix[L.i_perm + a]
            h[r, ga] = wf[oh + a]
            for b in range(a + 1):
                gb = ix[L.i_perm + b]
                v = wf[oM + a * nd + b]
                M[r, ga, gb] = v
                M[r, gb, ga] = v


@kernel
def sample_into(X, prm, ix, wf, sz, P, kin, ee):
    """Kinetic energy ``kin`` (N,) and end effector ``ee`` (N, 2) of the Q-order states X."""
    xi = np.empty(X.shape[1])
    for r in range(X.shape[0]):
        to_internal(X[r], ix, xi)
        kin[r] = kinetic_into(xi, prm, ix, wf, sz)
        p = tip_position(X[r], P)
        ee[r, 0] = p.real
        ee[r, 1] = p.imag


@kernel
def geometry_rows_into(X, prm, ix, wf, sz, out):
    """:func:`geometry_into` for each Q-order state (row) of X into the rows of out,
    (N, 4 + n)."""
    xi = np.empty(X.shape[1])
    for r in range(X.shape[0]):
        to_internal(X[r], ix, xi)
        geometry_into(xi, prm, ix, wf, sz, out[r])


@kernel
def tip_position(Q, P):
    """End-effector position ``p_{n+1}`` as a complex number ``x + i y`` [m] (Q order)."""
    n, nm, i_th, i_q = P.n, P.nm, P.i_theta, P.i_q
    length, phi_l, dphi_l = P.length, P.phi_l, P.dphi_l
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


@kernel
def path_accel_into(th, thd, thdd, q, qd, prm, ix, wf, sz, pidx, Kw, Dq, Qi, Qdi, S, out):
    """Modal accelerations with the link angles prescribed (planning.py's modal rows):
    ``M_qq q_dd = -(M_q,theta theta_dd + h_q + K_w q + D q_dot)``, the rotors turning with
    their links.

    ``pidx`` holds the internal indices of theta (n), of the modal coordinates (nq) and of
    the flexible joints' rotors (nf), then the joint index of each flexible joint (nf).
    ``Qi``, ``Qdi`` (nd) and ``S`` (nq^2 + 2 nq) are scratch; the result goes to ``out``.
    """
    n, nq = th.shape[0], q.shape[0]
    nf = (pidx.shape[0] - n - nq) // 2
    for i in range(n):
        Qi[pidx[i]] = th[i]
        Qdi[pidx[i]] = thd[i]
    for k in range(nq):
        Qi[pidx[n + k]] = q[k]
        Qdi[pidx[n + k]] = qd[k]
    for k in range(nf):
        j = pidx[n + nq + nf + k]
        Qi[pidx[n + nq + k]] = th[j]
        Qdi[pidx[n + nq + k]] = thd[j]
    mass_bias_into(Qi, Qdi, prm, ix, wf, sz)
    L = _lay(sz)
    nd, oM, oh = L.nd, L.w_m, L.w_h
    ob = nq * nq
    for r in range(nq):
        a = pidx[n + r]
        if len(sz[3]) == 2:     # "exact": the links' own elastic force, not K_w q
            acc = -(wf[oh + a] + wf[L.w_el + a] + Dq[r] * qd[r])
        else:
            acc = -(wf[oh + a] + Kw[r] * q[r] + Dq[r] * qd[r])
        for j in range(n):
            b = pidx[j]
            acc -= (wf[oM + a * nd + b] if b <= a else wf[oM + b * nd + a]) * thdd[j]
        S[ob + r] = acc
        for c in range(r + 1):
            b = pidx[n + c]
            S[r * nq + c] = wf[oM + a * nd + b] if b <= a else wf[oM + b * nd + a]
    chol_solve_into(S, 0, nq, nq, ob + nq, ob, out)


@kernel
def path_motion_into(TH, THD, THDD, h, prm, ix, wf, sz, pidx, Kw, Dq, q, qd, qdd):
    """RK4 of the modal rows along a prescribed path, from rest.

    TH, THD, THDD (2 N + 1, n): the path at half steps of h; q, qd, qdd (N + 1, nq) get
    the motion at the full steps.
    """
    nq = q.shape[1]
    nd = _lay(sz).nd
    Qi = np.zeros(nd)
    Qdi = np.zeros(nd)
    S = np.zeros(nq * nq + 2 * nq)
    y = np.zeros(nq)
    yd = np.zeros(nq)
    yt = np.empty(nq)
    ydt = np.empty(nq)
    l1 = np.empty(nq)
    l2 = np.empty(nq)
    l3 = np.empty(nq)
    l4 = np.empty(nq)
    k2 = np.empty(nq)
    k3 = np.empty(nq)
    k4 = np.empty(nq)
    path_accel_into(TH[0], THD[0], THDD[0], y, yd, prm, ix, wf, sz, pidx, Kw, Dq, Qi, Qdi,
                    S, l1)
    for r in range(nq):
        qdd[0, r] = l1[r]
    N = q.shape[0] - 1
    for k in range(N):
        j = 2 * k
        for r in range(nq):
            k2[r] = yd[r] + 0.5 * h * l1[r]
            yt[r] = y[r] + 0.5 * h * yd[r]
        path_accel_into(TH[j + 1], THD[j + 1], THDD[j + 1], yt, k2, prm, ix, wf, sz, pidx,
                        Kw, Dq, Qi, Qdi, S, l2)
        for r in range(nq):
            k3[r] = yd[r] + 0.5 * h * l2[r]
            yt[r] = y[r] + 0.5 * h * k2[r]
        path_accel_into(TH[j + 1], THD[j + 1], THDD[j + 1], yt, k3, prm, ix, wf, sz, pidx,
                        Kw, Dq, Qi, Qdi, S, l3)
        for r in range(nq):
            k4[r] = yd[r] + h * l3[r]
            yt[r] = y[r] + h * k3[r]
        path_accel_into(TH[j + 2], THD[j + 2], THDD[j + 2], yt, k4, prm, ix, wf, sz, pidx,
                        Kw, Dq, Qi, Qdi, S, l4)
        for r in range(nq):
            y[r] += h / 6.0 * (yd[r] + 2.0 * k2[r] + 2.0 * k3[r] + k4[r])
            ydt[r] = yd[r] + h / 6.0 * (l1[r] + 2.0 * l2[r] + 2.0 * l3[r] + l4[r])
        for r in range(nq):
            yd[r] = ydt[r]
        path_accel_into(TH[j + 2], THD[j + 2], THDD[j + 2], y, yd, prm, ix, wf, sz, pidx,
                        Kw, Dq, Qi, Qdi, S, l1)
        for r in range(nq):
            q[k + 1, r] = y[r]
            qd[k + 1, r] = yd[r]
            qdd[k + 1, r] = l1[r]


# ---------------------------------------------------------------- interface (Q order, P)
@interface
def mass_bias(Q, Qd, P):
    """Mass matrix ``M(Q)`` (n_dof, n_dof) and velocity terms ``h(Q, Q_dot)`` (n_dof,)."""
    M, h = mass_bias_rows(np.reshape(Q, (1, -1)), np.reshape(Qd, (1, -1)), P)
    return M[0], h[0]


@interface
def mass_bias_rows(Q, Qd, P):
    """:func:`mass_bias` at many states at once: ``M`` (N, n_dof, n_dof) and ``h``
    (N, n_dof) for the rows of Q and Qd (N, n_dof), in one compiled call."""
    prm, ix, sz = prepare(P)
    Q = np.ascontiguousarray(Q, dtype=float)
    Qd = np.ascontiguousarray(Qd, dtype=float)
    N, nd = Q.shape
    M = np.empty((N, nd, nd))
    h = np.empty((N, nd))
    mass_bias_rows_into(Q, Qd, prm, ix, work(sz), sz, M, h)
    return M, h


@interface
def chol_solve(M, b):
    """Solve ``M x = b`` for symmetric positive definite M (n, n) by Cholesky.

    Returns NaN everywhere when M is not positive definite.
    """
    nd = M.shape[0]
    W = np.concatenate([np.asarray(M, float).reshape(nd * nd), np.zeros(nd),
                        np.asarray(b, float)])
    x = np.empty(nd)
    chol_solve_into(W, 0, nd, nd, nd * nd, nd * nd + nd, x)
    return x


@interface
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
    prm, ix, sz = prepare(P)
    nx = x.shape[0]
    xi = np.empty(nx)
    di = np.empty(nx)
    dx = np.empty(nx)
    to_internal(np.ascontiguousarray(x, dtype=float), ix, xi)
    rhs_into(xi, np.ascontiguousarray(tau, dtype=float), prm, ix, work(sz), sz, di)
    from_internal(di, ix, dx)
    return dx


@interface
def input_vector(inp, t, side, tol):
    """All joint torques at t. ``inp = (knots, left, right, counts)`` with rows per joint."""
    tau = np.empty(inp[3].shape[0])
    input_into(compact_input(inp, inp[0].shape[1]), t, side, tol, tau)
    return tau


@interface
def _step(x, t, dt, P, sig, tol):
    prm, ix, sz = prepare(P)
    wf = work(sz)
    nx = x.shape[0]
    xi = np.empty(nx)
    xn = np.empty(nx)
    to_internal(np.ascontiguousarray(x, dtype=float), ix, xi)
    rk4_step_into(xi, t, dt, prm, ix, sig, tol, wf, sz, xn)
    out = np.empty(nx)
    k1 = np.empty(nx)
    from_internal(xn, ix, out)
    o = _lay(sz).w_stage
    from_internal(wf[o:o + nx], ix, k1)
    return out, k1


@interface
def rk4_step(x, t, dt, P, inp, tol):
    """One classical RK4 step with one-sided input sampling (docs/model.md, section 6).

    Returns ``(x_next, k1)``.
    """
    return _step(x, t, dt, P, compact_input(inp, inp[0].shape[1]), tol)


@interface
def rk4_step_held(x, dt, tau, P):
    """One RK4 step with the torque held constant over the step (zero-order hold)."""
    held = np.asarray(tau, dtype=float).reshape(-1, 1)
    n = held.shape[0]
    # a constant signal: one knot per joint with equal limits
    sig = compact_input((np.zeros((n, 1)), held, held, np.ones(n, dtype=np.int64)), 1)
    return _step(x, 0.0, dt, P, sig, 0.0)[0]


@interface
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
    prm, ix, sz = prepare(P)
    X = np.full((t_out.shape[0], x0.shape[0]), np.nan)
    filled, steps, nfev = rk4_integrate_into(
        np.ascontiguousarray(x0, dtype=float), t0, dt, int(n_steps),
        np.ascontiguousarray(t_out, dtype=float), prm, ix,
        compact_input(inp, inp[0].shape[1]), work(sz), sz, X)
    return X, filled, steps, nfev


@interface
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
    prm, ix, sz = prepare(P)
    X = np.ascontiguousarray(X, dtype=float)
    kin = np.empty(X.shape[0])
    ee = np.empty((X.shape[0], 2))
    sample_into(X, prm, ix, work(sz), sz, P, kin, ee)
    return kin, ee


@interface
def path_motion(P, TH, THD, THDD, h, Kw, Dq, Q_idx):
    """Modal motion along a prescribed link path (RK4 from rest, see
    :func:`path_motion_into`): ``(q, q_dot, q_dd)``, each (N + 1, nq).

    ``Q_idx`` holds the Q-order indices of theta (n), of the modal coordinates (nq), of the
    flexible joints' rotors (nf), then the joint index of each flexible joint (nf).
    """
    prm, ix, sz = prepare(P)
    nd = P.M0.shape[0]
    wf = work(sz)
    where = np.empty(nd, dtype=np.int64)      # internal index of each Q index
    where[ix[:nd]] = np.arange(nd)
    n, nq = TH.shape[1], Kw.shape[0]
    Q_idx = np.asarray(Q_idx, dtype=np.int64)
    nf = (Q_idx.shape[0] - n - nq) // 2
    pidx = Q_idx.copy()
    pidx[:n + nq + nf] = where[Q_idx[:n + nq + nf]]
    N = (TH.shape[0] - 1) // 2
    q = np.zeros((N + 1, nq))
    qd = np.zeros((N + 1, nq))
    qdd = np.zeros((N + 1, nq))
    path_motion_into(np.ascontiguousarray(TH), np.ascontiguousarray(THD),
                     np.ascontiguousarray(THDD), float(h), prm, ix, wf, sz, pidx,
                     np.asarray(Kw, float), np.asarray(Dq, float), q, qd, qdd)
    return q, qd, qdd


@interface
def geometry(X, P):
    """Gravity energy, "exact" elastic energy, end effector and axial shortening of each
    link at each state (see :func:`geometry_into`).

    Parameters
    ----------
    X : ndarray, shape (N, n_dof) or (N, 2 n_dof + 2)
        Q-order configurations (only the first n_dof columns are read).

    Returns
    -------
    ndarray, shape (N, 4 + n)
        Columns ``U_g`` [J], ``U_el`` [J], ``x, y`` [m], ``u_i(l_i)`` [m].
    """
    prm, ix, sz = prepare(P)
    X = np.atleast_2d(np.asarray(X, dtype=float))
    nd = P.M0.shape[0]
    Xs = np.zeros((X.shape[0], 2 * nd + 2))
    Xs[:, :nd] = X[:, :nd]
    out = np.empty((X.shape[0], 4 + int(P.n)))
    geometry_rows_into(Xs, prm, ix, work(sz), sz, out)
    return out


@interface
def elastic_force(Q, P):
    """"exact" elastic force ``dU_el/dq`` (n_dof,), Q order (zero on the joint angles; NaN
    when ``|v'| >= 1``); zeros for the other kinematics, whose elastic force is ``K q``."""
    prm, ix, sz = prepare(P)
    nd = P.M0.shape[0]
    if int(P.kin) != 2:
        return np.zeros(nd)
    L = _lay(sz)
    wf = work(sz)
    qi = np.empty(nd)
    Q = np.asarray(Q, dtype=float)
    qi[:] = Q[ix[:nd]]
    mass_bias_into(qi, np.zeros(nd), prm, ix, wf, sz)
    out = np.empty(nd)
    out[ix[:nd]] = wf[L.w_el:L.w_el + nd]
    if wf[L.w_fail] != 0.0:
        out[:] = np.nan
    return out
