"""The partitioned equations of prescribed joint motion (flexrun.models.prescribed): the
driving torque put back into the unconstrained equations gives the prescribed acceleration
and the same free accelerations, for every kinematics, with gravity, on mixed chains; the
compiled kernels equal the Python ones; with nothing prescribed they are the chain's own
right-hand side bit for bit (one force kernel, ``forces_into``, serves both)."""

import numpy as np
import pytest
from physics_cases import random_state, three_link_mixed

from flexrun.models import prescribed
from flexrun.models._jit import kernels as chain_kernels
from flexrun.models.chain import Chain, ChainParams, Joint, Link, Payload
from flexrun.models.prescribed import kernels, prescription


def _chain(base: Chain, kinematics: str, gravity=(0.0, 0.0)) -> Chain:
    return Chain(type(base.params)(**{**base.params.__dict__, "kinematics": kinematics,
                                      "gravity": gravity}))


def _rigid_ends(n_modes: int = 2) -> Chain:
    """Three links, joints rigid / flexible / rigid (two prescribed joints apart)."""
    links = (Link(0.5, 0.2, 2.0, (0.01,)), Link(0.4, 0.2, 1.5, (0.01,)),
             Link(0.3, 0.2, 1.0, (0.01,)))
    joints = (Joint(False, 0.02), Joint(True, 0.01, 5.0, 60.0, hub_mass=0.05),
              Joint(False, 0.005, hub_mass=0.05))
    return Chain(ChainParams(links, joints, Payload(0.05, 0.001), n_modes=n_modes))


CASES = [(three_link_mixed(n_modes=2), (1,)), (_rigid_ends(), (0, 2))]


def _state(chain, seed):
    Q, Qd = random_state(chain, seed, scale=0.2)
    Q[chain.n_flex + chain.n:] *= 0.01      # small deflection: "second"'s M stays positive
    x = np.zeros(chain.n_state)
    x[:chain.n_dof] = Q
    x[chain.n_dof:2 * chain.n_dof] = Qd
    return x


@pytest.mark.parametrize("kinematics", ["linear", "second", "exact"])
@pytest.mark.parametrize("gravity", [(0.0, 0.0), (0.0, -9.81)], ids=["g0", "g"])
@pytest.mark.parametrize("case", range(len(CASES)), ids=["mixed-joint2", "joints1and3"])
def test_driving_torque_closes_the_unconstrained_equations(kinematics, gravity, case):
    base, joints = CASES[case]
    chain = _chain(base, kinematics, gravity)
    P = chain.kernel_params
    pi = prescription(P, joints)
    rng = np.random.default_rng(case)
    for seed in range(3):
        x = _state(chain, seed)
        m = len(joints)
        pv = rng.normal(size=3 * m)
        tau = rng.normal(size=chain.n) * 0.1
        tau[list(joints)] = 0.0
        dx, drive = kernels.prescribed_rhs(x, tau, P, pi, pv)
        # the prescribed values replace the state's
        xk = x.copy()
        idx = chain.i_theta[list(joints)]
        xk[idx] = pv[:m]
        xk[chain.n_dof + idx] = pv[m:2 * m]
        full_tau = tau.copy()
        full_tau[list(joints)] = drive
        full = chain.rhs(xk, full_tau)
        nd = chain.n_dof
        acc = full[nd:2 * nd]
        np.testing.assert_allclose(acc[idx], pv[2 * m:], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(dx[:2 * nd], full[:2 * nd], rtol=1e-9, atol=1e-9)
        # the input power includes the driving torque on the prescribed rate
        np.testing.assert_allclose(dx[2 * nd:], full[2 * nd:], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("kinematics", ["linear", "exact"])
def test_compiled_equals_python(kinematics):
    chain = _chain(three_link_mixed(n_modes=2), kinematics, (0.0, -9.81))
    P = chain.kernel_params
    pi = prescription(P, (1,))
    x = _state(chain, 4)
    tau = np.array([0.1, 0.0, -0.05])
    pv = np.array([0.3, -0.7, 2.0])
    dx_c, d_c = kernels.prescribed_rhs(x, tau, P, pi, pv)
    dx_p, d_p = prescribed.prescribed_rhs(x, tau, P, pi, pv)
    np.testing.assert_allclose(dx_c, dx_p, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(d_c, d_p, rtol=1e-12, atol=1e-12)


def test_prescription_lists_the_free_coordinates():
    chain = _rigid_ends()
    pi = prescription(chain.kernel_params, (0, 2))
    m = int(pi[0])
    assert m == 2 and list(pi[1 + m:1 + 2 * m]) == [0, 2]
    k_int, free = pi[1:1 + m], pi[1 + 2 * m:]
    nk = chain.n * (1 + chain.n_modes)
    assert sorted([*k_int, *free]) == list(range(nk))    # the kinematic block, once each


@pytest.mark.parametrize("kinematics", ["linear", "exact"])
@pytest.mark.parametrize("case", range(len(CASES)), ids=["mixed-joint2", "joints1and3"])
def test_nothing_prescribed_is_the_chain_rhs_bit_for_bit(kinematics, case):
    chain = _chain(CASES[case][0], kinematics, (0.0, -9.81))
    P = chain.kernel_params
    pi = prescription(P, ())
    rng = np.random.default_rng(7)
    for seed in range(3):
        x = _state(chain, seed)
        tau = rng.normal(size=chain.n) * 0.1
        dx, drive = kernels.prescribed_rhs(x, tau, P, pi, np.empty(0))
        assert drive.shape == (0,)
        np.testing.assert_array_equal(dx, chain_kernels.rhs(x, tau, P))
