"""Chance-constrained MPC for the Bebop 2 (thesis Ch. 6, paper Sec. IV).

Modules: ``params`` (dataclasses, YAML), ``casadi_model`` (the vehicle model of
:mod:`mavtool.vehicle` as casadi functions), ``chance`` (collision chance constraints),
``fov`` (camera frustum half-spaces), ``ellipsoid_distance`` (exact point-to-ellipsoid
distance), ``obstacles`` (estimates and constant-velocity prediction), ``mpc`` (the casadi
NLP, fatrop / ipopt), ``jit_cache`` (the NLP compiled with gcc, cached on disk),
``planner`` (receding horizon, warm start, covariance propagation, fallback),
``perception`` (truth+noise or depth in the loop), ``worlds`` (the simulated scenarios),
``simulate`` (closed loop), ``replay`` (over logs), ``run_report`` (JSON and tables of
runs), ``run_plots``, ``mcap_out``. casadi is imported only when a solver is built.
"""
