"""The compiled closed loop: the built-in control laws inside a compiled RK4 loop.

A controller that can run compiled describes its law as data, a
:class:`~flexrun.controllers.compiled.CompiledLaw`: a flat float64 array ``lp`` (gains,
reference data, tables) and a flat int64 array ``li`` whose first entries are a
:data:`LawHeader` (the kind of law, its flags, sizes, and the offset of every block in
``lp``). :func:`law_into` evaluates the law at one time and state; :func:`closed_loop_into`
runs the whole fixed-step RK4 loop with it, sampling (zero-order hold or every stage),
saturation, the open-loop input and the output rows included, without returning to Python.

The arithmetic is the Python path's (:mod:`flexrun.simulation.integrate` ``_rk4_closed_loop`` with
the controllers' ``feedback``), operation for operation: the same kernels for the laws, the
same one-sided, tolerance-free sampling of the open-loop input, the same held RK4 step, the
same linear output rows (tests hold the two paths to 1e-10 of each signal's range; they
agree bit for bit on the shipped cases).

Kinds of law (``LawHeader.kind``):

- :data:`KIND_PD`: ``tau = Kp (theta_d - y) + Kd (theta_dot_d - y_dot)`` (``pd``);
- :data:`KIND_SLOW`: eq 106 (``computed-torque``; with ``grav`` plus the gravity torque of
  the controller's model) and, with ``fast``, the fast state feedback about a quasi-steady
  or planned elastic motion (``composite-sp``, ``paper-gains``), on the quintic or on a
  planned path (``ref``);
- :data:`KIND_LQR`: ``tau = tau_ff(t) - K (x - x_ref(t))`` from a table (``lqr-tracking``).

These functions call the chain's compiled kernels (:mod:`flexrun.models._kernels`) and the
controllers' (:mod:`flexrun.controllers._kernels`, the arithmetic the Python ``feedback``
does too, so both paths compute the same numbers), which live in other files. numba's disk
cache keys a function on its own file only, so the compiled clones here are named after a
hash of those files' sources too (``_TAG``): editing them recompiles these functions
instead of loading stale code.

Shapes: n links, ``nd`` = n_dof coordinates, ``nx = 2 nd + 2`` augmented state, ``ne``
elastic coordinates. States given to a law are in Q order (the chain's), the RK4 loop runs
in the kernels' internal order.
"""

from __future__ import annotations

import hashlib
import math
import sys
from pathlib import Path

import numpy as np

from flexrun.controllers import _kernels as _controller_source
from flexrun.controllers import law_layout as _law_layout
from flexrun.controllers._kernels import kernels as _ck
from flexrun.controllers._kernels import (
    lqr_torque,
    pd_torque,
    rest_state,
    slow_control,
    state_feedback,
)
from flexrun.controllers.law_layout import (
    KIND_LQR,
    KIND_OPEN,
    KIND_PD,
    QSS_COMMANDED,
    QSS_REFERENCE,
    REF_QUINTIC,
    REF_TABLE,
    LawHeader,
    LawLayout,
)
from flexrun.models import _kernels as _model_source
from flexrun.models._compile import compile_marked, interface, kernel
from flexrun.models._jit import kernels as _mk
from flexrun.models._kernels import (
    _S_HEADER,
    fill_rows,
    first_rows,
    from_internal,
    input_value,
    mass_bias_rows_into,
    quintic_terms,
    rhs_into,
    rk4_step_into,
    to_internal,
    work,
)

__all__ = ["closed_loop", "stage_rhs", "NO_APPLIED", "kernels"]

@kernel
def law_header(li):
    """The :data:`LawHeader` at the start of ``li``."""
    return LawHeader(li[0], li[1], li[2], li[3], li[4], li[5], li[6], li[7], li[8], li[9],
                     li[10], li[11], li[12], li[13], li[14], li[15], li[16], li[17], li[18],
                     li[19], li[20], li[21], li[22], li[23], li[24], li[25], li[26], li[27],
                     li[28], li[29], li[30], li[31], li[32], li[33], li[34], li[35], li[36],
                     li[37], li[38], li[39], li[40], li[41], li[42], li[43])


