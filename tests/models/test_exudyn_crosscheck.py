"""flexrun against an independent geometrically exact beam model: Exudyn's ANCF cables
(docs/model.md, "Cross-check against a geometrically exact beam"; the reference model is
``tests/exudyn_reference.py``, the full study ``benchmarks/exudyn_crosscheck.py``).

Slow (each reference is two Exudyn runs of 20-80 s) and skipped without Exudyn
(``pip install exudyn``, the ``crosscheck`` extra). The paper's Model I (5 s) and Model III
(2 s) bang-bang cases, undamped; the error is max |flexrun - reference| over the range of
the reference, of every joint angle and tip deflection.
"""

import numpy as np
import pytest

pytest.importorskip("exudyn", reason="the cross-check needs Exudyn (pip install exudyn, "
                    "the 'crosscheck' extra)")

import exudyn_reference as ref  # noqa: E402

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def reference():
    cache = {}

    def get(name):
        if name not in cache:
            case = ref.load_case(name)
            cache[name] = (case, ref.reference_response(case))
        return cache[name]
    return get


def _error(case, best, kinematics, n_modes):
    r = ref.flexrun_response(case, kinematics, n_modes)
    return max(float(np.max(ref.relative_error(r[k], best[k])))
               for k in ("theta", "tip_deflection"))


@pytest.mark.parametrize("name", sorted(ref.CASES))
def test_same_system_same_frequencies(name):
    # the linearised models at rest (every joint free): rigid-body modes, then the
    # flexible ones, which flexrun's assumed modes approach from above
    case = ref.load_case(name)
    n = case.params.n
    fx = ref.flexrun_frequencies(case, 5)[n:n + 3]
    ex = ref.exudyn_frequencies(case, 16)[n:n + 3]
    np.testing.assert_allclose(fx, ex, rtol=2e-4)
    assert fx[0] == pytest.approx(ex[0], rel=2e-6)


@pytest.mark.parametrize("name", sorted(ref.CASES))
def test_reference_is_converged_and_conserves_energy(reference, name):
    case, best = reference(name)
    assert best["step_change"] < 5e-3        # the coarser step alone is within 0.5%
    # undamped: E - E0 = W_in in the reference, and both models take the same work
    scale = np.abs(best["input_work"]).max()
    assert np.abs(best["energy"] - best["energy"][0] - best["input_work"]).max() < 1e-5 * scale
    fx = ref.flexrun_response(case, "exact", 5)
    assert fx["input_work"][-1] == pytest.approx(best["input_work"][-1], rel=2e-3)


def test_model_I_exact_5_modes_within_1_percent(reference):
    case, best = reference("I")
    assert _error(case, best, "exact", 5) < 0.01


def test_model_I_exact_converges_in_modes(reference):
    case, best = reference("I")
    errors = [_error(case, best, "exact", m) for m in (3, 4, 5)]
    assert errors[0] > errors[1] > errors[2]


def test_model_I_linear_and_second_are_far_off(reference):
    # the paper's case bends the link to 14% of its length: over 5 s the linear model is
    # most of the range away from the exact beam, and more modes do not bring it closer
    case, best = reference("I")
    for kinematics in ("linear", "second"):
        errors = [_error(case, best, kinematics, m) for m in (3, 5)]
        assert min(errors) > 0.5
        assert abs(errors[1] - errors[0]) < 0.02


def test_model_III_exact_4_modes_within_5_percent(reference):
    case, best = reference("III")
    assert _error(case, best, "exact", 4) < 0.05
