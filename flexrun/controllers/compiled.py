"""A control law as data, for the compiled closed loop.

A controller runs compiled when :meth:`Controller.compiled_law` returns a
:class:`CompiledLaw`: one of the built-in kinds of law with its numbers packed into two flat
arrays, which :mod:`flexrun.simulation.closed_loop` evaluates inside the compiled RK4 loop
(no Python call per step). :class:`LawPacker` builds them: it fills the
:data:`~flexrun.simulation.closed_loop.LawHeader` at the start of the int array and
appends each block of numbers to the float array, recording its offset.

The kinds and what each needs (all matrices row-major, the shapes of the header's
description):

- ``"pd"``: a quintic reference, ``Kp``, ``Kd`` and the measured angles ``iy``;
- ``"slow"``: the reference (a quintic, or a planned path's table), ``Kps``, ``Kvs``,
  ``J_flex``, ``S_def``, the flag ``grav`` (add the gravity torque); with a fast part also
  ``S_z``, the gain schedule and (quasi-steady state along the quintic) the quasi-steady
  table with its rest rows;
- ``"lqr"``: the gain ``K`` and the table of ``(x_ref, tau_ff)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexrun.controllers import law_layout as _cl
from flexrun.models._jit import kernels

__all__ = ["CompiledLaw", "LawPacker", "open_law"]

_KINDS = {"pd": _cl.KIND_PD, "slow": _cl.KIND_SLOW, "lqr": _cl.KIND_LQR,
          "open": _cl.KIND_OPEN}
_QSS = {"none": _cl.QSS_NONE, "reference": _cl.QSS_REFERENCE,
        "commanded": _cl.QSS_COMMANDED}


@dataclass(frozen=True)
class CompiledLaw:
    """A built-in kind of control law and its data (see the module docstring).

    Attributes
    ----------
    reals : ndarray of float64
        Gains, reference data and tables.
    ints : ndarray of int64
        The :data:`~flexrun.simulation.closed_loop.LawHeader`, then index arrays.
    """

    reals: np.ndarray
    ints: np.ndarray
    #: The size tag of the controller's own model (:func:`flexrun.models._kernels.sizes`),
    #: whose kernel parameters the law carries; None for a law that evaluates no model.
    sizes: tuple | None = None

    @property
    def kind(self) -> str:
        """``"pd"``, ``"slow"``, ``"lqr"`` or ``"open"``."""
        code = int(self.ints[0])
        return next(k for k, v in _KINDS.items() if v == code)

    def with_selection(self, sel: np.ndarray, nxp: int) -> CompiledLaw:
        """This law reading its state from a larger one (``nxp`` entries): entry k of the
        law's augmented state is entry ``sel[k]`` of the plant's (a design with fewer modes,
        :mod:`flexrun.controllers.design`)."""
        ints = self.ints.copy()
        f = _cl.LawHeader._fields.index
        ints[f("i_sel")] = ints.size
        ints[f("nxp")] = nxp
        block = np.ascontiguousarray(sel, dtype=np.int64).ravel()
        return CompiledLaw(self.reals, np.ascontiguousarray(np.concatenate([ints, block])),
                           self.sizes)

    def with_sensor(self, m) -> CompiledLaw:
        """This law reading the measurement ``m`` (a
        :class:`~flexrun.simulation.sensors.Measurement`) of the plant's state."""
        ints = self.ints.copy()
        f = _cl.LawHeader._fields.index
        rows, nxp = m.noise.shape
        head = {"sens": 1, "nxp": nxp, "n_noise": rows, "o_noise": self.reals.size,
                "o_res": self.reals.size + 1 + m.noise.size, "n_enc": m.i_enc.size,
                "i_enc": ints.size}
        for k, v in head.items():
            ints[f(k)] = v
        reals = np.concatenate([self.reals, [m.dt], m.noise.ravel(), m.resolution])
        ints = np.concatenate([ints, np.asarray(m.i_enc, np.int64)])
        return CompiledLaw(np.ascontiguousarray(reals), np.ascontiguousarray(ints),
                           self.sizes)

    def header(self) -> dict[str, int]:
        """The header as a dict (for inspection and tests)."""
        return dict(zip(_cl.LawHeader._fields, (int(v) for v in self.ints[:_cl.N_HEADER]),
                        strict=True))


