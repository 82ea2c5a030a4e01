"""The names of the time integrators ``[solver] method`` takes (no numba, no scipy: the
config schema reads them)."""

__all__ = ["ADAPTIVE_METHODS", "METHODS"]

#: scipy's ``solve_ivp`` methods (adaptive step, ``rtol`` / ``atol``).
ADAPTIVE_METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")
#: Every method: flexrun's fixed-step RK4 and the adaptive ones.
METHODS = ("rk4",) + ADAPTIVE_METHODS
