"""An independent, geometrically exact reference for flexrun's chain: Exudyn's ANCF cables.

Shared by ``benchmarks/exudyn_crosscheck.py`` (which prints the figures of docs/model.md,
"Cross-check against a geometrically exact beam") and
``tests/models/test_exudyn_crosscheck.py`` (which asserts them). Exudyn
(``pip install exudyn``, the ``crosscheck`` extra) is imported only by the functions that
build the reference; it is never a dependency of flexrun.

The reference model is the same system as flexrun's chain with rigid joints, built from
Exudyn's own elements and nothing of flexrun's (no mode shapes, no kernels):

- link i: ``n_elements`` ``ObjectANCFCable2D`` elements (cubic Hermite position and slope
  nodes, Bernoulli-Euler bending with the exact curvature, axial stiffness ``EA``; EA is
  made large, ``EA = axial_ratio * EI / l^2``, so the axis is practically inextensible as
  flexrun's is); mass per length rho, bending stiffness EI, no rotary inertia of the section;
- joint 1: a rigid body (the hub) pinned to the ground at the origin with the rotor's
  inertia ``J_1 = G_1^2 Ir_1``, the link's first node clamped to it (position and tangent);
- joint i >= 2: a body clamped to the tip of link i-1 (the stator: it carries the hub mass
  m_h,i) and a body pinned to it on which link i is clamped. flexrun's rotor energy is
  ``1/2 J_i theta_dot_i^2`` with ``theta_i`` relative to link i-1's tip frame (docs/model.md,
  section 3), so rotor i is a constant mass matrix ``J_i [[1, -1], [-1, 1]]`` on the two
  bodies' rotations (an ``ObjectGenericODE2``), and the joint torque acts +tau on link i's
  body and -tau on the stator;
- the payload: a rigid body of mass M_P and inertia I_P clamped to the last link's tip.

It is undamped: flexrun's link damping acts on its normalised modal coordinates (a
different physical damping in every basis), which a beam model has no counterpart of, so
both models are compared without damping (``load_case`` sets flexrun's to zero).

Time integration: Exudyn's generalised-alpha (index 3, spectral radius 0.9, Newton to its
default tolerances) at a fixed step; the torque of each step is the bang-bang value at the
step's midpoint, so the switches act at their instants as in flexrun's RK4.

Outputs, as flexrun defines them (docs/model.md, sections 9 and 15): ``theta`` (joint angles,
theta_i relative to the tangent at the tip of link i-1), ``tip_deflection`` ``w_i`` (the
transverse offset of link i's tip in link i's base frame), ``tip_axial`` (its axial offset
minus ``l_i``), the input work and the total energy (kinetic energy of the cables from
their consistent mass matrices, strain energy from the curvature and axial strain, the rigid
bodies; computed here from the nodal coordinates and rates).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexrun.config.load import load_config
from flexrun.models._jit import kernels
from flexrun.models.chain import Chain, ChainParams
from flexrun.models.chain_model import params_from_data

__all__ = ["CASES", "REFERENCE", "Case", "load_case", "flexrun_response", "exudyn_response",
           "reference_response", "extrapolate", "flexrun_frequencies", "exudyn_frequencies",
           "relative_error"]

ROOT = Path(__file__).resolve().parents[1]

#: The paper cases of the cross-check: config file and the window [s] of the comparison.
CASES = {"I": ("experiments/paper/model1_bangbang.toml", 5.0),
         "III": ("experiments/paper/model3_bangbang.toml", 2.0)}

#: The converged reference of each case: elements per link and the coarser of the two steps
#: of :func:`reference_response` (the convergence study of benchmarks/exudyn_crosscheck.py).
REFERENCE = {"I": (16, 2.5e-4), "III": (16, 2.5e-4)}


@dataclass(frozen=True)
class Case:
    """One cross-check case: the chain (undamped) and its bang-bang input.

    Attributes
    ----------
    name : str
    params : ChainParams
        Rigid joints, link damping set to zero.
    amplitude, duration, t0, switch : ndarray, shape (n,)
        The bang-bang input of each joint (docs/model.md, section 5) [N m, s, s, -].
    t_end : float
        The window of the comparison [s].
    """

    name: str
    params: ChainParams
    amplitude: np.ndarray
    duration: np.ndarray
    t0: np.ndarray
    switch: np.ndarray
    t_end: float

    def torque(self, t: float) -> np.ndarray:
        """The bang-bang torques at time t (right-continuous), shape (n,) [N m]."""
        s = t - self.t0
        on = (s >= 0.0) & (s < self.duration)
        sign = np.where(s < self.switch * self.duration, 1.0, -1.0)
        return np.where(on, sign * self.amplitude, 0.0)

    def knots(self) -> np.ndarray:
        """The switch times of every joint, sorted, shape (k,) [s]."""
        k = np.concatenate([self.t0, self.t0 + self.switch * self.duration,
                            self.t0 + self.duration])
        return np.unique(k)


def load_case(name: str) -> Case:
    """The cross-check case ``"I"`` or ``"III"`` from its experiments/paper config, undamped.

    Parameters
    ----------
    name : str
        A key of :data:`CASES`.

    Returns
    -------
    Case
    """
    path, t_end = CASES[name]
    cfg = load_config(ROOT / path)
    data = cfg.resolved()
    if any(j.get("type", "rigid") != "rigid" for j in data["joints"]):
        raise ValueError("the cross-check builds rigid joints only")
    for link in data["links"]:
        link["damping"] = [0.0]
    params = params_from_data(data)
    n = params.n
    inp = cfg.input
    if inp.type != "bang-bang":
        raise ValueError(f"{path}: the cross-check drives a bang-bang input, not {inp.type}")

    def per_joint(v):
        return np.broadcast_to(np.asarray(v, float), (n,)).copy()

    return Case(name, params, per_joint(inp.amplitude), per_joint(inp.duration),
                per_joint(inp.t0), per_joint(inp.switch), t_end)


def _bang_signal(case: Case):
    """The input tuple of the kernels' RK4 (knots, left and right limits, counts)."""
    n = case.params.n
    t0, T, f, A = case.t0, case.duration, case.switch, case.amplitude
    knots = np.column_stack([t0, t0 + f * T, t0 + T])
    left = np.column_stack([np.zeros(n), A, -A])
    right = np.column_stack([A, -A, np.zeros(n)])
    return knots, left, right, np.full(n, 3, dtype=np.int64)