class LawPacker:
    """Builds a :class:`CompiledLaw` for a chain.

    Parameters
    ----------
    kind : {"pd", "slow", "lqr"}
    chain : Chain
        The controller's model (its design, which need not be the plant): sizes, the index
        of theta_1 and of the first modal coordinate in Q, the kernels' coordinate
        permutation, and its kernel parameters, packed into the law.
    n_e : int
        Number of elastic coordinates.
    """

    def __init__(self, kind: str, chain, n_e: int):
        self._head = dict.fromkeys(_cl.LawHeader._fields, 0)
        nd = chain.n_dof
        self._reals: list[np.ndarray] = []
        self._ints: list[np.ndarray] = []
        self._n_reals = 0
        self._n_ints = _cl.N_HEADER
        self.set(kind=_KINDS[kind], n=chain.n, nd=nd, ne=n_e, th0=chain.n_flex,
                 q0=chain.n_flex + chain.n)
        prm, ix, self._sizes = kernels.prepare(chain.kernel_params)
        perm = ix[:nd]
        where = np.empty(nd, dtype=np.int64)
        where[perm] = np.arange(nd)
        self.ints("i_where", where)
        # the controller's own model: the law evaluates M_r from it, not from the plant
        self.set(n_dprm=prm.size, n_dix=ix.size)
        self.reals("o_dprm", prm)
        self.ints("i_dix", ix)

    def set(self, **values) -> LawPacker:
        """Set header fields (flags and sizes)."""
        for k, v in values.items():
            if k not in self._head:
                raise KeyError(k)
            self._head[k] = int(v)
        return self

    def reals(self, field: str, *blocks) -> LawPacker:
        """Append float blocks (concatenated, row-major) and store their offset in the
        header field ``field``."""
        self._head[field] = self._n_reals
        for b in blocks:
            a = np.ascontiguousarray(b, dtype=float).ravel()
            self._reals.append(a)
            self._n_reals += a.size
        return self

    def ints(self, field: str, values) -> LawPacker:
        """Append an int block and store its offset (in the int array) in ``field``."""
        a = np.ascontiguousarray(values, dtype=np.int64).ravel()
        self._head[field] = self._n_ints
        self._ints.append(a)
        self._n_ints += a.size
        return self

    # ------------------------------------------------------------- shared blocks
    def quintic(self, ref) -> LawPacker:
        """The quintic of a :class:`~flexrun.controllers.reference.Reference`."""
        self.set(ref=_cl.REF_QUINTIC)
        return self.reals("o_ref", ref._theta0, ref._span, ref._theta_f, [ref.t_d])

    def table(self, t_d: float, h: float, table: np.ndarray, after: np.ndarray,
              *more_after: np.ndarray) -> LawPacker:
        """A table ((n_grid + 1, n_col), spacing h over [0, t_d]) and the row(s) used
        outside it (a planned path's reference, or the LQR table)."""
        table = np.asarray(table, float)
        self.set(ref=_cl.REF_TABLE, n_grid=table.shape[0] - 1, n_col=table.shape[1])
        self.reals("o_ref", [t_d, h])
        self.reals("o_tab", table)
        return self.reals("o_after", after, *more_after)

    def slow(self, controller) -> LawPacker:
        """Eq 106 of a :class:`~flexrun.controllers.computed_torque.ComputedTorque`."""
        s = controller.slow
        self.set(f1=controller.velocity_terms, grav=controller.use_gravity)
        self.reals("o_kps", controller.Kps).reals("o_kvs", controller.Kvs)
        return self.reals("o_jflex", s.J_flex).reals("o_sdef", s.S_def)

    def fast(self, controller, qss: str, rates: bool) -> LawPacker:
        """The fast part of a :class:`~flexrun.controllers.composite.CompositeSP`."""
        self.set(fast=1, qss=_QSS[qss], rates=rates, n_gain=len(controller.gain_times))
        self.reals("o_sz", controller._S_z).reals("o_gt", controller.gain_times)
        return self.reals("o_gains", controller.gains)

    def law(self) -> CompiledLaw:
        head = np.array([self._head[f] for f in _cl.LawHeader._fields], dtype=np.int64)
        ints = np.concatenate([head, *self._ints]) if self._ints else head
        reals = np.concatenate(self._reals) if self._reals else np.zeros(1)
        return CompiledLaw(np.ascontiguousarray(reals), np.ascontiguousarray(ints),
                           self._sizes)


def open_law(chain) -> CompiledLaw:
    """The zero law (``"open"``): an open-loop run through the compiled closed loop, for
    what only that loop integrates (disturbances and friction,
    :mod:`flexrun.simulation.disturbances`)."""
    return LawPacker("open", chain, 0).law()
