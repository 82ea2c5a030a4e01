"""Run configuration: TOML files validated by pydantic v2 models.

A config names the model (a preset of the paper or the general chain with per-link and
per-joint tables), the input, the solver, the horizon and the output grid. Loading goes

    TOML text -> dict -> preset expanded underneath -> ``--set`` overrides -> validated Config

and every failure is a :class:`~flexrun.errors.ConfigError` naming the file, the line (for
TOML syntax errors) and the dotted field path. Nothing in a config is evaluated as code:
override values are parsed as TOML literals.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    field_validator,
    model_validator,
)

from flexrun.config.control import (
    DESIGN_KEYS,
    Design,
    Disturbance,
    Friction,
    Sensor,
    Shaper,
    design_errors,
    merge_design,
)
from flexrun.registry import input_registry
from flexrun.simulation.methods import METHODS
from flexrun.util.suggest import did_you_mean
from flexrun.util.text import CONTROL
from flexrun.util.tomlvalues import MAX_DEPTH

__all__ = ["Config", "LinkConfig", "JointConfig", "PayloadConfig", "InputConfig", "SolverConfig",
           "InitialConfig", "ReferenceConfig", "MetricsConfig", "ControllerConfig", "MotionConfig",
           "MOTION_PARAMETERS", "check_label",
           "MAX_DEPTH", "DT_MIN", "RTOL_MIN", "ATOL_MIN", "MAX_CONFIG_BYTES", "MAX_LABEL",
           "MAX_GRAVITY", "MAX_TURN_PER_STEP"]

#: Largest config file read [bytes].
MAX_CONFIG_BYTES = 16 * 2**20
#: The validity limits of the linear kinematics when ``[metrics]`` sets none: max |w_i| / l_i
#: and max link rate / first clamped frequency (docs/model.md, validity indicators).
DEFLECTION_LIMIT = 0.05
RATE_LIMIT = 0.5
#: Largest magnitude of ``gravity`` [m/s^2] (about 1000 g): beyond it a config is refused.
MAX_GRAVITY = 1e4
#: Most a ``[motion]`` spin-up may turn its joint in one RK4 step [rad] (RK4 integrates a
#: rotation at rate Omega stably up to Omega dt = 2.83; at 1 it is 5e-3 rad off per step).
MAX_TURN_PER_STEP = 1.0
#: Smallest fixed step [s]: below it round-off dominates any step a model needs.
DT_MIN = 1e-9
#: Tolerance floors of the adaptive solvers (scipy's own floor on rtol is 100 eps).
RTOL_MIN, ATOL_MIN = 1e-13, 1e-15
#: Longest label (``name``, plugin names) accepted.
MAX_LABEL = 200


def check_label(value: str) -> str:
    """A label is one printable line: no control characters, at most :data:`MAX_LABEL` long.

    Raises
    ------
    ValueError
    """
    if CONTROL.search(value):
        raise ValueError("must not contain control characters (newline, tab, escape, NUL)")
    if len(value) > MAX_LABEL:
        raise ValueError(f"is {len(value)} characters long; at most {MAX_LABEL}")
    return value


Label = Annotated[str, AfterValidator(check_label)]

def _field(*default: Any, description: str, unit: str | None = None,
           schema: dict | None = None, **kw: Any) -> Any:
    """A config field with its description and unit (``unit`` goes to the JSON schema:
    an SI unit, ``"-"`` for a dimensionless number; none for text and switches), and
    ``schema``: more JSON-schema keys for a field its validator checks (choices, sizes)."""
    extra = {**({"unit": unit} if unit is not None else {}), **(schema or {})} or None
    return Field(*default, description=description, json_schema_extra=extra, **kw)


Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
FloatOrList = float | list[float]


class _Strict(BaseModel):
    # strict: no lax coercion ("0.001" is not a number, 1 is not true, true is not 1);
    # allow_inf_nan: every float is finite (nothing in a config means infinity)
    model_config = ConfigDict(extra="forbid", validate_default=True, strict=True,
                              allow_inf_nan=False)


class LinkConfig(_Strict):
    """One link: ``length`` [m], ``rho`` [kg/m], ``EI`` [N m^2], modal ``damping`` [N m s]."""

    length: Positive = _field(description="link length l_i", unit="m")
    rho: Positive = _field(description="linear mass density rho_i", unit="kg/m")
    EI: Positive = _field(description="flexural rigidity EI_i", unit="N m^2")
    damping: list[NonNegative] = _field(
        default_factory=lambda: [0.0], min_length=1, unit="N m s",
        description="modal damping of the link's modes (one value for all, or one per mode)")


class JointConfig(_Strict):
    """One joint: ``type``, rotor inertia ``Ir`` [kg m^2], gear ratio ``G``, stiffness ``ks``
    [N m/rad] (flexible joints), ``hub_mass`` [kg] at the joint."""

    type: Literal["rigid", "flexible"] = _field(
        "rigid", description="rigid joint (alpha = theta) or flexible joint (torsional spring ks "
        "between rotor and link)")
    Ir: NonNegative = _field(0.0, description="rotor inertia Ir_i (seen on the link side as "
                             "G^2 Ir)", unit="kg m^2")
    G: Positive = _field(1.0, description="gear ratio G_i", unit="-")
    ks: Positive | None = _field(None, description="joint stiffness ks_i (flexible joints)",
                                 unit="N m/rad")
    hub_mass: NonNegative = _field(0.0, description="hub mass m_h,i at the joint (i >= 2)",
                                   unit="kg")
    friction: Friction | None = _field(None, description="Coulomb and viscous friction on the "
                                       "actuated coordinate (docs/controllers.md)")

    @model_validator(mode="after")
    def _ks_for_flexible(self):
        if self.type == "flexible" and self.ks is None:
            raise ValueError("a flexible joint needs ks > 0")
        return self


class PayloadConfig(_Strict):
    """Tip payload ``mass`` [kg] and ``inertia`` about its centre [kg m^2]."""

    mass: NonNegative = _field(0.0, description="tip payload mass M_P", unit="kg")
    inertia: NonNegative = _field(0.0, description="payload rotational inertia I_P about its "
                                  "centre", unit="kg m^2")


class InputConfig(_Strict):
    """Open-loop torque input (per joint where a list is given).

    ``type`` names a registered input (:data:`flexrun.registry.input_registry`); the
    built-in ones:

    - ``none``: zero torque;
    - ``bang-bang``: ``amplitude`` [N m], ``duration`` T [s], ``t0`` [s], ``switch`` fraction;
    - ``step``: ``amplitude`` from ``t0`` on;
    - ``constant``: ``amplitude`` throughout;
    - ``table``: ``t`` (k,) [s] and ``tau`` (k, n) [N m], linear, held outside.

    Keys other than these are accepted only when the input declares them in its
    ``OPTIONS`` (a plugin's own options, in ``model_extra``).
    """

    model_config = ConfigDict(extra="allow", validate_default=True, strict=True,
                              allow_inf_nan=False)

    type: Label = _field(
        "none", description="a registered input: none, bang-bang, step, constant, table, or "
        "an input plugin's (flexrun plugins lists them)")
    amplitude: FloatOrList = _field(0.0, description="torque amplitude (one for all joints, "
                                    "or one per joint)", unit="N m")
    duration: Annotated[FloatOrList, Field()] = _field(
        0.5, description="bang-bang duration T (per joint where a list)", unit="s")
    t0: FloatOrList = _field(0.0, description="start time of the bang-bang or step", unit="s")
    switch: FloatOrList = _field(0.5, description="bang-bang switch point as a fraction of "
                                 "the duration, in [0, 1]", unit="-")
    t: list[float] | None = _field(None, description="table times (k,), strictly increasing",
                                   unit="s")
    tau: list[list[float]] | list[float] | None = _field(
        None, description="table torques (k, n), interpolated linearly, held outside",
        unit="N m")

    @field_validator("type")
    @classmethod
    def _registered(cls, v):
        if v not in input_registry:
            raise ValueError(f"unknown input {v!r}{did_you_mean(v, input_registry.names())} "
                             f"(registered: {', '.join(input_registry.names())})")
        return v

    @model_validator(mode="after")
    def _options(self):
        extra = sorted(set(self.model_extra or {}) - set(input_registry.get(self.type).OPTIONS))
        if extra:
            raise ValueError(f"{extra[0]!r} is not an option of input {self.type!r}")
        return self

    @model_validator(mode="after")
    def _check(self):
        for name in ("duration",):
            v = np.atleast_1d(getattr(self, name))
            if self.type == "bang-bang" and np.any(v <= 0):
                raise ValueError(f"{name} must be > 0")
        sw = np.atleast_1d(self.switch)
        if np.any((sw < 0) | (sw > 1)):
            raise ValueError("switch must lie in [0, 1]")
        if self.type == "table":
            if not self.t or self.tau is None:
                raise ValueError("a table input needs t and tau")
            t = np.asarray(self.t, float)
            if np.any(np.diff(t) <= 0):
                raise ValueError("table times t must be strictly increasing")
            if len(self.tau) != len(t):
                raise ValueError(f"tau has {len(self.tau)} rows for {len(t)} times")
        return self


class SolverConfig(_Strict):
    """Integration settings.

    ``method`` is ``rk4`` (fixed step ``dt``) or a scipy ``solve_ivp`` method with
    ``rtol``/``atol``; ``t_end`` is the horizon [s]; ``output_dt`` the output spacing [s]
    (default: ``dt``); ``check_step`` says what an RK4 step outside the stability region
    does (``"substep"``: split into stable sub-steps; ``"refuse"``; ``"off"``).
    """

    method: Literal[METHODS] = _field(  # type: ignore[valid-type]
        "rk4", description="rk4 (fixed step dt) or a scipy solve_ivp method (adaptive, "
        "rtol/atol)")
    dt: Positive = _field(1e-3, description="RK4 step (adaptive methods: the first step "
                          "bound)", unit="s")
    t_end: Positive = _field(5.0, description="horizon: the run covers [0, t_end]", unit="s")
    output_dt: Positive | None = _field(None, description="spacing of the stored samples "
                                        "(default: dt)", unit="s")
    rtol: Positive = _field(1e-8, description="relative tolerance of the adaptive methods",
                            unit="-")
    atol: Positive = _field(1e-10, description="absolute tolerance of the adaptive methods "
                            "(on the state: rad, m and their rates)", unit="-")
    check_step: Literal["substep", "refuse", "off"] | bool = _field(
        "substep", description="what an RK4 step outside the stability region of the "
        "model's fastest mode does: split each step into equal stable sub-steps (substep), "
        "refuse the run (refuse, also true), or nothing (off, also false)")

    @field_validator("check_step")
    @classmethod
    def _step_policy(cls, v):
        return ("refuse" if v else "off") if isinstance(v, bool) else v
    max_steps: Annotated[int, Field(ge=1)] | None = _field(
        None, description="largest number of integration steps allowed (default: the "
        "built-in limit)", unit="-")

    @field_validator("dt", "output_dt")
    @classmethod
    def _step_floor(cls, v):
        if v is not None and v < DT_MIN:
            raise ValueError(f"must be >= {DT_MIN:g} s")
        return v

    @field_validator("rtol", "atol")
    @classmethod
    def _tolerance_floor(cls, v, info):
        floor = RTOL_MIN if info.field_name == "rtol" else ATOL_MIN
        if v < floor:
            raise ValueError(f"must be >= {floor:g} (an adaptive solver cannot reach less)")
        return v

    @model_validator(mode="after")
    def _check(self):
        if self.t_end < self.dt:
            raise ValueError(f"t_end = {self.t_end:g} s is shorter than dt = {self.dt:g} s")
        if self.method == "rk4":
            k = self.t_end / self.dt
            if k > 2**52:
                raise ValueError(f"t_end / dt = {k:.3g} steps cannot be counted")
            if abs(k - round(k)) > 1e-6:
                raise ValueError(f"t_end = {self.t_end:g} s is not a whole number of steps "
                                 f"dt = {self.dt:g} s")
        if self.output_dt is not None and self.output_dt > self.t_end:
            raise ValueError("output_dt is longer than t_end")
        return self

    def n_outputs(self) -> int:
        """Length of :meth:`output_times`, counted without building it."""
        h = self.output_dt or self.dt
        k = int(np.floor(self.t_end / h + 1e-9))
        return k + 1 + int(self.t_end - k * h > 1e-9 * h)

    def output_times(self) -> np.ndarray:
        h = self.output_dt or self.dt
        k = int(np.floor(self.t_end / h + 1e-9))
        t = np.arange(k + 1) * h
        if self.t_end - t[-1] > 1e-9 * h:
            t = np.append(t, self.t_end)
        return t


class InitialConfig(_Strict):
    """Initial state; omitted parts are zero and ``alpha`` defaults to ``theta``."""

    theta: list[float] | None = _field(None, description="link angles theta_i (n)",
                                       unit="rad")
    alpha: list[float] | None = _field(None, description="rotor angles alpha_i (n; default "
                                       "theta)", unit="rad")
    theta_dot: list[float] | None = _field(None, description="link angle rates (n)",
                                           unit="rad/s")
    alpha_dot: list[float] | None = _field(None, description="rotor angle rates (n)",
                                           unit="rad/s")
    q: list[list[float]] | None = _field(None, description="modal coordinates (n, n_modes)",
                                         unit="m")
    q_dot: list[list[float]] | None = _field(None, description="modal coordinate rates "
                                             "(n, n_modes)", unit="m/s")


class ReferenceConfig(_Strict):
    """Quintic reference of eq 112: ``theta0`` -> ``thetaf`` [rad] in ``t_d`` [s]."""

    type: Literal["quintic"] = _field("quintic", description="reference shape (the quintic "
                                      "of eq 112)")
    theta0: list[float] = _field(description="start link angles (n)", unit="rad")
    thetaf: list[float] = _field(description="final link angles (n)", unit="rad")
    t_d: Positive = _field(description="duration of the move", unit="s")


class MetricsConfig(_Strict):
    """Settings of the run's metrics: ``settle_band`` [rad] of the settling time."""

    settle_band: Positive = _field(1e-3, description="half-width of the band of the settling "
                                   "time", unit="rad")
    deflection_limit: Positive | None = _field(
        None, description="linear kinematics: max |w_i| / l_i above which the run warns "
        "(default 0.05; docs/model.md, validity indicators)", unit="-")
    rate_limit: Positive | None = _field(
        None, description="linear kinematics: max link rate / first clamped frequency above "
        "which the run warns (default 0.5)", unit="-")


#: The prescribed-motion profiles of ``[motion]`` and the parameters each takes.
MOTION_PARAMETERS = {"spin-up": ("Omega", "T"), "quintic": ("thetaf", "t_d"),
                     "table": ("t", "theta")}


class MotionConfig(_Strict):
    """Prescribed motion of rigid joints (docs/model.md, prescribed joint motion).

    ``joint`` is one 1-based joint index or a list; ``type`` the profile: ``spin-up``
    (``Omega`` [rad/s], ``T`` [s]), ``quintic`` (``thetaf`` [rad], ``t_d`` [s]) or ``table``
    (``t`` [s], ``theta`` [rad]). A parameter is one value for every prescribed joint or a
    list with one per joint (in the order of ``joint``); a table's ``theta`` is one column
    (k,) for every joint or rows (k, m) of one value per joint.
    """

    joint: int | list[int] = _field(
        description="the prescribed joint (1-based index of a rigid joint) or a list of them",
        unit="-")
    type: Literal["spin-up", "quintic", "table"] = _field(
        description="spin-up (Omega, T), quintic (thetaf, t_d) or table (t, theta)")
    Omega: FloatOrList | None = _field(None, description="spin-up: final rate (per joint "
                                       "where a list)", unit="rad/s")
    T: FloatOrList | None = _field(None, description="spin-up: duration of "
                                                 "the spin-up (per joint where a list)",
                                                 unit="s")
    thetaf: FloatOrList | None = _field(None, description="quintic: final angle from the "
                                        "initial one (per joint where a list)", unit="rad")
    t_d: FloatOrList | None = _field(None, description="quintic: duration of "
                                                   "the move (per joint where a list)",
                                                   unit="s")
    t: list[float] | None = _field(None, description="table: times (k,), strictly "
                                   "increasing, k >= 2", unit="s")
    # elements as a union (not two list types): an error names the element, not a member
    theta: list[float | list[float]] | None = _field(
        None, description="table: angles (k,) for every joint or (k, m) one column per "
        "joint; a cubic spline with zero end rates, held outside", unit="rad")

    @field_validator("joint")
    @classmethod
    def _distinct(cls, v):
        if isinstance(v, list) and (not v or len(set(v)) != len(v)):
            raise ValueError("must be a joint index or a non-empty list of distinct indices")
        if min(v if isinstance(v, list) else [v]) < 1:
            raise ValueError("joints are numbered from 1")
        return v

    @field_validator("T", "t_d")
    @classmethod
    def _positive(cls, v):
        if v is not None and min(v if isinstance(v, list) else [v], default=1.0) <= 0:
            raise ValueError("must be > 0")
        return v

    @field_validator("t")
    @classmethod
    def _increasing(cls, v):
        if v is not None and (len(v) < 2 or any(b <= a for a, b in zip(v, v[1:],
                                                                         strict=False))):
            raise ValueError("table times t must be at least two, strictly increasing")
        return v

    @property
    def joints(self) -> list[int]:
        """The prescribed joints, 1-based, as a list."""
        return self.joint if isinstance(self.joint, list) else [self.joint]


#: The field that sets a profile's rate, by type of motion (named by the step check).
_RATE_KEY = {"spin-up": "Omega", "quintic": "thetaf", "table": "theta"}


def _per_joint(v, m: int) -> list[float]:
    return list(v) if isinstance(v, list) else [v] * m


def _fastest_rate(mo: MotionConfig, theta0: list[float] | None) -> float:
    """The largest rate [rad/s] of a ``[motion]`` profile (the quintic's peak 15/8 of its
    mean rate; a table's steepest segment)."""
    m = len(mo.joints)
    if mo.type == "spin-up":
        return max(abs(w) for w in _per_joint(mo.Omega, m))
    if mo.type == "quintic":
        start = [0.0 if theta0 is None else theta0[k - 1] for k in mo.joints]
        return max(1.875 * abs(f - a) / d for f, a, d in zip(
            _per_joint(mo.thetaf, m), start, _per_joint(mo.t_d, m), strict=True))
    rows = [r if isinstance(r, list) else [r] for r in mo.theta]
    return max(abs(b - a) / (t1 - t0) for r0, r1, t0, t1 in zip(
        rows, rows[1:], mo.t, mo.t[1:], strict=False) for a, b in zip(r0, r1, strict=False))


class ControllerConfig(BaseModel):
    """Controller ``name`` (a registered controller) and its own options.

    Options other than the common ones are passed to the controller, which validates them.
    """

    model_config = ConfigDict(extra="allow", strict=True, allow_inf_nan=False)

    name: Label = _field("open-loop", description="a registered controller (flexrun "
                         "plugins); its own options sit beside the common ones")
    sampling: Literal["zoh", "continuous"] = _field(
        "zoh", description="zoh: feedback held over each integration step; continuous: "
        "evaluated at every stage")
    saturation: Positive | list[Positive] | None = _field(
        None, description="limit on |total torque| (one for all joints, or one per joint)",
        unit="N m")
    design: Design | None = _field(None, description="the model the controller is designed "
                                   "on: the plant's with these values replaced "
                                   "(docs/controllers.md)")


class Config(_Strict):
    """A complete run configuration. See ``docs/config.md`` for every field."""

    name: Label | None = _field(None, description="label of the run (reports, listings); not "
                                "part of the run id")
    model: Label = _field("chain", description="a registered model plugin")
    preset: Label | None = _field(None, description="a paper model (I, II, III, IV) expanded "
                                  "under this file's values")
    basis: Literal["paper", "clamped-mass", "clamped-free"] = _field(
        "paper", description="assumed-mode basis of the links (docs/model.md)")
    n_modes: Annotated[int, Field(ge=1, le=12)] = _field(2, description="assumed modes per "
                                                         "link", unit="-")
    gravity: list[float] | None = _field(
        None, description="gravity vector [g_x, g_y] in the base frame (default [0, 0]; "
        "[0, -9.81] is a vertical-plane arm)", unit="m/s^2",
        schema={"minItems": 2, "maxItems": 2})
    kinematics: str | None = _field(
        None, description="linear (the paper's, default), second (consistent linearisation: "
        "centrifugal stiffening) or exact (inextensible large deflection)",
        schema={"enum": ["linear", "second", "exact", None]})
    links: list[LinkConfig] = _field(min_length=1, description="the links from the base, one "
                                     "table each")
    joints: list[JointConfig] = _field(min_length=1, description="the joints from the base "
                                       "(joint i drives link i)")
    payload: PayloadConfig = _field(default_factory=PayloadConfig,
                                    description="tip payload of the last link")
    input: InputConfig = _field(default_factory=InputConfig,
                                description="open-loop torque input")
    reference: ReferenceConfig | None = _field(None, description="reference trajectory of "
                                               "the tracking controllers")
    controller: ControllerConfig = _field(default_factory=ControllerConfig,
                                          description="feedback controller and its options")
    solver: SolverConfig = _field(default_factory=SolverConfig,
                                  description="integration settings")
    initial: InitialConfig = _field(default_factory=InitialConfig,
                                    description="initial state (omitted parts are zero)")
    metrics: MetricsConfig | None = _field(None, description="settings of the run's metrics")
    sensor: Sensor | None = _field(None, description="noise and quantisation of what the "
                                   "controller reads (docs/controllers.md)")
    disturbance: Disturbance | None = _field(None, description="disturbance torques at the "
                                             "joints (docs/controllers.md)")
    shaper: Shaper | None = _field(None, description="input shaper of the open-loop input or "
                                   "the reference (docs/controllers.md)")
    motion: MotionConfig | None = _field(None, description="prescribed motion of rigid "
                                         "joints (docs/model.md, prescribed joint motion)")
    sweep: dict[str, Any] | None = _field(None, description="sweep definition (flexrun sweep; "
                                          "docs/sweeps.md), ignored by simulate")
    _source: str = PrivateAttr(default="config")

    @property
    def source(self) -> str:
        """Where the config came from (file name), for messages."""
        return self._source

    @field_validator("gravity")
    @classmethod
    def _gravity(cls, v):
        if v is not None and len(v) != 2:
            raise ValueError(f"gravity must be [g_x, g_y] (2 values), got {len(v)}")
        if v is not None and math.hypot(*v) > MAX_GRAVITY:
            raise ValueError(f"|g| = {math.hypot(*v):.3g} m/s^2 is not a gravity (at most "
                             f"{MAX_GRAVITY:g} m/s^2, about 1000 g)")
        return v

    @field_validator("kinematics")
    @classmethod
    def _kinematics(cls, v):
        choices = ("linear", "second", "exact")
        if v is not None and v not in choices:
            raise ValueError(f"unknown kinematics {v!r}{did_you_mean(v, choices)} (expected "
                             "linear, second or exact)")
        return v

    @model_validator(mode="after")
    def _shapes(self):
        n = len(self.links)
        if len(self.joints) != n:
            raise ValueError(f"{n} links but {len(self.joints)} joints")
        for key in ("amplitude", "duration", "t0", "switch"):
            v = getattr(self.input, key)
            if isinstance(v, list) and len(v) != n:
                raise ValueError(f"input.{key} has {len(v)} values for {n} joints")
        if self.input.type == "table":
            tau = self.input.tau
            rows = [len(r) if isinstance(r, list) else None for r in tau]
            if len(set(rows)) > 1:
                i = next(i for i, r in enumerate(rows) if r != rows[0])
                raise ValueError(f"input.tau is ragged: row {i} has "
                                 f"{rows[i] if rows[i] is not None else 'a number'}, row 0 "
                                 f"{rows[0] if rows[0] is not None else 'a number'}")
            width = 1 if rows[0] is None else rows[0]
            if width != n:
                raise ValueError(f"input.tau has {width} columns for {n} joints")
        ini = self.initial
        for key in ("theta", "alpha", "theta_dot", "alpha_dot"):
            v = getattr(ini, key)
            if v is not None and len(v) != n:
                raise ValueError(f"initial.{key} has {len(v)} values for {n} links")
        for key in ("q", "q_dot"):
            v = getattr(ini, key)
            if v is not None and (len(v) != n or any(len(r) != self.n_modes for r in v)):
                got = f"{len(v)} rows of {sorted({len(r) for r in v})} values"
                raise ValueError(f"initial.{key} must have shape ({n}, {self.n_modes}) "
                                 f"(got {got})")
        sat = self.controller.saturation
        if isinstance(sat, list) and len(sat) != n:
            raise ValueError(f"controller.saturation has {len(sat)} values for {n} joints")
        if self.reference is not None:
            for key in ("theta0", "thetaf"):
                if len(getattr(self.reference, key)) != n:
                    raise ValueError(f"reference.{key} must have {n} values")
        self._check_control(n)
        return self

    def _check_control(self, n: int) -> None:
        """The control-study tables against the model (flexrun.config.control)."""
        self._check_motion(n)
        lists = {"sensor": (self.sensor, ("theta", "theta_dot", "alpha", "alpha_dot", "q",
                                          "q_dot", "encoder")),
                 "disturbance": (self.disturbance, ("t0", "amplitude", "std"))}
        for name, (table, keys) in lists.items():
            for key in keys if table is not None else ():
                v = getattr(table, key)
                if isinstance(v, list) and len(v) != n:
                    raise ValueError(f"{name}.{key} has {len(v)} values for {n} joints")
        d = self.disturbance
        if d is not None and d.type == "table":
            if not d.t or d.tau is None:
                raise ValueError("disturbance.t, disturbance.tau: a table disturbance needs "
                                 "both")
            if any(b <= a for a, b in zip(d.t, d.t[1:], strict=False)):
                raise ValueError("disturbance.t must be strictly increasing")
            if len(d.tau) != len(d.t):
                raise ValueError(f"disturbance.tau has {len(d.tau)} rows for {len(d.t)} "
                                 "times")
            if any(len(r) != n if isinstance(r, list) else False for r in d.tau) or len(
                    {isinstance(r, list) for r in d.tau}) > 1:
                raise ValueError(f"disturbance.tau must have {n} columns (or be one value "
                                 "per time)")
        if self.shaper is not None:
            for key in ("frequency", "zeta"):
                v = getattr(self.shaper, key)
                if v is not None and len(v) != len(self.shaper.modes):
                    raise ValueError(f"shaper.{key} has {len(v)} values for "
                                     f"{len(self.shaper.modes)} modes")
            n_el = n * self.n_modes
            for m in self.shaper.modes:
                if m > n_el:
                    raise ValueError(f"shaper.modes: mode {m} is beyond the model's {n_el} "
                                     f"elastic modes ({n} links x n_modes = {self.n_modes})")
        if self.controller.design is not None:
            self.design_config()

    def _check_motion(self, n: int) -> None:
        """``[motion]`` against the model and the other tables (docs/model.md, prescribed
        joint motion). The input torque of a prescribed joint is checked on the built
        signal (:func:`flexrun.run.build.build_motion`)."""
        mo = self.motion
        if mo is None:
            return
        for k in mo.joints:
            if k > n:
                raise ValueError(f"motion.joint: joint {k} does not exist (the model has {n} "
                                 "joints)")
            if self.joints[k - 1].type != "rigid":
                raise ValueError(f"motion.joint: joint {k} is flexible; only a rigid joint's "
                                 "angle can be prescribed")
        for i, j in enumerate(self.joints):
            if j.friction is not None:
                why = ("it is prescribed (motion.joint); friction acts on a driven joint only"
                       if i + 1 in mo.joints else "friction is not supported with [motion]")
                raise ValueError(f"joints.{i}.friction: {why}")
        if self.controller.name != "open-loop":
            raise ValueError(f"controller.name: a run with [motion] is open loop; controller "
                             f"{self.controller.name!r} would drive the prescribed joint "
                             "too")
        if self.disturbance is not None:
            raise ValueError("disturbance: disturbance torques are not supported with "
                             "[motion]")
        m = len(mo.joints)
        wanted = MOTION_PARAMETERS[mo.type]
        for key in ("Omega", "T", "thetaf", "t_d", "t", "theta"):
            v = getattr(mo, key)
            if key not in wanted and v is not None:
                raise ValueError(f"motion.{key}: not a parameter of a {mo.type} motion (it "
                                 f"takes {' and '.join(wanted)})")
            if key in wanted and v is None:
                raise ValueError(f"motion.{key}: a {mo.type} motion needs {' and '.join(wanted)}")
            if key in ("Omega", "T", "thetaf", "t_d") and isinstance(v, list) and len(v) != m:
                raise ValueError(f"motion.{key} has {len(v)} values for {m} prescribed "
                                 f"joint{'s' if m != 1 else ''}")
        if mo.type == "table":
            if len(mo.theta) != len(mo.t):
                raise ValueError(f"motion.theta has {len(mo.theta)} rows for {len(mo.t)} "
                                 "times")
            rows = {len(r) if isinstance(r, list) else None for r in mo.theta}
            if len(rows) > 1 or rows not in ({None}, {m}):
                raise ValueError(f"motion.theta: must be one angle per time or rows of {m} "
                                 f"angle{'s' if m != 1 else ''} (one per prescribed joint)")
        rates = self.initial.theta_dot
        if rates is not None and any(rates[k - 1] != 0.0 for k in mo.joints):
            raise ValueError("initial.theta_dot: a prescribed joint starts at its profile's "
                             "rate; leave it out or 0")
        if self.solver.method == "rk4":
            self._check_motion_step(mo)

    def _check_motion_step(self, mo: MotionConfig) -> None:
        """An RK4 step must resolve the profile: the spin-up time, the quintic's duration
        and the table's spacing at least one step ``solver.dt``, and a spin-up turning the
        joint by less than :data:`MAX_TURN_PER_STEP` rad per step (the profile is sampled
        at the half steps; a shorter one is not seen, and its driving torque is lost)."""
        dt = self.solver.dt
        scales = {"T": mo.T, "t_d": mo.t_d,
                  "t": None if mo.t is None else [b - a for a, b in zip(mo.t, mo.t[1:],
                                                                         strict=False)]}
        for key, v in scales.items():
            shortest = min(v if isinstance(v, list) else [v]) if v is not None else None
            if shortest is not None and shortest < dt:
                what = "spacing" if key == "t" else "time"
                raise ValueError(f"motion.{key}: a {what} of {shortest:g} s is shorter than "
                                 f"the RK4 step solver.dt = {dt:g} s, which cannot resolve "
                                 "the profile; lengthen it or take a smaller dt")
        fastest, key = _fastest_rate(mo, self.initial.theta), _RATE_KEY[mo.type]
        if fastest * dt > MAX_TURN_PER_STEP:
            raise ValueError(f"motion.{key}: the profile's rate of about {fastest:.3g} rad/s "
                             f"turns the joint by {fastest * dt:.3g} rad per RK4 step "
                             f"(solver.dt = {dt:g} s), more than {MAX_TURN_PER_STEP:g}; "
                             "take a smaller dt")

    def design_config(self) -> Config | None:
        """The config the controller is designed on (``[controller.design]`` merged into
        this one, :func:`flexrun.config.control.merge_design`), or None without a design.

        Raises
        ------
        ValueError
            Naming the design field that is wrong.
        """
        d = self.controller.design
        if d is None:
            return None
        plant = self.resolved()
        given = d.given()
        fields = {k for k in DESIGN_KEYS if k in type(self).model_fields}
        err = design_errors(plant, given, fields)
        if err:
            raise ValueError(err)
        try:
            cfg = Config.model_validate(merge_design(plant, given))
        except ValidationError as exc:
            e = exc.errors()[0]
            loc = ".".join(str(p) for p in e["loc"])
            msg = e["msg"].removeprefix("Value error, ")
            if e["type"] == "extra_forbidden":
                msg = "unknown key"
            raise ValueError(f"controller.design.{loc}: {msg}" if loc else
                             f"controller.design: {msg}") from None
        cfg._source = self._source
        return cfg

    @property
    def label(self) -> str:
        return self.name or (f"Model {self.preset}" if self.preset else self.model)

    def resolved(self) -> dict:
        """The fully expanded config as plain data (what is hashed and stored)."""
        return self.model_dump(mode="json", exclude_none=True)
