"""Validation of controller options (the extra keys of the config's ``[controller]`` table).

Each built-in controller declares its options as a pydantic model (:class:`OptionsModel`,
the class attribute ``Options``): names, types, defaults, a description and a unit per
option. :func:`validate_options` checks a ``[controller]`` table against it (unknown keys,
types, choices); the shape checks that need the model (``n``, the number of elastic
coordinates) are the ``as_*`` helpers below, run when the controller is built.
:func:`options_schema` is the JSON schema of a controller's options (``flexrun schema``).

Every helper raises :class:`~flexrun.errors.ConfigError` with ``field`` set to the dotted
path ``controller.<key>``, so that the CLI reports the offending field and exits with
code 2. Nothing here is evaluated: options are plain numbers, lists and strings.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from flexrun.errors import ConfigError
from flexrun.util.suggest import did_you_mean

__all__ = ["OptionsModel", "option", "Gain", "option_defaults", "validate_options",
           "options_schema", "field", "check_keys", "as_vector", "as_matrix", "as_weight",
           "as_choice", "as_bool", "as_nonnegative", "as_positive_int"]


#: A gain or weight: a number (times the identity), the diagonal, or the full matrix.
Gain = float | list[float] | list[list[float]]


class OptionsModel(BaseModel):
    """Base of a controller's option model: no unknown keys, no lax coercion, finite."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


def option(default: Any, description: str, unit: str | None = None, **kw: Any) -> Any:
    """One option: its default (``None``: computed by the controller), a description and
    its unit (``"-"`` dimensionless; none for choices and switches)."""
    extra = {"unit": unit} if unit is not None else None
    return Field(default, description=description, json_schema_extra=extra, **kw)


def option_defaults(model: type[OptionsModel]) -> dict[str, Any]:
    """Option name -> default of an option model (the controllers' ``OPTIONS``)."""
    return {name: f.get_default(call_default_factory=True)
            for name, f in model.model_fields.items()}


def validate_options(model: type[OptionsModel], options: Mapping[str, Any], controller: str,
                     ) -> dict[str, Any]:
    """Check ``options`` against ``model``; returns them unchanged.

    Raises
    ------
    ConfigError
        With ``field = controller.<key>``: an unknown option (listing the known ones), a
        value of the wrong type or outside its choices.
    """
    check_keys(options, model.model_fields, controller)
    try:
        model.model_validate(dict(options))
    except ValidationError as err:
        e = err.errors()[0]
        key = str(e["loc"][0]) if e["loc"] else ""
        got = e.get("input")
        msg = e["msg"].removeprefix("Value error, ")
        if not isinstance(got, dict | list):
            msg += f" (got {got!r})"
        raise ConfigError(msg, field=field(key)) from None
    return dict(options)


def options_schema(model: type[OptionsModel]) -> dict[str, Any]:
    """JSON schema of a controller's options (``$defs`` inlined by pydantic as needed)."""
    return model.model_json_schema()


def field(key: str) -> str:
    """The dotted config path of controller option ``key``."""
    return f"controller.{key}"


def check_keys(options: Mapping[str, Any], allowed: Iterable[str], controller: str) -> None:
    """Refuse options that ``controller`` does not know (a typo would otherwise be ignored)."""
    allowed = set(allowed)
    for key in options:
        if key not in allowed:
            raise ConfigError(f"unknown option for controller {controller!r}"
                              f"{did_you_mean(key, allowed)} (expected one of "
                              f"{', '.join(sorted(allowed)) or '(none)'})", field=field(key))


def _array(value: Any, key: str) -> np.ndarray:
    if isinstance(value, str | bytes | Mapping):
        raise ConfigError(f"expected a number or an array of numbers, got {value!r}",
                          field=field(key))
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError("expected a number or a rectangular array of numbers",
                          field=field(key)) from None
    if not np.all(np.isfinite(a)):
        raise ConfigError("values must be finite", field=field(key))
    return a


def as_vector(value: Any, n: int, key: str, *, nonnegative: bool = False) -> np.ndarray:
    """A scalar (broadcast) or a list of ``n`` numbers -> array of shape (n,)."""
    a = _array(value, key)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ConfigError(f"expected a number or {n} numbers, got shape {a.shape}",
                          field=field(key))
    if nonnegative and np.any(a < 0):
        raise ConfigError("values must be >= 0", field=field(key))
    return a


def as_matrix(value: Any, shape: tuple[int, int], key: str, *, diagonal_ok: bool = True
              ) -> np.ndarray:
    """A gain matrix of ``shape``; a scalar or a list of ``shape[0]`` numbers is a diagonal
    (square shapes only, if ``diagonal_ok``)."""
    a = _array(value, key)
    square = shape[0] == shape[1]
    if diagonal_ok and square and a.ndim == 0:
        a = np.eye(shape[0]) * float(a)
    elif diagonal_ok and square and a.ndim == 1 and a.shape == (shape[0],):
        a = np.diag(a)
    if a.shape != shape:
        what = f"a {shape[0]} x {shape[1]} matrix"
        if diagonal_ok and square:
            what += f" (or a number, or {shape[0]} diagonal values)"
        raise ConfigError(f"expected {what}, got shape {a.shape}", field=field(key))
    return a


def as_weight(value: Any, n: int, key: str, *, definite: bool) -> np.ndarray:
    """An LQR weight: symmetric, positive definite (``definite``) or semi-definite.

    Accepts a number, ``n`` diagonal values or an ``n x n`` matrix.
    """
    W = as_matrix(value, (n, n), key)
    if not np.allclose(W, W.T, rtol=1e-10, atol=1e-12 * max(1.0, float(np.max(np.abs(W))))):
        raise ConfigError("the weight matrix must be symmetric", field=field(key))
    W = 0.5 * (W + W.T)
    lam = np.linalg.eigvalsh(W) if n else np.zeros(0)
    scale = max(1.0, float(np.max(np.abs(lam)))) if n else 1.0
    if definite and (n == 0 or np.min(lam) <= 1e-9 * scale):
        raise ConfigError(f"must be positive definite (smallest eigenvalue "
                          f"{np.min(lam) if n else 0:.3g})", field=field(key))
    if not definite and n and np.min(lam) < -1e-9 * scale:
        raise ConfigError(f"must be positive semi-definite (smallest eigenvalue "
                          f"{np.min(lam):.3g})", field=field(key))
    return W


def as_choice(value: Any, choices: Iterable[str], key: str) -> str:
    choices = tuple(choices)
    if value not in choices:
        raise ConfigError(f"expected one of {', '.join(map(repr, choices))}, got {value!r}",
                          field=field(key))
    return str(value)


def as_bool(value: Any, key: str) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(f"expected true or false, got {value!r}", field=field(key))
    return value


def as_nonnegative(value: Any, key: str) -> float:
    """A finite number >= 0."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not (
            np.isfinite(value) and value >= 0):
        raise ConfigError(f"expected a number >= 0, got {value!r}", field=field(key))
    return float(value)


def as_positive_int(value: Any, key: str, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(f"expected an integer >= {minimum}, got {value!r}", field=field(key))
    return int(value)
