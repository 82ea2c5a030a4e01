"""Mode shapes: closed-form eigenvalues, tip conditions, normalisation (docs/model.md,
section 4)."""

import numpy as np
import pytest

from flexrun.errors import ModelError
from flexrun.models.modes import TipBody, link_modes

# clamped-free beam: cos(l) cosh(l) = -1
CLAMPED_FREE = [1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349, 14.1371683910,
                17.2787595320]


def test_clamped_free_eigenvalues_match_closed_form():
    m = link_modes(2.0, 0.3, 5.0, 6)
    np.testing.assert_allclose(m.beta * 2.0, CLAMPED_FREE, rtol=1e-9)
    np.testing.assert_allclose(m.omega, m.beta**2 * np.sqrt(5.0 / 0.3), rtol=1e-14)


def test_clamped_point_mass_frequency_equation():
    # clamped beam with tip mass Mt: 1 + cos cosh + mu lam (cos sinh - sin cosh) = 0
    mu = 0.7
    m = link_modes(1.0, 1.0, 1.0, 3, TipBody(mass=mu))
    lam = m.beta
    res = 1 + np.cos(lam) * np.cosh(lam) + mu * lam * (np.cos(lam) * np.sinh(lam)
                                                       - np.sin(lam) * np.cosh(lam))
    np.testing.assert_allclose(res / np.cosh(lam), 0, atol=1e-12)


@pytest.mark.parametrize("tip", [TipBody(), TipBody(0.2, 0.0, 0.0), TipBody(0.2, 0.075, 2.03),
                                 TipBody(0.05, 0.02, 0.001)])
@pytest.mark.parametrize("n_modes", [1, 3, 5])
def test_tip_conditions_and_orthonormality(tip, n_modes):
    m = link_modes(0.5, 0.2, 1.0, n_modes, tip)
    assert np.all(np.diff(m.beta) > 0)
    assert np.abs(m.boundary_residuals()).max() < 1e-10
    np.testing.assert_allclose(m.mass_integrals(), m.mass * np.eye(n_modes), atol=1e-9 * m.mass)
    K = m.stiffness_integrals()
    np.testing.assert_allclose(K, np.diag(m.omega**2 * m.mass), rtol=1e-8,
                               atol=1e-8 * K.max())
    phi_l, _ = m.tip_values()
    assert np.all(phi_l > 0)
    # clamped at the base
    assert np.abs(m.shapes([0.0], 0)).max() < 1e-14
    assert np.abs(m.shapes([0.0], 1)).max() < 1e-12


def test_tip_mass_lowers_frequencies():
    free = link_modes(0.5, 0.2, 1.0, 2)
    loaded = link_modes(0.5, 0.2, 1.0, 2, TipBody(0.1, 0.0, 0.005))
    assert np.all(loaded.omega < free.omega)


@pytest.mark.parametrize("args", [(0.0, 1, 1), (1, -1, 1), (1, 1, 0)])
def test_non_physical_link_rejected(args):
    with pytest.raises(ModelError):
        link_modes(*args, 2)
