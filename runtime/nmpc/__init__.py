"""A real-time nonlinear MPC of the formation on the generated model.

The planner's formulation (:mod:`slungload.planning`) on a receding horizon: multiple shooting
with RK4 intervals on the model's generated functions, the planner's path-constraint families
(cable tension, separation, obstacles), rotor-thrust bounds, and a Gauss-Newton tracking cost
in the minimal coordinates of the time-varying LQR (:mod:`slungload.control.tvlqr`).

One sequential-QP step per control period (real-time iteration), warm-started from the
previous solution shifted by the period, solved by HPIPM (a Riccati interior-point method
shipped in the CasADi wheel). :mod:`~slungload.nmpc.horizon` builds and compiles the stage
functions, :mod:`~slungload.nmpc.qp` lays out the structured QP, :mod:`~slungload.nmpc.rti`
iterates, :mod:`~slungload.nmpc.controller` flies it and :mod:`~slungload.nmpc.settings` reads
the flight file's ``[nmpc]`` table.
"""
