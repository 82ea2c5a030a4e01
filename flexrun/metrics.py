"""Scalar summaries of a run (the ``/metrics`` group), from its sampled outputs.

All functions take the dictionary of sampled outputs keyed like the result file
(``"states/theta"``, ``"outputs/tip_deflection"``, ...) plus the time vector.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["energy_residual", "run_metrics"]


def energy_residual(kinetic, potential, input_work, dissipated) -> float:
    """``max_t |E - E0 - (W_in - W_d)| / max_t max(E, W_in)`` (spec section 8)."""
    E = np.asarray(kinetic) + np.asarray(potential)
    if E.size == 0:
        return float("nan")
    W = np.asarray(input_work) - np.asarray(dissipated)
    scale = max(float(np.max(np.abs(E))), float(np.max(np.abs(input_work))), 1e-300)
    return float(np.max(np.abs(E - E[0] - W)) / scale)


def run_metrics(t: np.ndarray, data: dict[str, np.ndarray], t_settle: float | None = None,
                ) -> dict[str, Any]:
    """Standard metrics of a run.

    Parameters
    ----------
    t : ndarray, shape (N,)
    data : dict
        Sampled outputs keyed by result-file path.
    t_settle : float, optional
        Start of the residual-vibration window [s] (for tracking runs: t_d + 0.5 s).

    Returns
    -------
    dict
        Per-link arrays of shape (n,) and scalars.
    """
    if len(t) == 0:
        return {}
    e = "outputs/energy/"
    w = data["outputs/tip_deflection"]
    tau = data["inputs/torque"]
    m: dict[str, Any] = {
        "energy_residual": energy_residual(data[e + "kinetic"], data[e + "potential"],
                                           data[e + "input_work"], data[e + "dissipated"]),
        "max_tip_deflection": np.max(np.abs(w), axis=0),
        "final_tip_deflection": w[-1],
        "max_joint_deflection": np.max(np.abs(data["outputs/joint_deflection"]), axis=0),
        "final_theta": data["states/theta"][-1],
        "peak_torque": np.max(np.abs(tau), axis=0),
        "rms_torque": np.sqrt(np.mean(tau**2, axis=0)),
        "final_energy": float(data[e + "kinetic"][-1] + data[e + "potential"][-1]),
        "t_end": float(t[-1]),
    }
    if "reference/theta_d" in data:
        err = data["reference/theta_d"] - data["states/theta"]
        m["rms_tracking_error"] = np.sqrt(np.mean(err**2, axis=0))
        m["max_tracking_error"] = np.max(np.abs(err), axis=0)
        m["final_tracking_error"] = np.abs(err[-1])
    if t_settle is not None:
        late = t >= t_settle
        m["residual_tip_vibration"] = (np.max(np.abs(w[late]), axis=0) if np.any(late)
                                       else np.full(w.shape[1], np.nan))
        m["residual_window_start"] = float(t_settle)
    return m
