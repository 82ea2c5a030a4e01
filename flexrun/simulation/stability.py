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


#: |R| above this is outside the stability region (the test of every point of the search).
_THRESHOLD = 1 + 1e-12
#: The march along each ray: |lambda dt| = 0.001, 0.002, ..., 3.2.
_MARCH = np.linspace(0, 3.2, 3201)[1:]
#: Halvings of a march step at most.
_HALVINGS = 60
#: |P(h)| above this decides the test without computing |R| (:func:`_excess_coefficients`):
#: about 70 times a bound on the rounding error of P and of |R|^2 together for h <= 3.2
#: (1.5e-12: P's terms sum to at most (sum_k 3.2^k / k!)^2 = 367 in magnitude, |R|'s to 19).
_DECIDED = 1e-10
#: Rounds of guessed halvings a ray may take before it is halved the plain way.
_ROUNDS = 6


def _excess_coefficients(unit: np.ndarray) -> np.ndarray:
    """Coefficients (highest power first) of P(h) = |R(h u)|^2 - _THRESHOLD^2 for each ray
    ``u`` of ``unit``: the degree-8 real polynomial in the step h whose sign is the test
    ``|R(h u)| > _THRESHOLD`` wherever ``|P| > _DECIDED``. Shape (n, 9)."""
    c = np.array([1.0, 1.0, 1 / 2, 1 / 6, 1 / 24])
    r = c[None, :] * unit[:, None] ** np.arange(5)[None, :]          # R's coefficients
    prod = (r[:, :, None] * np.conj(r[:, None, :])).real              # r_j conj(r_k)
    a = np.zeros((unit.size, 9))
    for j in range(5):
        a[:, j:j + 5] += prod[:, j, :]                                # power j + k
    a[:, 0] = 1.0 - _THRESHOLD * _THRESHOLD
    return a[:, ::-1]