def flexrun_response(case: Case, kinematics: str, n_modes: int, dt: float = 1e-3,
                     output_dt: float = 1e-3) -> dict[str, np.ndarray]:
    """flexrun's response of the case: RK4 at dt through the compiled kernels.

    Parameters
    ----------
    case : Case
    kinematics : {"linear", "second", "exact"}
    n_modes : int
        Modes per link.
    dt, output_dt : float
        Step and output spacing [s] (output_dt a multiple of dt).

    Returns
    -------
    dict
        ``t`` (N,), ``theta``, ``tip_deflection``, ``tip_axial`` (N, n), ``input_work``,
        ``energy`` (N,) [SI].
    """
    params = dataclasses.replace(case.params, kinematics=kinematics, n_modes=n_modes)
    chain = Chain(params)
    n_steps = int(round(case.t_end / dt))
    t = np.arange(int(round(case.t_end / output_dt)) + 1) * output_dt
    X, filled, _, _ = kernels.rk4_integrate(chain.pack(), 0.0, dt, n_steps, t,
                                            chain.kernel_params, _bang_signal(case))
    if filled != len(t):
        raise RuntimeError(f"flexrun {kinematics} n_m={n_modes}: the run stopped at "
                           f"t = {t[filled - 1]:g} s")
    s = chain.sample(X)
    return {"t": t, "theta": s["theta"], "tip_deflection": s["tip_deflection"],
            "tip_axial": s["tip_axial"], "input_work": s["input_work"],
            "energy": s["kinetic"] + s["potential"]}


