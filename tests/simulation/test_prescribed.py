"""Prescribed joint motion (flexrun.simulation.prescribed, docs/model.md section 17): the
profiles and their derivatives, the energy balance with the input work taken from the
stored torque (every kinematics, with and without gravity, two- and three-link chains with
free, driven and prescribed joints), the rigid limits, and the spin-up against the path
kernel of the test helpers."""

import numpy as np
import pytest
from kinematics_cases import energy_residual, spin_up_beam, spin_up_profile, spin_up_tip
from physics_cases import preset_chain, three_link_mixed

from flexrun.models.chain import Chain, ChainParams, Joint, Link, Payload
from flexrun.simulation.inputs import table
from flexrun.simulation.prescribed import integrate_prescribed, quintic, spin_up, spline_table

KINEMATICS = ["linear", "second", "exact"]
GRAVITY = {"g0": (0.0, 0.0), "g": (0.0, -9.81)}


def _with(chain: Chain, **changes) -> Chain:
    """``chain`` with its links 20 times stiffer (the paper's EI = 1 sags by half a link
    under gravity) and the given changes of its parameters."""
    links = tuple(type(k)(k.length, k.rho, 20.0 * k.EI, k.damping) for k in chain.params.links)
    return Chain(type(chain.params)(**{**chain.params.__dict__, "links": links, **changes}))


def _stored_work(t, tau, rate):
    """W_in at the even output rows from the stored torque and the actuated rates
    (composite Simpson: O(h^4), independent of the integrator's own input work)."""
    f = np.sum(tau * rate, axis=1)
    h = t[1] - t[0]
    panels = h / 3 * (f[0:-2:2] + 4 * f[1:-1:2] + f[2::2])
    return np.concatenate([[0.0], np.cumsum(panels)])


def _check_balance(chain, res):
    """E - E0 = W_in - W_d with W_in from the stored torque, to 1e-6 of the energies."""
    assert res.success, res.message
    s = chain.sample(res.x)
    assert energy_residual(s) < 1e-6
    E = (s["kinetic"] + s["potential"])[::2]
    W = _stored_work(res.t, res.tau, s["alpha_dot"])
    scale = max(np.abs(E - E[0]).max(), np.abs(W).max(), np.abs(E).max())
    assert np.abs(E - E[0] - (W - s["dissipated"][::2])).max() / scale < 1e-6
    # and the state's input work is the stored torque's
    assert np.abs(W - s["input_work"][::2]).max() / scale < 1e-6
    return s


# ---------------------------------------------------------------- profiles
def test_spin_up_is_the_benchmark_profile():
    t = np.linspace(0.0, 20.0, 2001)
    got = spin_up([0], 0.0, 4.0, 15.0)(t)
    for a, b in zip(got, spin_up_profile(4.0, 15.0, t), strict=True):
        np.testing.assert_array_equal(a[:, 0], b)


@pytest.mark.parametrize("motion", [
    spin_up([0, 1], [0.2, -0.1], [4.0, 10.0], [1.5, 2.0]),
    quintic([0, 2], [0.0, 0.5], [1.0, -0.3], [1.2, 2.0]),
    spline_table([0, 1], [0.0, 0.4, 1.1, 2.0], [[0.0, 0.1], [0.5, -0.2], [0.2, 0.3],
                                                  [1.0, 0.0]]),
], ids=["spin-up", "quintic", "table"])
def test_rates_and_accelerations_are_the_derivatives(motion):
    t = np.linspace(0.05, 2.4, 400)
    th, thd, thdd = motion(t)
    e = 1e-6
    p, m = motion(t + e), motion(t - e)
    np.testing.assert_allclose(thd, (p[0] - m[0]) / (2 * e), atol=1e-7)
    np.testing.assert_allclose(thdd, (p[1] - m[1]) / (2 * e), atol=1e-6)


def test_table_passes_its_points_with_zero_end_rates_then_holds():
    t = [0.0, 0.5, 1.0]
    mo = spline_table([0], t, [0.0, 1.0, 0.3])
    th, thd, thdd = mo(np.array([0.0, 0.5, 1.0, 1.7]))
    np.testing.assert_allclose(th[:, 0], [0.0, 1.0, 0.3, 0.3], atol=1e-15)
    assert thd[0, 0] == pytest.approx(0.0, abs=1e-14) and thd[2, 0] == pytest.approx(0.0,
                                                                                       abs=1e-14)
    assert thd[3, 0] == 0.0 and thdd[3, 0] == 0.0


