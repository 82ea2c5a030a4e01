"""The rigid-arm model, the quasi-steady deflection (eqs 101-102) and the precomputed reference."""

import numpy as np
import pytest

from flexrun.controllers.linear import elastic_coordinates, rest_configuration
from flexrun.controllers.reference import Reference
from flexrun.controllers.slow import SlowModel

THETA = np.array([0.4, 0.9])
THETA_DOT = np.array([0.7, -1.1])
THETA_DD = np.array([1.5, -2.0])


@pytest.mark.parametrize("name", ["model4", "model3"])
def test_rigid_inertia_is_the_projection_on_rigid_motion(name, request):
    """M_r = T_theta^T M T_theta: rotors of flexible joints turn with their links."""
    c = request.getfixturevalue(name)
    slow = SlowModel(c)
    Mr, f1 = slow.inertia(THETA)
    T = elastic_coordinates(c).T_theta
    np.testing.assert_allclose(Mr, T.T @ c.mass_matrix(rest_configuration(c, THETA)) @ T,
                               rtol=1e-12)
    assert np.all(f1 == 0)
    np.testing.assert_allclose(Mr, Mr.T, rtol=1e-12)
    assert np.all(np.linalg.eigvalsh(Mr) > 0)


def test_velocity_terms_are_the_rigid_arm_coriolis_terms(model4):
    """f1 is quadratic in theta_dot and does no work on the rigid motion (skew form)."""
    slow = SlowModel(model4)
    _, f1 = slow.inertia(THETA, THETA_DOT)
    _, f2 = slow.inertia(THETA, 2 * THETA_DOT)
    np.testing.assert_allclose(f2, 4 * f1, rtol=1e-12)
    # power balance of the rigid arm: d/dt (1/2 w^T M_r w) = w^T (M_r a + f1)
    # only if w^T f1 = 1/2 w^T dM_r/dt w; check that identity numerically
    eps = 1e-6
    Mp, _ = slow.inertia(THETA + eps * THETA_DOT)
    Mm, _ = slow.inertia(THETA - eps * THETA_DOT)
    Mdot = (Mp - Mm) / (2 * eps)
    assert THETA_DOT @ f1 == pytest.approx(0.5 * THETA_DOT @ Mdot @ THETA_DOT, rel=1e-6)


