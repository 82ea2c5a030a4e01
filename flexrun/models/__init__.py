"""The physics of flexrun: the chain model and its compiled kernels.

- :mod:`flexrun.models.base`: :class:`Model`, the contract a model plugin implements;
- :mod:`flexrun.models.modes`: assumed-mode shapes of one link with its tip body;
- :mod:`flexrun.models.chain`: the planar chain (parameters, coordinates, equations);
- :mod:`flexrun.models.chain_model`: the chain as the registered model ``"chain"``;
- :mod:`flexrun.models.presets`: the paper's Models I-IV as parameter presets;
- :mod:`flexrun.models.prescribed`: the partitioned equations of prescribed joint motion and
  their compiled RK4;
- :mod:`flexrun.models._kernels`, :mod:`flexrun.models._jit`, :mod:`flexrun.models._compile`:
  the numerical kernels, their compiled versions, and the compile markers.

Nothing here imports config, runner, io, sweeps, compare, report or cli.
"""

from flexrun.models.base import Model

__all__ = ["Model"]
