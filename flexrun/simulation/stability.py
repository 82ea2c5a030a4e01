"""The stability of a fixed RK4 step (docs/model.md, section 6): the largest stable step of
a linearisation's spectrum, and the sub-steps a run takes when its step is above it."""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np

from flexrun.errors import ModelError, StepTooLarge
from flexrun.models.chain import Chain

__all__ = ["rk4_max_stable_step", "check_rk4_step", "SubSteps", "rk4_substeps", "step_policy",
           "STEP_POLICIES", "SUBSTEP_MARGIN", "RK4_REAL_LIMIT", "StepTooLarge"]

#: |lambda dt| limit of classical RK4 on the negative real axis (for reference).
RK4_REAL_LIMIT = 2.785

#: What a fixed RK4 step outside the stability region does: split into sub-steps
#: (``"substep"``), raise :class:`StepTooLarge` (``"refuse"``), or go unchecked (``"off"``).
STEP_POLICIES = ("substep", "refuse", "off")
#: Sub-steps are chosen stable with this relative margin: ``(dt / m) (1 + margin) <= dt_max``.
SUBSTEP_MARGIN = 0.1


def _rk4_amplification(z):
    """|R(z)| of classical RK4, elementwise."""
    return np.abs(1 + z + z * z / 2 + z**3 / 6 + z**4 / 24)


def rk4_max_stable_step(eigenvalues: np.ndarray) -> tuple[float, complex]:
    """Largest RK4 step for which every ``lambda dt`` lies in the stability region.

    Parameters
    ----------
    eigenvalues : array_like of complex
        Spectrum of the linearisation [1/s].

    Returns
    -------
    dt_max : float
        [s] (``inf`` when all eigenvalues are zero).
    limiting : complex
        The eigenvalue that sets the limit.
    """
    lam = np.asarray(eigenvalues, dtype=complex).ravel()
    r = np.abs(lam)
    # zero or unstable modes are not a step-size question
    lam, r = lam[(r >= 1e-12) & ~(lam.real > 1e-9 * r)], r[(r >= 1e-12) & ~(lam.real > 1e-9 * r)]
    if lam.size == 0:
        return math.inf, 0j
    unit = lam / r
    # march along each ray to its first exit, then bisect (all rays at once)
    hs = np.linspace(0, 3.2, 3201)[1:]
    amp = _rk4_amplification(hs[None, :] * unit[:, None])
    out = amp > 1 + 1e-12
    exits = out.any(axis=1)
    if not exits.any():
        return math.inf, 0j
    unit, r = unit[exits], r[exits]
    first = np.argmax(out[exits], axis=1)
    lo = np.where(first > 0, hs[np.maximum(first - 1, 0)], 0.0)
    hi = hs[first]
    # ``lo`` inside, ``hi`` outside; once every ray's midpoint is one of its ends as set by
    # the halving itself (their verdicts known), the remaining halvings change nothing
    moved_lo = np.zeros(lo.shape, bool)
    moved_hi = np.zeros(hi.shape, bool)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if np.all(((mid == lo) & moved_lo) | ((mid == hi) & moved_hi)):
            break
        inside = _rk4_amplification(mid * unit) <= 1 + 1e-12
        moved_lo |= inside
        moved_hi |= ~inside
        lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
    dt = lo / r
    k = int(np.argmin(dt))
    return float(dt[k]), complex(lam[exits][k])


@dataclass(frozen=True)
class SubSteps:
    """How a fixed RK4 step ``dt`` is taken.

    Attributes
    ----------
    count : int
        Equal sub-steps per ``dt`` (1: the step as given).
    dt : float
        The requested step [s] (outputs and controller sampling stay on its grid).
    dt_max : float
        Largest stable RK4 step of the linearisation at the initial state [s]
        (``nan`` when not checked).
    limiting : complex
        The eigenvalue that sets ``dt_max`` [1/s].
    """

    count: int
    dt: float
    dt_max: float = math.nan
    limiting: complex = 0j

    @property
    def internal_dt(self) -> float:
        """The step actually taken [s]."""
        return self.dt / self.count


def step_policy(check_step: str | bool) -> str:
    """The policy name of ``check_step``: a name of :data:`STEP_POLICIES`, or a bool
    (``True`` = ``"refuse"``, the check of earlier versions; ``False`` = ``"off"``)."""
    if isinstance(check_step, bool):
        return "refuse" if check_step else "off"
    if check_step not in STEP_POLICIES:
        raise ModelError(f"unknown check_step {check_step!r}; expected one of {STEP_POLICIES}")
    return check_step


def rk4_substeps(chain: Chain, x0: np.ndarray, dt: float, check_step: str | bool = "substep",
                 margin: float = SUBSTEP_MARGIN) -> SubSteps:
    """The RK4 sub-steps for step ``dt`` [s] on the chain linearised at ``x0``.

    A step inside the stability region is taken as it is (``count = 1``, so the run is the
    same as without the check). A step outside it is split into the smallest whole number
    of equal sub-steps that is stable with the relative ``margin``
    (``"substep"``), or refused with :class:`StepTooLarge` (``"refuse"``); ``"off"``
    checks nothing.
    """
    policy = step_policy(check_step)
    if policy == "off":
        return SubSteps(1, dt)
    x0 = np.asarray(x0)[:chain.n_dof]
    key = (id(chain), np.ascontiguousarray(x0, float).tobytes())
    hit = _LIMITS.get(key)
    if hit is not None and hit[0]() is chain:
        dt_max, worst = hit[1]
    else:
        lam = np.linalg.eigvals(chain.linearize(x0))
        # conjugates have the same RK4 amplification: check one of each pair
        dt_max, worst = rk4_max_stable_step(lam[lam.imag >= 0])
        _remember(key, chain, (dt_max, worst))
    if dt <= dt_max:
        return SubSteps(1, dt, dt_max, worst)
    if policy == "refuse" or not math.isfinite(dt_max) or dt_max <= 0:
        raise StepTooLarge(dt, dt_max, worst)
    return SubSteps(max(2, math.ceil(dt * (1 + margin) / dt_max)), dt, dt_max, worst)


#: The largest stable steps found in this process, by chain (its identity, held weakly: a
#: model is not changed once built) and linearisation state: ``(ref, (dt_max,
#: limiting))``. A run's pre-check and its integration ask the same question (and a sweep's
#: pre-check on its worker, then the run there): the spectrum is computed once (4-9 ms a
#: Model III point).
_LIMITS: dict[tuple, tuple] = {}
_LIMITS_MAX = 4096


def _remember(key: tuple, chain, value: tuple) -> None:
    try:
        ref = weakref.ref(chain)
    except TypeError:   # a chain type without weak references: not remembered
        return
    while len(_LIMITS) >= _LIMITS_MAX:
        _LIMITS.pop(next(iter(_LIMITS)))
    _LIMITS[key] = (ref, value)


def check_rk4_step(chain: Chain, x0: np.ndarray, dt: float) -> None:
    """Raise :class:`StepTooLarge` when the RK4 step ``dt`` [s] is outside the stability
    region of the chain's linearisation at ``x0``."""
    rk4_substeps(chain, x0, dt, "refuse")
