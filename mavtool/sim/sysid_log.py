"""Synthetic platform-identification log (``mavtool synth sysid``), App. A-4.

``--channel all`` (this module): the model of docs/methods.md §2 (:mod:`mavtool.vehicle.dynamics`, Table A-3 parameters by default)
is flown with excitation commands (random steps and chirps on each of roll, pitch,
vertical speed and yaw rate) plus a weak position hold that keeps it inside a mocap
volume, integrated by the model's RK4 step at ``sim_rate_hz``. Process noise: white
accelerations on the horizontal and vertical velocity and white rates on roll and pitch
(added per integration step as ``sigma sqrt(h) N(0, 1)``). Published:

- ``/bebop/cmd_vel`` geometry_msgs/Twist at ``cmd_rate_hz`` (bebop_autonomy convention,
  normalised: linear.x = theta_d / tilt_max, linear.y = -phi_d / tilt_max,
  linear.z = vz_d / vz_max, angular.z = wz_d / wz_max; :mod:`mavtool.vehicle.cmd_vel`); the
  command at log time t acts from t + the model's ``delay_*`` on (0 by default: no latency).
- ``/vrpn_client_node/bebop/pose`` geometry_msgs/PoseStamped at 150 Hz: T_W_B with the
  model's attitude ``R_W_B = Rz(psi) Rx(phi) Ry(theta)`` (marker frame = body frame), with
  the mocap noise of :mod:`mavtool.sim.mocap_model`.

Truth (metadata ``mavtool.truth``, sidecar ``<log>.truth.json``): the model parameters
under ``params`` (Table A-3 names) and ``model`` (BebopParams field names, with the delays),
``channel``, ``input_limits`` (what a command of 1 means) and ``u_max``, noise levels, seed.

One channel (``--channel vz|phi|theta|wz``): the structure of real identification flights,
:mod:`mavtool.sim.sysid_channel` (bang-bang, the stream stopping, hover with braking,
latency), the pose on ``/bebop/pose`` at 120 Hz; its truth adds ``yaw_rate`` (the synthetic
yaw-rate loop), ``spans`` (``excite`` and ``hover``, s from the log start), ``last_cmd_s``,
``cmd_timeout_s`` and ``braking``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from mavtool.geometry import FloatArray, se3
from mavtool.io import rosmsg as rm
from mavtool.io import truth as tr
from mavtool.io.output import to_jsonable
from mavtool.io.serialize import TYPESTORE
from mavtool.io.writer import LogWriter
from mavtool.params import Params
from mavtool.sim import mocap_model
from mavtool.sim.generate import EPOCH_NS, WrittenLog, written_log
from mavtool.sim.sysid_channel import DEFAULT_CHANNEL_PARAMS, ChannelLogParams, fly_channel
from mavtool.vehicle.cmd_vel import CMD_CONVENTION, inputs_to_cmd_vel
from mavtool.vehicle.delay import DelayLine, input_delays
from mavtool.vehicle.dynamics import attitude_matrix, rk4_scalar
from mavtool.vehicle.params import BEBOP_LIMITS, BebopParams, InputLimits

CMD = "/bebop/cmd_vel"
BODY = "/vrpn_client_node/bebop/pose"
#: the body pose topic of the one-channel logs (mocap_optitrack's ``/<body>/pose``)
BODY_CHANNEL = "/bebop/pose"
#: the hover braking of the one-channel logs, in one line (written into their truth)
BRAKING_LAW = ("roll and pitch commands both 0: theta_d = -k_b v_fwd, phi_d = k_b v_left (yaw-aligned frame, "
               "clipped to the tilt limit, no latency); vz_d = 0, wz_d = 0 after the stream stops")
@dataclass(frozen=True)
class SysidLogParams(Params):
    """Excitation, feedback, noise and rates (SI units, angles rad).

    Rates > 0 with the integration rate at least the command and the mocap rate (each command
    and mocap sample spans a whole number of steps, rounded); step hold times 0 < min <= max (s); amplitudes, gains and
    noise >= 0, the tilt amplitude below 90 deg; ``chirp_fraction`` of the log in [0, 1].
    """

    LIMITS: ClassVar[Mapping[str, str]] = {
        "cmd_rate_hz": "> 0", "sim_rate_hz": "> 0", "mocap_rate_hz": "> 0", "step_hold_s": "> 0",
        "tilt_amp_rad": "[0, 1.5707963267948966)", "vz_amp": ">= 0", "wz_amp": ">= 0", "chirp_fraction": "[0, 1]",
        "kp_pos": ">= 0", "kd_pos": ">= 0", "kp_z": ">= 0", "z_ref": "any", "sigma_acc": ">= 0", "sigma_att_rate": ">= 0",
    }
    cmd_rate_hz: float = 20.0
    sim_rate_hz: float = 300.0
    mocap_rate_hz: float = 150.0
    step_hold_s: tuple[float, float] = (0.6, 2.5)
    tilt_amp_rad: float = float(np.deg2rad(8.0))
    vz_amp: float = 0.6
    wz_amp: float = float(np.deg2rad(40.0))
    chirp_fraction: float = 0.3
    kp_pos: float = 0.06
    kd_pos: float = 0.12
    kp_z: float = 0.8
    z_ref: float = 1.5
    sigma_acc: float = 0.01
    sigma_att_rate: float = float(np.deg2rad(0.5))

    def check(self) -> None:
        self.require(self.sim_rate_hz >= self.cmd_rate_hz, "sim_rate_hz",
                     f"must be >= cmd_rate_hz ({self.cmd_rate_hz:g}): integration steps per command")
        self.require(self.sim_rate_hz >= self.mocap_rate_hz, "sim_rate_hz",
                     f"must be >= mocap_rate_hz ({self.mocap_rate_hz:g}): integration steps per mocap sample")
        lo, hi = self.step_hold_s
        self.require(lo <= hi, "step_hold_s", "must be (min, max) with min <= max")


def _excitation(rng: np.random.Generator, t: FloatArray, p: SysidLogParams, amp: float) -> FloatArray:
    """Random steps (hold times uniform in ``step_hold_s``) and, in part of the log, a chirp."""
    n = len(t)
    out = np.zeros(n)
    k = 0
    while k < n:  # segments, not samples: a few dozen per log
        hold = int(rng.uniform(*p.step_hold_s) * p.cmd_rate_hz)
        out[k : k + max(hold, 1)] = rng.uniform(-amp, amp)
        k += max(hold, 1)
    dur = t[-1] - t[0] if n > 1 else 1.0
    t0 = rng.uniform(0, (1 - p.chirp_fraction) * dur)
    sel = (t - t[0] >= t0) & (t - t[0] < t0 + p.chirp_fraction * dur)
    tau = t[sel] - t[sel][0] if sel.any() else t[sel]
    f0, f1 = 0.1, 2.0
    T = max(p.chirp_fraction * dur, 1e-9)
    out[sel] = 0.8 * amp * np.sin(2 * np.pi * (f0 * tau + 0.5 * (f1 - f0) / T * tau**2))
    return out


def simulate_flight(
    duration: float, seed: int, model: BebopParams | None = None, p: SysidLogParams = SysidLogParams(),
    u_max: tuple[float, float, float, float] = BEBOP_LIMITS.u_max,
) -> dict[str, FloatArray]:
    """Fly the model: returns command times (s) and inputs (n, 4), state times (s) and states (m, 9).

    The integration loop is a recurrence over time steps (each needs the previous state). The
    model's input delays act on the commands (:mod:`mavtool.vehicle.delay`; none by default).
    """
    model = model or BebopParams()
    rng_exc, rng_noise = (np.random.default_rng(s) for s in np.random.SeedSequence([seed, 7]).spawn(2))
    t_cmd = np.arange(int(np.floor(duration * p.cmd_rate_hz))) / p.cmd_rate_hz
    exc = np.stack([_excitation(rng_exc, t_cmd, p, a) for a in (p.tilt_amp_rad, p.tilt_amp_rad, p.vz_amp, p.wz_amp)], axis=1)
    sub = round(p.sim_rate_hz / p.cmd_rate_hz)
    h = 1.0 / (p.cmd_rate_hz * sub)
    noise_std = np.array([0, 0, 0, p.sigma_acc, p.sigma_acc, p.sigma_acc, p.sigma_att_rate, p.sigma_att_rate, 0.0]) * np.sqrt(h)
    x = [0.0, 0.0, p.z_ref, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    U = np.zeros((len(t_cmd), 4))
    X = np.empty((len(t_cmd) * sub + 1, 9))
    X[0] = x
    lim = np.asarray(u_max)
    noise = (noise_std * rng_noise.standard_normal((len(t_cmd) * sub, 9))).tolist()
    line = None if not any(input_delays(model)) else DelayLine(input_delays(model))

    def stepper(y: list[float], u_act: FloatArray, dt: float) -> list[float]:
        return rk4_scalar(y, u_act.tolist(), dt, model)

    for k in range(len(t_cmd)):
        c, s = math.cos(x[8]), math.sin(x[8])
        p_fwd, p_left = c * x[0] + s * x[1], -s * x[0] + c * x[1]
        v_fwd, v_left = c * x[3] + s * x[4], -s * x[3] + c * x[4]
        fb = np.array([
            p.kp_pos * p_left + p.kd_pos * v_left,  # roll right (phi > 0) moves to -y
            -(p.kp_pos * p_fwd + p.kd_pos * v_fwd),
            -p.kp_z * (x[2] - p.z_ref),
            0.0,
        ])
        U[k] = np.clip(exc[k] + fb, -lim, lim)
        u = U[k].tolist()
        if line is not None:
            line.send(float(t_cmd[k]), U[k])
        for j in range(sub):
            w = noise[k * sub + j]
            if line is None:
                x = [a + b for a, b in zip(rk4_scalar(x, u, h, model), w, strict=True)]
            else:  # the model's input delays (mavtool.vehicle.delay)
                x = [a + b for a, b in zip(line.step(x, (k * sub + j) * h, h, stepper), w, strict=True)]
            X[k * sub + j + 1] = x
    t_x = np.arange(len(X), dtype=np.float64) * h
    return {"t_cmd": t_cmd, "u": U, "t_x": t_x, "x": X}


def write_sysid_log(
    out: Path, fmt: str = "mcap", seed: int = 0, duration: float = 120.0, model: BebopParams | None = None,
    params: SysidLogParams = SysidLogParams(), **structure: Any,
) -> dict[str, Any]:
    """Write the identification log ``out`` and ``out.truth.json``; return the truth dict
    (``structure``: the keyword arguments of :func:`generate_sysid_log` after ``params``)."""
    return generate_sysid_log(out, fmt, seed, duration, model, params, **structure)[0]


def generate_sysid_log(
    out: Path, fmt: str = "mcap", seed: int = 0, duration: float = 120.0, model: BebopParams | None = None,
    params: SysidLogParams = SysidLogParams(), channel: str = "all", excite_s: float = 10.0, hover_s: float = 3.0,
    limits: InputLimits = BEBOP_LIMITS, channel_params: ChannelLogParams = DEFAULT_CHANNEL_PARAMS,
) -> tuple[dict[str, Any], WrittenLog]:
    """:func:`write_sysid_log` that also returns what it wrote (topics, counts, size).

    ``channel`` "all": the excitation flight of ``duration`` s on every channel (``params``);
    one of "vz", "phi", "theta", "wz": the real-structure flight of
    :mod:`mavtool.sim.sysid_channel` (``excite_s`` of bang-bang, then ``hover_s`` of hover;
    ``channel_params``; ``duration`` unused). ``limits``: what a command of 1 means.
    """
    out = Path(out)
    model = model or BebopParams()
    u_max = limits.u_max
    mp = mocap_model.MocapParams()
    scaling = dataclasses.asdict(limits)
    if channel == "all":
        sim = simulate_flight(duration, seed, model, params, u_max)
        step = round(params.sim_rate_hz / params.mocap_rate_hz)
        t_cmd, cmd, body, rate = sim["t_cmd"], inputs_to_cmd_vel(sim["u"], u_max), BODY, params.mocap_rate_hz
        extra: dict[str, Any] = {"channel": "all", "input_limits": scaling}
        excitation = dataclasses.asdict(params)
    else:
        fl = fly_channel(channel, seed, excite_s, hover_s, model, limits, channel_params)
        sim = {"t_x": np.asarray(fl["t_x"]), "x": np.asarray(fl["x"])}
        step = round(channel_params.sim_rate_hz / channel_params.mocap_rate_hz)
        t_cmd, cmd, body, rate = np.asarray(fl["t_cmd"]), np.asarray(fl["cmd"]), BODY_CHANNEL, channel_params.mocap_rate_hz
        duration = excite_s + hover_s
        t_stop = float(fl["t_stop"])
        extra = {
            "channel": channel, "input_limits": scaling,
            "yaw_rate": {"K_wz": channel_params.k_wz, "tau_wz": channel_params.tau_wz, "delay_wz": model.delay_wz},
            "spans": {"excite": [0.0, t_stop], "hover": [t_stop, duration]},
            "last_cmd_s": float(fl["t_last"]), "cmd_timeout_s": channel_params.cmd_timeout_s,
            "braking": {"law": BRAKING_LAW, "gain_rad_per_mps": channel_params.brake_gain},
        }
        excitation = {**dataclasses.asdict(channel_params), "excite_s": excite_s, "hover_s": hover_s}
    idx = np.arange(0, len(sim["t_x"]), step)
    t_m, X = sim["t_x"][idx], sim["x"][idx]
    T_W_B = se3(attitude_matrix(X[:, 6], X[:, 7], X[:, 8]), X[:, :3])
    rng_m = np.random.default_rng(np.random.SeedSequence([seed, 11]))
    meas = mocap_model.noisy_poses(T_W_B, mp, rng_m)
    truth = {
        "generator": "mavtool synth sysid",
        "seed": seed,
        "duration_s": duration,
        "epoch_ns": EPOCH_NS,
        "params": model.table_a3(),
        "model": dataclasses.asdict(model),
        "u_max": list(u_max),
        "cmd_convention": CMD_CONVENTION,
        "excitation": to_jsonable(excitation),
        "mocap": {"rate_hz": rate, "position_noise_m": mp.position_noise_m, "rotation_noise_rad": mp.rotation_noise_rad},
        "topics": {"cmd_vel": CMD, "body": body},
        **extra,
    }
    truth_json = to_jsonable(truth)

    def ns(t: FloatArray) -> NDArray[np.int64]:
        return EPOCH_NS + np.rint(np.asarray(t) * 1e9).astype(np.int64)

    Twist, Vector3 = TYPESTORE.types["geometry_msgs/msg/Twist"], TYPESTORE.types["geometry_msgs/msg/Vector3"]
    with LogWriter(out, fmt) as writer:  # type: ignore[arg-type]
        writer.add_topic(CMD, "geometry_msgs/msg/Twist")
        writer.add_topic(body, "geometry_msgs/msg/PoseStamped")
        tr.write_metadata(writer, truth_json)
        tn = ns(t_m)
        writer.write_fixed_batch(body, tn, tn, rm.WORLD, rm.pose_values(meas))
        for t_ns, c in zip(ns(t_cmd).tolist(), cmd.tolist(), strict=True):  # one message object each
            msg = Twist(linear=Vector3(x=c[0], y=c[1], z=c[2]), angular=Vector3(x=0.0, y=0.0, z=c[3]))
            writer.write(CMD, int(t_ns), msg)
    log = written_log(writer)
    tr.write_sidecar(out, truth_json)
    out_truth: dict[str, Any] = truth_json
    return out_truth, log
