"""The planner's compiled quadrature (flexrun.controllers._plan_kernels) gives numpy's
einsum over the block-structured inputs bit for bit, and the planner's plan is the one the
einsum gives."""

from __future__ import annotations

import numpy as np
import pytest

from flexrun.controllers import _plan_kernels, planning
from flexrun.models._compile import marked


def _einsum(kern, vb, phi2):
    n, m = vb.shape[1], phi2.shape[1]
    inputs = np.zeros((len(phi2), n, n * m))
    for i in range(n):
        inputs[:, i, i * m:(i + 1) * m] = phi2
    return np.einsum("sm,mn,snk->mk", kern, vb, inputs)


def _case(rng, S, M, n, m, zeros_at_ends=True):
    lam = -rng.uniform(0.0, 5.0, M) + 1j * rng.uniform(-300.0, 300.0, M)
    t = np.linspace(0.0, rng.uniform(0.5, 4.0), S)
    w = rng.uniform(0.1, 1.0, S)
    kern = np.exp(np.outer(t[-1] - t, lam)) * w[:, None]
    vb = rng.normal(size=(M, n)) + 1j * rng.normal(size=(M, n))
    vb *= 10.0 ** rng.integers(-6, 6, size=(M, n))
    phi2 = rng.normal(size=(S, m)) * 10.0 ** rng.integers(-3, 4, size=m)
    if zeros_at_ends:                   # the basis' accelerations vanish at both ends
        phi2[0] = phi2[-1] = 0.0
    return kern, vb, phi2


@pytest.mark.parametrize("n,m", [(1, 1), (1, 8), (2, 1), (2, 4), (2, 8), (3, 5), (4, 8),
                                 (6, 3)])
def test_final_sums_are_numpys_einsum_bit_for_bit(n, m):
    rng = np.random.default_rng(100 * n + m)
    for S in (3, 5, 101, 5001, 10001):
        M = int(rng.integers(2, 25))
        kern, vb, phi2 = _case(rng, S, M, n, m, zeros_at_ends=S % 2 == 1)
        out = np.empty((M, n * m), complex)
        _plan_kernels.kernels.final_sums(kern, vb, phi2, out)
        ref = _einsum(kern, vb, phi2)
        assert np.array_equal(out.real, ref.real) and np.array_equal(out.imag, ref.imag), (
            S, M, n, m, np.max(np.abs(out - ref)))


def test_the_python_kernel_is_the_compiled_one():
    """FLEXRUN_JIT=0 runs the Python function: the same sums (a short grid)."""
    rng = np.random.default_rng(7)
    kern, vb, phi2 = _case(rng, 41, 8, 2, 8)
    a = np.empty((8, 16), complex)
    b = np.empty((8, 16), complex)
    _plan_kernels.final_sums(kern, vb, phi2, a)
    _plan_kernels.kernels.final_sums(kern, vb, phi2, b)
    assert np.array_equal(a, b)
    assert np.array_equal(a, _einsum(kern, vb, phi2))


def test_non_finite_terms_take_the_einsum():
    rng = np.random.default_rng(3)
    kern, vb, phi2 = _case(rng, 21, 4, 2, 3)
    kern[5, 1] = np.inf
    with np.errstate(invalid="ignore"):
        got = planning._quadrature(kern, vb, phi2)
        ref = _einsum(kern, vb, phi2)
    assert np.array_equal(got, ref, equal_nan=True)
    assert np.isnan(got).any()


def test_every_function_is_a_marked_kernel():
    assert marked(_plan_kernels, "kernel") == ("final_sums",)
    if _plan_kernels.kernels is not _plan_kernels:        # numba present and on
        assert hasattr(_plan_kernels.kernels.final_sums, "py_func")


def _einsum_sensitivity(chain, theta_f, t_half, phi2):
    """The first Jacobian's final states the einsum way (the planner before the kernel)."""
    lay = planning._Layout(chain)
    M0, A, _, _ = planning._clamped_modes(chain, lay, theta_f)
    iq = lay.i_q
    nq = len(iq)
    Bu = np.zeros((2 * nq, lay.n))
    Bu[nq:] = -np.linalg.solve(M0[np.ix_(iq, iq)], M0[np.ix_(iq, lay.i_theta)])
    lam, V = np.linalg.eig(A)
    Vi_B = np.linalg.solve(V, Bu.astype(complex))
    kern = (np.exp(np.outer(t_half[-1] - t_half, lam))
            * planning._simpson_weights(t_half)[:, None])
    return np.real(V @ _einsum(kern, Vi_B, phi2))


@pytest.mark.parametrize("chain_name", ["model4", "model3"])
def test_the_planners_sensitivity_is_the_einsums(chain_name, request, quintic):
    chain = request.getfixturevalue(chain_name)
    T, m = quintic.t_d + 0.5, 8
    t_half = np.linspace(0.0, T, 2 * 2500 + 1)
    phi2 = planning.path_basis(m, t_half / T)[2] / T**2
    theta_f = np.asarray(quintic(np.array([T]))[0][0], float)
    X, _, _ = planning._final_sensitivity(chain, planning._Layout(chain), theta_f, t_half,
                                          phi2)
    assert np.array_equal(X, _einsum_sensitivity(chain, theta_f, t_half, phi2))


def test_a_planned_composite_builds_no_reference_table(model4, quintic, monkeypatch):
    """With path = "rest-to-rest" the slow part tracks the plan: the table along the
    reference (TrackingController's Reference) is not made; with the reference it is."""
    from flexrun.controllers import reference, tracking
    from flexrun.controllers.composite import CompositeSP

    made = []

    class Counting(reference.Reference):
        def __init__(self, *args, **kwargs):
            made.append(1)
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(tracking, "Reference", Counting)
    planned = CompositeSP(model4, quintic, path="rest-to-rest", path_modes=2)
    assert isinstance(planned.ref, reference.PlannedReference) and made == []
    tracked = CompositeSP(model4, quintic)
    assert isinstance(tracked.ref, Counting) and made == [1]
