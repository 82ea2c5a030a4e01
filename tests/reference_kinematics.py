"""An independent evaluation of the chain's energies for every kinematics (tests only).

Positions of points along each link straight from docs/model.md, sections 2, 11 and 12, in
plain numpy (complex numbers for the plane), on a Gauss rule unrelated to the kernels'
(64 points per link; the shortening of "exact" by a separate 48-point rule on [0, x] at
each point). The mass matrix is ``J^H W J`` with the Jacobians of the positions by central
differences; "second" adds ``W + W^T``, ``W = <J0, dJ>`` (r0 the rigid positions, dr the
shortening with rigid frames). Nothing here calls the kernels.
"""

from __future__ import annotations

import numpy as np

from flexrun.models.chain import Chain

N_POINTS = 64
N_INNER = 48


def _rules(length):
    z, w = np.polynomial.legendre.leggauss(N_POINTS)
    x = 0.5 * length * (z + 1.0)
    return x, 0.5 * length * w


def _shortening(modes, q, x, kinematics):
    """u(x) at the points x of one link."""
    if kinematics == "linear":
        return np.zeros_like(x)
    z, w = np.polynomial.legendre.leggauss(N_INNER)
    xi = 0.5 * x[:, None] * (z[None, :] + 1.0)               # (points, inner)
    wi = 0.5 * x[:, None] * w[None, :]
    vp = (modes.shapes(xi.ravel(), 1) @ q).reshape(xi.shape)
    if kinematics == "second":
        return -0.5 * np.sum(wi * vp**2, axis=1)
    return np.sum(wi * (np.sqrt(1.0 - vp**2) - 1.0), axis=1)


def bodies(chain: Chain, Q: np.ndarray, kinematics: str | None = None):
    """Masses and positions ``(m (K,), r (K,) complex)`` of every body point, the rigid
    positions r0 (q = 0) and, for "second", the shortening dr with rigid frames, plus the
    payload angle. With ``kinematics = "second"`` r holds the linear positions."""
    kin = kinematics or chain.params.kinematics
    p = chain.params
    m_all, r_all, r0_all, dr_all = [], [], [], []
    c = 1.0 + 0j
    c0 = 1.0 + 0j
    pos = 0j
    pos0 = 0j
    dpos = 0j
    angle = 0.0
    for i, (lk, md) in enumerate(zip(p.links, chain.modes, strict=True)):
        th = Q[chain.i_theta[i]]
        q = Q[chain.i_q[i]:chain.i_q[i] + chain.n_modes]
        c = c * np.exp(1j * th)
        c0 = c0 * np.exp(1j * th)
        angle += th
        x, w = _rules(lk.length)
        v = md.shapes(x, 0) @ q
        u = _shortening(md, q, x, kin)
        if kin == "exact":
            r = pos + c * (x + u + 1j * v)
        else:
            r = pos + c * (x + 1j * v)
        m_all.append(lk.rho * w)
        r_all.append(r)
        r0_all.append(pos0 + c0 * x)
        dr_all.append(dpos + c0 * u if kin == "second" else np.zeros_like(r))
        xl = np.array([lk.length])
        vl = float(md.shapes(xl, 0)[0] @ q)
        s = float(md.shapes(xl, 1)[0] @ q)
        ul = float(_shortening(md, q, xl, kin)[0])
        pos = pos + c * ((lk.length + (ul if kin == "exact" else 0.0)) + 1j * vl)
        pos0 = pos0 + c0 * lk.length
        if kin == "second":
            dpos = dpos + c0 * ul
        mt = p.joints[i + 1].hub_mass if i + 1 < chain.n else p.payload.mass
        m_all.append(np.array([mt]))
        r_all.append(np.array([pos]))
        r0_all.append(np.array([pos0]))
        dr_all.append(np.array([dpos]))
        if kin == "exact":
            c = c * (np.sqrt(1.0 - s * s) + 1j * s)
            angle += np.arcsin(s)
        else:
            c = c * (1.0 + 1j * s)
            angle += s
    return (np.concatenate(m_all), np.concatenate(r_all), np.concatenate(r0_all),
            np.concatenate(dr_all), angle)


def _jac(f, Q, h=1e-6):
    cols = []
    for a in range(len(Q)):
        Qp, Qm = Q.copy(), Q.copy()
        Qp[a] += h
        Qm[a] -= h
        cols.append((f(Qp) - f(Qm)) / (2 * h))
    return np.array(cols)             # (n_dof, ...)


def mass_matrix(chain: Chain, Q: np.ndarray) -> np.ndarray:
    """``M(Q)`` from the positions (see the module docstring), (n_dof, n_dof)."""
    Q = np.asarray(Q, float)
    kin = chain.params.kinematics
    m = bodies(chain, Q)[0]
    K = len(m)

    def positions(X):
        """r, r0, dr and the payload angle of one evaluation of the bodies, (3 K + 1,)."""
        _, r, r0, dr, angle = bodies(chain, X)
        return np.concatenate([r, r0, dr, [angle]])

    # one set of differences for the four (the same numbers as four sets: each column is
    # the same evaluation of bodies, a quarter of the calls)
    D = _jac(positions, Q)                                   # (nd, 3 K + 1)
    J = D[:, :K]                                             # (nd, K)
    M = np.real((J.conj() * m) @ J.T)
    if kin == "second":
        J0, dJ = D[:, K:2 * K], D[:, 2 * K:3 * K]
        W = np.real((J0.conj() * m) @ dJ.T)
        M += W + W.T
    a = np.real(D[:, 3 * K])
    M += chain.params.payload.inertia * np.outer(a, a)
    for i, jt in enumerate(chain.params.joints):
        k = chain.i_actuated[i]
        M[k, k] += jt.J
    return M


def potential(chain: Chain, Q: np.ndarray) -> float:
    """Elastic, joint-spring and gravity energy of configuration Q [J]."""
    Q = np.asarray(Q, float)
    p = chain.params
    kin = p.kinematics
    m, r, _, dr, _ = bodies(chain, Q)
    g = complex(*p.gravity)
    U = -float(np.sum(m * np.real(np.conj(g) * (r + dr))))
    for i, (lk, md) in enumerate(zip(p.links, chain.modes, strict=True)):
        q = Q[chain.i_q[i]:chain.i_q[i] + chain.n_modes]
        x, w = _rules(lk.length)
        v2 = md.shapes(x, 2) @ q
        if kin == "exact":
            v1 = md.shapes(x, 1) @ q
            U += 0.5 * lk.EI * np.sum(w * v2**2 / (1.0 - v1**2))
        else:
            U += 0.5 * lk.EI * np.sum(w * v2**2)
        jt = p.joints[i]
        if jt.flexible:
            U += 0.5 * jt.ks * (Q[chain.i_alpha[i]] - Q[chain.i_theta[i]]) ** 2
    return U


def kinetic(chain: Chain, Q: np.ndarray, Qd: np.ndarray) -> float:
    return 0.5 * float(Qd @ mass_matrix(chain, Q) @ Qd)
