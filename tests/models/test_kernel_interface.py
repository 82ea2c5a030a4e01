"""The compiled interface functions (rhs, one RK4 step, held step, outputs, Cholesky) against
the uncompiled reference, and the layout helpers the kernels rely on."""

import numpy as np
import pytest
from physics_cases import preset_chain, random_state, three_link_mixed

from flexrun.models import _kernels
from flexrun.models._jit import JIT_ENABLED, kernels
from flexrun.simulation.inputs import bang_bang

needs_jit = pytest.mark.skipif(not JIT_ENABLED, reason="numba not available")

CHAINS = {"II": lambda: preset_chain("II"), "IV": lambda: preset_chain("IV"),
          "three-link": lambda: three_link_mixed(2)}


def _state(chain, seed):
    Q, Qd = random_state(chain, seed)
    x = chain.pack()
    x[:chain.n_dof], x[chain.n_dof:2 * chain.n_dof] = Q, Qd
    x[-2:] = (0.3, 0.1)         # work states ride along unchanged in the derivative
    return x


@needs_jit
@pytest.mark.parametrize("name", list(CHAINS))
def test_rhs_steps_and_outputs_equal_reference(name):
    chain = CHAINS[name]()
    P = chain.kernel_params
    inp = bang_bang(chain.n, 0.2, 0.5).packed()
    x = _state(chain, 5)
    tau = np.linspace(-0.2, 0.3, chain.n)
    scale = np.abs(_kernels.rhs(x, tau, P)).max()
    np.testing.assert_allclose(kernels.rhs(x, tau, P), _kernels.rhs(x, tau, P),
                               rtol=0, atol=1e-12 * scale)
    for fast, ref in [(kernels.rk4_step(x, 0.24, 1e-3, P, inp, 1e-9),
                       _kernels.rk4_step(x, 0.24, 1e-3, P, inp, 1e-9)),
                      ((kernels.rk4_step_held(x, 1e-3, tau, P),),
                       (_kernels.rk4_step_held(x, 1e-3, tau, P),))]:
        for f, r in zip(fast, ref, strict=True):
            np.testing.assert_allclose(f, r, rtol=0, atol=1e-12 * np.abs(r).max())
    X = np.stack([x, _state(chain, 6)])
    for f, r in zip(kernels.sample_outputs(X, P), _kernels.sample_outputs(X, P), strict=True):
        np.testing.assert_allclose(f, r, rtol=1e-13, atol=0)


def test_rhs_is_consistent_with_mass_matrix_and_bias():
    """Q_dd from rhs solves M Q_dd = B tau - K Q - D Q_dot - h (both paths of the interface)."""
    chain = three_link_mixed(2)
    P = chain.kernel_params
    x = _state(chain, 7)
    nd = chain.n_dof
    tau = np.array([0.1, -0.2, 0.05])
    for k in (kernels, _kernels):
        M, h = k.mass_bias(x[:nd], x[nd:2 * nd], P)
        np.testing.assert_array_equal(M, M.T)
        Qdd = k.rhs(x, tau, P)[nd:2 * nd]
        F = chain.B @ tau - chain.K @ x[:nd] - chain.D * x[nd:2 * nd] - h
        np.testing.assert_allclose(M @ Qdd, F, rtol=0, atol=1e-11 * np.abs(F).max())
        dx = k.rhs(x, tau, P)
        np.testing.assert_array_equal(dx[:nd], x[nd:2 * nd])
        assert dx[2 * nd] == pytest.approx((chain.B @ tau) @ x[nd:2 * nd], rel=1e-14)
        assert dx[2 * nd + 1] == pytest.approx(x[nd:2 * nd] @ (chain.D * x[nd:2 * nd]),
                                               rel=1e-14)


def test_cholesky_solves_and_flags_indefinite():
    rng = np.random.default_rng(2)
    A = rng.normal(size=(7, 7))
    M = A @ A.T + 7 * np.eye(7)
    b = rng.normal(size=7)
    for k in (kernels, _kernels):
        np.testing.assert_allclose(k.chol_solve(M, b), np.linalg.solve(M, b), rtol=1e-12)
        assert np.all(np.isnan(k.chol_solve(M - 30 * np.eye(7), b)))


def test_layout_blocks_do_not_overlap():
    fields = _kernels.Layout._fields
    for n, nm, nf in [(1, 1, 0), (2, 2, 2), (3, 3, 1), (5, 6, 5)]:
        for kin, ne, npe in [(0, 0, 0), (1, 0, 0), (2, 1, 14), (2, 2, 8)]:
            L = _kernels._layout(n, nm, nf, kin, ne, npe)
            nk, nd, nx = L.nk, L.nd, L.nx
            assert (nk, nd, nx) == (n * (1 + nm), n * (1 + nm) + nf,
                                    2 * (n * (1 + nm) + nf) + 2)
            k = 2 + nm
            ng = ne * npe
            bx = 2 + ng * (2 + 3 * nm) + npe * npe if kin == 2 else 0
            assert L.bx == bx
            prm = fields[fields.index("o_len"):fields.index("o_kv") + 1]
            prm_sizes = [n, n * nm, n * nm, n * k * k, n + 1, 1, nd * nd, nd, nd * n, 2, 1,
                         n * 3 * nm * nm if kin == 1 else 0, n * bx]
            assert list(np.diff([getattr(L, f) for f in prm])) == prm_sizes
            wf = fields[fields.index("w_m"):fields.index("w_size") + 1]
            extra = {0: 0, 1: 6 * nk + 3 * nm,
                     2: 13 * ng + 2 * ng * nm + 9 * nm + nm * nm + nk}[kin]
            wf_sizes = [nd * nd, nd, nd, nd, nm, 2 * nm, 2 * k, 6 * nk, 6 * nx, n, nd, 1, nd,
                        extra]
            assert list(np.diff([getattr(L, f) for f in wf])) == wf_sizes
            assert (L.i_perm, L.i_kptr, L.i_kcol) == (0, nd, 2 * nd + 1)
