"""Controller options: every bad value is a ConfigError naming ``controller.<field>``."""

import numpy as np
import pytest

from flexrun.controllers import PD, CompositeSP, ComputedTorque, LQRTracking, PaperGains
from flexrun.controllers.options import as_matrix, as_vector, as_weight, check_keys
from flexrun.errors import ConfigError


def _field(exc_info):
    return exc_info.value.field


def test_matrix_forms():
    np.testing.assert_array_equal(as_matrix(2.0, (2, 2), "K"), 2 * np.eye(2))
    np.testing.assert_array_equal(as_matrix([1, 3], (2, 2), "K"), np.diag([1.0, 3.0]))
    np.testing.assert_array_equal(as_matrix([[1, 2], [3, 4]], (2, 2), "K"), [[1, 2], [3, 4]])
    np.testing.assert_array_equal(as_vector(1.5, 3, "v"), [1.5, 1.5, 1.5])
    for bad in ([1, 2, 3], [[1, 2]], "fast", [[1, 2], [3]], float("nan")):
        with pytest.raises(ConfigError) as err:
            as_matrix(bad, (2, 2), "K")
        assert _field(err) == "controller.K"


def test_weights_must_be_symmetric_and_definite():
    assert as_weight([1, 0], 2, "Q", definite=False).shape == (2, 2)
    with pytest.raises(ConfigError, match="positive definite") as err:
        as_weight([1, 0], 2, "R", definite=True)
    assert _field(err) == "controller.R"
    with pytest.raises(ConfigError, match="semi-definite"):
        as_weight([1, -1], 2, "Q", definite=False)
    with pytest.raises(ConfigError, match="symmetric"):
        as_weight([[1, 1], [0, 1]], 2, "R", definite=True)
    with pytest.raises(ConfigError, match="positive definite"):
        as_weight([[1, 2], [2, 1]], 2, "R", definite=True)   # symmetric, eigenvalue -1


def test_unknown_option_is_named():
    with pytest.raises(ConfigError) as err:
        check_keys({"Kp": 1, "Kpp": 2}, ["Kp", "Kd"], "pd")
    assert _field(err) == "controller.Kpp"


@pytest.mark.parametrize("cls, options, field", [
    (PD, {"Kp": [1, 2, 3]}, "controller.Kp"),
    (PD, {"on": "motor"}, "controller.on"),
    (ComputedTorque, {"Kps": [[1, 2, 3]]}, "controller.Kps"),
    (ComputedTorque, {"velocity_terms": "yes"}, "controller.velocity_terms"),
    (CompositeSP, {"R": [1, -1]}, "controller.R"),
    (CompositeSP, {"R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}, "controller.R"),
    (CompositeSP, {"Q": [1, 2, 3]}, "controller.Q"),
    (CompositeSP, {"schedule": "online"}, "controller.schedule"),
    (CompositeSP, {"schedule": "trajectory", "schedule_points": 1}, "controller.schedule_points"),
    (CompositeSP, {"quasi_static": "yes"}, "controller.quasi_static"),
    (CompositeSP, {"Kpf": [[1]]}, "controller.Kpf"),     # not an option of composite-sp
    (PaperGains, {"Kpf": [[1, 2], [3, 4]]}, "controller.Kpf"),
    (PaperGains, {"sign": 2}, "controller.sign"),
    (PaperGains, {"scaling": "mu"}, "controller.scaling"),
    (LQRTracking, {"Q": 0.0}, "controller.Q"),          # rigid modes unweighted: no solution
    (LQRTracking, {"R": 0.0}, "controller.R"),
])
def test_bad_options(model4, quintic, cls, options, field):
    with pytest.raises(ConfigError) as err:
        cls.from_options(model4, options, quintic)
    assert _field(err) == field


@pytest.mark.parametrize("cls", [PD, ComputedTorque, CompositeSP, LQRTracking])
def test_tracking_controllers_need_a_reference(model4, cls):
    with pytest.raises(ConfigError) as err:
        cls.from_options(model4, {}, None)
    assert _field(err) == "reference"


def test_paper_gains_need_their_shape(model3, quintic):
    """The printed gains are 2 x 6 (two modes, flexible joints); other models must give
    their own, of the right shape."""
    with pytest.raises(ConfigError) as err:
        PaperGains.from_options(model3, {}, quintic)
    assert _field(err) == "controller.Kpf"
