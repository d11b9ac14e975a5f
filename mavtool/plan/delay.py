"""Input delay in the closed loop: the plant applies the model's delays, the MPC plans from the predicted state.

With per-channel input delays ``d_c`` (:class:`~mavtool.vehicle.params.BebopParams`
``delay_*``, docs/methods.md §2.6, §6.8) an input the MPC sends at t first acts on channel c at
``t + d_c``; until then the inputs already sent act. :class:`DelayedPlant` is both sides of it:

- the plant: :meth:`DelayedPlant.step` integrates the true vehicle over a substep with the
  delayed inputs (RK4 on each piece between the delayed switching instants,
  :class:`mavtool.vehicle.delay.DelayLine`);
- the compensation (a Smith-predictor-like state prediction): :meth:`DelayedPlant.plan_state`
  propagates the state estimate at t over the largest delay ``D = max_c d_c`` with the model
  and the inputs already sent, so the MPC's first stage starts at ``t + D``, when its first
  input acts. With equal delays the prediction is the exact model response; with unequal ones a
  channel whose new input would act before ``t + D`` is predicted with the last input sent held
  (the one the MPC cannot know yet).

With all delays 0 (the default) :meth:`plan_state` returns the estimate itself and
:meth:`step` is one RK4 step with the last input: the undelayed loop, bit for bit.
"""

from __future__ import annotations

import math

from mavtool.geometry import FloatArray
from mavtool.vehicle.delay import DelayLine, input_delays
from mavtool.vehicle.dynamics import rk4_step
from mavtool.vehicle.params import BebopParams


class DelayedPlant:
    """The vehicle with the model's input delays, and the planner's prediction over them.

    ``model``: the true vehicle (its ``delay_*``, s); ``h``: the integration step of the
    prediction (s, > 0; the plant's substep).
    """

    def __init__(self, model: BebopParams, h: float) -> None:
        if not h > 0:
            raise ValueError(f"h must be > 0 s, got {h}")
        self.model = model
        self.h = float(h)
        self.line = DelayLine(input_delays(model))
        self.horizon = max(input_delays(model))

    def _rk4(self, x: FloatArray, u: FloatArray, dt: float) -> FloatArray:
        return rk4_step(x, u, dt, self.model)

    def send(self, t: float, u: FloatArray) -> None:
        """The MPC sends the input ``u`` (4,) at ``t`` (s)."""
        self.line.send(t, u)

    def step(self, x: FloatArray, t: float, h: float) -> FloatArray:
        """The true state at ``t + h`` from ``x`` at ``t`` under the delayed inputs."""
        return self.line.step(x, t, h, self._rk4)

    def plan_state(self, x_hat: FloatArray, t: float) -> FloatArray:
        """The state the MPC plans from: ``x_hat`` (at ``t``) propagated over the largest delay with
        the inputs already sent; ``x_hat`` itself without delays."""
        if self.horizon == 0.0:
            return x_hat
        n = max(1, math.ceil(self.horizon / self.h - 1e-9))
        dt = self.horizon / n
        x = x_hat
        for i in range(n):  # a recurrence over the prediction steps
            x = self.line.step(x, t + i * dt, dt, self._rk4)
        return x