@kernel
def law_layout(hd):
    """The :data:`LawLayout` of the law with header ``hd``."""
    n, nd, ne = hd.n, hd.nd, hd.ne
    w_ref = 0
    w_m = w_ref + max(4 * n, hd.n_col)
    w_h = w_m + nd * nd
    w_k = w_h + nd
    w_z = w_k + 2 * n * ne
    w_tg = w_z + 2 * ne
    w_tgd = w_tg + ne
    w_row = w_tgd + ne
    w_x = w_row + 3 * ne
    w_y = w_x + 2 * nd + 2
    w_g = w_y + hd.nxp
    w_g0 = w_g + nd
    w_size = w_g0 + nd
    return LawLayout(w_ref, w_m, w_h, w_k, w_z, w_tg, w_tgd, w_row, w_x, w_y, w_g, w_g0,
                     w_size)


# ---------------------------------------------------------------- pieces of the laws
@kernel
def interp_row(lp, o_tab, ncol, n_grid, h, t, out, oo):
    """Row of the table ``lp[o_tab:]`` ((n_grid + 1, ncol), spacing h) at t in [0, n_grid h],
    linear between rows, into ``out[oo:oo + ncol]`` (``Reference.interpolate``)."""
    x = t / h
    i = min(int(x), n_grid - 1)
    f = x - i
    a = o_tab + i * ncol
    b = a + ncol
    for c in range(ncol):
        out[oo + c] = (1.0 - f) * lp[a + c] + f * lp[b + c]


@kernel
def reference_into(t, lp, hd, wl):
    """The reference at t into ``wl`` (from ``w_ref = 0``): theta_d, theta_dot_d,
    theta_dd_d and the jerk (n each), for a planned path the whole table row.

    The quintic is :func:`~flexrun.models._kernels.quintic_terms` (as in ``Reference.theta``
    and ``Reference.jerk``); a table is ``PlannedReference`` (its after-row from t_d on).
    """
    n = hd.n
    r = hd.o_ref
    if hd.ref == REF_QUINTIC:
        t_d = lp[r + 3 * n]
        if not 0.0 < t < t_d:
            for i in range(n):
                wl[i] = lp[r + i] if t <= 0.0 else lp[r + 2 * n + i]
                wl[n + i] = 0.0
                wl[2 * n + i] = 0.0
                wl[3 * n + i] = 0.0
            return
        s = t / t_d
        for i in range(n):
            disp, rate, acc, jerk = quintic_terms(s, lp[r + n + i], t_d)
            wl[i] = lp[r + i] + disp
            wl[n + i] = rate
            wl[2 * n + i] = acc
            wl[3 * n + i] = jerk
        return
    t_d = lp[r]
    if t >= t_d:
        for c in range(hd.n_col):
            wl[c] = lp[hd.o_after + c]
    else:
        interp_row(lp, hd.o_tab, hd.n_col, hd.n_grid, lp[r + 1], max(t, 0.0), wl, 0)


@kernel
def gain_into(t, lp, hd, K):
    """The fast gain in use at t into K (n, 2 ne): linear between the schedule's times, the
    ends held (``CompositeSP.gain_at``)."""
    ng, gt, og = hd.n_gain, hd.o_gt, hd.o_gains
    size = K.shape[0] * K.shape[1]
    k0 = ng - 1
    f = -1.0
    if ng > 1 and t < lp[gt + ng - 1]:
        k0 = 0
        if t > lp[gt]:
            while k0 < ng - 2 and lp[gt + k0 + 1] <= t:
                k0 += 1
            f = (t - lp[gt + k0]) / (lp[gt + k0 + 1] - lp[gt + k0])
    G = lp[og + k0 * size:og + (k0 + 1) * size].reshape(K.shape)
    if f < 0.0:
        K[:, :] = G
    else:
        G1 = lp[og + (k0 + 1) * size:og + (k0 + 2) * size].reshape(K.shape)
        for i in range(K.shape[0]):
            for c in range(K.shape[1]):
                K[i, c] = (1.0 - f) * G[i, c] + f * G1[i, c]


