"""The contract every model plugin implements.

A model is built from plain config data (a ``dict`` with the validated ``links``,
``joints``, ``payload``, ``n_modes`` and ``basis`` entries) by :meth:`Model.from_data`, and
exposes what the integrators, controllers and result writer use. The built-in
:class:`flexrun.models.chain_model.ChainModel` is the reference implementation; a plugin
that subclasses :class:`flexrun.models.chain.Chain` inherits all of it.

Attributes an implementation provides
-------------------------------------
n : int
    Number of links (and joints, and torque inputs).
n_modes : int
    Modes per link.
n_dof, n_state : int
    Generalised coordinates and augmented state size ``2 n_dof + 2``.
kernel_params : tuple
    Parameters of the compiled kernels in :mod:`flexrun.models._kernels`.
beta, omega, phi_tip, phi_tip_slope : ndarray, shape (n, n_modes)
    Mode data written to ``/modes``.

Methods
-------
pack(...) -> ndarray
    Initial augmented state from named parts.
sample(X) -> dict
    Every output of spec section 9 from states of shape (N, n_state).
linearize(Q) -> ndarray
    State matrix about rest, used for the RK4 step check.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

__all__ = ["Model"]


class Model(ABC):
    """Abstract model plugin; see the module docstring for the contract."""

    #: Registry name.
    name: str = ""

    @classmethod
    @abstractmethod
    def from_data(cls, data: dict[str, Any]) -> Model:
        """Build the model from validated config data."""
