"""Chance-constrained MPC for the Bebop 2 (thesis Ch. 6, paper Sec. IV).

Modules: ``params`` (dataclasses, YAML), ``model`` (Bebop 2 dynamics, RK4), ``chance``
(collision chance constraints), ``fov`` (camera frustum half-spaces), ``ellipsoid_distance``
(exact point-to-ellipsoid distance), ``obstacles`` (estimates and constant-velocity
prediction), ``mpc`` (the casadi NLP, fatrop / ipopt), ``planner`` (receding horizon,
warm start, covariance propagation, fallback), ``perception`` (truth+noise or depth in the
loop), ``scenarios``, ``simulate`` (closed loop), ``replay`` (over logs), ``report``,
``plots``, ``mcap_out``. casadi is imported only when a solver is built.
"""