@kernel
def law_into(t, xq, lp, li, wl, wd, dsz, tau):
    """The controller's torque [N m] at time t and the plant's Q-order state xq into
    ``tau`` (n,).

    ``wl`` is the law's work array (:func:`law_layout`), ``wd`` the work array of the
    controller's own model (:func:`flexrun.models._kernels.work` of its sizes ``dsz``): the
    law evaluates that model from its own kernel parameters (``o_dprm``, ``i_dix``), never
    from the plant's. A design with fewer modes reads its state from the plant's
    (``i_sel``). The arithmetic is done by the same kernels the controllers' ``feedback``
    calls (:mod:`flexrun.controllers._kernels`).
    """
    hd = law_header(li)
    if hd.i_sel == 0 and hd.sens == 0:
        law_at(t, xq, lp, li, hd, wl, wd, dsz, tau)
        return
    ll = law_layout(hd)
    y = wl[ll.w_y:ll.w_y + hd.nxp]
    for k in range(hd.nxp):
        y[k] = xq[k]
    if hd.sens:
        measure_into(t, lp, li, hd, y)
    if hd.i_sel == 0:
        law_at(t, y, lp, li, hd, wl, wd, dsz, tau)
        return
    nxd = 2 * hd.nd + 2
    xd = wl[ll.w_x:ll.w_x + nxd]
    for k in range(nxd):
        xd[k] = y[li[hd.i_sel + k]]
    law_at(t, xd, lp, li, hd, wl, wd, dsz, tau)


@kernel
def measure_into(t, lp, li, hd, y):
    """What the controller reads: y (the plant's state, Q order) plus the noise of the
    step of t, the encoder's entries rounded to its resolution
    (:meth:`flexrun.simulation.sensors.Measurement.measure`)."""
    o = hd.o_noise
    dt = lp[o]
    k = min(int(t / dt + 1e-6), hd.n_noise - 1)
    row = o + 1 + k * hd.nxp
    for a in range(hd.nxp):
        y[a] = y[a] + lp[row + a]
    for e in range(hd.n_enc):
        i = li[hd.i_enc + e]
        r = lp[hd.o_res + e]
        y[i] = math.floor(y[i] / r + 0.5) * r


