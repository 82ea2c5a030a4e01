"""The fast subsystem, the full linearisation and the LQR design (docs/model.md, section 7)."""

import numpy as np
import pytest

from flexrun.controllers.composite import CompositeSP
from flexrun.controllers.linear import (
    elastic_coordinates,
    fast_subsystem,
    full_linearization,
    lqr_gain,
    rest_configuration,
)
from flexrun.errors import ConfigError

THETA = np.array([np.pi / 2, np.pi / 6])


def _link_blocks(chain, Q):
    """H = M^-1 on the link coordinates (theta, q), split into theta (1) and q (2) blocks."""
    M = chain.mass_matrix(Q)
    link = np.concatenate([chain.i_theta, np.arange(chain.n_flex + chain.n, chain.n_dof)])
    H = np.linalg.inv(M[np.ix_(link, link)])
    n = chain.n
    return H[:n, :n], H[:n, n:], H[n:, :n], H[n:, n:]


def test_fast_subsystem_is_the_spec_formula_with_flexible_joints(model4):
    """q_dd = -H22 Kw q + H21 Ks delta - H22 D q_dot,
    delta_dd = H12 Kw q - (J^-1 + H11) Ks delta + H12 D q_dot + J^-1 tau."""
    c = model4
    Q = rest_configuration(c, THETA)
    Q[c.n_flex + c.n:] = [0.05, -0.01, 0.02, 0.003]          # a deflected configuration
    H11, H12, H21, H22 = _link_blocks(c, Q)
    Kw = np.diag(c.K_w)
    Ks = np.diag([j.ks for j in c.params.joints])
    Jinv = np.diag([1 / j.J for j in c.params.joints])
    D = np.diag(c.D[c.n_flex + c.n:])
    Z = np.zeros
    A_spec = np.block([
        [Z((6, 6)), np.eye(6)],
        [np.block([[-H22 @ Kw, H21 @ Ks], [H12 @ Kw, -(Jinv + H11) @ Ks]]),
         np.block([[-H22 @ D, Z((4, 2))], [H12 @ D, Z((2, 2))]])]])
    B_spec = np.vstack([Z((10, 2)), Jinv])
    A, B = fast_subsystem(c, Q)
    np.testing.assert_allclose(A, A_spec, rtol=1e-10, atol=1e-9 * np.abs(A_spec).max())
    np.testing.assert_allclose(B, B_spec, rtol=1e-10, atol=1e-12)


