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