@kernel
def law_at(t, xq, lp, li, hd, wl, wd, dsz, tau):
    """:func:`law_into` for the state xq of the controller's own model (Q order)."""
    ll = law_layout(hd)
    n, nd, ne = hd.n, hd.nd, hd.ne
    if hd.kind == KIND_OPEN:
        tau[:] = 0.0
        return
    if hd.kind == KIND_LQR:
        ncol = hd.n_col
        if 0.0 <= t < lp[hd.o_ref]:
            interp_row(lp, hd.o_tab, ncol, hd.n_grid, lp[hd.o_ref + 1], t, wl, 0)
        else:
            src = hd.o_after + ncol if t < 0.0 else hd.o_after
            for c in range(ncol):
                wl[c] = lp[src + c]
        K = lp[hd.o_k:hd.o_k + 2 * n * nd].reshape((n, 2 * nd))
        tau[:] = lqr_torque(K, xq, wl[:2 * nd], wl[2 * nd:2 * nd + n])
        return
    reference_into(t, lp, hd, wl)
    pos, vel, acc, jerk = wl[:n], wl[n:2 * n], wl[2 * n:3 * n], wl[3 * n:4 * n]
    if hd.kind == KIND_PD:
        Kp = lp[hd.o_kp:hd.o_kp + n * n].reshape((n, n))
        Kd = lp[hd.o_kd:hd.o_kd + n * n].reshape((n, n))
        tau[:] = pd_torque(Kp, Kd, pos, vel, xq, li[hd.i_iy:hd.i_iy + n], nd)
        return
    # eq 106 at the measured angles and rates, q = 0 (ComputedTorque.slow_parts)
    Q, Qd = rest_state(xq, nd, hd.q0)
    M = wl[ll.w_m:ll.w_m + nd * nd].reshape((1, nd, nd))
    h = wl[ll.w_h:ll.w_h + nd].reshape((1, nd))
    dprm = lp[hd.o_dprm:hd.o_dprm + hd.n_dprm]
    dix = li[hd.i_dix:hd.i_dix + hd.n_dix]
    g = wl[ll.w_g:ll.w_g + nd].reshape((1, nd))
    if hd.grav:         # the gravity force at rest: h without rates (M is recomputed below)
        g0 = wl[ll.w_g0:ll.w_g0 + nd]
        g0[:] = 0.0
        mass_bias_rows_into(Q.reshape((1, nd)), g0.reshape((1, nd)), dprm, dix, wd, dsz, M, g)
    mass_bias_rows_into(Q.reshape((1, nd)), Qd.reshape((1, nd)), dprm, dix, wd, dsz, M, h)
    tau_s, e_bar, e_bar_dot = slow_control(
        xq, M[0], h[0], g[0], pos, vel, acc, jerk,
        lp[hd.o_kps:hd.o_kps + n * n].reshape((n, n)),
        lp[hd.o_kvs:hd.o_kvs + n * n].reshape((n, n)), lp[hd.o_jflex:hd.o_jflex + n],
        lp[hd.o_sdef:hd.o_sdef + ne * nd].reshape((ne, nd)), hd.th0, nd, hd.f1 != 0,
        hd.grav != 0)
    if not hd.fast:
        tau[:] = tau_s
        return
    # the fast part about its targets (CompositeSP.feedback, _planned_feedback)
    tg = wl[ll.w_tg:ll.w_tg + ne]
    tgd = wl[ll.w_tgd:ll.w_tgd + ne]
    if hd.ref == REF_TABLE:
        # planned path: row = theta (4 n) | e, e_dot, e_ddot | qs, qs_dot | ff | f1
        c1 = 4 * n
        c2 = c1 + 3 * ne
        c3 = c2 + 2 * ne
        for k in range(ne):
            tg[k] = wl[c1 + k]
            tgd[k] = wl[c1 + ne + k]
        if hd.qss == QSS_COMMANDED:
            for k in range(ne):
                tg[k] = tg[k] + (e_bar[k] - wl[c2 + k])
                if hd.rates:
                    tgd[k] = tgd[k] + (e_bar_dot[k] - wl[c2 + ne + k])
        for i in range(n):
            tau_s[i] = tau_s[i] + (wl[c3 + i] - wl[c3 + n + i] if hd.f1 else wl[c3 + i])
    elif hd.qss == QSS_REFERENCE:
        oe = hd.o_etab
        if 0.0 <= t < lp[oe]:
            interp_row(lp, oe + 2, 3 * ne, hd.e_grid, lp[oe + 1], t, wl, ll.w_row)
        else:           # at rest: Reference.rest_before / rest_after (0 without gravity)
            rest = oe + 2 + (hd.e_grid + 1) * 3 * ne + (0 if t < 0.0 else 3 * ne)
            for k in range(3 * ne):
                wl[ll.w_row + k] = lp[rest + k]
        for k in range(ne):
            tg[k] = wl[ll.w_row + k]
            tgd[k] = wl[ll.w_row + ne + k] if hd.rates else 0.0
    elif hd.qss == QSS_COMMANDED:
        for k in range(ne):
            tg[k] = e_bar[k]
            tgd[k] = e_bar_dot[k] if hd.rates else 0.0
    else:
        tg[:] = 0.0
        tgd[:] = 0.0
    nz = 2 * ne
    nx = 2 * nd + 2
    z = wl[ll.w_z:ll.w_z + nz]
    Sz = lp[hd.o_sz:hd.o_sz + nz * nx].reshape((nz, nx))
    for r in range(nz):          # one or two non-zeros per row: exact in any order
        acc_r = 0.0
        for c in range(nx):
            acc_r += Sz[r, c] * xq[c]
        z[r] = acc_r
    for k in range(ne):
        z[k] -= tg[k]
        z[ne + k] -= tgd[k]
    K = wl[ll.w_k:ll.w_k + n * nz].reshape((n, nz))
    gain_into(t, lp, hd, K)
    fast = state_feedback(K, z)
    for i in range(n):
        tau[i] = tau_s[i] + fast[i]


