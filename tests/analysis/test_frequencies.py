"""Pinned and clamped frequencies: a closed-form beam on a hub, Rayleigh-Ritz convergence."""

import numpy as np
import pytest
from physics_cases import PAPER, preset_chain, three_link_mixed
from scipy.optimize import brentq

from flexrun.analysis.frequencies import clamped_modes, link_deflection, pinned_modes
from flexrun.analysis.linearize import linear_model
from flexrun.analysis.transfer import transfer
from flexrun.models.chain import Chain, ChainParams, Joint, Link, Payload

# a uniform link on a free hub of inertia J (no tip body, no damping)
L, RHO, EI, J_HUB = 0.8, 0.5, 2.0, 0.05


def _ids(v):
    return v if isinstance(v, str) else ""


def hub_beam(n_modes: int) -> Chain:
    return Chain(ChainParams((Link(L, RHO, EI, (0.0,)),), (Joint(False, J_HUB),), Payload(),
                             n_modes=n_modes))


def beam_on_hub_frequencies(count: int) -> np.ndarray:
    """Roots of the exact frequency equation, derived here independently of flexrun.

    Total transverse displacement y(x) sin(w t) of the beam, y'''' = b^4 y with
    b^4 = rho w^2 / EI. Pinned at the hub axis: y(0) = 0, so
    y = A sin bx + B sinh bx + C (cos bx - cosh bx). The hub turns with the beam's root
    slope y'(0) = b (A + B); Hamilton's principle on 1/2 J y_t'(0)^2 + beam energies gives
    J y_tt'(0) = EI y''(0), i.e. -w^2 J b (A + B) = -2 EI b^2 C, so
    C = b^3 J (A + B) / (2 rho). Free end: y''(l) = y'''(l) = 0. With lambda = b l and
    mu = J / (rho l^3) the determinant of
        [[-sin, sinh, -(cos + cosh)], [-cos, cosh, sin - sinh], [lambda^3 mu / 2 (twice), -1]]
    vanishes; w = lambda^2 / l^2 sqrt(EI / rho).
    """
    mu = J_HUB / (RHO * L**3)

    def det(lam):
        s, c, sh, ch = np.sin(lam), np.cos(lam), np.sinh(lam), np.cosh(lam)
        h = lam**3 * mu / 2
        m = np.array([[-s / ch, sh / ch, -(c + ch) / ch], [-c / ch, 1.0, (s - sh) / ch],
                      [h, h, -1.0]])
        return np.linalg.det(m)

    grid = np.arange(0.05, 40.0, 0.01)
    vals = np.array([det(g) for g in grid])
    roots = [brentq(det, grid[i], grid[i + 1], xtol=1e-14, rtol=1e-15)
             for i in np.nonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0]]
    # sanity of the equation itself: J -> 0 is pinned-free (tan = tanh), J -> inf clamped-free
    return (np.array(roots[:count]) / L) ** 2 * np.sqrt(EI / RHO)


def test_beam_on_hub_converges_from_above_to_the_closed_form():
    exact = beam_on_hub_frequencies(4)
    errors = {}
    for nm in (2, 4, 6):
        m = pinned_modes(hub_beam(nm))
        assert m.rigid_modes == 1
        k = min(nm, 4)
        rel = (m.omega_undamped[:k] - exact[:k]) / exact[:k]
        assert np.all(rel > 0), (nm, rel)             # Rayleigh-Ritz: upper bounds
        errors[nm] = rel
    # measured: first frequency 1.4e-5 (2 modes), 1.5e-7 (4), 9.5e-9 (6) relative
    assert errors[2][0] < 3e-5 and errors[4][0] < 3e-7 and errors[6][0] < 2e-8
    assert errors[6][0] < errors[4][0] < errors[2][0]
    assert errors[6][1] < errors[4][1] < errors[2][1]
    assert errors[6][3] < 1e-7


def test_tip_position_has_a_real_nonminimum_phase_zero_pair():
    lm = linear_model(hub_beam(4), damping=False)
    tr = transfer(lm, "tau1", "ee_y")                 # l theta + w(l) at theta = 0
    z = tr.zeros
    real = z[np.abs(z.imag) <= 1e-9 * np.abs(z)]
    pos = real[real.real > 0].real
    assert len(pos) >= 1 and tr.nonminimum_phase
    for r in pos:   # the mirror image -z is a zero too (undamped: symmetric about the axis)
        assert np.min(np.abs(real.real + r)) < 1e-6 * r
    collocated = transfer(lm, "tau1", "theta1")
    assert not collocated.nonminimum_phase


