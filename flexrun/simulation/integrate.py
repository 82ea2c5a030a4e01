"""Time integration of a :class:`~flexrun.models.chain.Chain` (docs/model.md, section 6).

Two families behind one function, :func:`integrate`:

- ``"rk4"``: fixed-step classical Runge-Kutta 4 (the paper's method, dt = 1 ms by default).
  Open-loop runs execute entirely in compiled code; switching inputs are sampled one-sidedly
  inside each step. The step is checked against the spectrum of the linearisation first.
- any :func:`scipy.integrate.solve_ivp` method (``"RK45"``, ``"DOP853"``, ``"Radau"``,
  ``"BDF"``, ``"LSODA"``, ...), integrated piecewise between input switch times.

Closed-loop runs pass a ``feedback(t, x) -> tau`` callable. With ``hold=True`` it is sampled
once per step and held (zero-order hold at the integration step); otherwise it is evaluated
at every stage (continuous control). With RK4, a ``law``
(:class:`~flexrun.controllers.compiled.CompiledLaw`, the same law as data) runs the whole
closed loop compiled instead (:func:`_rk4_closed_loop_compiled`), saturation included; the
Python loop (:func:`_rk4_closed_loop`) is the reference it is tested against.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from flexrun.errors import ModelError
from flexrun.models._jit import kernels
from flexrun.models.chain import Chain
from flexrun.simulation.inputs import InputSignal, constant
from flexrun.simulation.methods import ADAPTIVE_METHODS, METHODS
from flexrun.simulation.stability import rk4_substeps

__all__ = ["IntegrationResult", "integrate", "ADAPTIVE_METHODS", "METHODS"]


Feedback = Callable[[float, np.ndarray], np.ndarray]


def signal_and_grid(n: int, signal: InputSignal | None, t_end: float, dt: float,
                    t_out: np.ndarray | None) -> tuple[InputSignal, np.ndarray]:
    """The torque signal (zero torques when none is given) and the output times of a run.

    Parameters
    ----------
    n : int
        Number of joint torques.
    signal : InputSignal or None
    t_end, dt : float
        End time and step [s].
    t_out : ndarray or None
        Output times [s]; default every ``dt`` from 0 to ``t_end`` (the last one clipped).

    Returns
    -------
    signal : InputSignal
    t_out : ndarray, shape (N,)
    """
    signal = signal or InputSignal(tuple())
    if signal.n == 0:
        signal = constant(n, 0.0)
    if t_out is None:
        t_out = np.arange(int(round(t_end / dt)) + 1) * dt
        t_out[-1] = min(t_out[-1], t_end)
    return signal, np.asarray(t_out, dtype=float)


@dataclass
class IntegrationResult:
    """States on the output grid, with diagnostics (in the manner of scipy's OdeResult).

    Attributes
    ----------
    t : ndarray, shape (N,)
        Output times [s] actually reached.
    x : ndarray, shape (N, n_state)
        Augmented states ``(Q, Q_dot, W_in, W_d)``.
    tau : ndarray, shape (N, n)
        Torque applied at each output time [N m].
    success : bool
    status : int
        0 finished, -1 failed (non-finite state or solver failure).
    message : str
    nfev : int
        Right-hand-side evaluations.
    n_steps : int
        Steps taken (accepted steps for adaptive methods).
    wall_time_s : float
    """

    t: np.ndarray
    x: np.ndarray
    tau: np.ndarray
    success: bool
    status: int
    message: str
    nfev: int = 0
    n_steps: int = 0
    wall_time_s: float = 0.0
    extra: dict = field(default_factory=dict)


def _failure_message(t: float, x: np.ndarray) -> str:
    return f"state became non-finite at t = {t:.6g} s (max |x| before: {np.nanmax(np.abs(x)):.3g})"


def integrate(chain: Chain, x0: np.ndarray, t_end: float, *, method: str = "rk4",
              dt: float = 1e-3, t_out: np.ndarray | None = None,
              signal: InputSignal | None = None, feedback: Feedback | None = None,
              hold: bool = True, rtol: float = 1e-8, atol: float = 1e-10,
              check_step: str | bool = "substep", law=None,
              saturation: np.ndarray | None = None, applied=None) -> IntegrationResult:
    """Integrate the chain from ``x0`` over ``[0, t_end]``.

    Parameters
    ----------
    chain : Chain
    x0 : ndarray, shape (n_state,)
        Initial augmented state (see :meth:`Chain.pack`).
    t_end : float
        Horizon [s].
    method : str
        ``"rk4"`` or a :func:`scipy.integrate.solve_ivp` method name.
    dt : float
        RK4 step [s]; ignored by adaptive methods except as the default output spacing.
    t_out : ndarray, optional
        Output times in [0, t_end]; default every ``dt``.
    signal : InputSignal, optional
        Open-loop torques (default zero).
    feedback : callable, optional
        ``feedback(t, x) -> tau`` (n,) for closed-loop runs; added to ``signal``.
    hold : bool
        Zero-order hold of ``feedback`` over each RK4 step (True) or evaluation at every stage.
    rtol, atol : float
        Tolerances of adaptive methods.
    check_step : {"substep", "refuse", "off"} or bool
        What an RK4 step outside the stability region of the linearisation at ``x0`` does
        (:func:`rk4_substeps`): split into equal sub-steps (outputs, input sampling at the
        ``dt`` grid and a held controller torque stay on the ``dt`` grid), raise
        :class:`StepTooLarge`, or nothing. ``True`` means ``"refuse"``, ``False`` ``"off"``.
        ``extra["substeps"]`` of the result records the :class:`SubSteps`.
    law : CompiledLaw, optional
        The controller's law as data (:meth:`Controller.compiled_law`): RK4 then runs the
        closed loop compiled, ``feedback`` unused (adaptive methods still call it, so pass
        both: they must be the same law).
    saturation : array_like, shape (n,) or scalar, optional
        With ``law``: the total torque is clipped to it [N m] (``feedback`` is expected to
        saturate itself, as :func:`flexrun.run.simulate.simulate` arranges).
    applied : Applied, optional
        Disturbance torques and joint friction added to the actuators' torque at every
        stage (:mod:`flexrun.simulation.disturbances`); an open-loop RK4 run with them goes
        through the compiled closed loop with the zero law.

    Returns
    -------
    IntegrationResult
        States on the output grid with the applied torque and the solver's diagnostics;
        ``success`` is False (and the states end) where the state became non-finite.
    """
    if method not in METHODS:
        raise ModelError(f"unknown solver method {method!r}; expected one of {METHODS}")
    n = chain.n
    signal, t_out = signal_and_grid(n, signal, t_end, dt, t_out)
    x0 = np.ascontiguousarray(x0, dtype=float)
    start = time.perf_counter()
    flat = None if applied is None else applied.flat(chain)
    if method == "rk4":
        sub = rk4_substeps(chain, x0, dt, check_step)
        if flat is not None and feedback is None:
            from flexrun.controllers.compiled import open_law  # as the loop: lazily

            law, hold = open_law(chain), False
        if law is not None:
            res = _rk4_closed_loop_compiled(chain, x0, t_end, dt, t_out, signal, law, hold,
                                            saturation, sub.count, flat)
        else:
            res = (_rk4_open_loop if feedback is None else _rk4_closed_loop)(
                chain, x0, t_end, dt, t_out, signal, feedback, hold, sub.count, flat)
        res.extra["substeps"] = sub
    else:
        res = _adaptive(chain, x0, t_end, method, t_out, signal, feedback, rtol, atol, flat,
                        None if applied is None else applied.signal)
    res.wall_time_s = time.perf_counter() - start
    return res


def _whole_steps(t_end: float, dt: float) -> int:
    n_steps = int(round(t_end / dt))
    if abs(n_steps * dt - t_end) > 1e-9 * max(t_end, dt):
        raise ModelError(f"t_end = {t_end:g} s is not a whole number of steps dt = {dt:g} s")
    return n_steps


def _rk4_open_loop(chain, x0, t_end, dt, t_out, signal, feedback, hold, n_sub=1, flat=None):
    # sub-steps: the internal step h = dt / n_sub; the input is sampled one-sidedly in each
    # sub-step, so switches on the dt grid still act exactly at their instant
    h = dt / n_sub
    n_steps = _whole_steps(t_end, dt) * n_sub
    X, filled, steps, nfev = kernels.rk4_integrate(x0, 0.0, h, n_steps, t_out,
                                                   chain.kernel_params, signal.packed())
    t = t_out[:filled]
    ok = filled == len(t_out)
    msg = "finished" if ok else _failure_message((steps + 1) * h, X[max(filled - 1, 0)])
    return IntegrationResult(t, X[:filled], signal(t, side=1), ok, 0 if ok else -1, msg,
                             nfev, steps)


def _rk4_closed_loop(chain, x0, t_end, dt, t_out, signal, feedback, hold, n_sub=1, flat=None):
    P = chain.kernel_params
    if flat is None:
        def rhs(t, side, x, tau):
            return kernels.rhs(x, tau, P)

        def held(x, t, h, tau, t_e):
            return kernels.rk4_step_held(x, h, tau, P)
    else:   # disturbance and friction at every stage: the compiled loop's arithmetic
        from flexrun.simulation.closed_loop import kernels as loop

        def rhs(t, side, x, tau):
            return loop.stage_rhs(t, side, x, tau, P, flat)

        def held(x, t, h, tau, t_e):
            k1 = rhs(t, 1, x, tau)
            k2 = rhs(t + 0.5 * h, 1, x + 0.5 * h * k1, tau)
            k3 = rhs(t + 0.5 * h, 1, x + 0.5 * h * k2, tau)
            k4 = rhs(t_e, -1, x + h * k3, tau)
            return x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
    n_steps = int(round(t_end / dt))
    h = dt / n_sub
    tol = 1e-6 * dt
    nx = len(x0)
    X = np.full((len(t_out), nx), np.nan)
    TAU = np.full((len(t_out), chain.n), np.nan)
    x = x0.copy()
    jo = 0
    nfev = 0

    def tau_at(t, xs, side):
        return signal(np.array([t]), side=side)[0] + np.asarray(feedback(t, xs), float)

    pending: list[int] = []  # outputs on the step grid take the torque of the next step
    tau_k = tau_at(0.0, x, 1)
    while jo < len(t_out) and t_out[jo] <= tol:
        X[jo] = x
        pending.append(jo)
        jo += 1
    for k in range(n_steps):
        t = k * dt
        t1 = (k + 1) * dt
        tau_k = tau_at(t, x, 1)
        TAU[pending] = tau_k
        pending.clear()
        xn = x
        for i in range(n_sub):  # the held torque stays for the whole dt
            ts = t + i * h
            tm, te = ts + 0.5 * h, (t1 if i == n_sub - 1 else ts + h)
            if hold:
                xn = held(xn, ts, h, tau_k, te)
            else:
                k1 = rhs(ts, 1, xn, tau_k if i == 0 else tau_at(ts, xn, 1))
                k2 = rhs(tm, 1, xn + 0.5 * h * k1, tau_at(tm, xn + 0.5 * h * k1, 1))
                k3 = rhs(tm, 1, xn + 0.5 * h * k2, tau_at(tm, xn + 0.5 * h * k2, 1))
                k4 = rhs(te, -1, xn + h * k3, tau_at(te, xn + h * k3, -1))
                xn = xn + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
        nfev += 4 * n_sub
        if not np.all(np.isfinite(xn)):
            return IntegrationResult(t_out[:jo], X[:jo], TAU[:jo], False, -1,
                                     _failure_message(t1, x), nfev, k)
        while jo < len(t_out) and t_out[jo] <= t1 + tol:
            s = (t_out[jo] - t) / dt
            if abs(t_out[jo] - t1) <= tol:
                X[jo] = xn
                pending.append(jo)
            else:
                X[jo] = (1 - s) * x + s * xn
                TAU[jo] = tau_k
            jo += 1
        x = xn
    if pending:
        TAU[pending] = tau_at(n_steps * dt, x, 1)
    return IntegrationResult(t_out[:jo], X[:jo], TAU[:jo], True, 0, "finished", nfev, n_steps)


def _rk4_closed_loop_compiled(chain, x0, t_end, dt, t_out, signal, law, hold, saturation,
                              n_sub=1, flat=None):
    """The closed loop of :func:`_rk4_closed_loop` with the law compiled: one call of
    :func:`flexrun.simulation.closed_loop.closed_loop_into`."""
    from flexrun.simulation.closed_loop import kernels as loop

    n = chain.n
    n_steps = int(round(t_end / dt))
    packed = signal.packed()
    sig = kernels.compact_input(packed, packed[0].shape[1])
    limit = (np.full(n, -1.0) if saturation is None
             else np.array(np.broadcast_to(np.asarray(saturation, float), (n,))))
    X, TAU, filled, steps, nfev, ok, last = loop.closed_loop(
        x0, dt, n_steps, t_out, chain.kernel_params, sig, limit, law.reals, law.ints, hold,
        n_sub, law.sizes, flat)
    t = t_out[:filled]
    if ok:
        return IntegrationResult(t, X[:filled], TAU[:filled], True, 0, "finished", nfev, steps)
    return IntegrationResult(t, X[:filled], TAU[:filled], False, -1,
                             _failure_message((steps + 1) * dt, last), nfev, steps)


def _adaptive(chain, x0, t_end, method, t_out, signal, feedback, rtol, atol, flat=None,
              disturbance=None, rhs=None, breaks=()):
    """solve_ivp piecewise between the input's breakpoints (and ``breaks``); ``rhs(t, x,
    tau)``, when given, replaces the chain's right-hand side (prescribed motion)."""
    from scipy.integrate import solve_ivp

    from flexrun.simulation.closed_loop import kernels as loop

    P = chain.kernel_params
    bps = signal.breakpoints()
    if disturbance is not None:
        bps = np.union1d(bps, disturbance.breakpoints())
    if len(breaks):
        bps = np.union1d(bps, np.asarray(breaks, float))
    edges = np.unique(np.concatenate([[0.0], bps[(bps > 0) & (bps < t_end)], [t_end]]))
    xs, ts = [], []
    nfev = 0
    nsteps = 0
    x = x0.copy()
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        mid = 0.5 * (a + b)

        def tau(t, xx, mid=mid):
            side = 1 if t <= mid else -1  # the piece's own one-sided value at its ends
            u = signal(np.array([t]), side=side)[0]
            return u if feedback is None else u + np.asarray(feedback(t, xx), float)

        def f(t, xx, tau=tau, mid=mid):
            xx = np.ascontiguousarray(xx)
            if rhs is not None:
                return rhs(t, xx, tau(t, xx))
            if flat is not None:
                return loop.stage_rhs(t, 1 if t <= mid else -1, xx, tau(t, xx), P, flat)
            return kernels.rhs(xx, tau(t, xx), P)

        last = b == edges[-1]
        sel = (t_out >= a) & ((t_out <= b) if last else (t_out < b))
        wanted = t_out[sel]
        t_eval = np.unique(np.concatenate([wanted, [b]]))
        sol = solve_ivp(f, (a, b), x, method=method, rtol=rtol, atol=atol, t_eval=t_eval)
        nfev += sol.nfev
        nsteps += len(sol.t)
        st = np.asarray(sol.t, float)   # scipy gives [] when the first step failed
        keep = np.isin(st, wanted)
        if sol.status < 0 or not np.all(np.isfinite(sol.y)):
            y = np.reshape(sol.y, (len(x), -1))
            good = keep & np.all(np.isfinite(y), axis=0)
            ts.append(st[good])
            xs.append(y.T[good])
            t = np.concatenate(ts)
            X = np.concatenate(xs)
            return IntegrationResult(t, X, _applied(signal, feedback, t, X), False, -1,
                                     f"{method} failed in [{a:g}, {b:g}] s: {sol.message}",
                                     nfev, nsteps)
        ts.append(sol.t[keep])
        xs.append(sol.y.T[keep])
        x = sol.y[:, -1]
    t = np.concatenate(ts)
    X = np.concatenate(xs)
    return IntegrationResult(t, X, _applied(signal, feedback, t, X), True, 0, "finished", nfev,
                             nsteps)


def _applied(signal, feedback, t, X):
    tau = signal(t, side=1)
    if feedback is not None:
        tau = tau + np.array([feedback(ti, xi) for ti, xi in zip(t, X, strict=True)])
    return tau