# ---------------------------------------------------------------- applied torques
@kernel
def stage_rhs_into(t, side, x, tau, prm, ix, wf, sz, ap, ai, asig, tt, dx):
    """The chain's derivative at the internal-order state x under the actuators' torque
    ``tau`` plus the disturbance at t (sampled on ``side``) and the friction at x
    (:mod:`flexrun.simulation.disturbances`: ``ap``, ``ai``, ``asig``; ``ai[0] == 0``: none,
    exactly :func:`~flexrun.models._kernels.rhs_into`). The friction's power is moved
    from the input work to the dissipated work. ``tt`` (n,) is scratch."""
    if ai[0] == 0:
        rhs_into(x, tau, prm, ix, wf, sz, dx)
        return
    n = tau.shape[0]
    nd = (x.shape[0] - 2) // 2
    pf = 0.0
    for j in range(n):
        v = tau[j]
        if ai[0] & 1:
            v += signal_value(asig, j, t, side)
        if ai[0] & 2:
            w = x[nd + ai[1 + j]]
            f = -(ap[j] * math.tanh(w / ap[2 * n]) + ap[n + j] * w)
            v += f
            pf += f * w
        tt[j] = v
    rhs_into(x, tt, prm, ix, wf, sz, dx)
    dx[2 * nd] -= pf
    dx[2 * nd + 1] -= pf


@kernel
def rk4_held_into(x, t, h, tau, prm, ix, wf, sz, ap, ai, asig, tt, k1, k2, k3, k4, xs, xn,
                  last):
    """One RK4 step of length h from t with the actuators' torque held at ``tau`` and the
    applied torques at every stage (the end stage's disturbance sampled from the left, at
    ``t + h``, or at ``last`` when given: the step's end on the dt grid)."""
    nx = x.shape[0]
    stage_rhs_into(t, 1, x, tau, prm, ix, wf, sz, ap, ai, asig, tt, k1)
    tm = t + 0.5 * h
    for a in range(nx):
        xs[a] = x[a] + 0.5 * h * k1[a]
    stage_rhs_into(tm, 1, xs, tau, prm, ix, wf, sz, ap, ai, asig, tt, k2)
    for a in range(nx):
        xs[a] = x[a] + 0.5 * h * k2[a]
    stage_rhs_into(tm, 1, xs, tau, prm, ix, wf, sz, ap, ai, asig, tt, k3)
    for a in range(nx):
        xs[a] = x[a] + h * k3[a]
    stage_rhs_into(last, -1, xs, tau, prm, ix, wf, sz, ap, ai, asig, tt, k4)
    for a in range(nx):
        xn[a] = x[a] + (h / 6) * (k1[a] + 2 * k2[a] + 2 * k3[a] + k4[a])


# ---------------------------------------------------------------- the loop
@kernel
def signal_value(sig, j, t, side):
    """Torque of joint j at t from the flat open-loop signal, one-sided without tolerance:
    the semantics of ``PiecewiseLinear.__call__`` (``side`` +1: the last knot <= t; -1: the
    last knot < t), which the Python closed loop samples. For -1 the knots are searched at
    the float just below t (``knot <= prev(t)`` is ``knot < t``)."""
    if side >= 0:
        return input_value(sig, j, t, 1.0, 0.0)
    return input_value(sig, j, t, -1.0, t - np.nextafter(t, -np.inf))


@kernel
def torque_into(t, xs, side, sig, limit, lp, li, ix, wl, wd, dsz, xq, fb, tau):
    """Applied torque at t for the internal-order state xs: the open-loop input sampled on
    ``side`` plus the law, with the total clipped to ``limit`` when ``limit[0] >= 0``
    (``runner._feedback`` and the integrator's ``tau_at``)."""
    from_internal(xs, ix, xq)
    law_into(t, xq, lp, li, wl, wd, dsz, fb)
    sat = limit[0] >= 0.0
    for j in range(tau.shape[0]):
        u = signal_value(sig, j, t, side)
        if sat:
            u0 = signal_value(sig, j, t, 1)
            v = u0 + fb[j]
            lim = limit[j]
            if v > lim:
                v = lim
            elif v < -lim:
                v = -lim
            tau[j] = u + (v - u0)
        else:
            tau[j] = u + fb[j]


