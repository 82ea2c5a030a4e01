"""The mode eigenvalues of :func:`flexrun.models.modes.link_modes` (the grid's terms cached,
the bisection in Python floats) are those of the numpy-scalar code it replaced, bit for
bit, on thousands of links and tip bodies and over a payload sweep."""

from __future__ import annotations

import numpy as np
import pytest

from flexrun.models import modes
from flexrun.models.modes import TipBody, link_modes


def _bisect(a, b, fa, mu, sigma, iota):
    """The scalar bisection the refinement replaced (flexrun 0.x ``modes._bisect``)."""
    for _ in range(200):
        m = 0.5 * (a + b)
        if m <= a or m >= b:
            break
        fm = modes._det(m, mu, sigma, iota)
        if fm == 0.0:
            return m
        if np.sign(fm) == np.sign(fa):
            a, fa = m, fm
        else:
            b = m
    return 0.5 * (a + b)


def _brackets(mu, sigma, iota, n_modes):
    """The grid scan as it was: :func:`modes._det` on the whole grid."""
    lam_max = np.pi * (n_modes + 2) + 10.0
    count = int(np.ceil((lam_max - 1e-3) / 0.01)) + 2
    grid = np.cumsum(np.concatenate([[1e-3], np.full(count, 0.01)]))
    grid = grid[:np.searchsorted(grid, lam_max, side="left") + 1]
    d = modes._det(grid, mu, sigma, iota)
    change = np.nonzero((d[1:] == 0.0) | (np.sign(d[1:]) != np.sign(d[:-1])))[0]
    return [(grid[k], grid[k + 1], d[k], d[k + 1]) for k in change[:n_modes]]


def _scalar_modes(length, rho, EI, n_modes, tip):
    """``(beta, gamma)`` as the numpy-scalar code computed them, one root at a time."""
    m = rho * length
    mu, sigma, iota = tip.mass / m, tip.first_moment / (m * length), tip.inertia / (m * length**2)
    brackets = _brackets(mu, sigma, iota, n_modes)
    assert [tuple(map(float, b)) for b in brackets] == [
        tuple(map(float, b)) for b in modes._brackets(mu, sigma, iota, n_modes)]
    roots = [b if db == 0.0 else _bisect(a, b, da, mu, sigma, iota)
             for a, b, da, db in brackets]
    lam = np.array(roots[:n_modes])
    gamma = np.empty(n_modes)
    for j, lj in enumerate(lam):
        R = modes._rows(lj, mu, sigma, iota)
        k = 0 if abs(R[0, 1]) >= abs(R[1, 1]) else 1
        gamma[j] = -R[k, 0] / R[k, 1]
    return lam / length, gamma


def _random_links(n: int, seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        length = float(rng.uniform(0.1, 2.0))
        rho = float(10 ** rng.uniform(-1, 1.5))
        EI = float(10 ** rng.uniform(-1, 3))
        m = rho * length
        kind = rng.integers(4)
        mass = 0.0 if kind == 0 else float(m * 10 ** rng.uniform(-3, 1.5))
        first = 0.0 if kind < 2 else float(mass * length * rng.uniform(-0.3, 0.3))
        inertia = 0.0 if kind < 3 else float(mass * length**2 * 10 ** rng.uniform(-4, 0))
        yield length, rho, EI, int(rng.integers(1, 7)), TipBody(mass, first, inertia)


def test_the_roots_and_shapes_equal_scalar_bisection_bit_for_bit():
    checked = 0
    for length, rho, EI, nm, tip in _random_links(700, seed=23):
        beta, gamma = _scalar_modes(length, rho, EI, nm, tip)
        got = link_modes(length, rho, EI, nm, tip)
        assert np.array_equal(got.beta, beta), (length, rho, EI, nm, tip)
        assert np.array_equal(got.gamma, gamma), (length, rho, EI, nm, tip)
        checked += nm
    assert checked > 2000


@pytest.mark.parametrize("mass", np.linspace(0.0, 0.5, 41))
def test_the_paper_links_over_a_payload_sweep_equal_scalar_bisection(mass):
    """Model III's links (docs/model.md) with the payloads a sweep gives them."""
    for length, rho, EI in ((0.5, 1.0, 10.0), (0.3, 0.8, 4.0)):
        tip = TipBody(float(mass), 0.0, float(mass) * 1e-4)
        for nm in (1, 2, 3, 5):
            beta, gamma = _scalar_modes(length, rho, EI, nm, tip)
            got = link_modes(length, rho, EI, nm, tip)
            assert np.array_equal(got.beta, beta) and np.array_equal(got.gamma, gamma)


def test_the_determinant_in_python_floats_is_numpys_bit_for_bit():
    rng = np.random.default_rng(7)
    lam = np.concatenate([rng.uniform(1e-3, 40.0, 4000), rng.uniform(1.0, 5.0, 4000)])
    for mu, sigma, iota in ((0.0, 0.0, 0.0), (0.3, 0.01, 1e-4), (12.0, -0.25, 0.4)):
        scalar = [modes._det(x, mu, sigma, iota) for x in lam]
        assert [modes._det_at(float(x), mu, sigma, iota) for x in lam] == scalar


def test_sign_is_numpys():
    for v in (0.0, -0.0, 1e-300, -2.5, np.inf, -np.inf, np.nan):
        assert np.array_equal(modes._sign(v), np.sign(v), equal_nan=True)