def test_fast_subsystem_with_rigid_joints_acts_on_q_alone(model3):
    """Model III: e = q; q_dd = -H22 Kw q - H22 D q_dot + H21 tau."""
    c = model3
    coords = elastic_coordinates(c)
    assert coords.n_e == c.n * c.n_modes == 4
    Q = rest_configuration(c, THETA)
    _, _, H21, H22 = _link_blocks(c, Q)
    A, B = fast_subsystem(c, Q)
    Kw, D = np.diag(c.K_w), np.diag(c.D[c.n:])
    np.testing.assert_allclose(A[4:, :4], -H22 @ Kw, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(A[4:, 4:], -H22 @ D, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(B[4:], H21, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("name", ["model4", "model3"])
def test_fast_spectrum_is_the_elastic_spectrum_of_the_full_linearisation(name, request):
    """The full linearisation = the fast subsystem plus n double integrators (rigid modes)."""
    c = request.getfixturevalue(name)
    Q = rest_configuration(c, THETA)
    fast = np.sort_complex(np.linalg.eigvals(fast_subsystem(c, Q)[0]))
    full = np.linalg.eigvals(full_linearization(c, Q)[0])
    rigid = np.abs(full) < 1e-3      # double zeros of a Jordan block come out near 1e-7
    assert rigid.sum() == 2 * c.n
    np.testing.assert_allclose(fast, np.sort_complex(full[~rigid]), rtol=1e-8)


def test_full_linearization_matches_chain_linearize(model4):
    Q = rest_configuration(model4, THETA)
    A, B = full_linearization(model4, Q)
    np.testing.assert_allclose(A, model4.linearize(Q), rtol=1e-12, atol=1e-12)
    M = model4.mass_matrix(Q)
    np.testing.assert_allclose(M @ B[model4.n_dof:], model4.B, atol=1e-12)


@pytest.mark.parametrize("name", ["model4", "model3"])
def test_designed_fast_loop_is_stable(name, request, quintic):
    c = request.getfixturevalue(name)
    ctl = CompositeSP(c, quintic)
    n_z = 2 * elastic_coordinates(c).n_e
    assert ctl.K_f.shape == (c.n, n_z)
    assert np.all(ctl.fast_eigs.real < 0)
    # the LQR moves the fast loop: its slowest elastic mode gets more damping
    A, _ = fast_subsystem(c, rest_configuration(c, quintic.thetaf))
    open_loop = np.linalg.eigvals(A)
    slow_mode = lambda e: e[np.argmin(np.abs(e))]  # noqa: E731
    assert slow_mode(ctl.fast_eigs[-1]).real < slow_mode(open_loop).real
    # and so is the linearised composite loop (slow and fast parts together)
    assert np.all(np.linalg.eigvals(ctl.closed_loop_matrix()).real < 0)


def test_scheduled_gains_along_the_trajectory(model4, quintic):
    ctl = CompositeSP(model4, quintic, schedule="trajectory", schedule_points=5)
    assert ctl.gains.shape == (5, 2, 12)
    assert np.all(ctl.fast_eigs.real < 0)
    np.testing.assert_allclose(ctl.gain_at(0.0), ctl.gains[0])
    np.testing.assert_allclose(ctl.gain_at(0.25), 0.5 * (ctl.gains[0] + ctl.gains[1]))
    np.testing.assert_allclose(ctl.gain_at(10.0), ctl.gains[-1])
    # theta_2 goes from 0 to pi/6: the gains change, but not by much
    assert 0 < np.abs(ctl.gains[0] - ctl.gains[-1]).max() < 0.5 * np.abs(ctl.gains[-1]).max()


def test_lqr_that_cannot_stabilise_is_a_config_error():
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(ConfigError) as err:
        lqr_gain(A, B, np.zeros((2, 2)), np.eye(1))     # the double integrator unweighted
    assert err.value.field == "controller.Q"
    K, eigs = lqr_gain(A, B, np.eye(2), np.eye(1))
    np.testing.assert_allclose(K, [[1.0, np.sqrt(3.0)]], rtol=1e-8)  # textbook result
    assert np.all(eigs.real < 0)


def test_composite_defaults_are_spec_section_7(model4, quintic):
    """With no options, tau = tau_s (eq 106) - K_f [q - q_bar, delta - delta_bar, q_dot,
    delta_dot], q_bar and delta_bar the quasi-steady state of the reference acceleration."""
    ctl = CompositeSP(model4, quintic)
    rng = np.random.default_rng(3)
    for t in (0.3, 1.1, 1.9, 3.0):
        x = np.zeros(model4.n_state)
        x[:2 * model4.n_dof] = 0.05 * rng.standard_normal(2 * model4.n_dof)
        pos, vel, acc = quintic(np.array([t]))
        e_bar = ctl.slow.quasi_static(pos[0], vel[0], acc[0]) if t < 2.0 else 0.0
        Q, Qd = x[:model4.n_dof], x[model4.n_dof:2 * model4.n_dof]
        th, thd = Q[model4.i_theta], Qd[model4.i_theta]
        Mr, _ = ctl.slow.inertia(th)
        tau_s = Mr @ (acc[0] + 5.0 * (pos[0] - th) + 2.0 * (vel[0] - thd))
        z = np.concatenate([ctl.coords.S @ Q - e_bar, ctl.coords.S @ Qd])
        np.testing.assert_allclose(ctl.feedback(t, x), tau_s - ctl.K_f @ z, rtol=1e-6,
                                   atol=1e-9)
