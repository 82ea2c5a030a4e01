"""``paper-gains``: the composite controller with the fast gains printed in the paper.

Section 9 of the paper gives ``Kps = diag(5, 5)``, ``Kvs = diag(2, 2)`` and two 2 x 6
matrices ``Kpf``, ``Kvf`` for eq 107, ``tau_f = Kpf x_f + Kvf dx_f/dt_f``. The paper does
not say how x_f is ordered, scaled or signed beyond eqs 98-104, so this controller
documents one reading and makes the others selectable:

- ordering: ``x_f = (q11, q12, q21, q22, delta_1, delta_2)`` minus their quasi-steady
  values, rates ``(q_dot, delta_dot)`` (docs/model.md, section 7);
- ``scaling = "paper"`` (default): the gains act on the paper's scaled fast variables,
  ``x_f = k_c (e - e_bar)`` and ``dx_f/dt_f = sqrt(mu) k_c e_dot = sqrt(k_c) e_dot``
  (eqs 98-104 with ``mu = 1/k_c``, ``t_f = t / sqrt(mu)``), so the SI gains are
  ``k_c Kpf`` and ``sqrt(k_c) Kvf``; ``scaling = "none"``: they act on the SI
  coordinates directly;
- ``sign = 1`` (default) is eq 107 as printed (``tau_f = +Kpf x_f + Kvf ...``);
  ``sign = -1`` is the usual state-feedback convention ``tau_f = -K x``.

``Kpf`` and ``Kvf`` may be given to replace the printed ones (shape n x n_e). The printed
gains were designed for the paper's own (incomplete) A_f of eq 104, not for this model; the
controller must run, not perform. See ``docs/controllers.md`` for what each reading does.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import numpy as np

from flexrun.controllers.composite import CompositeSP, PathOptions
from flexrun.controllers.options import (
    OptionsModel,
    as_choice,
    as_matrix,
    field,
    option,
    option_defaults,
)
from flexrun.errors import ConfigError
from flexrun.registry import controller_registry

__all__ = ["PaperGains", "PAPER_KPF", "PAPER_KVF"]

#: Fast gains of the paper's section 9, columns (q11, q12, q21, q22, delta_1, delta_2).
PAPER_KPF = [[4.0, 2.5, -1.3, 1.8, 28.3, -58.26],
             [0.0, -1.0, -1.0, 0.0, 5.6, 8.6]]
PAPER_KVF = [[8.0, -37.2, -1.5, 28.8, 126.0, 58.03],
             [4.0, 0.0, 5.0, -3.0, -8.6, 14.7]]


class PaperGainsOptions(PathOptions):
    """Options of ``paper-gains``."""

    Kpf: list[list[float]] | None = option(None, "fast position gain of eq 107, n x n_e "
                                           "(default: the paper's)", "N m/m")
    Kvf: list[list[float]] | None = option(None, "fast rate gain of eq 107, n x n_e "
                                           "(default: the paper's)", "N m s/m")
    scaling: Literal["paper", "none"] = option(
        "paper", "the gains act on the paper's scaled fast variables, or on SI coordinates")
    sign: int = option(1, "1: eq 107 as printed (tau_f = +K x_f); -1: tau_f = -K x_f", "-")


@controller_registry.register("paper-gains")
class PaperGains(CompositeSP):
    """Composite control with fixed fast gains (see the module docstring). Options:
    those of ``computed-torque``, ``Kpf``, ``Kvf`` (default: the paper's), ``scaling``
    (``"paper"`` or ``"none"``), ``sign`` (1 or -1), ``quasi_static``,
    ``quasi_static_rates``."""

    requires_flexible_joints = True
    Options: ClassVar[type[OptionsModel]] = PaperGainsOptions
    OPTIONS: ClassVar[dict[str, Any]] = option_defaults(PaperGainsOptions)

    def design_gains(self, times: np.ndarray) -> np.ndarray:
        c = self.coords
        shape = (self.n, c.n_e)
        printed = shape == (2, 6) and c.n_q == 4
        gains = []
        for key, default in (("Kpf", PAPER_KPF), ("Kvf", PAPER_KVF)):
            value = self.opts[key]
            if value is None:
                if not printed:
                    raise ConfigError(
                        f"the paper's gains are for 2 links with 2 modes and flexible joints "
                        f"(2 x 6); this model needs {shape[0]} x {shape[1]}: give {key}",
                        field=field(key))
                value = default
            gains.append(as_matrix(value, shape, key, diagonal_ok=False))
        Kpf, Kvf = gains
        self.scaling = as_choice(self.opts["scaling"], ("none", "paper"), "scaling")
        sign = self.opts["sign"]
        if isinstance(sign, bool) or sign not in (1, -1):
            raise ConfigError(f"expected 1 or -1, got {sign!r}", field=field("sign"))
        k_c = self.k_c
        sp, sv = (k_c, np.sqrt(k_c)) if self.scaling == "paper" else (1.0, 1.0)
        K = -float(sign) * np.hstack([sp * Kpf, sv * Kvf])   # tau_f = -K z
        return np.repeat(K[None], len(times), axis=0)
