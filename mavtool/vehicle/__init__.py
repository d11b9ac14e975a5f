"""The Bebop 2 vehicle model shared by the planner, the identification and the log generators.

Modules: ``params`` (Table A-3 parameters and names, input limits, the stable RK4 step),
``dynamics`` (state layout, right-hand side, attitude convention, RK4, rollout),
``cmd_vel`` (the driver's normalised velocity command and the model inputs), ``delay`` (the
per-channel input delay: the command sent at t - delay acts at t).
"""