def _chains():
    for name in PAPER:
        yield name, lambda nm, name=name: preset_chain(name, nm)
    yield "three-link", lambda nm: three_link_mixed(nm, damping=False)


@pytest.mark.parametrize("name,make", list(_chains()), ids=_ids)
def test_rayleigh_ritz_monotone_convergence(name, make):
    """Adding modes never raises a frequency (nested bases), pinned and clamped, 1..5 modes;
    pinned ones strictly decrease (clamped ones of a single link with its exact tip body are
    exact already, see below)."""
    for which in (pinned_modes, clamped_modes):
        prev = None
        for nm in range(1, 6):
            w = which(make(nm), damping=False).omega_undamped
            if prev is not None:
                k = len(prev)
                assert np.all(w[:k] <= prev * (1 + 1e-12)), (which.__name__, nm)
                if which is pinned_modes:
                    assert np.all(w[:k] < prev * (1 - 1e-12)), nm
            prev = w


@pytest.mark.parametrize("name", ["I", "II"])
def test_clamped_single_link_has_the_exact_clamped_tip_mass_frequencies(name):
    """One link clamped at its hub, carrying the payload: the assumed modes (clamped beam
    with that tip body) are its exact eigenfunctions, so the clamped frequencies are the
    modes' own omega whatever the count."""
    for nm in (2, 3, 5):
        c = preset_chain(name, nm)
        np.testing.assert_allclose(clamped_modes(c, damping=False).omega, c.omega[0],
                                   rtol=1e-9)


def test_rigid_modes_are_counted():
    for name, n in (("I", 1), ("II", 1), ("III", 2), ("IV", 2)):
        c = preset_chain(name)
        assert pinned_modes(c).rigid_modes == n
        assert clamped_modes(c).rigid_modes == n - 1
    c = three_link_mixed(2)
    p = pinned_modes(c)
    assert p.rigid_modes == 3
    # every coordinate but the three rigid motions is an elastic mode
    assert len(p.omega_undamped) == c.n_dof - 3 == len(p.shapes)


def test_damped_frequencies_are_the_eigenvalues_of_the_state_matrix():
    for name in PAPER:
        c = preset_chain(name)
        m = pinned_modes(c)
        assert np.all(np.diff(m.omega) >= 0) and np.all(m.zeta > 0) and np.all(m.zeta <= 1)
        und = pinned_modes(c, damping=False)
        np.testing.assert_array_equal(und.omega, und.omega_undamped)
        np.testing.assert_allclose(m.omega_undamped, und.omega, rtol=1e-12)
        eig = np.linalg.eigvals(linear_model(c).A)
        eig = eig[np.abs(eig) > 1e-3]                  # without the rigid double zeros
        n_pairs = np.sum(eig.imag > 0)
        assert len(m.omega) == n_pairs + np.sum(eig.imag == 0)
        for w, z in zip(m.omega, m.zeta, strict=True):
            s = complex(-z * w, w * np.sqrt(max(1 - z * z, 0.0)))
            assert np.min(np.abs(eig - s)) < 1e-8 * w


def test_clamped_frequencies_do_not_depend_on_theta1_but_on_theta2():
    c = preset_chain("III")
    a = clamped_modes(c, [0.0, 0.4]).omega
    b = clamped_modes(c, [1.3, 0.4]).omega
    d = clamped_modes(c, [0.0, 1.4]).omega
    np.testing.assert_allclose(a, b, rtol=1e-10)
    assert np.max(np.abs(a - d) / a) > 1e-3


def test_mode_shapes_are_deflections_of_each_link():
    c = preset_chain("IV")
    m = clamped_modes(c)
    x = np.linspace(0, 1, 11)
    w = link_deflection(c, m.shapes[0], x)
    assert w.shape == (2, 11)
    np.testing.assert_allclose(w[:, 0], 0.0, atol=1e-12)      # clamped at each link's root
    np.testing.assert_allclose(w[:, -1], [c.phi_tip[i] @ m.shapes[0][c.i_q[i]:c.i_q[i] + 2]
                                          for i in range(2)], rtol=1e-12)
