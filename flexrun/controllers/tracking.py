"""Common parts of the controllers that track the run's reference trajectory.

:class:`TrackingController` checks that the run has a reference, keeps the index arrays to
read the augmented state ``x = (Q, Q_dot, W_in, W_d)`` cheaply, the chain's
:class:`~flexrun.controllers.slow.SlowModel` and the precomputed
:class:`~flexrun.controllers.reference.Reference`. Subclasses declare their options as a
pydantic model ``Options`` (:class:`~flexrun.controllers.options.OptionsModel`; ``OPTIONS``
holds its defaults) and parse them in ``__init__``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from flexrun.controllers.base import Controller
from flexrun.controllers.compiled import LawPacker
from flexrun.controllers.linear import ElasticCoordinates, elastic_coordinates
from flexrun.controllers.options import OptionsModel, validate_options
from flexrun.controllers.reference import PlannedReference, Reference
from flexrun.controllers.slow import SlowModel
from flexrun.errors import ConfigError

__all__ = ["TrackingController"]


class TrackingController(Controller):
    """Base of the tracking controllers (see the module docstring).

    Parameters
    ----------
    model : Chain
    reference : Quintic
        Required; a run without ``[reference]`` is a ConfigError.
    **options
        The controller's own options, checked against ``Options``.
    """

    #: The options as a pydantic model (names, types, defaults, descriptions, units).
    Options: ClassVar[type[OptionsModel] | None] = OptionsModel
    #: Option names and their defaults (``None``: computed by the controller).
    OPTIONS: ClassVar[dict[str, Any]] = {}

    def __init__(self, model, reference=None, **options: Any):
        super().__init__(model, reference)
        validate_options(self.Options, options, self.name)
        if reference is None:
            raise ConfigError(f"controller {self.name!r} tracks a reference trajectory; add a "
                              f"[reference] table", field="reference")
        self.opts = {**self.OPTIONS, **options}
        chain = model
        nd = chain.n_dof
        self.n, self.nd = chain.n, nd
        self.i_theta = np.asarray(chain.i_theta)
        self.i_act = np.asarray(chain.i_actuated)
        self.flex = np.nonzero(chain.flexible)[0]
        self.coords: ElasticCoordinates = elastic_coordinates(chain)
        self.slow = SlowModel(chain)
        self.ref = self._tracked_reference(reference)
        c = self.coords
        self._S_z = np.zeros((2 * c.n_e, chain.n_state))     # z = S_z x
        self._S_z[:c.n_e, :nd] = c.S
        self._S_z[c.n_e:, nd:2 * nd] = c.S

    def _tracked_reference(self, reference):
        """The precomputed reference the controller tracks (:class:`Reference`); called once
        by ``__init__`` with ``self.opts`` and ``self.slow`` set."""
        return Reference(reference, self.slow)

    @classmethod
    def from_options(cls, model, options: dict[str, Any], reference=None) -> Controller:
        return cls(model, reference, **options)

    # ----------------------------------------------------------------- state access
    def elastic_state(self, x: np.ndarray) -> np.ndarray:
        """``z = (q, delta_flex, q_dot, delta_dot_flex)`` from the augmented state."""
        return self._S_z @ x

    # ----------------------------------------------------------------- compiled law
    def _law_packer(self, kind: str) -> LawPacker | None:
        """A :class:`LawPacker` with the reference in use packed (the quintic, or a planned
        path's table); None when the reference cannot be compiled (not a quintic)."""
        p = LawPacker(kind, self.model, self.coords.n_e)
        ref = self.ref
        if isinstance(ref, PlannedReference):
            return p.table(ref.t_d, ref.h, ref._table, ref._after)
        if not ref._quintic:
            return None
        return p.quintic(ref)