def test_quasi_static_deflection_is_eqs_101_102(model4):
    """xi_delta = Ks~^-1 (tau - J theta_dd); xi_q = Kw~^-1 H22^-1 (-H21 f1 - H22 f2 +
    H21 (tau - J theta_dd)), with tau the slow torque that gives theta_dd (eq 103)."""
    c = model4
    slow = SlowModel(c)
    M, h = slow.mass_bias(THETA, THETA_DOT)
    link = np.concatenate([c.i_theta, np.arange(c.n_flex + c.n, c.n_dof)])
    H = np.linalg.inv(M[np.ix_(link, link)])
    H21, H22 = H[2:, :2], H[2:, 2:]
    f1, f2 = h[c.i_theta], h[c.n_flex + c.n:]
    J = np.array([j.J for j in c.params.joints])
    Ks = np.array([j.ks for j in c.params.joints])
    Mr, _ = slow.inertia(THETA)
    tau = Mr @ THETA_DD + f1                      # slow subsystem (eq 103) solved for tau
    delta_bar = (tau - J * THETA_DD) / Ks
    q_bar = np.linalg.solve(H22, -H21 @ f1 - H22 @ f2 + H21 @ (tau - J * THETA_DD)) / c.K_w
    e = slow.quasi_static(THETA, THETA_DOT, THETA_DD)
    np.testing.assert_allclose(e[:4], q_bar, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(e[4:], delta_bar, rtol=1e-9, atol=1e-12)


def test_quasi_static_deflection_holds_the_equations_of_motion(model3):
    """With q = q_bar and q_dd = q_dot = 0, the modal rows of the EoM balance (to first
    order in the deflection) for a rigid-joint arm too."""
    c = model3
    slow = SlowModel(c)
    th_dd = 1e-3 * THETA_DD                       # small, so second-order terms vanish
    q_bar = slow.quasi_static(THETA, 0 * THETA, th_dd)
    Q = rest_configuration(c, THETA)
    Q[c.n:] = q_bar
    Qdd = np.zeros(c.n_dof)
    Qdd[c.i_theta] = th_dd
    resid = (c.mass_matrix(Q) @ Qdd + c.K @ Q)[c.n:]
    assert np.abs(resid).max() < 1e-4 * np.abs(c.K_w * q_bar).max()


def test_reference_matches_the_quintic_and_its_derivatives(model4, quintic):
    ref = Reference(quintic, SlowModel(model4))
    for t in (-0.1, 0.0, 0.3, 1.0, 1.7, 2.0, 3.0):
        want = quintic(np.array([t]))
        for got, w in zip(ref.theta(t), want, strict=True):
            np.testing.assert_allclose(got, w[0], rtol=1e-12, atol=1e-14)
    h = 1e-5
    for t in (0.2, 1.1, 1.9):
        fd = (quintic(np.array([t + h]))[2] - quintic(np.array([t - h]))[2])[0] / (2 * h)
        np.testing.assert_allclose(ref.jerk(t), fd, rtol=1e-6)
    np.testing.assert_allclose(ref.theta_final, quintic.thetaf)


def test_reference_deflection_table(model4, quintic):
    slow = SlowModel(model4)
    ref = Reference(quintic, slow)
    ne = ref.n_e
    assert ne == 6
    assert np.all(ref.elastic(-0.01) == 0) and np.all(ref.elastic(2.0) == 0)
    assert np.all(ref.elastic(4.0) == 0)
    for t in (0.1234, 0.77, 1.5):
        e = ref.elastic(t)
        pos, vel, acc = quintic(np.array([t]))
        exact = slow.quasi_static(pos[0], vel[0], acc[0])
        np.testing.assert_allclose(e[:ne], exact, rtol=1e-5, atol=1e-8 * np.abs(exact).max())
        h = 1e-4
        pp = [slow.quasi_static(*(a[0] for a in quintic(np.array([s])))) for s in (t - h, t + h)]
        np.testing.assert_allclose(e[ne:2 * ne], (pp[1] - pp[0]) / (2 * h), rtol=1e-4,
                                   atol=1e-6 * np.abs(e[ne:2 * ne]).max())


def test_slow_control_kernel_is_eq_106_and_the_commanded_manifold(model4, quintic):
    """The per-step kernel against the same quantities from SlowModel (numpy), compiled and
    pure Python."""
    from flexrun.controllers import _kernels as ck

    c = model4
    slow = SlowModel(c)
    x = c.pack(theta=THETA, theta_dot=THETA_DOT, alpha=THETA + 0.01,
               q=[[0.02, 0.001], [0.003, 0.0]])
    Q, Qd = ck.rest_state(x, c.n_dof, c.n_flex + c.n)
    M, h = slow.mass_bias(THETA, THETA_DOT)
    pos, vel, acc = (np.array(a) for a in ([0.5, 0.8], [0.3, -0.2], [1.0, 2.0]))
    jerk = np.array([3.0, -1.0])
    Kps, Kvs = np.diag([5.0, 4.0]), np.array([[2.0, 0.1], [0.0, 3.0]])
    v = acc + Kps @ (pos - THETA) + Kvs @ (vel - THETA_DOT)
    v_dot = jerk + Kps @ (vel - THETA_DOT) + Kvs @ (acc - v)
    Mr, f1 = slow.inertia(THETA, THETA_DOT)
    want = (Mr @ v + f1, slow.quasi_static(THETA, THETA_DOT, v),
            slow.deflection(M, 0 * h, v_dot))
    args = (x, M, h, 0 * h, pos, vel, acc, jerk, Kps, Kvs, slow.J_flex, slow.S_def, c.n_flex,
            c.n_dof, True, False)
    for fn in (ck.slow_control, ck.kernels.slow_control):
        for got, w in zip(fn(*args), want, strict=True):
            np.testing.assert_allclose(got, w, rtol=1e-12, atol=1e-14)
