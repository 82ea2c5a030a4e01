"""Runs shared by the gravity and kinematics tests (tests only): a bang-bang RK4 run at the
kernel level with its energy residual, and the Kane-Ryan-Banerjee spin-up."""

from __future__ import annotations

import numpy as np

from flexrun.models._jit import kernels
from flexrun.models.chain import Chain, ChainParams, Joint, Link, Payload


def bang_signal(n: int, amplitude: float, duration: float = 0.5):
    """The packed piecewise-constant signal (knots, left, right, counts) of a bang-bang on
    every joint: +A on [0, T/2), -A on [T/2, T), 0 after."""
    knots = np.tile([0.0, duration / 2, duration], (n, 1))
    left = np.tile([0.0, amplitude, -amplitude], (n, 1))
    right = np.tile([amplitude, -amplitude, 0.0], (n, 1))
    return knots, left, right, np.full(n, 3, dtype=np.int64)


def run_rk4(chain: Chain, t_end: float = 1.0, dt: float = 1e-3, amplitude: float = 0.0,
            x0: np.ndarray | None = None):
    """RK4 at dt from x0 (rest by default) under a bang-bang of the given amplitude;
    returns (t, samples) with the samples of :meth:`Chain.sample`."""
    n_steps = int(round(t_end / dt))
    t = np.arange(n_steps + 1) * dt
    x0 = chain.pack() if x0 is None else x0
    X, filled, _, _ = kernels.rk4_integrate(x0, 0.0, dt, n_steps, t, chain.kernel_params,
                                            bang_signal(chain.n, amplitude))
    assert filled == len(t), "the run stopped early"
    return t, chain.sample(X)


def energy_residual(s) -> float:
    """max |E - E0 - (W_in - W_d)| / max(E, W_in) (docs/model.md, section 8)."""
    E = s["kinetic"] + s["potential"]
    W = s["input_work"] - s["dissipated"]
    scale = max(np.abs(E - E[0]).max(), np.abs(s["input_work"]).max(), np.abs(E).max())
    return float(np.abs(E - E[0] - W).max() / scale)


def spin_up_profile(omega: float, T: float, t: np.ndarray):
    """theta, its rate and acceleration of the spin-up (docs/model.md, section 12.5)."""
    a = 2 * np.pi / T
    th = np.where(t <= T, (omega / T) * (t**2 / 2 + (np.cos(a * t) - 1) / a**2),
                  omega * (t - T / 2))
    thd = np.where(t <= T, (omega / T) * (t - np.sin(a * t) / a), omega)
    thdd = np.where(t <= T, (omega / T) * (1 - np.cos(a * t)), 0.0)
    return th, thd, thdd


def spin_up_beam(kinematics: str, n_modes: int = 4) -> Chain:
    """Kane, Ryan and Banerjee's beam: l = 10 m, rho = 1.2 kg/m, EI = 14000 N m^2,
    clamped-free, undamped, no payload, hub inertia 0."""
    return Chain(ChainParams((Link(10.0, 1.2, 14000.0, (0.0,)),), (Joint(False, 0.0),),
                             Payload(), n_modes=n_modes, basis="clamped-free",
                             kinematics=kinematics))


def spin_up_tip(kinematics: str, omega: float, t_end: float = 20.0, h: float = 2e-3,
                n_modes: int = 4):
    """Tip deflection (N + 1,) along the prescribed spin-up (the modal rows integrated by
    the compiled path kernel), and the times. An integration independent of ``[motion]``
    (flexrun.simulation.prescribed), which tests/simulation/test_prescribed.py and
    tests/run/test_motion_run.py compare with it."""
    c = spin_up_beam(kinematics, n_modes)
    N = int(round(t_end / h))
    half = np.arange(2 * N + 1) * h / 2
    TH, THD, THDD = (a[:, None] for a in spin_up_profile(omega, 15.0, half))
    Q_idx = np.concatenate([c.i_theta, c.n_flex + c.n + np.arange(c.n * n_modes)])
    q, _, _ = kernels.path_motion(c.kernel_params, TH, THD, THDD, h, c.K_w,
                                  c.D[c.n_flex + c.n:], Q_idx)
    return np.arange(N + 1) * h, q @ c.phi_tip[0]
