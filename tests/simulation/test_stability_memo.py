"""The RK4 step limit: the halving stops once it can change nothing (the same bits as all 60
halvings), and a chain's limit at a state is found once per process."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexrun.config import parse_config
from flexrun.run.build import build_model
from flexrun.simulation import stability
from flexrun.simulation.stability import StepTooLarge, rk4_max_stable_step, rk4_substeps


def _sixty_halvings(eigenvalues):
    """The search as it was: every ray halved 60 times."""
    lam = np.asarray(eigenvalues, dtype=complex).ravel()
    r = np.abs(lam)
    keep = (r >= 1e-12) & ~(lam.real > 1e-9 * r)
    lam, r = lam[keep], r[keep]
    if lam.size == 0:
        return math.inf, 0j
    unit = lam / r
    hs = np.linspace(0, 3.2, 3201)[1:]
    out = stability._rk4_amplification(hs[None, :] * unit[:, None]) > 1 + 1e-12
    exits = out.any(axis=1)
    if not exits.any():
        return math.inf, 0j
    unit, r = unit[exits], r[exits]
    first = np.argmax(out[exits], axis=1)
    lo = np.where(first > 0, hs[np.maximum(first - 1, 0)], 0.0)
    hi = hs[first]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        inside = stability._rk4_amplification(mid * unit) <= 1 + 1e-12
        lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
    dt = lo / r
    k = int(np.argmin(dt))
    return float(dt[k]), complex(lam[exits][k])


def test_the_limit_is_that_of_sixty_halvings_bit_for_bit():
    rng = np.random.default_rng(5)
    for _ in range(300):
        k = int(rng.integers(1, 12))
        mag = 10 ** rng.uniform(-1, 4, k)
        angle = rng.uniform(np.pi / 2, np.pi, k)   # the left half-plane and its edge
        angle[rng.random(k) < 0.3] = np.pi / 2    # undamped modes
        lam = mag * np.exp(1j * angle)
        assert rk4_max_stable_step(lam) == _sixty_halvings(lam)
    for lam in ([0.0], [-1.0, 2.0 + 0j], [-5.0], [1j, -1j, -2.0]):
        assert rk4_max_stable_step(lam) == _sixty_halvings(lam)


@pytest.fixture
def spectra(monkeypatch):
    calls = []
    real = stability.rk4_max_stable_step

    def counting(lam):
        calls.append(len(lam))
        return real(lam)

    monkeypatch.setattr(stability, "rk4_max_stable_step", counting)
    monkeypatch.setattr(stability, "_LIMITS", {})
    return calls


def test_a_chain_and_state_are_checked_once_whatever_the_step_and_policy(spectra):
    chain = build_model(parse_config({"preset": "III", "payload": {"mass": 0.123}}))
    x0 = np.zeros(chain.n_state)
    first = rk4_substeps(chain, x0, 1e-3)
    assert rk4_substeps(chain, x0.copy(), 1e-3) == first
    many = rk4_substeps(chain, x0, 5 * first.dt_max)
    assert many.count > 1 and many.dt_max == first.dt_max
    with pytest.raises(StepTooLarge):
        rk4_substeps(chain, x0, 5 * first.dt_max, "refuse")
    assert len(spectra) == 1
    moved = x0.copy()
    moved[0] = 0.3                          # another linearisation state
    rk4_substeps(chain, moved, 1e-3)
    assert len(spectra) == 2


def test_an_equal_chain_built_again_is_checked_again(spectra):
    cfg = parse_config({"preset": "III", "payload": {"mass": 0.321}})
    a = type(build_model(cfg)).from_data(cfg.resolved())
    b = type(a).from_data(cfg.resolved())
    x0 = np.zeros(a.n_state)
    assert rk4_substeps(a, x0, 1e-3) == rk4_substeps(b, x0, 1e-3)
    assert len(spectra) == 2


def test_the_memo_is_bounded(spectra, monkeypatch):
    monkeypatch.setattr(stability, "_LIMITS_MAX", 2)
    chain = build_model(parse_config({"preset": "III"}))
    for k in range(4):
        x0 = np.zeros(chain.n_state)
        x0[0] = 0.1 * k
        rk4_substeps(chain, x0, 1e-3)
    assert len(stability._LIMITS) == 2
