"""Gravity compensation of the model-based controllers (docs/model.md, section 14).

computed-torque, composite-sp, lqr-tracking and paper-gains add the gravity torque of their
own (design) model's rigid arm, ``g(theta) = dU_g/dtheta`` at ``q = 0``; pd does not, so
its steady-state sag is the closed form ``Kp^-1 g`` (rigid arm, small angles). A vertical arm
held horizontal shows the difference; the compiled and the Python loops compute the same
numbers; a near-rigid arm tracks a quintic under gravity with the error it has without."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexrun.config import parse_config
from flexrun.controllers.slow import SlowModel
from flexrun.errors import ConfigError
from flexrun.run.build import build_controller, build_model, build_reference
from flexrun.run.simulate import simulate

G = [0.0, -9.81]
HANG = -math.pi / 2
#: Model III/IV links twenty times stiffer (experiments/physics/vertical_arm_pd.toml)
LINKS = [{"length": 0.5, "rho": 0.2, "EI": 20.0, "damping": [0.015, 0.02]}] * 2
PD_KP = [20.0, 10.0]

#: the four model-based controllers; paper-gains needs flexible joints (Model IV)
CONTROLLERS = {
    "computed-torque": ("III", {}),
    "composite-sp": ("III", {"quasi_static": "commanded", "quasi_static_rates": True}),
    "lqr-tracking": ("III", {}),
    "paper-gains": ("IV", {"quasi_static": "commanded", "quasi_static_rates": True}),
}
#: The paper's printed fast gains destabilise the twenty-times stiffer links: paper-gains
#: holds Model IV with links twice as stiff as the paper's (EI = 2 N m^2, sagging to 19 % of
#: a link), where the rigid model's g(theta) leaves an offset of the order of that sag
#: (docs/controllers.md); the threshold is relative to pd's sag on the same arm.
PAPER_LINKS = [{"length": 0.5, "rho": 0.2, "EI": 2.0, "damping": [0.015, 0.02]}] * 2
HOLD = {"computed-torque": (LINKS, 0.02), "composite-sp": (LINKS, 0.02),
        "lqr-tracking": (LINKS, 0.02), "paper-gains": (PAPER_LINKS, 0.1)}


def _config(preset, controller, gravity=G, theta=(0.0, 0.0), thetaf=(0.0, 0.0), t_end=3.0,
            links=LINKS, **extra):
    data = {"name": "vertical", "preset": preset, "n_modes": 2, "links": links,
            "initial": {"theta": list(theta)},
            "reference": {"theta0": list(theta), "thetaf": list(thetaf), "t_d": 1.0},
            "controller": controller,
            "solver": {"method": "rk4", "dt": 0.0005, "t_end": t_end}, **extra}
    if gravity is not None:
        data["gravity"] = list(gravity)
    return parse_config(data)


def _settled(res) -> np.ndarray:
    """Largest link-angle error against the setpoint over the last 0.5 s [rad], (n,)."""
    t = res.time
    err = res.data["states/theta"] - res.data["reference/theta_d"]
    return np.abs(err[t >= t[-1] - 0.5]).max(axis=0)


def _offset(res) -> np.ndarray:
    """The steady-state error: the mean link-angle error over the last second [rad], (n,)
    (a lightly damped oscillation about it averages out)."""
    t = res.time
    err = res.data["states/theta"] - res.data["reference/theta_d"]
    return np.abs(err[t >= t[-1] - 1.0].mean(axis=0))


def _raise(preset, controller, links=LINKS, dt=0.0005):
    """Raised from hanging (-pi/2, 0) to horizontal in 2 s, held to 6 s."""
    cfg = _config(preset, controller, theta=(HANG, 0.0), t_end=6.0, links=links)
    return cfg.model_copy(update={
        "reference": cfg.reference.model_copy(update={"t_d": 2.0}),
        "solver": cfg.solver.model_copy(update={"dt": dt})})


def _worst(a, b) -> float:
    """Largest difference of two runs' series, relative to each series' range."""
    worst = 0.0
    for key, y in b.data.items():
        x = a.data[key]
        span = np.nanmax(y, axis=0) - np.nanmin(y, axis=0)
        span = np.where(span > 0, span, 1.0)
        if y.size:
            worst = max(worst, float(np.nanmax(np.abs(x - y) / span)))
    return worst


def _pd_sag(preset, links):
    """pd raising the arm: its measured offset and the closed form Kp^-1 g(0)."""
    cfg = _raise(preset, {"name": "pd", "Kp": PD_KP, "Kd": [6.0, 3.0]}, links,
                 0.0005 if links is LINKS else 0.001)
    res = simulate(cfg)
    tau_g = build_model(cfg).gravity_torque(np.zeros(2))
    return _offset(res), np.abs(tau_g / np.array(PD_KP))


@pytest.fixture(scope="module")
def pd_sag():
    return _pd_sag("III", LINKS)


def test_pd_sags_by_the_closed_form(pd_sag):
    """pd does not compensate gravity: it sags by Kp^-1 g(0) (the rigid arm's torque over
    the gain; the links' own sag changes it by a few percent)."""
    measured, closed = pd_sag
    assert np.all(closed > 0.05)                      # a real sag: tens of mrad
    np.testing.assert_allclose(measured, closed, rtol=0.05)


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_model_based_controller_holds_the_vertical_arm(name, pd_sag):
    """Raised from hanging to horizontal, each of the four holds it with a steady-state
    error far below pd's sag (2 %; paper-gains 10 %, see PAPER_LINKS)."""
    preset, opts = CONTROLLERS[name]
    links, share = HOLD[name]
    res = simulate(_raise(preset, {"name": name, **opts}, links,
                          0.0005 if links is LINKS else 0.001))
    assert res.ok and res.info["closed_loop"] == "compiled"
    sag = pd_sag[1] if links is LINKS else _pd_sag(preset, links)[0]
    err = _offset(res)
    assert np.all(err < share * sag), (err, sag)


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_compiled_equals_python_under_gravity(name):
    preset, opts = CONTROLLERS[name]
    links = HOLD[name][0]
    cfg = _config(preset, {"name": name, **opts}, thetaf=(0.6, -0.4), t_end=1.5, links=links)
    if links is not LINKS:
        cfg = cfg.model_copy(update={"solver": cfg.solver.model_copy(update={"dt": 0.001})})
    fast, slow = simulate(cfg), simulate(cfg, compiled=False)
    assert (fast.info["closed_loop"], slow.info["closed_loop"]) == ("compiled", "python")
    assert _worst(fast, slow) <= 1e-10


@pytest.mark.parametrize("opts", [{"name": "computed-torque", "velocity_terms": True},
                                  {"name": "composite-sp", "quasi_static": "reference",
                                   "quasi_static_rates": True},
                                  {"name": "lqr-tracking", "velocity_terms": False},
                                  {"name": "composite-sp", "quasi_static": "commanded",
                                   "design": {"n_modes": 1}}],
                         ids=["ct-f1", "composite-reference", "lqr-no-f1", "reduced-design"])
def test_other_branches_compiled_equal_python_and_hold(opts):
    """The gravity torque inside h (f1 on), the quasi-steady table with its rest rows, the
    LQR feedforward without rates: the two loops agree, and the arm is held."""
    cfg = _raise("III", opts)
    # the loops compared over the raise and the first second of the hold (3 s): every branch
    # named above runs in it (the rest rows from t_d = 2 s on); the hold over the whole 6 s
    short = cfg.model_copy(update={"solver": cfg.solver.model_copy(update={"t_end": 3.0})})
    assert _worst(simulate(short), simulate(short, compiled=False)) <= 1e-10
    fast = simulate(cfg)
    tau_g = build_model(cfg).gravity_torque(np.zeros(2))
    assert np.all(_offset(fast) < 0.02 * np.abs(tau_g / np.array(PD_KP)))


def _controller(cfg):
    model = build_model(cfg)
    return build_controller(cfg, model, build_reference(cfg)), model


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_torque_at_rest_on_the_reference_is_the_design_models_gravity(name):
    """On the reference at rest (no error) the torque is the design model's g(theta):
    the plant's with the plant as design, the design's when the design differs (here a
    heavier payload and a 10% stronger gravity)."""
    preset, opts = CONTROLLERS[name]
    theta = np.array([0.4, -0.7])
    design = {"gravity": [0.0, -10.791], "payload": {"mass": 0.3, "inertia": 0.005}}
    for extra in ({}, {"design": design}):
        cfg = _config(preset, {"name": name, **opts, **extra}, theta=theta, thetaf=theta)
        ctrl, model = _controller(cfg)
        want_model = build_model(_config(preset, {"name": "pd"}, theta=theta, **{
            k: v for k, v in design.items() if extra}))
        want = want_model.gravity_torque(theta)
        # the rest state the controllers aim at: the link angles, with the static sag
        # for lqr-tracking (it holds the sagging arm), none for the slow laws (q = 0)
        x = model.pack(theta=theta)
        if name == "lqr-tracking":
            x = np.concatenate([ctrl.reference_state(5.0)[0], [0.0, 0.0]])
        got = ctrl.feedback(5.0, x)
        if name == "lqr-tracking":      # tau_ff at rest: the design's g(theta_f)
            np.testing.assert_allclose(ctrl.reference_state(5.0)[1], want, rtol=1e-12)
            np.testing.assert_allclose(got, want, rtol=1e-12)
        elif name in ("composite-sp", "paper-gains"):
            # the fast part acts on q - q_bar: zero at q = 0 only when q_bar = 0, so
            # compare the slow part alone
            np.testing.assert_allclose(ctrl.slow_parts(5.0, x)[0], want, rtol=1e-12)
        else:
            np.testing.assert_allclose(got, want, rtol=1e-12)
        if extra:       # and it is not the plant's
            assert not np.allclose(want, model.gravity_torque(theta), rtol=1e-3)


def test_design_without_gravity_does_not_compensate():
    """A design that leaves gravity out (design gravity [0, 0]) sags like an
    uncompensated arm: the compensation comes from the design model, not the plant."""
    ct = {"name": "computed-torque", "Kps": 25.0, "Kvs": 10.0}
    good = simulate(_config("III", ct))
    bad = simulate(_config("III", {**ct, "design": {"gravity": [0.0, 0.0]}}))
    assert np.all(_settled(bad) > 100 * _settled(good))


def test_slow_model_gravity_is_the_chains():
    cfg = _config("IV", {"name": "pd"}, links=[{"length": 0.5, "rho": 0.2, "EI": 20.0,
                                                  "damping": [0.015, 0.02]}] * 2,
                  joints=[{"type": "flexible", "Ir": 0.02, "G": 10.0, "ks": 100.0,
                           "hub_mass": 0.3}] * 2)
    chain = build_model(cfg)
    slow = SlowModel(chain)
    assert slow.gravity
    for theta in ([0.0, 0.0], [0.3, -1.2], [-math.pi / 2, 0.5]):
        np.testing.assert_array_equal(slow.gravity_torque(np.array(theta)),
                                      chain.gravity_torque(np.array(theta)))
    assert not SlowModel(build_model(_config("IV", {"name": "pd"}, gravity=None))).gravity


def test_static_deflection_is_the_static_equilibrium_of_one_link():
    """One link, linear kinematics: U_g is linear in q, so the slow model's sag at rest
    (K_w q_bar = -dU_g/dq at q = 0) is the chain's static equilibrium exactly."""
    cfg = parse_config({"preset": "I", "n_modes": 4, "gravity": G})
    chain = build_model(cfg)
    Q, _ = chain.static_equilibrium(np.zeros(1))
    e = SlowModel(chain).static_deflection(np.zeros(1))
    np.testing.assert_allclose(e, Q[chain.n_flex + chain.n:], rtol=1e-9)
    assert np.abs(e).max() > 1e-3


def test_reference_rest_rows_hold_the_sag():
    """The quasi-steady state before and after the move is the static sag (zero without
    gravity), continuous with the table at 0 and t_d."""
    cfg = _config("III", {"name": "composite-sp"}, theta=(-0.5, 0.0), thetaf=(0.2, 0.3))
    ctrl, _ = _controller(cfg)
    ref, slow = ctrl.ref, ctrl.slow
    ne = ref.n_e
    np.testing.assert_allclose(ref.elastic(-1.0)[:ne], slow.static_deflection(
        np.array([-0.5, 0.0])), rtol=1e-12)
    np.testing.assert_allclose(ref.elastic(9.0)[:ne], slow.static_deflection(
        np.array([0.2, 0.3])), rtol=1e-12)
    assert np.abs(ref.elastic(9.0)[:ne]).max() > 1e-3
    scale = np.abs(ref.e_bar).max()
    assert np.abs(ref.elastic(1e-9)[:ne] - ref.elastic(-1.0)[:ne]).max() < 1e-6 * scale
    assert np.abs(ref.elastic(1.0 - 1e-9)[:ne] - ref.elastic(9.0)[:ne]).max() < 1e-6 * scale
    flat, _ = _controller(_config("III", {"name": "composite-sp"}, gravity=None))
    assert not flat.ref.rest_after.any() and not flat.ref.rest_before.any()


def test_rest_to_rest_plan_is_refused_under_gravity():
    cfg = _config("III", {"name": "composite-sp", "path": "rest-to-rest"}, thetaf=(0.5, 0.0))
    with pytest.raises(ConfigError) as exc:
        _controller(cfg)
    assert exc.value.field == "controller.path"


def _tracking_errors(EI, velocity_terms):
    """max_tracking_error of computed torque on a quintic, without and with gravity (the
    latter started from the static equilibrium, as the former starts from its own)."""
    links = [{"length": 0.5, "rho": 0.2, "EI": EI, "damping": [0.015, 0.02]}] * 2
    ct = {"name": "computed-torque", "velocity_terms": velocity_terms}
    dt = 0.0005 * math.sqrt(200.0 / EI)          # the highest mode's frequency ~ sqrt(EI)
    out = []
    for g in (None, G):
        cfg = _config("III", ct, gravity=g, theta=(-0.8, 0.3), thetaf=(0.7, -0.4), t_end=2.0,
                      links=links)
        init = {}
        if g is not None:
            m = build_model(cfg)
            Q, _ = m.static_equilibrium(np.array([-0.8, 0.3]))
            init["q"] = Q[m.n_flex + m.n:].reshape(m.n, m.n_modes).tolist()
        cfg = cfg.model_copy(update={
            "initial": cfg.initial.model_copy(update=init),
            "solver": cfg.solver.model_copy(update={"dt": dt})})
        out.append(simulate(cfg).metrics["max_tracking_error"])
    return out


def test_near_rigid_computed_torque_tracks_as_without_gravity():
    """A stiff (near-rigid) arm: with g(theta) compensated the tracking error of a quintic
    is what it is without gravity (a rigid arm's error dynamics do not see the weight; the
    error here is eq 106's missing f1); uncompensated, the weight alone would cost about
    g / (M_r Kps) ~ 1 rad. The difference is the links' sag, O(1/EI)."""
    e0, eg = _tracking_errors(2000.0, False)
    assert np.all(e0 > 1e-2)                 # a non-trivial error to compare
    np.testing.assert_allclose(eg, e0, rtol=0.01)
    soft = _tracking_errors(200.0, False)
    assert np.all(np.abs(soft[1] - soft[0]) > 5 * np.abs(eg - e0))


def test_near_rigid_computed_torque_with_f1_converges_to_the_rigid_limit():
    """With f1 (gravity then comes through the chain's h) the rigid-arm error vanishes and
    what is left with and without gravity is the links' flexibility: the difference falls
    by about 10x for 10x the stiffness."""
    stiff = _tracking_errors(2000.0, True)
    soft = _tracking_errors(200.0, True)
    d_stiff, d_soft = (np.abs(e[1] - e[0]) for e in (stiff, soft))
    assert np.all(d_stiff < 0.2 * d_soft)
    assert np.all(d_stiff < 2e-4)


def test_slow_control_kernel_adds_the_gravity_torque():
    """The per-step kernel: without f1 it adds the theta rows of g; with f1 it adds h's
    (which hold g already) and ignores g; compiled and pure Python alike."""
    from flexrun.controllers import _kernels as ck

    cfg = _config("IV", {"name": "pd"})
    chain = build_model(cfg)
    slow = SlowModel(chain)
    theta, rates = np.array([0.3, -0.6]), np.array([0.4, 0.2])
    x = chain.pack(theta=theta, theta_dot=rates)
    M, h = slow.mass_bias(theta, rates)
    g = slow.gravity_force(theta)
    Mr, f1 = slow.inertia(theta, rates)
    pos, vel, acc, jerk = theta + 0.1, rates, np.array([1.0, -2.0]), np.zeros(2)
    Kps, Kvs = 5.0 * np.eye(2), 2.0 * np.eye(2)
    v = acc + Kps @ (pos - theta)
    common = (pos, vel, acc, jerk, Kps, Kvs, slow.J_flex, slow.S_def, chain.n_flex,
              chain.n_dof)
    for fn in (ck.slow_control, ck.kernels.slow_control):
        tau_g = fn(x, M, h, g, *common, False, True)[0]
        tau_0 = fn(x, M, h, g, *common, False, False)[0]
        tau_f1 = fn(x, M, h, 7.0 * g, *common, True, True)[0]
        np.testing.assert_allclose(tau_0, Mr @ v, rtol=1e-12)
        np.testing.assert_allclose(tau_g, Mr @ v + slow.gravity_torque(theta), rtol=1e-12)
        np.testing.assert_allclose(tau_f1, Mr @ v + f1, rtol=1e-12)
    assert np.abs(slow.gravity_torque(theta)).min() > 0.1


def test_shipped_vertical_arm_composite_holds_where_pd_sags():
    """experiments/physics/vertical_arm_composite.toml against its pd counterpart."""
    from pathlib import Path

    from flexrun.config import load_config

    physics = Path(__file__).resolve().parents[2] / "experiments" / "physics"
    comp = simulate(load_config(physics / "vertical_arm_composite.toml"))
    pd = simulate(load_config(physics / "vertical_arm_pd.toml"))
    assert comp.ok and pd.ok
    assert np.all(comp.metrics["final_tracking_error"] < 1e-3)
    assert np.all(pd.metrics["final_tracking_error"] > 0.05)
    assert comp.info["closed_loop"] == "compiled"
