"""The model's input delay (mavtool.vehicle.delay): a first-order step response with dead time in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavtool.vehicle.delay import DelayLine, applied_inputs, input_delays
from mavtool.vehicle.dynamics import rk4_step
from mavtool.vehicle.params import BebopParams

# a delay that is no whole number of steps: the switch falls inside a step
D_VZ, H, T_SEND = 0.065, 0.01, 0.02
MODEL = BebopParams(delay_vz=D_VZ, delay_phi=0.03, delay_theta=0.04, delay_wz=0.05)


def _stepper(x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    return rk4_step(x, u, dt, MODEL)


def test_first_order_step_with_dead_time() -> None:
    """vz_d = 1 sent at T_SEND: vz(t) = 0 until T_SEND + d, then K (1 - exp(-(t - T_SEND - d) / tau))."""
    line = DelayLine(input_delays(MODEL))
    x = np.zeros(9)
    t_grid = np.arange(0, 101) * H
    vz = [0.0]
    for k, t in enumerate(t_grid[:-1]):
        if k == 2:
            line.send(T_SEND, np.array([0.0, 0.0, 1.0, 0.0]))
        x = line.step(x, float(t), H, _stepper)
        vz.append(x[5])
    lag = np.clip(t_grid - T_SEND - D_VZ, 0.0, None)
    exact = MODEL.k_vz * (1.0 - np.exp(-lag / MODEL.tau_vz))
    assert np.max(np.abs(np.array(vz) - exact)) < 1e-8
    assert vz[8] == 0.0  # t = 0.08 < 0.085: not yet acting


def test_applied_inputs_is_the_command_sent_delay_earlier() -> None:
    t_cmd = np.array([0.0, 0.1, 0.2])
    u = np.array([[1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0], [9.0, 10.0, 11.0, 12.0]])
    d = input_delays(MODEL)  # (phi 0.03, theta 0.04, vz 0.065, wz 0.05)
    t = np.array([0.0, 0.029, 0.03, 0.064, 0.065, 0.149, 0.15, 0.3])
    got = applied_inputs(t, t_cmd, u, d, u_idle=(-1.0, -2.0, -3.0, -4.0))
    for i, ti in enumerate(t):
        for c in range(4):
            sent = t_cmd[t_cmd <= ti - d[c] + 1e-12]
            want = (-1.0 - c) if len(sent) == 0 else u[len(sent) - 1, c]
            assert got[i, c] == want, (ti, c)
    # the online line agrees
    line = DelayLine(d, (-1.0, -2.0, -3.0, -4.0))
    for tk, uk in zip(t_cmd, u, strict=True):
        line.send(float(tk), uk)
    assert np.array_equal(np.array([line.applied(float(ti)) for ti in t])[-1], got[-1])
    assert line.switches(0.0, 0.3) == pytest.approx(sorted({tk + dc for tk in t_cmd for dc in d if 0 < tk + dc < 0.3}))


def test_without_delay_one_plain_rk4_step() -> None:
    line = DelayLine((0.0, 0.0, 0.0, 0.0))
    x = np.array([0.1, 0.2, 1.0, 0.3, -0.2, 0.1, 0.05, -0.04, 0.3])
    u = np.array([0.1, -0.05, 0.4, 0.2])
    line.send(1.0 / 15, u)
    assert np.array_equal(line.step(x, 1.0 / 15, 1.0 / 60, _stepper), rk4_step(x, u, 1.0 / 60, MODEL))
    assert line.zero


def test_memory_stays_bounded_and_time_goes_forward() -> None:
    line = DelayLine(input_delays(MODEL))
    for k in range(1000):
        line.send(k / 15, np.full(4, float(k)))
    assert len(line._t) <= 4
    assert line.applied(999 / 15 + 0.07)[2] == 999.0  # vz: 0.065 s after the last
    with pytest.raises(ValueError, match="before the last"):
        line.send(0.0, np.zeros(4))
    with pytest.raises(ValueError, match=">= 0"):
        DelayLine((0.0, -0.1, 0.0, 0.0))
    assert math.isclose(max(input_delays(MODEL)), 0.065)
