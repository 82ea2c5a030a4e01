"""The quintic of eq 112 is computed in one place, ``flexrun.models._kernels.quintic_terms``:
it is eq 112 with its exact derivatives, and every path that evaluates the quintic
(``Quintic``, ``Reference.theta``/``theta_rows``/``jerk``, the prescribed motion's profile,
the compiled closed loop's ``reference_into``) returns the kernel's numbers bit for bit, on
a grid of times through 0, t_d and beyond; the compiled kernel equals the Python one."""

import math
import re
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

import flexrun
from flexrun.config import parse_config
from flexrun.controllers.pd import PD
from flexrun.models import _kernels
from flexrun.models._jit import kernels as compiled
from flexrun.run.build import build_model
from flexrun.simulation import closed_loop
from flexrun.simulation.inputs import Quintic
from flexrun.simulation.prescribed import quintic as quintic_motion

#: (theta0, thetaf, t_d): the paper's reference, the three-link example's duration, and
#: durations whose square and cube are not exact in floating point
CASES = [([0.0, 0.0], [math.pi / 2, math.pi / 6], 2.0),
         ([0.1, -0.2], [0.7, -1.1], 1.5),
         ([-0.4, 0.3], [1.2, 0.25], 0.7),
         ([0.5, -1.0], [-0.9, 2.0], 3.3)]


def _times(t_d):
    """Through the rest before 0, t = 0, the move, t = t_d and the rest after it."""
    rng = np.random.default_rng(int(t_d * 10))
    return np.concatenate([[0.0, t_d, -0.1, t_d + 0.1, 5 * t_d, np.nextafter(0.0, 1.0),
                            np.nextafter(t_d, 0.0)],
                           np.linspace(-0.05 * t_d, 1.05 * t_d, 211), rng.uniform(0, t_d, 60)])


def _expected(th0, thf, t_d, t, rows=False):
    """theta, theta_dot, theta_dd, jerk (each (N, n)) from the kernel at the times t, the
    rest held outside (0, t_d): one scalar call per time, or (``rows``) one call on all
    times at once, as the vectorised paths make it (numpy's loops, not its scalars)."""
    th0, thf = np.asarray(th0, float), np.asarray(thf, float)
    d = thf - th0
    inside = (t > 0.0) & (t < t_d)
    out = np.zeros((4, len(t), len(th0)))
    out[0] = np.where((t <= 0.0)[:, None], th0, th0 + d)
    if rows:
        terms = _kernels.quintic_terms((t[inside] / t_d)[:, None], d, t_d)
        out[:, inside] = terms
        out[0, inside] += th0
        return out
    for k in np.flatnonzero(inside):
        out[:, k] = _kernels.quintic_terms(float(t[k]) / t_d, d, t_d)
        out[0, k] += th0
    return out


def test_the_kernel_is_eq_112_with_its_derivatives():
    d, t_d = 0.8, 1.7
    s = np.linspace(0.0, 1.0, 41)
    disp, rate, acc, jerk = _kernels.quintic_terms(s, d, t_d)
    for k, sk in enumerate(s.tolist()):         # exact rational arithmetic at the same s
        q = Fraction(sk)
        dd, T = Fraction(d), Fraction(t_d)
        want = [(6 * q**5 - 15 * q**4 + 10 * q**3) * dd,
                (30 * q**4 - 60 * q**3 + 30 * q**2) * dd / T,
                (120 * q**3 - 180 * q**2 + 60 * q) * dd / T**2,
                (360 * q**2 - 360 * q + 60) * dd / T**3]
        for got, w, scale in zip((disp, rate, acc, jerk), want,
                                 (d, 15 / 8 * d / t_d, 5.8 * d / t_d**2, 60 * d / t_d**3),
                                 strict=True):
            assert abs(float(got[k]) - float(w)) <= 1e-14 * scale
    # rest to rest: no rate and acceleration at both ends, the whole span covered
    assert disp[0] == 0.0 and disp[-1] == d
    assert rate[0] == rate[-1] == acc[0] == acc[-1] == 0.0
    # each term is the derivative of the one before (central differences in t)
    h = 1e-6
    for a in (0.13, 0.37, 0.91):        # away from the zeros of acc (0.5) and jerk
        lo = _kernels.quintic_terms(a - h / t_d, d, t_d)
        hi = _kernels.quintic_terms(a + h / t_d, d, t_d)
        mid = _kernels.quintic_terms(a, d, t_d)
        for k in range(3):
            assert (hi[k] - lo[k]) / (2 * h) == pytest.approx(mid[k + 1], rel=1e-6)