def test_quintic_moves_from_the_initial_angle_and_holds():
    mo = quintic([0], 0.4, 1.4, 2.0)
    th, thd, thdd = mo(np.array([0.0, 1.0, 2.0, 3.0]))
    np.testing.assert_allclose(th[:, 0], [0.4, 0.9, 1.4, 1.4])
    assert thd[0, 0] == thd[3, 0] == thdd[3, 0] == 0.0


# ---------------------------------------------------------------- the spin-up
@pytest.mark.parametrize("kinematics", ["second", "exact"])
def test_spin_up_equals_the_path_kernel(kinematics):
    """The partitioned RK4 and the test helpers' modal-row integration (both RK4 at 2 ms)
    agree, and the hub angle is the profile exactly."""
    chain = spin_up_beam(kinematics)
    res = integrate_prescribed(chain, chain.pack(), 20.0, spin_up([0], 0.0, 10.0, 15.0),
                               dt=2e-3)
    t, w = spin_up_tip(kinematics, 10.0)
    s = chain.sample(res.x)
    np.testing.assert_allclose(s["tip_deflection"][:, 0], w, rtol=0, atol=1e-12)
    th, thd, _ = spin_up_profile(10.0, 15.0, res.t)
    np.testing.assert_array_equal(s["theta"][:, 0], th)
    np.testing.assert_array_equal(s["theta_dot"][:, 0], thd)
    _check_balance(chain, res)


# ---------------------------------------------------------------- energy balance
@pytest.mark.parametrize("kinematics", KINEMATICS)
@pytest.mark.parametrize("gravity", list(GRAVITY))
def test_energy_two_links_joint1_prescribed_joint2_free(kinematics, gravity):
    chain = _with(preset_chain("III"), kinematics=kinematics, gravity=GRAVITY[gravity])
    res = integrate_prescribed(chain, chain.pack(), 1.5, quintic([0], 0.0, 0.5, 1.0))
    s = _check_balance(chain, res)
    assert np.abs(s["theta"][:, 1]).max() > 1e-3     # joint 2 swings freely
    assert np.abs(res.tau[:, 1]).max() == 0.0


@pytest.mark.parametrize("kinematics", KINEMATICS)
def test_energy_two_links_joint2_under_input(kinematics):
    chain = _with(preset_chain("III"), kinematics=kinematics, gravity=(0.0, -9.81))
    signal = table([0.0, 0.3, 0.6], [[0.0, 0.0], [0.0, 0.05], [0.0, 0.0]])
    res = integrate_prescribed(chain, chain.pack(), 1.0, spin_up([0], 0.0, 1.0, 1.0),
                               signal=signal)
    _check_balance(chain, res)
    np.testing.assert_array_equal(res.tau[:, 1], signal(res.t)[:, 1])


@pytest.mark.parametrize("kinematics", KINEMATICS)
@pytest.mark.parametrize("gravity", list(GRAVITY))
def test_energy_three_link_mixed_joints(kinematics, gravity):
    """Joint 2 (rigid) prescribed between two flexible joints under input. (A move of
    0.4 rad takes "second" out of its range on this chain: its mass matrix, positive only
    to first order in q, loses definiteness at about 3 mm of tip deflection, since the
    linear one's smallest eigenvalue is only 1e-5.)"""
    chain = _with(three_link_mixed(n_modes=2), kinematics=kinematics,
                  gravity=GRAVITY[gravity])
    signal = table([0.0, 0.2, 0.4], [[0.0, 0.0, 0.0], [0.015, 0.0, -0.006], [0.0, 0.0, 0.0]])
    motion = quintic([1], 0.0, 0.12, 0.8)
    res = integrate_prescribed(chain, chain.pack(), 1.0, motion, signal=signal)
    s = _check_balance(chain, res)
    np.testing.assert_array_equal(s["theta"][:, 1], motion(res.t)[0][:, 0])


