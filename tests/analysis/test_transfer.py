"""Poles, zeros and DC gains of the torque-to-output transfer functions."""

import numpy as np
import pytest
from physics_cases import PAPER, preset_chain, three_link_mixed

from flexrun.analysis.frequencies import clamped_modes
from flexrun.analysis.linearize import linear_model
from flexrun.analysis.transfer import (
    analyze_pair,
    invariant_zeros,
    minimal_realization,
    sort_complex,
    transfer,
)


def undamped(name, nm=2):
    data_chain = preset_chain(name, nm)
    links = [lk.__class__(lk.length, lk.rho, lk.EI, (0.0,)) for lk in data_chain.params.links]
    p = data_chain.params
    return data_chain.__class__(p.__class__(tuple(links), p.joints, p.payload, nm, p.basis))


@pytest.mark.parametrize("name,nm,theta", [("I", 2, [0.0]), ("I", 3, [0.4]),
                                           ("III", 2, [0.0, 0.0]), ("III", 3, [0.3, 1.1]),
                                           ("III", 4, [-0.5, -2.0])])
def test_collocated_zeros_are_the_clamped_frequencies(name, nm, theta):
    """Rigid joint 1, no damping: the zeros of tau1 -> theta1 are +-i omega_clamped (the zero
    dynamics of the collocated output is the chain with joint 1 held)."""
    chain = undamped(name, nm)
    tr = transfer(linear_model(chain, theta), "tau1", "theta1")
    clamped = clamped_modes(chain, theta)
    z = tr.zeros
    nonzero = z[np.abs(z) > 1e-6]
    assert np.all(np.abs(nonzero.real) <= 1e-9 * np.abs(nonzero))
    w = np.sort(nonzero.imag[nonzero.imag > 0])
    np.testing.assert_allclose(w, clamped.omega_undamped, rtol=1e-9)
    assert not tr.nonminimum_phase and tr.dc_gain is None
    # the clamped chain's free distal joint (Model III) cancels against the free chain's
    # second rigid motion in the minimal realisation: no zero at the origin, one double
    # integrator among the poles
    assert len(z) == len(nonzero) == 2 * len(clamped.omega_undamped)
    assert np.sum(tr.poles == 0) == 2


def _frequency_response(lm, inp, out, s):
    sel = lm.select([inp], [out])
    return sel.C_Q[0] @ np.linalg.solve(sel.M * s * s + sel.Dq * s + sel.K, sel.B_Q[:, 0])


@pytest.mark.parametrize("name", list(PAPER) + ["three-link"])
def test_poles_and_zeros_reproduce_the_frequency_response(name):
    """G(s1) / G(s2) from the product of (s - z) / (s - p) equals the ratio of the
    directly solved responses c^T (M s^2 + D s + K)^-1 b (damping included)."""
    chain = three_link_mixed(2) if name == "three-link" else preset_chain(name)
    lm = linear_model(chain, np.linspace(0.2, 0.9, chain.n))
    s1, s2 = 3.1j + 0.4, 17.0j - 0.2
    for out in ("theta1", "tip1", "ee_x", "ee_y", f"tip{chain.n}"):
        tr = transfer(lm, "tau1", out)
        g1, g2 = (_frequency_response(lm, "tau1", out, s) for s in (s1, s2))

        def prod(s, tr=tr):
            return np.prod(s - tr.zeros) / np.prod(s - tr.poles)

        np.testing.assert_allclose(prod(s1) / prod(s2), g1 / g2, rtol=1e-7)
        if tr.dc_gain is not None:
            # Re G(i w) = G(0) - a w^2 + O(w^4): Richardson from w = 0.01 and 0.02 rad/s
            ga, gb = (_frequency_response(lm, "tau1", out, 1j * w).real for w in (1e-2, 2e-2))
            np.testing.assert_allclose(tr.dc_gain, (4 * ga - gb) / 3, rtol=1e-7)
        else:
            assert np.sum(np.abs(tr.poles) == 0) == 2


def test_dc_gain_of_the_tip_deflection_is_the_quasi_static_bending():
    tr = transfer(linear_model(preset_chain("I")), "tau1", "tip1")
    assert tr.dc_gain is not None and tr.dc_gain < 0          # the tip lags the hub
    assert np.all(tr.poles.real < 0)


def test_minimal_realization_removes_hidden_modes():
    A = np.diag([-1.0, -2.0, -3.0])
    b = np.array([1.0, 1.0, 0.0])      # mode 3 uncontrollable
    c = np.array([1.0, 0.0, 1.0])      # mode 2 unobservable
    Am, bm, cm = minimal_realization(A, b, c)
    assert Am.shape == (1, 1)
    np.testing.assert_allclose(np.linalg.eigvals(Am), [-1.0])
    tr = analyze_pair(A, b, c)
    assert tr.order == 1 and tr.dc_gain == pytest.approx(1.0)


def test_invariant_zeros_of_a_known_system():
    # (s + 2)(s - 3) / ((s + 1)(s + 4)(s + 5)) in controllable canonical form
    den = np.poly([-1.0, -4.0, -5.0])
    num = np.poly([-2.0, 3.0])
    A = np.zeros((3, 3))
    A[0] = -den[1:]
    A[1, 0] = A[2, 1] = 1.0
    b = np.array([1.0, 0.0, 0.0])
    c = num                          # s^2 - s - 6 on the states (s^2, s, 1) X
    np.testing.assert_allclose(np.sort(invariant_zeros(A, b, c).real), [-2.0, 3.0])
    tr = analyze_pair(A, b, c)
    assert tr.nonminimum_phase
    assert tr.dc_gain == pytest.approx(-6.0 / 20.0)


def test_sorting_is_by_imaginary_then_real_part():
    z = sort_complex(np.array([1 + 1j, -1 + 1j, 2 - 3j, 0j, -5 + 0j]))
    assert list(z) == [2 - 3j, -5 + 0j, 0j, -1 + 1j, 1 + 1j]
