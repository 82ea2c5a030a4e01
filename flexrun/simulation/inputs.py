"""Open-loop input signals and reference trajectories (docs/model.md, section 5).

Every open-loop torque signal is a :class:`PiecewiseLinear` per joint: knots with left and
right limits, linear in between, so that jumps (bang-bang switches, steps) are exact and the
integrators can sample them one-sidedly. :class:`Quintic` is the reference trajectory of the
paper's eq 112.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from flexrun.errors import InputError
from flexrun.models._kernels import quintic_terms
from flexrun.registry import input_registry

__all__ = ["PiecewiseLinear", "InputSignal", "bang_bang", "step", "constant", "table",
           "Quintic", "Input", "NoInput", "BangBang", "Step", "Constant", "Table"]


@dataclass(frozen=True)
class PiecewiseLinear:
    """Scalar piecewise-linear signal with jumps.

    Attributes
    ----------
    knots : ndarray, shape (k,)
        Strictly increasing times [s].
    left, right : ndarray, shape (k,)
        Limits from below and above at each knot. The value is ``left[0]`` before the first
        knot, ``right[-1]`` after the last, and linear from ``right[j]`` to ``left[j+1]``
        in between.
    """

    knots: np.ndarray
    left: np.ndarray
    right: np.ndarray

    def __post_init__(self):
        k = np.asarray(self.knots, float)
        if k.ndim != 1 or len(k) < 1 or np.any(np.diff(k) <= 0):
            raise InputError("knots must be a non-empty, strictly increasing 1-D array")
        object.__setattr__(self, "knots", k)
        object.__setattr__(self, "left", np.asarray(self.left, float).reshape(k.shape))
        object.__setattr__(self, "right", np.asarray(self.right, float).reshape(k.shape))

    def __call__(self, t, side: int = 1) -> np.ndarray:
        """Evaluate at times t; ``side=+1`` right limits at knots, ``-1`` left limits."""
        t = np.asarray(t, dtype=float)
        k, lv, rv = self.knots, self.left, self.right
        if side >= 0:
            j = np.searchsorted(k, t, side="right") - 1
        else:
            j = np.searchsorted(k, t, side="left") - 1
        out = np.empty(t.shape)
        before = j < 0
        after = j >= len(k) - 1
        mid = ~(before | after)
        out[before] = lv[0]
        out[after] = rv[-1]
        jm = j[mid]
        u = (t[mid] - k[jm]) / (k[jm + 1] - k[jm])
        out[mid] = rv[jm] + u * (lv[jm + 1] - rv[jm])
        return out

    @property
    def breakpoints(self) -> np.ndarray:
        """Times where the signal jumps (left != right)."""
        return self.knots[self.left != self.right]


@dataclass(frozen=True)
class InputSignal:
    """Torques of all n joints: one :class:`PiecewiseLinear` per joint."""

    channels: tuple[PiecewiseLinear, ...]

    @property
    def n(self) -> int:
        return len(self.channels)

    def __call__(self, t, side: int = 1) -> np.ndarray:
        """Torques at times t, shape ``t.shape + (n,)`` [N m]."""
        t = np.asarray(t, dtype=float)
        return np.stack([c(t, side) for c in self.channels], axis=-1)

    def breakpoints(self) -> np.ndarray:
        """Sorted union of all jump times."""
        bps = [c.breakpoints for c in self.channels]
        return np.unique(np.concatenate(bps)) if bps else np.empty(0)

    def packed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Padded arrays ``(knots, left, right, counts)`` for the compiled kernels."""
        width = max(len(c.knots) for c in self.channels)
        n = self.n
        knots = np.zeros((n, width))
        left = np.zeros((n, width))
        right = np.zeros((n, width))
        counts = np.zeros(n, dtype=np.int64)
        for j, c in enumerate(self.channels):
            m = len(c.knots)
            knots[j, :m], left[j, :m], right[j, :m], counts[j] = c.knots, c.left, c.right, m
        return knots, left, right, counts


def _per_joint(value, n: int) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    return np.full(n, float(v)) if v.ndim == 0 else v.reshape(n)


def bang_bang(n: int, amplitude, duration, t0=0.0, switch=0.5) -> InputSignal:
    """``+A`` on [t0, t0 + f T), ``-A`` on [t0 + f T, t0 + T), 0 otherwise, per joint.

    Parameters
    ----------
    n : int
        Joints.
    amplitude : float or sequence of float, length n
        ``A`` [N m].
    duration : float or sequence of float, length n
        ``T`` [s].
    t0 : float or sequence of float, length n
        Start [s].
    switch : float or sequence of float, length n
        Switch fraction ``f`` of the duration [-].

    Returns
    -------
    InputSignal
        One channel per joint; ``signal(t)`` is (N, n) [N m].
    """
    A, T, t0, f = (_per_joint(v, n) for v in (amplitude, duration, t0, switch))
    chans = []
    for j in range(n):
        ts = t0[j] + f[j] * T[j]
        knots = [t0[j], ts, t0[j] + T[j]]
        chans.append(PiecewiseLinear(knots, [0.0, A[j], -A[j]], [A[j], -A[j], 0.0]))
    return InputSignal(tuple(chans))


def step(n: int, amplitude, t0=0.0) -> InputSignal:
    """0 before t0, ``amplitude`` from t0 on, per joint.

    Parameters
    ----------
    n : int
        Joints.
    amplitude : float or sequence of float, length n
        [N m].
    t0 : float or sequence of float, length n
        Step time [s].

    Returns
    -------
    InputSignal
        One channel per joint; ``signal(t)`` is (N, n) [N m].
    """
    A, t0 = _per_joint(amplitude, n), _per_joint(t0, n)
    return InputSignal(tuple(PiecewiseLinear([t0[j]], [0.0], [A[j]]) for j in range(n)))


