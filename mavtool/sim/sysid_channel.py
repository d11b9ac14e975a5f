"""One-channel identification flight with the structure of real ones (``mavtool synth sysid --channel C``), App. A-4.

What real Bebop 2 identification flights (bebop_autonomy + OptiTrack) look like, flown through the
model of docs/methods.md §2 (:mod:`mavtool.vehicle.dynamics`):

- Excitation (``excite_s``): +-1 bang-bang on one ``cmd_vel`` field (linear.x: theta, linear.y: phi,
  linear.z: vz, angular.z: wz) at ``cmd_rate_hz`` (15 Hz), random doublets (:func:`bang_bang`,
  half-doublets uniform in ``hold_s``, whole command periods, seeded); the other fields 0.
- The command stream then stops. The driver (bebop_autonomy's ``cmd_vel_timeout``, 0.2 s) holds
  the last command ``cmd_timeout_s`` after the last message, then sends zero: the vehicle
  hovers for ``hover_s``.
- Active braking (the autopilot's hover): whenever the acting roll and pitch commands are both 0
  (below :data:`RP_FLAG_MIN`: bebop_autonomy then sends the piloting command with its roll/pitch
  flag off), the attitude
  set-points are a velocity feedback in the yaw-aligned frame, ``theta_d = -k_b v_fwd``,
  ``phi_d = k_b v_left`` (``k_b = brake_gain``, rad per m/s, clipped to the tilt limit), applied
  on board without command latency; ``vz_d = 0``, ``wz_d = 0``.
- Command latency: each channel's input is delayed by the model's ``delay_*``
  (:mod:`mavtool.vehicle.delay`; the braking mode switches when the delayed zero command acts).
- Yaw: a first-order yaw-rate loop ``dr/dt = (K_wz wz_d - r) / tau_wz``, ``dpsi/dt = r`` (the
  planner's model has ``dpsi/dt = wz_d``; the identification fits this loop as channel "wz").
- Process noise as :class:`~mavtool.sim.sysid_log.SysidLogParams` (white accelerations and
  attitude rates per integration step, ``sigma sqrt(h) N(0, 1)``).

The integration is RK4 at ``sim_rate_hz``, split exactly at the delayed switching instants.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from mavtool.geometry import FloatArray
from mavtool.params import Params
from mavtool.vehicle.cmd_vel import cmd_vel_to_inputs
from mavtool.vehicle.delay import DelayLine, input_delays
from mavtool.vehicle.dynamics import rhs_components, rk4_list
from mavtool.vehicle.params import BebopParams, InputLimits

CHANNELS = ("vz", "phi", "theta", "wz")
#: the cmd_vel field each channel's excitation is on: (linear.x, linear.y, linear.z, angular.z)
CMD_FIELD = {"theta": 0, "phi": 1, "vz": 2, "wz": 3}


@dataclass(frozen=True)
class ChannelLogParams(Params):
    """Rates (Hz), bang-bang holds (s), driver timeout (s), braking gain (rad per m/s), the
    synthetic yaw-rate loop (gain -, time constant s), noise, start height (m).

    The integration rate must be a whole multiple of the command and the mocap rate; holds
    ``0 < min <= max``.
    """

    LIMITS: ClassVar[Mapping[str, str]] = {
        "cmd_rate_hz": "> 0", "sim_rate_hz": "> 0", "mocap_rate_hz": "> 0", "hold_s": "> 0",
        "cmd_timeout_s": ">= 0", "brake_gain": ">= 0", "k_wz": "> 0", "tau_wz": "> 0",
        "sigma_acc": ">= 0", "sigma_att_rate": ">= 0", "z0": "any",
    }
    cmd_rate_hz: float = 15.0
    sim_rate_hz: float = 600.0
    mocap_rate_hz: float = 120.0
    hold_s: tuple[float, float] = (0.3, 0.8)
    cmd_timeout_s: float = 0.2
    brake_gain: float = 0.12
    k_wz: float = 1.0
    tau_wz: float = 0.12
    sigma_acc: float = 0.01
    sigma_att_rate: float = float(np.deg2rad(0.5))
    z0: float = 1.5

    def check(self) -> None:
        for name in ("cmd_rate_hz", "mocap_rate_hz"):
            ratio = self.sim_rate_hz / getattr(self, name)
            self.require(abs(ratio - round(ratio)) < 1e-9 and ratio >= 1, "sim_rate_hz",
                         f"must be a whole multiple of {name} ({getattr(self, name):g})")
        lo, hi = self.hold_s
        self.require(lo <= hi, "hold_s", "must be (min, max) with min <= max")


#: bebop_autonomy's Move() sets the roll/pitch flag of the piloting command when |roll| or |pitch| of
#: the normalised command reaches this (bebop_driver/src/bebop.cpp)
RP_FLAG_MIN = 1e-3
#: the default parameters (a module-level instance for argument defaults)
DEFAULT_CHANNEL_PARAMS = ChannelLogParams()


def bang_bang(rng: np.random.Generator, n: int, rate_hz: float, hold_s: tuple[float, float]) -> FloatArray:
    """``n`` commands at ``rate_hz``, each +-1: random doublets. Doublet i holds ``s_i`` then
    ``-s_i`` for ``T_i`` each (``T_i`` uniform in ``hold_s`` s, whole command periods, at least
    one), ``s_i = s_0 (-1)^i`` with ``s_0`` random: the sign switches at every half-doublet
    boundary but one in two (those merge into one hold of ``T_i + T_{i+1}``). Each doublet brings a
    tilt channel's velocity back near where it started and the displacements of consecutive
    doublets cancel, so the flight stays in a mocap volume."""
    lo, hi = hold_s
    n_pairs = int(n / max(2 * lo * rate_hz, 1.0)) + 2
    holds = np.maximum(np.rint(rng.uniform(lo, hi, n_pairs) * rate_hz).astype(np.int64), 1)
    first = 1.0 if rng.random() < 0.5 else -1.0
    s_i = first * (-1.0) ** np.arange(n_pairs)
    signs = np.stack([s_i, -s_i], axis=1).ravel()
    return np.repeat(signs, np.repeat(holds, 2))[:n].astype(np.float64)


def channel_commands(channel: str, seed: int, excite_s: float, p: ChannelLogParams) -> tuple[FloatArray, FloatArray]:
    """Command times (n,) (s, from 0) and normalised cmd_vel (n, 4) of the excitation of ``channel``."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 23]))
    n = math.floor(excite_s * p.cmd_rate_hz + 1e-9)
    t_cmd = np.arange(n) / p.cmd_rate_hz
    cmd = np.zeros((n, 4))
    cmd[:, CMD_FIELD[channel]] = bang_bang(rng, n, p.cmd_rate_hz, p.hold_s)
    return t_cmd, cmd


