"""Time integration of a built chain: input signals, RK4 and scipy's solvers, the RK4 step
check and its sub-steps, batched RK4 and the compiled closed loop.

- :mod:`~flexrun.simulation.inputs`: open-loop torque signals (bang-bang, step, table, ...)
  and the quintic reference;
- :mod:`~flexrun.simulation.integrate`: :func:`integrate` (RK4 or any ``solve_ivp`` method);
- :mod:`~flexrun.simulation.stability`: the largest stable RK4 step and the sub-steps;
- :mod:`~flexrun.simulation.batch`: many chains of one structure in one compiled call;
- :mod:`~flexrun.simulation.closed_loop`: the compiled RK4 loop with a control law as data;
- :mod:`~flexrun.simulation.prescribed`: prescribed joint motion (``[motion]``): the
  profiles and :func:`integrate_prescribed`.
"""
