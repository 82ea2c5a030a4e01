"""The RK4 step limit decided by the polynomial |R(h u)|^2 - (1 + 1e-12)^2 where it is far
from zero, |R| computed elsewhere: the same bits as computing |R| at every point of the
march and of the halving (the search as it was), on random spectra and on real models."""

from __future__ import annotations

import numpy as np
import pytest
from test_stability_memo import _sixty_halvings

from flexrun.config import parse_config
from flexrun.run.build import build_model
from flexrun.simulation import stability
from flexrun.simulation.stability import rk4_max_stable_step


@pytest.fixture
def paths(monkeypatch):
    """How often the guessed halving and the plain one ran."""
    count = {"guessed": 0, "plain": 0}
    guessed, plain = stability._halve, stability._halve_plainly

    def counting_guessed(*a):
        count["guessed"] += 1
        return guessed(*a)

    def counting_plain(*a):
        count["plain"] += 1
        return plain(*a)

    monkeypatch.setattr(stability, "_halve", counting_guessed)
    monkeypatch.setattr(stability, "_halve_plainly", counting_plain)
    return count


def _spectrum(rng, edge: float) -> np.ndarray:
    k = int(rng.integers(1, 10))
    mag = 10 ** rng.uniform(-1, 4, k)
    angle = rng.uniform(np.pi / 2, np.pi, k)   # the left half-plane and its edge
    pick = rng.random(k)
    angle[pick < 0.25] = np.pi / 2             # undamped modes
    right = pick > 1 - edge
    angle[right] = np.pi / 2 - rng.uniform(0, 1e-9, right.sum())   # a hair right of the axis
    angle[(pick > 0.5) & (pick < 0.6)] = np.pi  # real
    return mag * np.exp(1j * angle)


def test_random_spectra_give_the_bits_of_the_plain_search(paths):
    rng = np.random.default_rng(23)
    for _ in range(150):
        lam = _spectrum(rng, edge=0.0)
        assert rk4_max_stable_step(lam) == _sixty_halvings(lam), lam
    assert paths["guessed"] == 150 and paths["plain"] <= 15   # rare: a ray nearly tangent


def test_rays_a_hair_right_of_the_axis_leave_early_and_fall_back_alike(paths):
    # real parts up to 1e-9 |lambda| are tolerated: such a ray leaves the region near the
    # origin, where |R| is within rounding of the limit and the guesses go wrong
    rng = np.random.default_rng(7)
    for _ in range(60):
        lam = _spectrum(rng, edge=0.3)
        assert rk4_max_stable_step(lam) == _sixty_halvings(lam), lam
    assert paths["plain"] > 0


def test_model_spectra_give_the_bits_of_the_plain_search():
    cases = [{"preset": "III", "payload": {"mass": m}} for m in np.linspace(0, 0.5, 12)]
    cases += [{"preset": "IV", "payload": {"mass": m}} for m in (0.05, 0.3, 0.5)]
    cases += [{"preset": "III", "n_modes": 4}, {"preset": "IV", "n_modes": 3}]
    for data in cases:
        chain = build_model(parse_config(data))
        for theta in (0.0, 0.7):
            x0 = np.zeros(chain.n_dof)
            x0[0] = theta
            lam = np.linalg.eigvals(chain.linearize(x0))
            lam = lam[lam.imag >= 0]
            assert rk4_max_stable_step(lam) == _sixty_halvings(lam), data


def test_the_polynomial_is_within_a_hundredth_of_its_band_of_the_computed_test():
    # the worst rays for its rounding: |h| up to 3.2 in every direction of the half-plane
    angle = np.concatenate([np.linspace(np.pi / 2, np.pi, 181), [np.pi / 2 - 1e-9]])
    unit = np.exp(1j * angle)
    unit = unit / np.abs(unit)
    coef = stability._excess_coefficients(unit)
    h = stability._MARCH
    p = np.zeros((unit.size, h.size))
    for k in range(9):
        p = p * h + coef[:, k:k + 1]
    amp = stability._rk4_amplification(h[None, :] * unit[:, None])
    excess = amp * amp - stability._THRESHOLD ** 2
    assert np.max(np.abs(p - excess)) < stability._DECIDED / 100
    decided = np.abs(p) > stability._DECIDED
    assert decided.mean() > 0.9
    np.testing.assert_array_equal((p > 0)[decided], (amp > stability._THRESHOLD)[decided])