@kernel
def closed_loop_into(x0, dt, n_steps, t_out, prm, ix, sig, limit, lp, li, hold, sz, dsz, X,
                     TAU, last, n_sub, ap, ai, asig):
    """Fixed-step RK4 of the chain under the law ``(lp, li)`` from t = 0 over n_steps.

    Parameters
    ----------
    x0 : (nx,)
        Initial state, Q order.
    t_out : (N,)
        Output times; rows of X (N, nx) and TAU (N, n) must be NaN on entry.
    sig : flat open-loop signal (:func:`flexrun.models._kernels.compact_input`)
    limit : (n,)
        Saturation of the total torque [N m]; ``limit[0] < 0``: none.
    hold : bool
        Zero-order hold of the torque over each step; else the law at every stage.
    sz, dsz : tuple
        Size tags of the plant and of the controller's own model (equal unless the design
        has fewer modes).
    last : (nx,)
        Gets the state before the step that became non-finite (Q order).
    n_sub : int
        Equal RK4 sub-steps per step (1: none); a held torque is held over the whole step,
        continuous sampling evaluates the law at every stage of every sub-step.
    ap, ai, asig : arrays
        Disturbance and friction (:meth:`flexrun.simulation.disturbances.Applied.flat`);
        ``ai[0] == 0``: none.

    Returns
    -------
    n_filled, steps, nfev : int
    ok : bool
        False when a state became non-finite (then steps is the failing step's index).

    Output rows on the step grid take the state and the torque of the step they start;
    rows between take the linear interpolant of the step and its torque (the Python loop's
    rules, rows pending until the next torque is known).
    """
    n = len(sz[0])
    nx = x0.shape[0]
    nout = t_out.shape[0]
    tol = 1e-6 * dt
    wf = work(sz)
    wd = work(dsz)
    hd = law_header(li)
    wl = np.zeros(law_layout(hd).w_size)
    xq = np.empty(nx)
    fb = np.empty(n)
    tau = np.empty(n)       # the step's torque (held, and the torque of its rows)
    ts = np.empty(n)        # a stage's torque (continuous sampling)
    # the held torque as a constant flat signal (one knot per joint, equal limits)
    hsig = np.zeros(_S_HEADER + 4 * n)
    hsig[0] = n
    hsig[1] = 1
    for j in range(n):
        hsig[_S_HEADER + 3 * n + j] = 1.0
    x = np.empty(nx)
    xn = np.empty(nx)
    k1 = np.empty(nx)
    k2 = np.empty(nx)
    k3 = np.empty(nx)
    k4 = np.empty(nx)
    xs = np.empty(nx)
    xb = np.empty(nx)
    h = dt / n_sub
    tt = np.empty(n)
    pending = np.empty(nout, dtype=np.int64)
    to_internal(x0, ix, x)
    jo = npend = first_rows(x0, 0.0, tol, t_out, X, pending)
    nfev = 0
    for step in range(n_steps):
        t = step * dt
        t1 = (step + 1) * dt
        torque_into(t, x, 1, sig, limit, lp, li, ix, wl, wd, dsz, xq, fb, tau)
        fill_rows(TAU, pending, npend, tau)
        npend = 0
        if hold and ai[0] != 0:
            for a in range(nx):
                xb[a] = x[a]
            for i in range(n_sub):
                t_s = t + i * h
                t_e = t1 if i == n_sub - 1 else t_s + h
                rk4_held_into(xb, t_s, h, tau, prm, ix, wf, sz, ap, ai, asig, tt, k1, k2, k3,
                              k4, xs, xn, t_e)
                for a in range(nx):
                    xb[a] = xn[a]
        elif hold:
            for j in range(n):
                hsig[_S_HEADER + n + j] = tau[j]
                hsig[_S_HEADER + 2 * n + j] = tau[j]
            if n_sub == 1:
                rk4_step_into(x, 0.0, dt, prm, ix, hsig, 0.0, wf, sz, xn)
            else:
                for a in range(nx):
                    xs[a] = x[a]
                for _ in range(n_sub):
                    rk4_step_into(xs, 0.0, h, prm, ix, hsig, 0.0, wf, sz, xn)
                    for a in range(nx):
                        xs[a] = xn[a]
        else:
            for a in range(nx):
                xn[a] = x[a]
            for i in range(n_sub):
                t_s = t + i * h
                t_e = t1 if i == n_sub - 1 else t_s + h
                for a in range(nx):
                    xb[a] = xn[a]
                if i == 0:
                    stage_rhs_into(t_s, 1, xb, tau, prm, ix, wf, sz, ap, ai, asig, tt, k1)
                else:
                    torque_into(t_s, xb, 1, sig, limit, lp, li, ix, wl, wd, dsz, xq, fb,
                                ts)
                    stage_rhs_into(t_s, 1, xb, ts, prm, ix, wf, sz, ap, ai, asig, tt, k1)
                tm = t_s + 0.5 * h
                for a in range(nx):
                    xs[a] = xb[a] + 0.5 * h * k1[a]
                torque_into(tm, xs, 1, sig, limit, lp, li, ix, wl, wd, dsz, xq, fb, ts)
                stage_rhs_into(tm, 1, xs, ts, prm, ix, wf, sz, ap, ai, asig, tt, k2)
                for a in range(nx):
                    xs[a] = xb[a] + 0.5 * h * k2[a]
                torque_into(tm, xs, 1, sig, limit, lp, li, ix, wl, wd, dsz, xq, fb, ts)
                stage_rhs_into(tm, 1, xs, ts, prm, ix, wf, sz, ap, ai, asig, tt, k3)
                for a in range(nx):
                    xs[a] = xb[a] + h * k3[a]
                torque_into(t_e, xs, -1, sig, limit, lp, li, ix, wl, wd, dsz, xq, fb, ts)
                stage_rhs_into(t_e, -1, xs, ts, prm, ix, wf, sz, ap, ai, asig, tt, k4)
                for a in range(nx):
                    xn[a] = xb[a] + (h / 6) * (k1[a] + 2 * k2[a] + 2 * k3[a] + k4[a])
        nfev += 4 * n_sub
        for a in range(nx):
            if not math.isfinite(xn[a]):
                from_internal(x, ix, last)
                return jo, step, nfev, False
        while jo < nout and t_out[jo] <= t1 + tol:
            s = (t_out[jo] - t) / dt
            if abs(t_out[jo] - t1) <= tol:
                from_internal(xn, ix, X[jo])
                pending[npend] = jo
                npend += 1
            else:
                for a in range(nx):
                    xs[a] = (1 - s) * x[a] + s * xn[a]
                from_internal(xs, ix, X[jo])
                for j in range(n):
                    TAU[jo, j] = tau[j]
            jo += 1
        for a in range(nx):
            x[a] = xn[a]
    if npend:
        torque_into(n_steps * dt, x, 1, sig, limit, lp, li, ix, wl, wd, dsz, xq, fb, tau)
        fill_rows(TAU, pending, npend, tau)
    return jo, n_steps, nfev, True


