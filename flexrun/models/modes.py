"""Assumed-mode shapes of a clamped beam carrying a rigid tip body (docs/model.md, section 4).

Each mode of link i is

    phi(x) = N [cos(b x) - cosh(b x) + gamma (sin(b x) - sinh(b x))]

which is clamped at x = 0. At x = l the beam carries a rigid tip body (mass ``Mt``, first
moment ``St`` about the tip along the link axis, rotational inertia ``It`` about the tip), so
that with ``omega^2 = b^4 EI / rho``::

    EI phi'''(l) = -omega^2 (Mt phi(l) + St phi'(l))
    EI phi''(l)  = +omega^2 (St phi(l) + It phi'(l))

The eigenvalues ``b`` are the positive roots of the 2x2 determinant of these conditions, found
numerically by bracketing on a fine grid and refining by bisection to the last bit. The shapes are
normalised so that the mass operator (beam plus tip body) is ``m = rho l`` times the identity,
and they are signed so that ``phi(l) > 0``.

Everything here is a pure function of the link data: no I/O, no global state.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from flexrun.errors import ModelError

__all__ = ["TipBody", "LinkModes", "link_modes", "N_QUADRATURE"]

#: Gauss-Legendre points used for every modal integral (exact to round-off for the mode
#: counts flexrun supports: the integrands are entire functions of modest frequency).
N_QUADRATURE = 96


@dataclass(frozen=True)
class TipBody:
    """Rigid body at the tip of a link, as seen by that link's mode shapes.

    Attributes
    ----------
    mass : float
        ``Mt`` [kg].
    first_moment : float
        ``St`` [kg m], about the tip, along the link axis (positive outboard).
    inertia : float
        ``It`` [kg m^2], about the tip.
    """

    mass: float = 0.0
    first_moment: float = 0.0
    inertia: float = 0.0


@dataclass(frozen=True)
class LinkModes:
    """Mode data of one link.

    Attributes
    ----------
    beta : ndarray, shape (n_m,)
        Eigenvalues ``b_j`` [1/m], ascending.
    omega : ndarray, shape (n_m,)
        Natural frequencies ``omega_j = b_j^2 sqrt(EI / rho)`` [rad/s].
    gamma : ndarray, shape (n_m,)
        Shape coefficients.
    norm : ndarray, shape (n_m,)
        Normalisation constants ``N_j``.
    length, rho, EI : float
        The link data the modes were built for.
    tip : TipBody
        The tip body used in the boundary conditions.
    """

    beta: np.ndarray
    omega: np.ndarray
    gamma: np.ndarray
    norm: np.ndarray
    length: float
    rho: float
    EI: float
    tip: TipBody

    @property
    def n_modes(self) -> int:
        return len(self.beta)

    @property
    def mass(self) -> float:
        return self.rho * self.length

    def shapes(self, x: np.ndarray, derivative: int = 0) -> np.ndarray:
        """Evaluate the mode shapes or one of their derivatives.

        Parameters
        ----------
        x : array_like, shape (k,)
            Positions along the link [m].
        derivative : int
            0 to 3.

        Returns
        -------
        ndarray, shape (k, n_m)
        """
        x = np.atleast_1d(np.asarray(x, dtype=float))
        return _shape(self.beta, self.gamma, self.norm, x, derivative)

    def tip_values(self) -> tuple[np.ndarray, np.ndarray]:
        """``(phi_j(l), phi_j'(l))``, each of shape (n_m,)."""
        xl = np.array([self.length])
        return self.shapes(xl, 0)[0], self.shapes(xl, 1)[0]

    def gram(self) -> np.ndarray:
        """rho-weighted Gram matrix of the basis ``(1, x, phi_1, ..., phi_nm)``.

        Returns
        -------
        ndarray, shape (2 + n_m, 2 + n_m)
            ``G[a, b] = int_0^l rho B_a(x) B_b(x) dx`` [kg m^(p)].
        """
        x, w = _quadrature(self.length)
        basis = np.column_stack([np.ones_like(x), x, self.shapes(x, 0)])
        return self.rho * (basis * w[:, None]).T @ basis

    def stiffness_integrals(self) -> np.ndarray:
        """``int_0^l EI phi_j'' phi_k'' dx``, shape (n_m, n_m) [N m]."""
        x, w = _quadrature(self.length)
        d2 = self.shapes(x, 2)
        return self.EI * (d2 * w[:, None]).T @ d2

    def mass_integrals(self) -> np.ndarray:
        """Beam plus tip-body mass operator on the modes, shape (n_m, n_m) [kg]."""
        x, w = _quadrature(self.length)
        phi = self.shapes(x, 0)
        beam = self.rho * (phi * w[:, None]).T @ phi
        p, s = self.tip_values()
        tip = self.tip
        coupling = tip.first_moment * (np.outer(p, s) + np.outer(s, p))
        return beam + tip.mass * np.outer(p, p) + coupling + tip.inertia * np.outer(s, s)

    def shortening_integrals(self) -> np.ndarray:
        """The modal integrals of the "second" kinematics (docs/model.md, section 12.2).

        With ``Psi_jk(x) = int_0^x phi_j' phi_k'``: ``G = Psi(l)``, ``int_0^l rho Psi dx =
        rho int phi_j' phi_k' (l - x) dx`` and ``int_0^l rho x Psi dx =
        rho int phi_j' phi_k' (l^2 - x^2) / 2 dx``.

        Returns
        -------
        ndarray, shape (3, n_m, n_m)
            ``G`` [1/m], ``int rho Psi`` [kg/m], ``int rho x Psi`` [kg].
        """
        x, w = _quadrature(self.length)
        d1 = self.shapes(x, 1)
        l = self.length
        out = np.empty((3, self.n_modes, self.n_modes))
        for r, weight in enumerate((np.ones_like(x), self.rho * (l - x),
                                    self.rho * 0.5 * (l * l - x * x))):
            out[r] = (d1 * (w * weight)[:, None]).T @ d1
        return out

    def exact_quadrature(self, n_elements: int, n_points: int) -> np.ndarray:
        """The quadrature block of the "exact" kernels for this link (docs/model.md, 12.4).

        A composite Gauss-Legendre rule: ``n_elements`` equal elements of ``n_points``
        points. Layout (see ``flexrun.models._kernels._layout``): ``EI, rho``, then per
        point ``w, x, phi_j (n_m), phi_j' (n_m), phi_j'' (n_m)``, then the element
        integration matrix ``S[a, b]`` (n_points, n_points): the integral from the
        element's start to its point a of the Lagrange polynomial through its points that
        is 1 at point b (so cumulative integrals at the points are spectrally accurate).

        Returns
        -------
        ndarray, shape (2 + n_elements n_points (2 + 3 n_m) + n_points^2,)
        """
        z, wz = _gauss_legendre(n_points)
        h = self.length / n_elements
        x = np.concatenate([e * h + 0.5 * h * (z + 1.0) for e in range(n_elements)])
        w = np.tile(0.5 * h * wz, n_elements)
        pts = np.column_stack([w, x, self.shapes(x, 0), self.shapes(x, 1), self.shapes(x, 2)])
        # Lagrange polynomial b = sum_k c_bk P_k with c_bk = w_b P_k(z_b) (2k + 1) / 2
        # (discrete orthogonality of the Gauss rule); int_{-1}^{y} P_k = (P_{k+1} - P_{k-1})
        # / (2k + 1) for k >= 1 and y + 1 for k = 0
        leg = np.polynomial.legendre
        P = np.stack([leg.legval(z, np.eye(n_points + 1)[k]) for k in range(n_points + 1)])
        I = np.empty((n_points, n_points))          # I[a, k] = int_{-1}^{z_a} P_k
        I[:, 0] = z + 1.0
        for k in range(1, n_points):
            I[:, k] = (P[k + 1] - P[k - 1]) / (2 * k + 1)
        C = (wz[:, None] * P[:n_points].T) * (2 * np.arange(n_points) + 1) / 2.0
        S = 0.5 * h * I @ C.T
        return np.concatenate([[self.EI, self.rho], pts.ravel(), S.ravel()])

    def boundary_residuals(self) -> np.ndarray:
        """Residuals of the two tip conditions, shape (2, n_m), relative to their terms."""
        xl = np.array([self.length])
        p, s, d2, d3 = (self.shapes(xl, k)[0] for k in range(4))
        w2 = self.omega**2
        t = self.tip
        shear = self.EI * d3 + w2 * (t.mass * p + t.first_moment * s)
        moment = self.EI * d2 - w2 * (t.first_moment * p + t.inertia * s)
        # each condition is a difference of terms of size EI b^k N cosh(b l): measure against it
        size = np.abs(self.norm) * np.cosh(self.beta * self.length) * self.EI
        scale1 = size * self.beta**3
        scale2 = size * self.beta**2
        return np.vstack([shear / scale1, moment / scale2])


@functools.lru_cache(maxsize=4)
def _gauss_legendre(n: int) -> tuple[np.ndarray, np.ndarray]:
    # leggauss solves an eigenproblem (about 10 ms for 96 points): compute it once
    return np.polynomial.legendre.leggauss(n)


def _quadrature(length: float) -> tuple[np.ndarray, np.ndarray]:
    z, w = _gauss_legendre(N_QUADRATURE)
    return 0.5 * length * (z + 1.0), 0.5 * length * w


def _shape(beta, gamma, norm, x, derivative):
    bx = np.outer(x, beta)
    c, s, ch, sh = np.cos(bx), np.sin(bx), np.cosh(bx), np.sinh(bx)
    # derivatives of (cos - cosh) and (sin - sinh) in units of b^k
    u0, u1 = {
        0: (c - ch, s - sh),
        1: (-s - sh, c - ch),
        2: (-c - ch, -s - sh),
        3: (s - sh, -c - ch),
    }[derivative]
    return norm * beta**derivative * (u0 + gamma * u1)


def _rows(lam: float, mu: float, sigma: float, iota: float) -> np.ndarray:
    """Tip-condition rows at dimensionless ``lam = b l``, divided by cosh(lam).

    Returns a 2x2 array ``R`` with condition k reading ``R[k, 0] + gamma R[k, 1] = 0``.
    ``mu = Mt/m``, ``sigma = St/(m l)``, ``iota = It/(m l^2)``.
    """
    c, s = np.cos(lam), np.sin(lam)
    ch = np.cosh(lam)
    th = np.tanh(lam)
    cs, ss = c / ch, s / ch  # trig scaled by 1/cosh
    U = (cs - 1.0, ss - th)          # phi(l)
    V = (-ss - th, cs - 1.0)         # phi'(l) / b
    W = (-cs - 1.0, -ss - th)        # phi''(l) / b^2
    X = (ss - th, -cs - 1.0)         # phi'''(l) / b^3
    R = np.empty((2, 2) + np.shape(lam))
    for k in range(2):
        R[0, k] = X[k] + lam * mu * U[k] + lam**2 * sigma * V[k]
        R[1, k] = W[k] - lam**2 * sigma * U[k] - lam**3 * iota * V[k]
    return R


def _det(lam, mu, sigma, iota):
    R = _rows(lam, mu, sigma, iota)
    return R[0, 0] * R[1, 1] - R[0, 1] * R[1, 0]


def _det_at(lam: float, mu: float, sigma: float, iota: float) -> float:
    """:func:`_det` at one point, in Python floats: the same operations on the same values
    in the same order (numpy's ufuncs for the transcendental functions, ``**`` through the
    C library's ``pow`` as numpy's scalars do), so the same bits, at a quarter of the cost
    of numpy scalars (``tests/models/test_modes_roots.py``)."""
    c, s = float(np.cos(lam)), float(np.sin(lam))
    ch, th = float(np.cosh(lam)), float(np.tanh(lam))
    cs, ss = c / ch, s / ch
    u0, u1 = cs - 1.0, ss - th
    v0, v1 = -ss - th, cs - 1.0
    w0, w1 = -cs - 1.0, -ss - th
    x0, x1 = ss - th, -cs - 1.0
    lm, l2, l3 = lam * mu, lam**2 * sigma, lam**3 * iota
    r00 = x0 + lm * u0 + l2 * v0
    r01 = x1 + lm * u1 + l2 * v1
    r10 = w0 - l2 * u0 - l3 * v0
    r11 = w1 - l2 * u1 - l3 * v1
    return r00 * r11 - r01 * r10


@functools.lru_cache(maxsize=8)
def _grid(n_modes: int) -> tuple[np.ndarray, tuple]:
    """The bracketing grid of :func:`_brackets` and what :func:`_rows` computes on it that
    does not depend on the tip body: ``(grid, (lam**2, lam**3, U, V, W, X))``."""
    lam_max = np.pi * (n_modes + 2) + 10.0
    count = int(np.ceil((lam_max - 1e-3) / 0.01)) + 2
    grid = np.cumsum(np.concatenate([[1e-3], np.full(count, 0.01)]))  # sequential sums
    lam = grid[:np.searchsorted(grid, lam_max, side="left") + 1]
    c, s = np.cos(lam), np.sin(lam)
    ch = np.cosh(lam)
    th = np.tanh(lam)
    cs, ss = c / ch, s / ch
    terms = (lam**2, lam**3, (cs - 1.0, ss - th), (-ss - th, cs - 1.0),
             (-cs - 1.0, -ss - th), (ss - th, -cs - 1.0))
    for a in (lam, *terms[:2], *(x for pair in terms[2:] for x in pair)):
        a.flags.writeable = False
    return lam, terms


def _brackets(mu: float, sigma: float, iota: float, n_modes: int) -> list[tuple]:
    """Sign changes of the determinant on the grid ``1e-3 + 0.01 k`` (summed step by step,
    as a scan would), at most ``n_modes``: ``(a, b, det(a), det(b))`` each, ascending.

    The determinant is :func:`_det` on the grid, its terms that do not depend on the tip
    body computed once per mode count (:func:`_grid`)."""
    lam, (lam2, lam3, U, V, W, X) = _grid(n_modes)
    R = [[X[k] + lam * mu * U[k] + lam2 * sigma * V[k] for k in range(2)],
         [W[k] - lam2 * sigma * U[k] - lam3 * iota * V[k] for k in range(2)]]
    d = R[0][0] * R[1][1] - R[0][1] * R[1][0]
    change = np.nonzero((d[1:] == 0.0) | (np.sign(d[1:]) != np.sign(d[:-1])))[0]
    return [(lam[k], lam[k + 1], d[k], d[k + 1]) for k in change[:n_modes]]


def _sign(v: float) -> float:
    """``np.sign`` of a Python float (nan for nan)."""
    return v if v != v else float((v > 0.0) - (v < 0.0))


def _bisect(f, a: float, b: float, fa: float, args: tuple) -> float:
    """Root of f in [a, b] (f(a) = fa and f(b) of opposite signs) to the last bit.

    Plain bisection in Python floats: 45-50 halvings of a 0.01-wide bracket reach the
    spacing of doubles, and it avoids importing scipy.optimize (a third of a cold start).
    """
    a, b, fa = float(a), float(b), float(fa)
    for _ in range(200):
        m = 0.5 * (a + b)
        if m <= a or m >= b:
            break
        fm = f(m, *args)
        if fm == 0.0:
            return m
        if _sign(fm) == _sign(fa):
            a, fa = m, fm
        else:
            b = m
    return 0.5 * (a + b)


def link_modes(length: float, rho: float, EI: float, n_modes: int, tip: TipBody | None = None,
               ) -> LinkModes:
    """Mode shapes of one link with a rigid tip body.

    Parameters
    ----------
    length : float
        Link length ``l`` [m], > 0.
    rho : float
        Linear mass density [kg/m], > 0.
    EI : float
        Flexural rigidity [N m^2], > 0.
    n_modes : int
        Number of modes, >= 1.
    tip : TipBody, optional
        Tip body; ``None`` means clamped-free.

    Returns
    -------
    LinkModes

    Raises
    ------
    ModelError
        If the parameters are not physical or fewer than ``n_modes`` roots are found.
    """
    tip = tip or TipBody()
    if length <= 0 or rho <= 0 or EI <= 0:
        raise ModelError("link length, rho and EI must be positive")
    if n_modes < 1:
        raise ModelError("n_modes must be >= 1")
    if tip.mass < 0 or tip.inertia < 0:
        raise ModelError("tip mass and inertia must be non-negative")
    m = rho * length
    mu, sigma, iota = tip.mass / m, tip.first_moment / (m * length), tip.inertia / (m * length**2)

    # the scan is vectorised over the grid; each root is then refined by bisection in
    # Python floats (bit for bit what numpy scalars give, faster)
    roots = [b if db == 0.0 else _bisect(_det_at, a, b, da, (mu, sigma, iota))
             for a, b, da, db in _brackets(mu, sigma, iota, n_modes)]
    if len(roots) < n_modes:
        raise ModelError(f"found only {len(roots)} of {n_modes} mode eigenvalues")

    lam = np.array(roots[:n_modes])
    beta = lam / length
    gamma = np.empty(n_modes)
    for j, lj in enumerate(lam):
        R = _rows(lj, mu, sigma, iota)
        k = 0 if abs(R[0, 1]) >= abs(R[1, 1]) else 1
        gamma[j] = -R[k, 0] / R[k, 1]
    omega = beta**2 * np.sqrt(EI / rho)

    unit = LinkModes(beta, omega, gamma, np.ones(n_modes), length, rho, EI, tip)
    p_tip, _ = unit.tip_values()
    modal_mass = np.diag(unit.mass_integrals())
    norm = np.sqrt(m / modal_mass) * np.sign(p_tip)
    norm[norm == 0] = np.sqrt(m / modal_mass[norm == 0])
    return LinkModes(beta, omega, gamma, norm, length, rho, EI, tip)
