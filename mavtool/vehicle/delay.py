"""Input delay of the Bebop 2 model (docs/methods.md §2.6): the input that acts at t is the command sent at t - delay.

Each channel of ``u = [phi_d, theta_d, vz_d, wz_d]`` has its own delay
(:class:`~mavtool.vehicle.params.BebopParams` ``delay_phi``, ``delay_theta``, ``delay_vz``,
``delay_wz``, s). A command ``u_k`` sent at ``t_k`` acts on channel c on
``[t_k + d_c, t_{k+1} + d_c)``; before the first command acts, the channel has its idle input
(hover: 0). :func:`applied_inputs` evaluates this for a whole command history at once;
:class:`DelayLine` keeps it online (commands sent one by one, as in a closed loop) and
integrates the model across the switching instants exactly (RK4 piecewise, the input
constant on each piece). With all delays 0 :meth:`DelayLine.step` is one RK4 step with the
last command, the undelayed model.
"""

from __future__ import annotations

import bisect
import itertools
from collections.abc import Callable, Sequence
from typing import TypeVar

import numpy as np

from mavtool.geometry import FloatArray
from mavtool.vehicle.params import BebopParams

#: two instants closer than this (s) are one: a command whose delayed start falls within it of a
#: step boundary switches at that boundary (float sums of steps are not exact)
TIME_TOL_S = 1e-9


def input_delays(model: BebopParams) -> tuple[float, float, float, float]:
    """The delays (s) in input order ``(phi_d, theta_d, vz_d, wz_d)``."""
    return (model.delay_phi, model.delay_theta, model.delay_vz, model.delay_wz)


def applied_inputs(t: FloatArray, t_cmd: FloatArray, u_cmd: FloatArray, delays: Sequence[float],
                   u_idle: Sequence[float] = (0.0, 0.0, 0.0, 0.0)) -> FloatArray:
    """The inputs (n, 4) acting at the times ``t`` (n,) (s) under commands ``u_cmd`` (m, 4) sent at
    ``t_cmd`` (m,) (s, increasing), each channel c delayed by ``delays[c]`` (s); ``u_idle`` where no
    command acts yet. A command acts from exactly ``t_k + d_c`` on (within :data:`TIME_TOL_S`)."""
    t = np.asarray(t, dtype=np.float64)
    t_cmd = np.asarray(t_cmd, dtype=np.float64)
    u_cmd = np.asarray(u_cmd, dtype=np.float64).reshape(len(t_cmd), 4)
    out = np.empty((len(t), 4))
    for c in range(4):  # four channels
        k = np.searchsorted(t_cmd + delays[c], t + TIME_TOL_S, side="right") - 1
        out[:, c] = np.where(k >= 0, u_cmd[np.maximum(k, 0), c] if len(t_cmd) else u_idle[c], u_idle[c])
    return out


S = TypeVar("S")


class DelayLine:
    """The commands sent so far and the delayed input of each channel (online).

    ``send(t, u)`` records a command; ``applied(t)`` is the input (4,) acting at t;
    ``switches(t0, t1)`` the instants in (t0, t1) where a channel's input changes;
    ``step(x, t, h, stepper)`` advances the state over [t, t + h] with ``stepper(x, u, dt)``
    (one RK4 step of the model) on each piece between switches. Commands sent must not go back
    in time. Commands that no channel can apply any more are dropped (the memory stays bounded).
    """

    def __init__(self, delays: Sequence[float], u_idle: Sequence[float] = (0.0, 0.0, 0.0, 0.0)) -> None:
        self.delays = tuple(float(d) for d in delays)
        if len(self.delays) != 4 or not all(d >= 0.0 for d in self.delays):
            raise ValueError(f"delays must be four values >= 0 s, got {delays}")
        self._idle = np.asarray(u_idle, dtype=np.float64)
        self._t: list[float] = []
        self._u: list[FloatArray] = []

    @property
    def zero(self) -> bool:
        """True when no channel is delayed."""
        return not any(self.delays)

    def send(self, t: float, u: FloatArray) -> None:
        """Record the command ``u`` (4,) sent at ``t`` (s, not before the last one)."""
        if self._t and t < self._t[-1]:
            raise ValueError(f"command at t = {t} s comes before the last one at {self._t[-1]} s")
        self._t.append(float(t))
        self._u.append(np.array(u, dtype=np.float64))
        # keep from the one before the command that the most delayed channel applies at t on (a
        # command may be sent up to a step ahead of the integration)
        keep = self._index(t, max(self.delays)) - 1
        if keep > 0:
            del self._t[:keep], self._u[:keep]

    def _index(self, t: float, delay: float) -> int:
        """Index of the last command acting at ``t`` on a channel with ``delay`` (-1: none)."""
        return bisect.bisect_right(self._t, t - delay + TIME_TOL_S) - 1

    def applied(self, t: float) -> FloatArray:
        """The input (4,) acting at ``t`` (s)."""
        out = self._idle.copy()
        for c, d in enumerate(self.delays):
            k = self._index(t, d)
            if k >= 0:
                out[c] = self._u[k][c]
        return out

    def switches(self, t0: float, t1: float) -> list[float]:
        """The sorted instants in (t0, t1) (s, away from both ends by :data:`TIME_TOL_S`) where a
        channel starts applying a command."""
        out = {s + d for s in self._t for d in self.delays if t0 + TIME_TOL_S < s + d < t1 - TIME_TOL_S}
        return sorted(out)

    def step(self, x: S, t: float, h: float, stepper: Callable[[S, FloatArray, float], S]) -> S:
        """The state at ``t + h`` from ``x`` at ``t``: ``stepper`` on each piece between switches
        with the input acting on it (one call with the acting input when there is no switch)."""
        edges = [t, *self.switches(t, t + h), t + h]
        for a, b in itertools.pairwise(edges):
            x = stepper(x, self.applied(a), h if len(edges) == 2 else b - a)
        return x
