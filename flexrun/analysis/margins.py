"""Closed-loop poles and stability margins of a controller about its final configuration.

The controller is linearised by central differences of its own feedback law,
``F = d tau / d x`` (shape ``(n, 2 n_dof)``), at the state of rest at the final
configuration ``theta_f`` (the reference's end) and a time ``t`` after the reference (and
any plan) has ended, so that the result holds for every controller plugin without each
one having to provide a linearisation. The feedback laws are linear or smooth in ``x``, so
the central differences are exact to round-off and O(h^2).

With the chain's ``x_dot = A x + B tau`` about ``theta_f``:

- closed loop ``A_cl = A + B F``; its eigenvalues are the closed-loop poles;
- the loop broken at torque input ``i`` (the other loops closed): ``A_i = A + B_{-i}
  F_{-i}``, loop transfer function (negative-feedback convention)
  ``L_i(s) = -F_i (s I - A_i)^-1 b_i``; gain and phase margins on its minimal
  realisation (crossings below ``1e-6`` of the loop's fastest pole, such as the -180 deg
  of a double integrator at omega = 0, count as the static limit), with the crossings
  python-control's ``stability_margins`` looks for, found as eigenvalues instead of
  polynomial roots (:func:`magnitude_crossings`, :func:`real_crossings`);
- the bandwidth of loop i: the first -3 dB frequency of ``T_i = L_i / (1 + L_i)``
  (:func:`bandwidth`, every crossing found, not a grid search).

Continuous time: a zero-order hold at the integration step (1 ms) adds a phase lag of
``omega dt / 2`` (0.5 deg at 17 rad/s) that the margins here do not include. Saturation is
ignored (a linear analysis).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from flexrun.analysis._lapack import lu_factor, lu_solve
from flexrun.analysis.linearize import linear_model, rest_coordinates
from flexrun.analysis.transfer import invariant_zeros, minimal_realization, sort_complex
from flexrun.controllers.linear import controller_gain

__all__ = ["LoopMargins", "ClosedLoop", "controller_gain", "linear_closed_loop", "loop_margins",
           "magnitude_crossings", "real_crossings", "bandwidth", "dc_gain"]


@dataclass(frozen=True)
class LoopMargins:
    """Margins of the loop broken at one torque input.

    Attributes
    ----------
    input : str
    gain_margin : float
        Factor [-] (``inf`` when the phase never crosses -180 deg).
    gain_margin_db : float
        [dB].
    phase_margin_deg : float
        [deg] (``inf`` when the gain never crosses 1).
    phase_crossover : float or None
        Frequency of the gain margin [rad/s].
    gain_crossover : float or None
        Frequency of the phase margin [rad/s].
    bandwidth : float or None
        -3 dB frequency of the complementary sensitivity [rad/s].
    A, b, c : ndarray
        Minimal realisation of ``L_i``.
    """

    input: str
    gain_margin: float
    gain_margin_db: float
    phase_margin_deg: float
    phase_crossover: float | None
    gain_crossover: float | None
    bandwidth: float | None
    A: np.ndarray
    b: np.ndarray
    c: np.ndarray

    def response(self, omega: np.ndarray) -> np.ndarray:
        """``L_i(j omega)`` for frequencies ``omega`` [rad/s], shape (k,)."""
        n = self.A.shape[0]
        return np.array([self.c @ np.linalg.solve(1j * w * np.eye(n) - self.A, self.b)
                         for w in np.atleast_1d(omega)])


@dataclass(frozen=True)
class ClosedLoop:
    """The linearised closed loop about the final configuration.

    Attributes
    ----------
    theta : ndarray, shape (n,)
        Final configuration [rad].
    t : float
        Time the controller was linearised at [s].
    F : ndarray, shape (n, 2 n_dof)
        ``d tau / d x`` [N m per state unit].
    tau0 : ndarray, shape (n,)
        The controller's torque at the equilibrium [N m] (zero for a true equilibrium).
    A : ndarray, shape (2 n_dof, 2 n_dof)
        Closed-loop state matrix.
    poles : ndarray of complex
        [1/s], sorted by imaginary then real part.
    loops : list of LoopMargins
    """

    theta: np.ndarray
    t: float
    F: np.ndarray
    tau0: np.ndarray
    A: np.ndarray
    poles: np.ndarray
    loops: list

    @property
    def max_real(self) -> float:
        """Largest real part of the poles [1/s] (negative when stable)."""
        return float(np.max(self.poles.real))

    @property
    def stable(self) -> bool:
        return self.max_real < 0


def _response(A: np.ndarray, b: np.ndarray, c: np.ndarray, w: float
              ) -> tuple[complex, complex]:
    """``G(j w) = c (j w I - A)^-1 b`` and its derivative ``dG/dw = -j c (j w I - A)^-2 b``."""
    lu = lu_factor(1j * w * np.eye(A.shape[0]) - A)
    x = lu_solve(lu, b.astype(complex))
    y = lu_solve(lu, x)
    return complex(c @ x), complex(-1j * (c @ y))


def _polish(f, w: float) -> float | None:
    """Newton's method on ``f(w) -> (value, derivative, scale)`` from ``w``; the root, or
    ``None`` when it does not converge to ``|value| <= 1e-9 scale`` near ``w``."""
    w0 = w
    for _ in range(30):
        v, dv, scale = f(w)
        if abs(v) <= 1e-12 * scale or dv == 0.0:
            break
        step = v / dv
        w -= step
        if not np.isfinite(w) or w <= 0 or abs(w - w0) > 1e-3 * w0:
            return None
        if abs(step) <= 1e-15 * w:
            break
    v, _, scale = f(w)
    return w if abs(v) <= 1e-9 * scale else None


def _axis_frequencies(ev: np.ndarray) -> np.ndarray:
    """Positive imaginary parts of the eigenvalues ``ev`` that lie on the imaginary axis to
    round-off (the candidates the frequency-domain conditions are polished from)."""
    scale = max(float(np.max(np.abs(ev))), 1.0) if ev.size else 1.0
    on = (np.abs(ev.real) <= 1e-6 * np.maximum(np.abs(ev), 1e-6 * scale)) & (ev.imag > 0)
    return np.unique(ev.imag[on])


def magnitude_crossings(A: np.ndarray, b: np.ndarray, c: np.ndarray, gamma: float,
                        epsw: float = 0.0) -> np.ndarray:
    """Frequencies ``w > epsw`` [rad/s] where ``|G(j w)| = gamma`` for ``G = c (sI - A)^-1 b``.

    They are the imaginary eigenvalues ``j w`` of the Hamiltonian matrix
    ``[[A, b b^T / gamma^2], [-c^T c, -A^T]]`` (whose eigenvalues are the roots of
    ``D(s) D(-s) - N(s) N(-s) / gamma^2``, the polynomial of python-control's method,
    without forming it), each polished by Newton's method on ``|G(j w)|^2 - gamma^2``.

    Returns
    -------
    ndarray, shape (k,), sorted
    """
    H = np.block([[A, np.outer(b, b) / gamma**2], [-np.outer(c, c), -A.T]])
    out = []
    for w in _axis_frequencies(np.linalg.eigvals(H)):
        def f(w):
            g, dg = _response(A, b, c, w)
            return abs(g) ** 2 - gamma**2, 2 * (g.conjugate() * dg).real, gamma**2
        r = _polish(f, float(w))
        if r is not None and r > epsw:
            out.append(r)
    return _distinct(out)


def real_crossings(A: np.ndarray, b: np.ndarray, c: np.ndarray, epsw: float = 0.0
                   ) -> np.ndarray:
    """Frequencies ``w >= epsw`` [rad/s] where ``G(j w)`` is real (``Im G(j w) = 0``).

    They are the imaginary zeros of the odd function ``G(s) - G(-s)`` (realisation
    ``(diag(A, -A), [b; b], [c, c])``), each polished by Newton's method on ``Im G(j w)``.
    Zeros at the poles of ``G`` on the imaginary axis (where ``|G|`` is infinite) are not
    crossings and are dropped.

    Returns
    -------
    ndarray, shape (k,), sorted
    """
    n = A.shape[0]
    A2 = np.block([[A, np.zeros((n, n))], [np.zeros((n, n)), -A]])
    zeros = invariant_zeros(A2, np.concatenate([b, b]), np.concatenate([c, c]))
    p = np.linalg.eigvals(A)
    axis = np.abs(p[(np.abs(p.real) <= 1e-9 * np.abs(p)) & (np.abs(p) > 0)].imag)
    out = []
    for w in _axis_frequencies(zeros):
        if np.any(np.abs(w - axis) <= 1e-6 * axis):
            continue
        def f(w):
            g, dg = _response(A, b, c, w)
            return g.imag, dg.imag, abs(g)
        r = _polish(f, float(w))
        if r is not None and r >= epsw:
            out.append(r)
    return _distinct(out)


def _distinct(w: list[float]) -> np.ndarray:
    """Sorted, with roots polished onto the same frequency (to 1e-9) kept once."""
    w = np.sort(np.asarray(w, float))
    return w[np.concatenate([[True], np.diff(w) > 1e-9 * w[1:]])] if w.size else w


def dc_gain(A: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """``G(0) = -c A^-1 b``; ``inf`` for a pole at the origin."""
    try:
        lu = scipy.linalg.lu_factor(A, check_finite=False)
    except (ValueError, np.linalg.LinAlgError):
        return np.inf
    if np.min(np.abs(np.diag(lu[0]))) <= 1e-14 * max(float(np.max(np.abs(A))), 1e-300):
        return np.inf
    return float(-c @ scipy.linalg.lu_solve(lu, b, check_finite=False))


def bandwidth(A: np.ndarray, b: np.ndarray, c: np.ndarray, dbdrop: float = -3.0
              ) -> float | None:
    """The first frequency [rad/s] where ``|G(j w)|`` falls ``dbdrop`` dB below ``|G(0)|``;
    ``None`` for an infinite or zero DC gain or when it never does."""
    dc = abs(dc_gain(A, b, c))
    if not np.isfinite(dc) or dc == 0.0:
        return None
    w = magnitude_crossings(A, b, c, dc * 10 ** (dbdrop / 20))
    return float(w[0]) if w.size else None


def _margins(A: np.ndarray, b: np.ndarray, c: np.ndarray, name: str,
             A_cl: np.ndarray) -> LoopMargins:
    Am, bm, cm = minimal_realization(A, b, c)
    gm = pm = np.inf
    wpc = wgc = None
    bw = None
    if Am.shape[0]:
        bv, cv = bm[:, 0], cm[0]
        # a double integrator in the loop has phase -180 deg at omega = 0 exactly: a static
        # limit, not a crossover (python-control's epsw)
        epsw = 1e-6 * float(np.max(np.abs(np.linalg.eigvals(Am))))
        w180 = real_crossings(Am, bv, cv, epsw)
        r180 = np.array([_response(Am, bv, cv, w)[0] for w in w180], complex)
        w180, r180 = w180[r180.real <= 0], r180[r180.real <= 0]   # the negative real axis
        with np.errstate(divide="ignore"):
            GM = 1.0 / np.abs(r180)
        finite = np.isfinite(GM) & (GM > 0)
        if np.any(finite):       # python-control's choice: the margin closest to 0 dB
            k = np.flatnonzero(finite)[np.argmin(np.abs(np.log(GM[finite])))]
            gm, wpc = float(GM[k]), float(w180[k])
        wc = magnitude_crossings(Am, bv, cv, 1.0, epsw)
        if wc.size:
            PM = np.array([np.remainder(np.angle(_response(Am, bv, cv, w)[0], deg=True), 360)
                           - 180.0 for w in wc])
            k = int(np.argmin(np.abs(PM)))
            pm, wgc = float(PM[k]), float(wc[k])
        # complementary sensitivity L / (1 + L): closing loop i gives A_cl
        Tm = minimal_realization(A_cl, b, c)
        if Tm[0].shape[0]:
            bw = bandwidth(Tm[0], Tm[1][:, 0], Tm[2][0])
    gm_db = 20 * np.log10(gm) if np.isfinite(gm) and gm > 0 else float(gm)
    return LoopMargins(name, gm, float(gm_db), pm, wpc, wgc, bw, Am, bm[:, 0] if bm.size
                       else np.zeros(0), cm[0] if cm.size else np.zeros(0))


def loop_margins(A: np.ndarray, B: np.ndarray, F: np.ndarray, i: int, name: str | None = None
                 ) -> LoopMargins:
    """Margins of the loop broken at input ``i`` of ``x_dot = A x + B u``, ``u = F x``."""
    others = [k for k in range(B.shape[1]) if k != i]
    Ai = A + B[:, others] @ F[others]
    return _margins(Ai, B[:, i], -F[i], name or f"tau{i + 1}", A + B @ F)


def linear_closed_loop(chain, controller, theta_f, t: float, linear=None) -> ClosedLoop:
    """Linearise ``controller`` about rest at ``theta_f`` [rad] at time ``t`` [s].

    Parameters
    ----------
    chain : Chain
    controller : Controller
        A built controller plugin (its ``feedback(t, x)`` is differentiated).
    theta_f : array_like, shape (n,)
    t : float
        After the reference (and any planned path) has ended.
    linear : LinearModel, optional
        The chain's linear model about ``theta_f`` (computed when omitted).
    """
    lm = linear or linear_model(chain, theta_f)
    nd = chain.n_dof
    # about the operating point of the linear model: rest, or under gravity the static
    # equilibrium (the controller is differentiated where the plant is linearised)
    Q0 = rest_coordinates(chain, theta_f) if lm.Q_star is None else lm.Q_star
    x0 = np.concatenate([Q0, np.zeros(nd + 2)])
    F, tau0 = controller_gain(controller, chain, x0, t)
    A_cl = lm.A + lm.B @ F
    poles = sort_complex(np.linalg.eigvals(A_cl))
    loops = [loop_margins(lm.A, lm.B, F, i) for i in range(chain.n)]
    return ClosedLoop(np.asarray(lm.theta), float(t), F, tau0, A_cl, poles, loops)