def constant(n: int, value) -> InputSignal:
    """A constant torque per joint.

    Parameters
    ----------
    n : int
        Joints.
    value : float or sequence of float, length n
        [N m].

    Returns
    -------
    InputSignal
        One channel per joint; ``signal(t)`` is (N, n) [N m].
    """
    v = _per_joint(value, n)
    return InputSignal(tuple(PiecewiseLinear([0.0], [v[j]], [v[j]]) for j in range(n)))


def table(t: Sequence[float], tau) -> InputSignal:
    """Linear interpolation in a (t, tau) table, held constant outside it.

    Parameters
    ----------
    t : sequence, shape (k,)
        Strictly increasing times [s].
    tau : array_like, shape (k, n) or (k,)
        Torques [N m]; a 1-D table drives a single joint.

    Returns
    -------
    InputSignal
        One channel per joint; ``signal(t)`` is (N, n) [N m].
    """
    t = np.asarray(t, float)
    tau = np.asarray(tau, float)
    if tau.ndim == 1:
        tau = tau[:, None]
    return InputSignal(tuple(PiecewiseLinear(t, tau[:, j], tau[:, j]) for j in range(tau.shape[1])))


# ---------------------------------------------------------------- input plugins
class Input:
    """Base class of input plugins: the open-loop torque signal of a config's ``[input]``.

    The registry :data:`flexrun.registry.input_registry` maps ``input.type`` to a subclass;
    the runner calls its :meth:`signal`. An implementation provides

    - ``OPTIONS``: the keys of ``[input]`` it reads besides the common ones (``type``,
      ``amplitude``, ``duration``, ``t0``, ``switch``, ``t``, ``tau``, which the config
      validates for every input); any other key is refused when the config is validated;
    - :meth:`signal`, a classmethod building an :class:`InputSignal` of n joints.

    Registration names it once: ``@input_registry.register("name")`` in flexrun, or an entry
    point in the group ``flexrun.inputs`` from another package (``docs/config.md``).

    Attributes
    ----------
    name : str
        Registry name (set by the registration).
    OPTIONS : tuple of str
        Keys of ``[input]`` this input reads beyond the common ones.
    """

    #: Registry name (set by the registration).
    name: str = ""
    #: Keys of ``[input]`` this input reads beyond the common ones.
    OPTIONS: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def signal(cls, options: Any, n: int) -> InputSignal:
        """The torque signal of n joints.

        Parameters
        ----------
        options : InputConfig
            The validated ``[input]`` table: the common fields as attributes, this input's
            own ``OPTIONS`` in ``options.model_extra`` (plain TOML values, never code).
        n : int
            Number of joints.

        Returns
        -------
        InputSignal

        Raises
        ------
        InputError
            For values the signal cannot be built from (reported as a config error on the
            field ``input``).
        """
        raise NotImplementedError


@input_registry.register("none")
class NoInput(Input):
    """Zero torque (the default)."""

    @classmethod
    def signal(cls, options, n):
        return constant(n, 0.0)


@input_registry.register("bang-bang")
class BangBang(Input):
    """:func:`bang_bang` from ``amplitude``, ``duration``, ``t0`` and ``switch``."""

    @classmethod
    def signal(cls, options, n):
        return bang_bang(n, options.amplitude, options.duration, options.t0, options.switch)


@input_registry.register("step")
class Step(Input):
    """:func:`step` from ``amplitude`` and ``t0``."""

    @classmethod
    def signal(cls, options, n):
        return step(n, options.amplitude, options.t0)


@input_registry.register("constant")
class Constant(Input):
    """:func:`constant` at ``amplitude``."""

    @classmethod
    def signal(cls, options, n):
        return constant(n, options.amplitude)


@input_registry.register("table")
class Table(Input):
    """:func:`table` from ``t`` and ``tau``."""

    @classmethod
    def signal(cls, options, n):
        return table(options.t, options.tau)


@dataclass(frozen=True)
class Quintic:
    """Quintic point-to-point reference of eq 112.

    ``theta_d(t) = theta_0 + (6 s^5 - 15 s^4 + 10 s^3)(theta_f - theta_0)``,
    ``s = clip(t / t_d, 0, 1)``, with exact first and second derivatives (the numbers of
    :func:`flexrun.models._kernels.quintic_terms`, the one quintic every path evaluates).

    Attributes
    ----------
    theta0, thetaf : ndarray, shape (n,)
        Start and end angles [rad].
    t_d : float
        Duration [s].
    """

    theta0: np.ndarray
    thetaf: np.ndarray
    t_d: float

    def __post_init__(self):
        object.__setattr__(self, "theta0", np.atleast_1d(np.asarray(self.theta0, float)))
        object.__setattr__(self, "thetaf", np.atleast_1d(np.asarray(self.thetaf, float)))
        if self.t_d <= 0:
            raise InputError("t_d must be positive")

    def __call__(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(theta_d, theta_dot_d, theta_ddot_d)`` at times t, each ``t.shape + (n,)``."""
        t = np.asarray(t, dtype=float)
        s = np.clip(t / self.t_d, 0.0, 1.0)[..., None]
        inside = ((t > 0) & (t < self.t_d))[..., None]
        disp, vel, acc, _ = quintic_terms(s, self.thetaf - self.theta0, self.t_d)
        return self.theta0 + disp, np.where(inside, vel, 0.0), np.where(inside, acc, 0.0)
