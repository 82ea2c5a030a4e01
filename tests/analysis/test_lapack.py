"""flexrun.analysis._lapack makes the wrappers' LAPACK calls: the same numbers bit for
bit, and the wrappers' errors and warnings where the fast path does not go."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.linalg

from flexrun.analysis import _lapack


def _same(a, b):
    return np.array_equal(a, b) and a.shape == b.shape and a.dtype == b.dtype


def _matrices(rng, count=200):
    for _ in range(count):
        m = int(rng.integers(1, 20))
        k = int(rng.integers(1, m + 1))
        W = rng.normal(size=(m, k)) * 10.0 ** rng.integers(-8, 8)
        if k > 1 and rng.random() < 0.3:            # rank-deficient blocks
            W[:, -1] = W[:, 0] * rng.normal()
        yield W


def test_orth_columns_are_numpys_svd():
    rng = np.random.default_rng(1)
    for W in _matrices(rng):
        for tol in (0.0, 1e-9 * np.abs(W).max(), 1e300):
            U, s, _ = np.linalg.svd(W, full_matrices=False)
            assert _same(_lapack.orth_columns(W, tol), U[:, s > tol])
            Wt = W.T                                    # a non-contiguous view
            U, s, _ = np.linalg.svd(Wt, full_matrices=False)
            assert _same(_lapack.orth_columns(Wt, tol), U[:, s > tol])


def test_norm2_is_numpys():
    rng = np.random.default_rng(2)
    for W in _matrices(rng):
        assert _lapack.norm2(W) == np.linalg.norm(W, 2)
        assert _lapack.norm2(W.T) == np.linalg.norm(W.T, 2)


def test_lu_is_scipys():
    rng = np.random.default_rng(3)
    for _ in range(200):
        n = int(rng.integers(1, 33))
        M = rng.normal(size=(n, n)) + 1j * rng.normal(size=(n, n)) * rng.random()
        b = (rng.normal(size=n) + 0j) * 10.0 ** rng.integers(-5, 5)
        ref = scipy.linalg.lu_factor(M, check_finite=False)
        got = _lapack.lu_factor(M)
        assert _same(got[0], ref[0]) and _same(got[1], ref[1])
        x_ref = scipy.linalg.lu_solve(ref, b, check_finite=False)
        x = _lapack.lu_solve(got, b)
        assert _same(x, x_ref)
        assert _same(_lapack.lu_solve(got, x), scipy.linalg.lu_solve(ref, x_ref,
                                                                     check_finite=False))


def test_non_finite_input_raises_numpys_error_without_other_warnings():
    W = np.full((4, 2), np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(np.linalg.LinAlgError):
            _lapack.orth_columns(W, 0.0)
        with pytest.raises(np.linalg.LinAlgError):
            _lapack.norm2(W)


def test_a_singular_factorisation_warns_as_scipy_does():
    M = np.zeros((3, 3), complex)
    with pytest.warns(scipy.linalg.LinAlgWarning):
        ref = scipy.linalg.lu_factor(M, check_finite=False)
    with pytest.warns(scipy.linalg.LinAlgWarning):
        got = _lapack.lu_factor(M)
    assert _same(got[0], ref[0]) and _same(got[1], ref[1])