def test_adaptive_agrees_with_rk4():
    chain = _with(preset_chain("III"), kinematics="second", gravity=(0.0, -9.81))
    motion = quintic([0], 0.0, 1.0, 0.5)
    t_out = np.linspace(0.0, 1.0, 101)
    a = integrate_prescribed(chain, chain.pack(), 1.0, motion, t_out=t_out, dt=2.5e-4)
    b = integrate_prescribed(chain, chain.pack(), 1.0, motion, t_out=t_out, method="DOP853",
                             rtol=1e-10, atol=1e-12)
    assert b.success
    for key in ("tip_deflection", "theta"):
        x, y = chain.sample(a.x)[key], chain.sample(b.x)[key]
        assert np.abs(x - y).max() <= 1e-6 * np.ptp(x)
    assert np.abs(a.tau - b.tau).max() <= 1e-6 * np.ptp(a.tau)


# ---------------------------------------------------------------- rigid limits
def _one_link(EI):
    return Chain(ChainParams((Link(1.0, 1.0, EI, (0.0,)),), (Joint(False, 0.1),),
                             Payload(0.2, 0.01), n_modes=2))


def test_stiff_link_torque_is_inertia_times_acceleration():
    """tau = (J + rho l^3/3 + M_P l^2 + I_P) theta_dd for a stiff beam, error O(1/EI) (the
    spin-up starts with zero jerk, so the vibration it excites is O(1/EI) too)."""
    J_total = 0.1 + 1.0 / 3 + 0.2 + 0.01
    motion = spin_up([0], 0.0, 1.0, 1.0)
    errors = []
    for EI in (1e3, 1e4):
        chain = _one_link(EI)
        res = integrate_prescribed(chain, chain.pack(), 1.0, motion, dt=5e-4)
        rigid = J_total * motion(res.t)[2][:, 0]
        errors.append(np.abs(res.tau[:, 0] - rigid).max() / np.abs(rigid).max())
    assert errors[1] < 1e-3
    assert 5 < errors[0] / errors[1] < 20       # O(1/EI)


def test_stiff_two_link_torques_are_the_rigid_inverse_dynamics():
    """Both joints prescribed on stiff links: tau = M(theta) theta_dd + c(theta, theta_dot)
    of the rigid two-link arm (rods, hub mass, payload, rotors), in closed form."""
    l1, l2, r, mh, MP, IP, J1, J2 = 0.5, 0.4, 0.2, 0.05, 0.1, 0.005, 0.02, 0.01
    m1, m2 = r * l1, r * l2
    errors = []
    motion = spin_up([0, 1], [0.0, 0.3], [1.2, -0.6], [1.0, 0.8])
    for EI in (2e2, 2e3):
        chain = Chain(ChainParams((Link(l1, r, EI, (0.0,)), Link(l2, r, EI, (0.0,))),
                                  (Joint(False, J1), Joint(False, J2, hub_mass=mh)),
                                  Payload(MP, IP), n_modes=1))
        x0 = chain.pack(theta=[0.0, 0.3])
        res = integrate_prescribed(chain, x0, 1.0, motion, dt=2.5e-4)
        th, thd, thdd = motion(res.t)
        c2, s2 = np.cos(th[:, 1]), np.sin(th[:, 1])
        b = l1 * (m2 * l2 / 2 + MP * l2)
        M11 = (J1 + m1 * l1**2 / 3 + (mh + m2 + MP) * l1**2 + m2 * l2**2 / 3 + MP * l2**2
               + IP + 2 * b * c2)
        M12 = m2 * l2**2 / 3 + MP * l2**2 + IP + b * c2
        M22 = J2 + m2 * l2**2 / 3 + MP * l2**2 + IP
        tau1 = M11 * thdd[:, 0] + M12 * thdd[:, 1] - b * s2 * (2 * thd[:, 0] * thd[:, 1]
                                                               + thd[:, 1]**2)
        tau2 = M12 * thdd[:, 0] + M22 * thdd[:, 1] + b * s2 * thd[:, 0]**2
        rigid = np.stack([tau1, tau2], axis=1)
        errors.append(np.abs(res.tau - rigid).max() / np.abs(rigid).max())
    assert errors[1] < 1e-3
    assert 5 < errors[0] / errors[1] < 20       # O(1/EI)
