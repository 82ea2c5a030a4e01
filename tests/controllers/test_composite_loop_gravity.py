"""composite-sp's closed-loop diagnostics under gravity: the linearised loop about the static
equilibrium predicts the response of the nonlinear closed loop to a small perturbation.

The arm is held at a pose where gravity's tangent stiffness and the slope of the design
model's gravity torque matter (not horizontal); the prediction is ``expm(A_cl t) dx0`` and
the measured response the difference of two runs, from the static equilibrium and from it
perturbed (which cancels the loop's own slow drift to its offset equilibrium). The closed
form about rest that the loop used before (no gravity stiffness, no slope of ``g(theta)``)
predicts the same response 2.4% off; this one 0.55%.
"""

import numpy as np
import pytest
import scipy.linalg

from flexrun.config import load_config
from flexrun.run.build import build_controller, build_model, build_reference
from flexrun.run.simulate import simulate

CONFIG = "experiments/physics/vertical_arm_composite.toml"
POSE = [0.6, -0.9]
BASE = [f"reference.theta0={POSE}", f"reference.thetaf={POSE}", "reference.t_d=0.05",
        "solver.t_end=1.0"]


def _literal(a) -> str:
    return "[" + ",".join(_literal(v) if np.ndim(v) else repr(float(v)) for v in a) + "]"


@pytest.fixture(scope="module")
def loop():
    cfg = load_config(CONFIG, BASE)
    model = build_model(cfg)
    ctrl = build_controller(cfg, model, build_reference(cfg))
    Q_star, _ = model.static_equilibrium(np.array(POSE))
    i_q = np.concatenate([np.arange(i, i + model.n_modes) for i in model.i_q])
    return model, ctrl, Q_star, i_q


def _theta(model, Q_star, i_q, dQ):
    Q = Q_star + dQ
    q = Q[i_q].reshape(model.n, model.n_modes)
    res = simulate(load_config(CONFIG, BASE + [f"initial.theta={_literal(Q[model.i_theta])}",
                                                f"initial.q={_literal(q)}"]))
    return res.time, res.data["states/theta"]


def test_linearised_loop_predicts_the_perturbed_response(loop):
    model, ctrl, Q_star, i_q = loop
    nd = model.n_dof
    dQ = np.zeros(nd)
    dQ[model.i_theta] = [2e-4, -1e-4]
    dQ[i_q[[0, 3]]] = [1e-5, -1e-5]
    t, th0 = _theta(model, Q_star, i_q, np.zeros(nd))
    _, th1 = _theta(model, Q_star, i_q, dQ)
    A = ctrl.closed_loop_matrix()
    x0 = np.concatenate([dQ, np.zeros(nd)])
    predicted = np.array([(scipy.linalg.expm(A * tk) @ x0)[model.i_theta] for tk in t])
    error = np.abs((th1 - th0) - predicted).max() / np.abs(predicted).max()
    assert error < 0.01
    # the diagnostic metric is this loop's (and the same as the analysis's final loop)
    assert np.max(np.linalg.eigvals(A).real) < 0