@kernel
def closed_loop_batch(X0, dt, n_steps, t_out, prm, ix, sig, limit, lp, lp_at, li, li_at,
                      hold, sz, dsz, X, TAU, last, info, n_sub, ap, ai, asig):
    """:func:`closed_loop_into` for each member of a batch of same-structure chains.

    Parameters
    ----------
    X0 : (batch, nx)
    prm : (batch, len_prm)
        Rows from :func:`flexrun.models._kernels.compact` sharing one ``ix``.
    sig : (batch, len_sig)
        Flat open-loop signals of one width.
    limit : (batch, n)
    lp, li : 1-D
        The members' laws one after the other; member b's are ``lp[lp_at[b]:lp_at[b + 1]]``
        and ``li[li_at[b]:li_at[b + 1]]`` (laws of any kind).
    X, TAU, last : (batch, N, nx), (batch, N, n), (batch, nx)
        Outputs (NaN-filled by the caller).
    info : int64 (batch, 4)
        ``(n_filled, steps, nfev, ok)`` per member.
    n_sub : int
        RK4 sub-steps per step, for all members.
    dsz : tuple
        Size tag of the members' controller models (one for all).
    ap, ai, asig : arrays
        Applied torques of all members (``ai[0] == 0``: none; batched runs have none).
    """
    for b in range(X0.shape[0]):
        filled, steps, nfev, ok = closed_loop_into(
            X0[b], dt, n_steps, t_out, prm[b], ix, sig[b], limit[b],
            lp[lp_at[b]:lp_at[b + 1]], li[li_at[b]:li_at[b + 1]], hold, sz, dsz, X[b], TAU[b],
            last[b], n_sub, ap, ai, asig)
        info[b, 0] = filled
        info[b, 1] = steps
        info[b, 2] = nfev
        info[b, 3] = 1 if ok else 0