@pytest.mark.parametrize("case", range(len(CASES)))
def test_compiled_kernel_equals_the_python_kernel(case):
    th0, thf, t_d = CASES[case]
    d = float(thf[0] - th0[0])
    for t in _times(t_d):
        s = min(max(t / t_d, 0.0), 1.0)
        assert compiled.quintic_terms(s, d, t_d) == _kernels.quintic_terms(s, d, t_d)


@pytest.mark.parametrize("case", range(len(CASES)))
def test_quintic_signal_is_the_kernel(case):
    th0, thf, t_d = CASES[case]
    t = _times(t_d)
    want = _expected(th0, thf, t_d, t, rows=True)
    for got, w in zip(Quintic(th0, thf, t_d)(t), want[:3], strict=True):
        np.testing.assert_array_equal(got, w)


@pytest.mark.parametrize("case", range(len(CASES)))
def test_prescribed_quintic_motion_is_the_kernel(case):
    th0, thf, t_d = CASES[case]
    t = _times(t_d)
    want = _expected(th0, thf, t_d, t, rows=True)
    got = quintic_motion([0, 1], th0, thf, t_d)(t)
    for g, w in zip(got, want[:3], strict=True):
        np.testing.assert_array_equal(g, w)


@pytest.fixture(scope="module")
def model4():
    return build_model(parse_config({"preset": "IV"}))


@pytest.mark.parametrize("case", range(len(CASES)))
def test_reference_and_compiled_closed_loop_are_the_kernel(model4, case):
    th0, thf, t_d = CASES[case]
    t = _times(t_d)
    want = _expected(th0, thf, t_d, t)
    ctrl = PD(model4, Quintic(th0, thf, t_d))
    ref = ctrl.ref
    # Python: the scalar methods and the rows
    for k, tk in enumerate(t):
        pos, vel, acc = ref.theta(float(tk))
        for got, w in zip((pos, vel, acc, ref.jerk(float(tk))), want[:, k], strict=True):
            np.testing.assert_array_equal(got, w)
    rows = _expected(th0, thf, t_d, t, rows=True)
    for got, w in zip(ref.theta_rows(t), rows[:3], strict=True):
        np.testing.assert_array_equal(got, w)
    # compiled: the law's reference (theta_d, rate, acceleration, jerk) in its work array
    law = ctrl.compiled_law()
    k = closed_loop.kernels
    hd = k.law_header(law.ints)
    wl = np.zeros(k.law_layout(hd).w_size)
    n = len(th0)
    for j, tk in enumerate(t):
        k.reference_into(float(tk), law.reals, hd, wl)
        np.testing.assert_array_equal(wl[:4 * n].reshape(4, n), want[:, j])


def test_the_quintic_polynomial_is_written_once():
    """No module but the kernels' spells out eq 112's coefficients."""
    # the s^4 term as powers (15 * s**4, 15.0 * s4) or in Horner form (10.0 - 15.0 * s)
    pattern = re.compile(r"15(\.0)?\s*\*\s*s|10(\.0)?\s*-\s*15")
    root = Path(flexrun.__file__).parent
    hits = sorted(str(p.relative_to(root)) for p in root.rglob("*.py")
                  if pattern.search(p.read_text()))
    assert hits == ["models/_kernels.py"]
