"""The result file layout (schema 1) as data: every dataset's dimensions, unit and long name.

One table describes the layout for the writer (:mod:`flexrun.io.hdf5`), the in-memory
xarray conversion (:mod:`flexrun.results`) and the series export, so that a netCDF tool,
``xarray.open_datatree(path, engine="h5netcdf")`` and flexrun's own readers all see the
same named axes::

    /time   (time,)  s          dimension scale, coordinate variable
    /link   (link,)  1..n       dimension scale, coordinate variable
    /joint  (joint,) 1..n
    /mode   (mode,)  1..n_m
    /xy     (xy,)    "x", "y"
    /states/q  (time, link, mode) m        ... every other dataset: see :data:`VARIABLES`

netCDF-4 conventions followed (what netCDF-C and h5netcdf read): a dimension is an HDF5
dimension scale whose ``NAME`` is the dimension name, with an ``_Netcdf4Dimid`` attribute
(int32) giving its order; a variable names its dimensions by attaching the scales to each
axis (``DIMENSION_LIST``); every axis of every dataset has a scale (a mix of labelled and
unlabelled axes is what netCDF readers refuse). Dimension scales live in the root group,
so every group sees them (netCDF dimension scoping looks up the parent groups).

:func:`create_variable` is the one place where datasets of a result file are created.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from flexrun.results.catalogue import metric_info as _catalogue

__all__ = ["DIMENSIONS", "Variable", "VARIABLES", "variable_info", "metric_variable",
           "coordinate_values", "is_dimension_path", "REQUIRED", "REFERENCE", "DIMENSION_SIZES",
           "UNITS", "ANALYSIS_UNITS", "shape_symbols", "MAX_BYTES"]

#: The named axes of a result: name -> (long name, unit of its coordinate values).
DIMENSIONS: dict[str, tuple[str, str]] = {
    "time": ("time", "s"),
    "link": ("link number, 1..n from the base", "-"),
    "joint": ("joint number, 1..n from the base (joint i drives link i)", "-"),
    "mode": ("assumed-mode number, 1..n_m per link", "-"),
    "xy": ("Cartesian component in the base frame", ""),
}
#: NAME of a netCDF dimension without coordinate values (netCDF-C's own marker text).
NOT_A_VARIABLE = "This is a netCDF dimension but not a netCDF variable."


@dataclass(frozen=True)
class Variable:
    """One dataset of the layout.

    Attributes
    ----------
    dims : tuple of str
        Dimension names of its axes, in order.
    units : str
        ``"-"`` for a dimensionless quantity.
    long_name : str
    """

    dims: tuple[str, ...]
    units: str
    long_name: str


def _v(dims: str, units: str, long_name: str) -> Variable:
    return Variable(tuple(dims.split()), units, long_name)


#: Every dataset of the layout by path (spec: paths, shapes and units are the contract).
#: Long names are short (axis labels); the meaning of each quantity: docs/model.md.
VARIABLES: dict[str, Variable] = {
    "time": _v("time", "s", "time"),
    "inputs/torque": _v("time joint", "N m", "joint torque"),
    "inputs/disturbance": _v("time joint", "N m", "disturbance torque"),
    "states/theta": _v("time link", "rad", "link angle"),
    "states/theta_dot": _v("time link", "rad/s", "link angle rate"),
    "states/alpha": _v("time joint", "rad", "rotor angle"),
    "states/alpha_dot": _v("time joint", "rad/s", "rotor angle rate"),
    "states/q": _v("time link mode", "m", "modal coordinate"),
    "states/q_dot": _v("time link mode", "m/s", "modal coordinate rate"),
    "outputs/tip_deflection": _v("time link", "m", "tip deflection"),
    "outputs/joint_deflection": _v("time joint", "rad", "joint deflection"),
    "outputs/end_effector": _v("time xy", "m", "end-effector position"),
    "outputs/energy/kinetic": _v("time", "J", "kinetic energy"),
    "outputs/energy/potential": _v("time", "J", "potential energy"),
    "outputs/energy/input_work": _v("time", "J", "input work"),
    "outputs/energy/dissipated": _v("time", "J", "dissipated work"),
    "outputs/energy/gravity": _v("time", "J", "gravity energy"),
    "outputs/tip_axial": _v("time link", "m", "tip axial shortening"),
    "reference/theta_d": _v("time link", "rad", "reference link angle"),
    "reference/theta_dot_d": _v("time link", "rad/s", "reference link angle rate"),
    "reference/theta_plan": _v("time link", "rad", "planned link angle"),
    "reference/theta_dot_plan": _v("time link", "rad/s", "planned link angle rate"),
    "reference/end_effector_d": _v("time xy", "m", "reference end-effector position"),
    "modes/beta": _v("link mode", "1/m", "mode wavenumber"),
    "modes/omega": _v("link mode", "rad/s", "natural frequency"),
    "modes/phi_tip": _v("link mode", "-", "mode shape at the tip"),
    "modes/phi_tip_slope": _v("link mode", "1/m", "mode slope at the tip"),
}


#: Largest estimated result (time series of one run, in memory and on disk) [bytes]: the
#: limit a run is checked against before it starts, and what a reader allocates at most.
MAX_BYTES = 2 * 2**30
#: The datasets every result file has (the others of :data:`VARIABLES` appear when they
#: apply: a reference, a plan, an analysis).
REQUIRED: tuple[str, ...] = (
    "time", "inputs/torque", "states/theta", "states/theta_dot", "states/alpha",
    "states/alpha_dot", "states/q", "states/q_dot", "outputs/tip_deflection",
    "outputs/joint_deflection", "outputs/end_effector", "outputs/energy/kinetic",
    "outputs/energy/potential", "outputs/energy/input_work", "outputs/energy/dissipated",
    "modes/beta", "modes/omega", "modes/phi_tip", "modes/phi_tip_slope",
)
#: Present when the config has a reference.
REFERENCE: tuple[str, ...] = ("reference/theta_d", "reference/theta_dot_d")
#: The size of each dimension in a shape: ``N`` samples, ``n`` links (and joints), ``m``
#: modes per link, 2 Cartesian components.
DIMENSION_SIZES: dict[str, str | int] = {"time": "N", "link": "n", "joint": "n", "mode": "m",
                                         "xy": 2}
#: Units of every dataset of the layout by path (the ``units`` attribute written).
UNITS: dict[str, str] = {path: var.units for path, var in VARIABLES.items()}
#: Units of the ``/analysis`` datasets of a result file (``simulate --analyze``).
ANALYSIS_UNITS: dict[str, str] = {
    "analysis/theta": "rad",
    "analysis/pinned/omega_undamped": "rad/s", "analysis/pinned/omega": "rad/s",
    "analysis/pinned/zeta": "-", "analysis/pinned/rigid_modes": "-",
    "analysis/clamped/omega_undamped": "rad/s", "analysis/clamped/omega": "rad/s",
    "analysis/clamped/zeta": "-", "analysis/clamped/rigid_modes": "-",
    "analysis/transfer/poles": "1/s", "analysis/transfer/zeros": "1/s",
    "analysis/transfer/dc_gain": "output unit/(N m)", "analysis/transfer/nonminimum_phase": "-",
    "analysis/closed_loop/poles": "1/s", "analysis/closed_loop/max_real": "1/s",
    "analysis/closed_loop/gain_margin": "dB", "analysis/closed_loop/phase_margin": "deg",
    "analysis/closed_loop/bandwidth": "rad/s",
}


def shape_symbols(path: str) -> tuple[str | int, ...]:
    """The shape of dataset ``path`` in :data:`DIMENSION_SIZES` symbols, e.g.
    ``("N", "n", "m")`` for ``states/q``."""
    return tuple(DIMENSION_SIZES[d] for d in VARIABLES[path].dims)


def variable_info(path: str, shape: tuple[int, ...] | None = None, n: int | None = None,
                  n_modes: int | None = None) -> Variable:
    """The layout entry of ``path``; for a dataset the layout does not list, a fallback.

    The fallback (a plugin's extra series, or a listed path of another rank) takes its
    dimensions from the shape: ``time`` first under ``inputs/``, ``states/``, ``outputs/``
    and ``reference/``, then ``link`` for an axis of length ``n``, ``mode`` for length
    ``n_modes``, ``xy`` for a last axis of length 2, else ``dim<k>`` (a dimension of
    length k without coordinates). Its unit is ``""`` (unknown).
    """
    info = VARIABLES.get(path.strip("/"))
    if info is not None and (shape is None or len(info.dims) == len(shape)):
        return info
    dims: list[str] = []
    timed = path.strip("/").split("/", 1)[0] in ("inputs", "states", "outputs", "reference")
    shape = tuple(shape or ())
    for axis, size in enumerate(shape):
        if axis == 0 and timed:
            name = "time"
        elif size == n and "link" not in dims:
            name = "link"
        elif size == n_modes and "mode" not in dims:
            name = "mode"
        elif size == 2 and axis == len(shape) - 1 and "xy" not in dims:
            name = "xy"
        else:
            name = f"dim{size}"
        dims.append(name)
    long_name = info.long_name if info else path.rsplit("/", 1)[-1].replace("_", " ")
    return Variable(tuple(dims), info.units if info else "", long_name)


def metric_variable(name: str, value: Any) -> Variable:
    """Dimensions, unit and long name of metric ``name`` holding ``value``.

    Units and the link/joint axis come from the metric catalogue
    (:func:`flexrun.results.catalogue.metric_info`); a vector metric it does not list is per link.
    """
    info = _catalogue(name, value)
    if isinstance(value, str | bytes) or np.ndim(value) == 0:
        dims: tuple[str, ...] = ()
    else:
        dims = (info.per if info.per in ("link", "joint") else "link",)
        dims += tuple(f"dim{s}" for s in np.shape(value)[1:])
    return Variable(dims, info.unit, info.description)


def coordinate_values(name: str, n: int, n_modes: int) -> np.ndarray | None:
    """Coordinate values of dimension ``name`` (``None`` for time and ``dim<k>``)."""
    if name in ("link", "joint"):
        return np.arange(1, n + 1, dtype=np.int32)
    if name == "mode":
        return np.arange(1, n_modes + 1, dtype=np.int32)
    if name == "xy":
        return np.array(["x", "y"], dtype=object)
    return None


def is_dimension_path(path: str) -> bool:
    """Whether ``path`` is a coordinate dataset other than ``/time``.

    These are ``/link``, ``/joint``, ``/mode``, ``/xy`` and each group's own copies
    (``/states/time``, ``/states/link``, ...), and ``dim<k>`` dimensions.
    """
    path = path.strip("/")
    name = path.rsplit("/", 1)[-1]
    return path != "time" and (name in DIMENSIONS or re.fullmatch(r"dim\d+", name) is not None)