@interface
def closed_loop(x0, dt, n_steps, t_out, P, sig, limit, lp, li, hold, n_sub=1, dsz=None,
                applied=None):
    """Run :func:`closed_loop_into` for the chain with kernel parameters P (Q order in and
    out); ``dsz``: the size tag of the law's own model (default the chain's); ``applied``:
    ``(ap, ai, asig)`` of :meth:`~flexrun.simulation.disturbances.Applied.flat` (default
    none). Returns ``(X, TAU, n_filled, steps, nfev, ok, last)``."""
    prm, ix, sz = _mk.prepare(P)
    dsz = sz if dsz is None else dsz
    ap, ai, asig = NO_APPLIED if applied is None else applied
    n = int(P.n)
    X = np.full((t_out.shape[0], x0.shape[0]), np.nan)
    TAU = np.full((t_out.shape[0], n), np.nan)
    last = np.full(x0.shape[0], np.nan)
    filled, steps, nfev, ok = closed_loop_into(
        np.ascontiguousarray(x0, dtype=float), float(dt), int(n_steps),
        np.ascontiguousarray(t_out, dtype=float), prm, ix, sig,
        np.ascontiguousarray(limit, dtype=float), lp, li, bool(hold), sz, dsz, X, TAU, last,
        int(n_sub), ap, ai, asig)
    return X, TAU, int(filled), int(steps), int(nfev), bool(ok), last


#: ``(ap, ai, asig)`` of a run without disturbance or friction.
NO_APPLIED = (np.zeros(1), np.zeros(1, dtype=np.int64), np.zeros(1))


@interface
def stage_rhs(t, side, x, tau, P, applied):
    """:func:`stage_rhs_into` for the Q-order state x of the chain with kernel parameters P
    (the Python loop's right-hand side with applied torques; Q order in and out)."""
    prm, ix, sz = _mk.prepare(P)
    ap, ai, asig = applied
    xi = np.empty_like(x)
    to_internal(x, ix, xi)
    di = np.empty_like(x)
    stage_rhs_into(float(t), side, xi, np.ascontiguousarray(tau, dtype=float), prm, ix,
                   work(sz), sz, ap, ai, asig, np.empty(len(tau)), di)
    out = np.empty_like(x)
    from_internal(di, ix, out)
    return out


# numba's disk cache sees edits of this file only: the clones are named after a hash of the
# kernels' sources they call too (module docstring), so an edit there recompiles them.
_TAG = hashlib.sha1(b"".join(Path(m.__file__).read_bytes() for m in (
    _model_source, _controller_source, _law_layout))).hexdigest()[:10]
_compiled = compile_marked(sys.modules[__name__], uses={**vars(_mk), **vars(_ck)}, salt=_TAG)
#: The functions in use: compiled when numba is available, else the Python ones above.
kernels = _compiled if _compiled is not None else sys.modules[__name__]