def brake_inputs(u: list[float], x: list[float], gain: float, tilt: float) -> list[float]:
    """The acting input with the autopilot's hover braking when roll and pitch commands are both 0
    (below :data:`RP_FLAG_MIN` of the tilt limit ``tilt``, rad):
    ``theta_d = -k_b v_fwd``, ``phi_d = k_b v_left`` (rad, clipped to +-``tilt``; velocities in the
    yaw-aligned frame)."""
    if abs(u[0]) >= RP_FLAG_MIN * tilt or abs(u[1]) >= RP_FLAG_MIN * tilt:
        return u
    c, s = math.cos(x[8]), math.sin(x[8])
    v_fwd, v_left = c * x[3] + s * x[4], -s * x[3] + c * x[4]
    return [min(max(gain * v_left, -tilt), tilt), min(max(-gain * v_fwd, -tilt), tilt), u[2], u[3]]


def _rk4_yaw(x: list[float], u: list[float], h: float, model: BebopParams, k_wz: float, tau_wz: float) -> list[float]:
    """One RK4 step of the model extended by the yaw-rate state ``x[9] = r`` (``dpsi/dt = r``)."""
    def f(y: list[float]) -> list[float]:
        d: list[float] = rhs_components(y, [u[0], u[1], u[2], y[9]], model, math.sin, math.cos, math.tan)
        d.append((k_wz * u[3] - y[9]) / tau_wz)
        return d

    return rk4_list(f, x, h)


def fly_channel(
    channel: str, seed: int, excite_s: float, hover_s: float, model: BebopParams, limits: InputLimits,
    p: ChannelLogParams = DEFAULT_CHANNEL_PARAMS,
) -> dict[str, Any]:
    """Fly one channel's excitation and the hover after it.

    Returns command times ``t_cmd`` (s) and normalised cmd_vel ``cmd`` (n, 4) as published, the
    state times ``t_x`` (s) and states ``x`` (m, 9) at the integration rate, the yaw rate ``r``
    (m,) (rad/s), the last command's time ``t_last`` and the instant ``t_stop`` the driver zeroes
    the command (s). The loop is a recurrence over integration steps.
    """
    if channel not in CHANNELS:
        raise ValueError(f"channel must be one of {CHANNELS}, got {channel!r}")
    t_cmd, cmd = channel_commands(channel, seed, excite_s, p)
    u_max = limits.u_max
    u_cmd = cmd_vel_to_inputs(cmd, u_max)
    t_last = float(t_cmd[-1]) if len(t_cmd) else 0.0
    t_stop = t_last + p.cmd_timeout_s if len(t_cmd) else 0.0
    line = DelayLine(input_delays(model))
    sends = [*zip(t_cmd.tolist(), u_cmd.tolist(), strict=True), (t_stop, [0.0, 0.0, 0.0, 0.0])]
    h = 1.0 / p.sim_rate_hz
    n_steps = round((excite_s + hover_s) * p.sim_rate_hz)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 29]))
    std = np.array([0, 0, 0, p.sigma_acc, p.sigma_acc, p.sigma_acc, p.sigma_att_rate, p.sigma_att_rate, 0.0, 0.0]) * math.sqrt(h)
    noise = (std * rng.standard_normal((n_steps, 10))).tolist()
    X = np.empty((n_steps + 1, 10))
    x = [0.0, 0.0, p.z0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    X[0] = x
    tilt = u_max[0]

    def stepper(y: list[float], u: FloatArray, dt: float) -> list[float]:
        return _rk4_yaw(y, brake_inputs(u.tolist(), y, p.brake_gain, tilt), dt, model, p.k_wz, p.tau_wz)

    i_send = 0
    for j in range(n_steps):
        t = j * h
        while i_send < len(sends) and sends[i_send][0] < t + h - 1e-9:  # commands sent within this step
            line.send(sends[i_send][0], np.asarray(sends[i_send][1]))
            i_send += 1
        x = line.step(x, t, h, stepper)
        x = [a + b for a, b in zip(x, noise[j], strict=True)]
        X[j + 1] = x
    t_x = np.arange(n_steps + 1) * h
    return {"t_cmd": t_cmd, "cmd": cmd, "t_x": t_x, "x": X[:, :9], "r": X[:, 9], "t_last": t_last, "t_stop": t_stop}
