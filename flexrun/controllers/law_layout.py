"""The layout of a compiled control law (:class:`~flexrun.controllers.compiled.CompiledLaw`):
the kinds of law, the header at the start of its int array ``li`` and the offsets of its work
array. The compiled closed loop (:mod:`flexrun.simulation.closed_loop`) reads laws in this
layout; :class:`~flexrun.controllers.compiled.LawPacker` writes them."""

from __future__ import annotations

from collections import namedtuple

__all__ = ["LawHeader", "LawLayout", "N_HEADER", "KIND_PD", "KIND_SLOW", "KIND_LQR", "KIND_OPEN",
           "REF_QUINTIC", "REF_TABLE", "QSS_NONE", "QSS_REFERENCE", "QSS_COMMANDED"]

KIND_PD, KIND_SLOW, KIND_LQR, KIND_OPEN = 1, 2, 3, 4
REF_QUINTIC, REF_TABLE = 0, 1
QSS_NONE, QSS_REFERENCE, QSS_COMMANDED = 0, 1, 2

#: The header at the start of ``li``. Sizes and flags: ``kind``, ``n``, ``nd``, ``ne``,
#: ``th0`` (index of theta_1 in Q; the link angles are contiguous), ``q0`` (index of the
#: first modal coordinate in Q; they come last), ``ref`` (:data:`REF_QUINTIC` or
#: :data:`REF_TABLE`), ``f1`` (velocity terms in the slow torque), ``fast`` (a fast
#: part), ``qss`` (:data:`QSS_NONE`, :data:`QSS_REFERENCE`, :data:`QSS_COMMANDED`),
#: ``rates`` (quasi-steady rates subtracted), ``n_gain`` (scheduled gains), ``n_grid`` and
#: ``n_col`` (intervals and width of the reference or LQR table), ``e_grid`` (intervals of
#: the quasi-steady table). Offsets in ``li``: ``i_iy`` (the measured angles of pd, n),
#: ``i_where`` (internal index of each Q index, nd). Offsets in ``lp``: ``o_ref``
#: (quintic: theta_0, span, theta_f (n each), t_d; table: t_d, h), ``o_tab`` (the
#: reference or LQR table, (n_grid + 1, n_col)), ``o_after`` (its row after t_d, for an
#: LQR table the row before 0 follows), ``o_kp``, ``o_kd``, ``o_kps``, ``o_kvs`` (n, n),
#: ``o_jflex`` (n), ``o_sdef`` (ne, nd), ``o_sz`` (2 ne, nx), ``o_gt`` (n_gain),
#: ``o_gains`` (n_gain, n, 2 ne), ``o_etab`` (t_d, h, then the quasi-steady table
#: (e_grid + 1, 3 ne) and its rest rows before 0 and after t_d (3 ne each)), ``o_k``
#: (LQR gain (n, 2 nd)). Unused offsets are 0.
#: The controller's own model (the design, which need not be the plant): ``o_dprm`` and
#: ``n_dprm`` (its flat kernel parameters ``prm`` in ``lp``), ``i_dix`` and ``n_dix`` (its
#: ``ix`` in ``li``); ``nd`` and ``ne`` are the design's sizes. ``i_sel`` (0: none): the
#: index in the plant's augmented state of each entry of the design's (``2 nd + 2``), for a
#: design with fewer modes than the plant (its first modes of each link). The sensor
#: (:mod:`flexrun.simulation.sensors`; ``sens`` 0: none): ``nxp`` the plant's augmented
#: size, ``o_noise`` (dt, then the noise table (n_noise, nxp)), ``i_enc`` and ``n_enc`` (the
#: quantised entries), ``o_res`` (their resolutions). ``grav``: add the gravity torque of the
#: controller's model (the ``h`` of its rest state without rates) to the slow torque.
LawHeader = namedtuple("LawHeader", "kind n nd ne th0 q0 ref f1 fast qss rates n_gain n_grid "
                       "n_col e_grid i_iy i_where o_ref o_tab o_after o_kp o_kd o_kps o_kvs "
                       "o_jflex o_sdef o_sz o_gt o_gains o_etab o_k o_dprm n_dprm i_dix n_dix "
                       "i_sel sens nxp n_noise o_noise n_enc i_enc o_res grav")
N_HEADER = len(LawHeader._fields)

#: Offsets in a law's work array (from :func:`law_layout`): the reference row ``w_ref``
#: (position, rate, acceleration, jerk, or a whole table row), the mass matrix and velocity
#: terms at the rest state ``w_m`` (nd, nd), ``w_h`` (nd), the gain in use ``w_k``
#: (n, 2 ne), the fast state ``w_z`` (2 ne), its targets ``w_tg``, ``w_tgd`` (ne each), a
#: quasi-steady row ``w_row`` (3 ne), the design's state read from the plant's ``w_x``
#: (2 nd + 2), the measured plant state ``w_y`` (nxp), the gravity force at rest ``w_g``
#: and zero rates ``w_g0`` (nd each), and the size ``w_size``.
LawLayout = namedtuple("LawLayout", "w_ref w_m w_h w_k w_z w_tg w_tgd w_row w_x w_y w_g w_g0 "
                       "w_size")