def _march(unit: np.ndarray, coef: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The march of every ray at once: whether each ray leaves the region within
    ``h <= 3.2``, and its first point outside (index into :data:`_MARCH`).

    The test ``|R(h u)| > _THRESHOLD`` at every point as computing |R| there gives it:
    decided by the sign of P where ``|P| > _DECIDED``, |R| computed (those points alone,
    the same floating-point operations) elsewhere."""
    p = np.empty((unit.size, _MARCH.size))
    p[:] = coef[:, :1]
    for k in range(1, 9):                                             # Horner
        p *= _MARCH
        p += coef[:, k:k + 1]
    first = np.argmax(p >= -_DECIDED, axis=1)      # every point before it is inside
    rows = np.arange(unit.size)
    exits = p[rows, first] > _DECIDED              # outside, or undecided or no exit
    near = np.flatnonzero(~exits)
    if near.size:                                  # these rays point by point
        q = p[near]
        out = q > _DECIDED
        ray, at = np.nonzero(np.abs(q) <= _DECIDED)
        if ray.size:
            out[ray, at] = _rk4_amplification(_MARCH[at] * unit[near[ray]]) > _THRESHOLD
        exits[near], first[near] = out.any(axis=1), np.argmax(out, axis=1)
    return exits, first


def _guess_halving(state: tuple, coef: tuple, known: dict) -> tuple[float, list]:
    """The halving of one ray's march step from ``state`` ``(lo, hi, lo moved, hi moved,
    halvings left)``, as the plain halving (:func:`_halve_plainly`) does it: each
    midpoint's test decided by the sign of P where ``|P| > _DECIDED``, else taken from
    ``known`` (``{h: inside}``, computed), else guessed from the sign of P.

    Returns the last ``lo`` and the guesses ``[(h, inside guessed, state before)]``: the
    result stands if every guess is right."""
    lo, hi, moved_lo, moved_hi, left = state
    a8, a7, a6, a5, a4, a3, a2, a1, a0 = coef
    guesses = []
    while left:
        mid = 0.5 * (lo + hi)
        if (mid == lo and moved_lo) or (mid == hi and moved_hi):
            break               # the verdicts at both ends are known: nothing can move
        p = ((((((((a8 * mid + a7) * mid + a6) * mid + a5) * mid + a4) * mid + a3) * mid
               + a2) * mid + a1) * mid + a0)
        if p > _DECIDED:
            inside = False
        elif p < -_DECIDED:
            inside = True
        elif mid in known:
            inside = known[mid]
        else:
            inside = p <= 0.0
            guesses.append((mid, inside, (lo, hi, moved_lo, moved_hi, left)))
        if inside:
            lo, moved_lo = mid, True
        else:
            hi, moved_hi = mid, True
        left -= 1
    return lo, guesses


def _halve(lo: np.ndarray, hi: np.ndarray, unit: np.ndarray, coef: np.ndarray
           ) -> np.ndarray:
    """The last ``lo`` of the halving of every ray's march step ``[lo, hi]`` (``lo``
    inside or 0, ``hi`` outside), the same bits as :func:`_halve_plainly`.

    Each ray's halving is guessed (:func:`_guess_halving`); the guessed midpoints of all
    rays are then tested in one array call, and a ray whose guess was wrong is guessed
    again from there with that verdict known. A ray still guessing after
    :data:`_ROUNDS` rounds is halved the plain way."""
    n = unit.size
    result = np.empty(n)
    known: list[dict] = [{} for _ in range(n)]
    coefs = [tuple(row) for row in coef.tolist()]
    states = {k: (float(lo[k]), float(hi[k]), False, False, _HALVINGS) for k in range(n)}
    for _ in range(_ROUNDS):
        asked = {}
        for k, state in states.items():
            last, guesses = _guess_halving(state, coefs[k], known[k])
            result[k] = last
            if guesses:
                asked[k] = guesses
        states = {}
        if not asked:
            return result
        rays = [k for k, g in asked.items() for _ in g]
        steps = np.array([h for g in asked.values() for h, _, _ in g])
        verdict = (_rk4_amplification(steps * unit[rays]) <= _THRESHOLD).tolist()
        at = 0
        for k, guesses in asked.items():
            for h, guessed, before in guesses:
                known[k][h] = verdict[at]
                if k not in states and verdict[at] != guessed:
                    states[k] = before      # guessed wrong: again from there
                at += 1
    rest = sorted(states)
    if rest:
        result[rest] = _halve_plainly(lo[rest], hi[rest], unit[rest])
    return result


def _halve_plainly(lo: np.ndarray, hi: np.ndarray, unit: np.ndarray) -> np.ndarray:
    """The halving of every ray's march step ``[lo, hi]`` at once, |R| computed at every
    midpoint: the last ``lo`` of each ray."""
    # ``lo`` inside, ``hi`` outside; once every ray's midpoint is one of its ends as set by
    # the halving itself (their verdicts known), the remaining halvings change nothing
    moved_lo = np.zeros(lo.shape, bool)
    moved_hi = np.zeros(hi.shape, bool)
    for _ in range(_HALVINGS):
        mid = 0.5 * (lo + hi)
        if np.all(((mid == lo) & moved_lo) | ((mid == hi) & moved_hi)):
            break
        inside = _rk4_amplification(mid * unit) <= _THRESHOLD
        moved_lo |= inside
        moved_hi |= ~inside
        lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
    return lo


def rk4_max_stable_step(eigenvalues: np.ndarray) -> tuple[float, complex]:
    """Largest RK4 step for which every ``lambda dt`` lies in the stability region.

    Each eigenvalue's ray ``h lambda / |lambda|`` is marched in steps of 0.001 up to
    ``|h| = 3.2`` to its first point outside (``|R(z)| > 1 + 1e-12``, R the RK4
    amplification), and that step halved 60 times (or until nothing can move). The test
    at a point is decided by the sign of ``|R|^2 - (1 + 1e-12)^2``, a polynomial of degree
    8 in h, where that is far above its rounding error, and computed otherwise: the same
    points and the same verdicts as computing |R| at each (the same bits).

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
    keep = (r >= 1e-12) & ~(lam.real > 1e-9 * r)
    lam, r = lam[keep], r[keep]
    if lam.size == 0:
        return math.inf, 0j
    unit = lam / r
    coef = _excess_coefficients(unit)
    plain = not np.all(np.isfinite(coef))    # a ray the polynomial cannot describe
    if plain:
        out = _rk4_amplification(_MARCH[None, :] * unit[:, None]) > _THRESHOLD
        exits, first = out.any(axis=1), np.argmax(out, axis=1)
    else:
        exits, first = _march(unit, coef)
    if not exits.any():
        return math.inf, 0j
    unit, r, first, coef = unit[exits], r[exits], first[exits], coef[exits]
    lo = np.where(first > 0, _MARCH[np.maximum(first - 1, 0)], 0.0)
    hi = _MARCH[first]
    last = _halve_plainly(lo, hi, unit) if plain else _halve(lo, hi, unit, coef)
    dt = last / r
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
