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
  ``L_i(s) = -F_i (s I - A_i)^-1 b_i``; gain and phase margins from python-control's
  ``stability_margins`` on ``L_i`` (reduced to its minimal realisation first; crossings
  below ``1e-6`` of the loop's fastest pole, such as the -180 deg of a double integrator at
  omega = 0, count as the static limit);
- the bandwidth of loop i: the -3 dB frequency of ``T_i = L_i / (1 + L_i)`` (python-control
  ``bandwidth``).

Continuous time: a zero-order hold at the integration step (1 ms) adds a phase lag of
``omega dt / 2`` (0.5 deg at 17 rad/s) that the margins here do not include. Saturation is
ignored (a linear analysis).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexrun.analysis.linearize import rest_state
from flexrun.analysis.transfer import minimal_realization, sort_complex

__all__ = ["LoopMargins", "ClosedLoop", "controller_gain", "closed_loop", "loop_margins"]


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


def controller_gain(controller, chain, x0: np.ndarray, t: float, h: float = 1e-6
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Central differences of ``controller.feedback(t, x)`` about the augmented state ``x0``.

    Returns
    -------
    F : ndarray, shape (n, 2 n_dof)
    tau0 : ndarray, shape (n,)
    """
    nd = chain.n_dof
    x0 = np.asarray(x0, dtype=float)
    F = np.zeros((chain.n, 2 * nd))
    for j in range(2 * nd):
        xp, xm = x0.copy(), x0.copy()
        xp[j] += h
        xm[j] -= h
        F[:, j] = (np.asarray(controller.feedback(t, xp), float)
                   - np.asarray(controller.feedback(t, xm), float)) / (2 * h)
    return F, np.asarray(controller.feedback(t, x0.copy()), float)


def _margins(A: np.ndarray, b: np.ndarray, c: np.ndarray, name: str,
             A_cl: np.ndarray) -> LoopMargins:
    import control  # lazy: python-control takes about a second to import

    Am, bm, cm = minimal_realization(A, b, c)
    gm = pm = np.inf
    wpc = wgc = None
    bw = None
    if Am.shape[0]:
        L = control.ss(Am, bm, cm, np.zeros((1, 1)))
        # a double integrator in the loop has phase -180 deg at omega = 0 exactly: a static
        # limit, not a crossover (python-control's epsw)
        epsw = 1e-6 * float(np.max(np.abs(np.linalg.eigvals(Am))))
        with np.errstate(over="ignore", invalid="ignore"):   # polynomials of high order
            GM, PM, _, w180, wc, _ = control.stability_margins(L, returnall=True,
                                                               epsw=epsw)
        GM, PM = np.atleast_1d(GM), np.atleast_1d(PM)
        w180, wc = np.atleast_1d(w180), np.atleast_1d(wc)
        # an undamped pole on the imaginary axis is a root of the polynomial method's phase
        # condition with |L| infinite there: not a phase crossover
        p = np.linalg.eigvals(Am)
        axis = np.abs(p[(np.abs(p.real) <= 1e-9 * np.abs(p)) & (np.abs(p) > 0)].imag)
        keep = np.array([not np.any(np.abs(w - axis) <= 1e-6 * axis) for w in w180], bool)
        GM, w180 = GM[keep] if len(GM) else GM, w180[keep] if len(w180) else w180
        finite = np.isfinite(GM) & (GM > 0)
        if np.any(finite):       # python-control's choice: the margin closest to 0 dB
            k = np.flatnonzero(finite)[np.argmin(np.abs(np.log(GM[finite])))]
            gm, wpc = float(GM[k]), float(w180[k])
        if len(PM):
            k = int(np.argmin(np.abs(PM)))
            pm, wgc = float(PM[k]), float(wc[k])
        # complementary sensitivity L / (1 + L): closing loop i gives A_cl
        Tm = minimal_realization(A_cl, b, c)
        try:
            bw = float(control.bandwidth(control.ss(*Tm, np.zeros((1, 1)))))
            bw = bw if np.isfinite(bw) else None
        except (ValueError, ArithmeticError, control.ControlArgument):
            bw = None
    gm_db = 20 * np.log10(gm) if np.isfinite(gm) and gm > 0 else float(gm)
    return LoopMargins(name, gm, float(gm_db), pm, wpc, wgc, bw, Am, bm[:, 0] if bm.size
                       else np.zeros(0), cm[0] if cm.size else np.zeros(0))


def loop_margins(A: np.ndarray, B: np.ndarray, F: np.ndarray, i: int, name: str | None = None
                 ) -> LoopMargins:
    """Margins of the loop broken at input ``i`` of ``x_dot = A x + B u``, ``u = F x``."""
    others = [k for k in range(B.shape[1]) if k != i]
    Ai = A + B[:, others] @ F[others]
    return _margins(Ai, B[:, i], -F[i], name or f"tau{i + 1}", A + B @ F)


def closed_loop(chain, controller, theta_f, t: float, linear=None) -> ClosedLoop:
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
    from flexrun.analysis.linearize import linear_model

    lm = linear or linear_model(chain, theta_f)
    nd = chain.n_dof
    x0 = np.concatenate([rest_state(chain, theta_f), np.zeros(nd + 2)])
    F, tau0 = controller_gain(controller, chain, x0, t)
    A_cl = lm.A + lm.B @ F
    poles = sort_complex(np.linalg.eigvals(A_cl))
    loops = [loop_margins(lm.A, lm.B, F, i) for i in range(chain.n)]
    return ClosedLoop(np.asarray(lm.theta), float(t), F, tau0, A_cl, poles, loops)