def flexrun_frequencies(case: Case, n_modes: int, kinematics: str = "linear") -> np.ndarray:
    """Undamped natural frequencies [rad/s] of flexrun's linearisation about rest (every
    joint free: the first is the rigid-body mode, 0), ascending, shape (n_dof,)."""
    chain = Chain(dataclasses.replace(case.params, kinematics=kinematics, n_modes=n_modes))
    ev = np.linalg.eigvals(chain.linearize())
    return np.sort(np.abs(ev.imag))[::2]


# ---------------------------------------------------------------------------- Exudyn
def _hermite(xi: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cubic Hermite shape functions of an ANCF cable element of length h at xi in [0, 1]
    for the nodal (r0, r0', r1, r1'), and their first and second derivatives in x."""
    S = np.stack([1 - 3 * xi**2 + 2 * xi**3, h * (xi - 2 * xi**2 + xi**3),
                  3 * xi**2 - 2 * xi**3, h * (-xi**2 + xi**3)], axis=-1)
    S1 = np.stack([-6 * xi + 6 * xi**2, h * (1 - 4 * xi + 3 * xi**2),
                   6 * xi - 6 * xi**2, h * (-2 * xi + 3 * xi**2)], axis=-1) / h
    S2 = np.stack([-6 + 12 * xi, h * (-4 + 6 * xi), 6 - 12 * xi, h * (-2 + 6 * xi)],
                  axis=-1) / h**2
    return S, S1, S2


def _cable_energy(pos: np.ndarray, vel: np.ndarray, h: float, rho: float, EI: float,
                  EA: float) -> np.ndarray:
    """Kinetic plus strain energy of one cable over time.

    ``pos``, ``vel``: (N, n_nodes, 4) nodal (x, y, x', y') and their rates. The curvature is
    ``(r' x r'') / |r'|^2`` and the strain ``|r'| - 1``, each integrated by 5-point
    Gauss-Legendre per element (the mass term exactly).
    """
    z, w = np.polynomial.legendre.leggauss(5)
    xi, w = 0.5 * (z + 1.0), 0.5 * h * w
    S, S1, S2 = _hermite(xi, h)
    energy = np.zeros(pos.shape[0])
    for e in range(pos.shape[1] - 1):
        qe = np.concatenate([pos[:, e], pos[:, e + 1]], axis=1)       # (N, 8)
        ve = np.concatenate([vel[:, e], vel[:, e + 1]], axis=1)
        # coordinate layout (x0, y0, x0', y0', x1, y1, x1', y1'): shape k goes with k-th
        # (x, y) pair: x-components at 0, 2, 4, 6
        def field(c, F):
            return (np.einsum("gk,Nk->Ng", F, c[:, 0::2]),
                    np.einsum("gk,Nk->Ng", F, c[:, 1::2]))
        vx, vy = field(ve, S)
        r1x, r1y = field(qe, S1)
        r2x, r2y = field(qe, S2)
        n2 = r1x**2 + r1y**2
        kappa = (r1x * r2y - r1y * r2x) / n2
        strain = np.sqrt(n2) - 1.0
        energy += (0.5 * rho * (vx**2 + vy**2) + 0.5 * EI * kappa**2
                   + 0.5 * EA * strain**2) @ w
    return energy


def _build_exudyn(case: Case, n_elements: int, axial_ratio: float):
    """The Exudyn system of the case (see the module docstring); returns ``(SC, mbs, h)``
    with h the handles: nodes, sensors, link data."""
    import exudyn as exu
    import exudyn.itemInterface as ei

    p = case.params
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    ground = mbs.AddObject(ei.ObjectGround())
    h = {"links": [], "cable_nodes": [], "base_nodes": [], "stator_nodes": [], "sensors": {},
         "loads": []}

    def rigid(pos, mass, inertia):
        node = mbs.AddNode(ei.NodeRigidBody2D(referenceCoordinates=[pos[0], pos[1], 0.0]))
        body = mbs.AddObject(ei.ObjectRigidBody2D(nodeNumber=node, mass=mass, inertia=inertia))
        return node, body

    def clamp(body_a, body_b, local_b):
        ma = mbs.AddMarker(ei.MarkerBodyRigid(bodyNumber=body_a, localPosition=[0, 0, 0]))
        mb = mbs.AddMarker(ei.MarkerBodyRigid(bodyNumber=body_b, localPosition=local_b))
        mbs.AddObject(ei.ObjectJointGeneric(markerNumbers=[ma, mb],
                                            constrainedAxes=[1, 1, 0, 0, 0, 1]))

    def pin(body_a, body_b):
        ma = mbs.AddMarker(ei.MarkerBodyPosition(bodyNumber=body_a, localPosition=[0, 0, 0]))
        mb = mbs.AddMarker(ei.MarkerBodyPosition(bodyNumber=body_b, localPosition=[0, 0, 0]))
        mbs.AddObject(ei.ObjectJointRevolute2D(markerNumbers=[ma, mb]))

    def torque_load(node, sign, j):
        marker = mbs.AddMarker(ei.MarkerNodeCoordinate(nodeNumber=node, coordinate=2))
        h["loads"].append((mbs.AddLoad(ei.LoadCoordinate(markerNumber=marker, load=0.0)),
                           sign, j))

    x0 = 0.0
    stator_prev = None
    for i, (lk, jt) in enumerate(zip(p.links, p.joints, strict=True)):
        if i == 0:
            base_node, base = rigid((x0, 0.0), 0.0, jt.J)
            pin(ground, base)
        else:
            base_node, base = rigid((x0, 0.0), 0.0, 0.0)
            pin(stator_prev[1], base)
            M = np.zeros((6, 6))
            M[2, 2] = M[5, 5] = jt.J
            M[2, 5] = M[5, 2] = -jt.J
            mbs.AddObject(ei.ObjectGenericODE2(nodeNumbers=[stator_prev[0], base_node],
                                               massMatrix=M))
            torque_load(stator_prev[0], -1.0, i)
        torque_load(base_node, 1.0, i)
        he = lk.length / n_elements
        EA = axial_ratio * lk.EI / lk.length**2
        nodes = [mbs.AddNode(ei.NodePoint2DSlope1(referenceCoordinates=[x0 + k * he, 0, 1, 0]))
                 for k in range(n_elements + 1)]
        elems = [mbs.AddObject(ei.ObjectANCFCable2D(
            length=he, massPerLength=lk.rho, bendingStiffness=lk.EI, axialStiffness=EA,
            nodeNumbers=[nodes[k], nodes[k + 1]])) for k in range(n_elements)]
        clamp(base, elems[0], [0, 0, 0])
        x0 += lk.length
        if i + 1 < p.n:
            stator = rigid((x0, 0.0), p.joints[i + 1].hub_mass, 0.0)
        else:
            stator = rigid((x0, 0.0), p.payload.mass, p.payload.inertia)
        clamp(stator[1], elems[-1], [he, 0, 0])
        h["links"].append((lk, he, EA))
        h["cable_nodes"].append(nodes)
        h["base_nodes"].append(base_node)
        h["stator_nodes"].append(stator[0])
        stator_prev = stator
    sens = h["sensors"]
    h["sensor_list"] = []
    for node in [nd for nodes in h["cable_nodes"] for nd in nodes] + h["base_nodes"] + \
            h["stator_nodes"]:
        sens[node] = tuple(mbs.AddSensor(ei.SensorNode(nodeNumber=node, storeInternal=True,
                                                       outputVariableType=ov))
                           for ov in (exu.OutputVariableType.Coordinates,
                                      exu.OutputVariableType.Coordinates_t))
        h["sensor_list"] += [((node, 0), sens[node][0]), ((node, 1), sens[node][1])]
    mbs.Assemble()
    return SC, mbs, h


def exudyn_frequencies(case: Case, n_elements: int, axial_ratio: float = 1e6,
                       count: int = 8) -> np.ndarray:
    """The lowest ``count`` natural frequencies [rad/s] of the Exudyn model linearised at
    rest (constraints projected out by Exudyn), ascending; the first is the rigid-body mode."""
    _, mbs, _ = _build_exudyn(case, n_elements, axial_ratio)
    ev = mbs.ComputeODE2Eigenvalues()[0]
    return np.sqrt(np.sort(np.abs(ev)))[:count]


def exudyn_response(case: Case, n_elements: int, dt: float = 1e-4,
                    axial_ratio: float = 1e6, output_dt: float = 1e-3,
                    spectral_radius: float = 0.9, newton_tolerance: float = 1e-6,
                    ) -> dict[str, np.ndarray]:
    """The Exudyn reference response of the case on the output grid of
    :func:`flexrun_response`.

    Parameters
    ----------
    case : Case
    n_elements : int
        ANCF cable elements per link.
    dt : float
        Fixed step of the generalised-alpha integrator [s].
    axial_ratio : float
        ``EA l^2 / EI`` of every link (the axis' extensibility; flexrun's is 0).
    output_dt : float
        [s]
    spectral_radius : float
        Of the generalised-alpha method (1: no numerical dissipation).
    newton_tolerance : float
        Relative tolerance of its Newton iterations (the stiff axial forces of a large EA
        do not let the residual fall much below 1e-6 of its scale).

    Returns
    -------
    dict
        ``t`` (N,), ``theta``, ``tip_deflection``, ``tip_axial`` (N, n), ``input_work``,
        ``energy`` (N,) [SI].
    """
    import exudyn as exu

    _, mbs, h = _build_exudyn(case, n_elements, axial_ratio)
    s = exu.SimulationSettings()
    ti = s.timeIntegration
    ti.verboseMode = 0
    ti.adaptiveStep = False
    ti.generalizedAlpha.spectralRadius = spectral_radius
    ti.newton.relativeTolerance = newton_tolerance
    s.solution.file.write = False
    s.solution.sensors.writePeriod = output_dt
    s.parallel.numberOfThreads = 1
    # the torque is constant between its switch times: one solve per interval, each
    # starting from the last state with the accelerations of the new torque (so a switch
    # acts exactly at its instant and the method keeps its order)
    edges = np.unique(np.concatenate([[0.0], case.knots(), [case.t_end]]))
    edges = edges[(edges >= 0.0) & (edges <= case.t_end)]
    records: dict = {}
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        tau = case.torque(0.5 * (a + b))
        for load, sign, j in h["loads"]:
            mbs.SetLoadParameter(load, "load", sign * float(tau[j]))
        ti.startTime = float(a)
        ti.endTime = float(b)
        ti.numberOfSteps = max(1, int(round((b - a) / dt)))
        mbs.SolveDynamic(s)
        for key, sensor in h["sensor_list"]:
            records.setdefault(key, []).append(np.array(mbs.GetSensorStoredData(sensor)))
        state = mbs.systemData.GetSystemState(exu.ConfigurationType.Current)
        mbs.systemData.SetSystemState(state, configuration=exu.ConfigurationType.Initial)

    t = np.arange(int(round(case.t_end / output_dt)) + 1) * output_dt

    def read(node, k):
        d = np.concatenate(records[(node, k)])
        d = d[np.unique(d[:, 0], return_index=True)[1]]
        return np.column_stack([np.interp(t, d[:, 0], d[:, c]) for c in range(1, d.shape[1])])

    def rigid_state(node):
        ref = np.asarray(mbs.GetNodeParameter(node, "referenceCoordinates"), float)
        return read(node, 0) + ref, read(node, 1)

    n = case.params.n
    theta = np.empty((len(t), n))
    w = np.empty((len(t), n))
    u = np.empty((len(t), n))
    energy = np.zeros(len(t))
    stator_prev = None
    for i in range(n):
        lk, he, EA = h["links"][i]
        nodes = h["cable_nodes"][i]
        pos = np.stack([read(nd, 0) + np.asarray(mbs.GetNodeParameter(nd, "referenceCoordinates"))
                        for nd in nodes], axis=1)
        vel = np.stack([read(nd, 1) for nd in nodes], axis=1)
        energy += _cable_energy(pos, vel, he, lk.rho, lk.EI, EA)
        bq, bv = rigid_state(h["base_nodes"][i])
        sq, sv = rigid_state(h["stator_nodes"][i])
        J = case.params.joints[i].J
        if i == 0:
            theta[:, 0] = bq[:, 2]
            energy += 0.5 * J * bv[:, 2] ** 2
        else:
            theta[:, i] = bq[:, 2] - stator_prev[0][:, 2]
            energy += 0.5 * J * (bv[:, 2] - stator_prev[1][:, 2]) ** 2
        if i + 1 < n:
            m_s, I_s = case.params.joints[i + 1].hub_mass, 0.0
        else:
            m_s, I_s = case.params.payload.mass, case.params.payload.inertia
        energy += 0.5 * m_s * (sv[:, 0] ** 2 + sv[:, 1] ** 2) + 0.5 * I_s * sv[:, 2] ** 2
        d = pos[:, -1, :2] - bq[:, :2]
        c, sn = np.cos(bq[:, 2]), np.sin(bq[:, 2])
        w[:, i] = -sn * d[:, 0] + c * d[:, 1]
        u[:, i] = c * d[:, 0] + sn * d[:, 1] - lk.length
        stator_prev = (sq, sv)
    # input work: the torque is constant between output points (switches on the grid)
    tau_mid = np.array([case.torque(tm) for tm in 0.5 * (t[1:] + t[:-1])])
    work = np.concatenate([[0.0], np.cumsum((tau_mid * np.diff(theta, axis=0)).sum(axis=1))])
    return {"t": t, "theta": theta, "tip_deflection": w, "tip_axial": u,
            "input_work": work, "energy": energy}


def reference_response(case: Case, n_elements: int | None = None, dt: float | None = None,
                       **options) -> dict[str, np.ndarray]:
    """The Exudyn response extrapolated to a zero step (Richardson, the method being of
    second order): ``r(dt/2) + (r(dt/2) - r(dt)) / 3``.

    Parameters
    ----------
    case : Case
    n_elements, dt : int, float
        Default: :data:`REFERENCE` of the case.
    **options
        Passed to :func:`exudyn_response`.

    Returns
    -------
    dict
        As :func:`exudyn_response`, plus ``step_change``: the largest change of theta and of
        the tip deflection between the two steps relative to their ranges (an error estimate
        of the coarser step; the extrapolated one is much smaller).
    """
    ne0, dt0 = REFERENCE[case.name]
    ne = ne0 if n_elements is None else n_elements
    dt = dt0 if dt is None else dt
    return extrapolate(exudyn_response(case, ne, dt=dt, **options),
                       exudyn_response(case, ne, dt=0.5 * dt, **options))


def extrapolate(coarse: dict[str, np.ndarray], fine: dict[str, np.ndarray],
                ) -> dict[str, np.ndarray]:
    """Richardson extrapolation of two responses of a second-order method at steps dt and
    dt/2 (see :func:`reference_response`), with their ``step_change``."""
    out = {k: fine[k] + (fine[k] - coarse[k]) / 3.0 for k in fine if k != "t"}
    out["t"] = fine["t"]
    out["step_change"] = max(float(np.max(relative_error(coarse[k], fine[k])))
                             for k in ("theta", "tip_deflection"))
    return out

def relative_error(a: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``max_t |a - ref| / (max_t ref - min_t ref)`` per column (per joint or link).

    Parameters
    ----------
    a, ref : ndarray, shape (N,) or (N, n)

    Returns
    -------
    ndarray, shape () or (n,)
    """
    a, ref = np.asarray(a, float), np.asarray(ref, float)
    return np.abs(a - ref).max(axis=0) / np.ptp(ref, axis=0)

