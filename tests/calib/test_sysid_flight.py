"""A test-local identification flight with the real structure, and its check against the closed form.

One channel (or none) gets +-1 bang-bang commands on cmd_vel at 15 Hz (holds of 1-8 periods)
for ``excite_s``; before and after, no command is sent: the driver (timeout 0.2 s) hovers and
the autopilot brakes (attitude against the velocity). Every channel acts ``delay[c]`` s late.
The vehicle: the Bebop 2 model (mavtool.vehicle.dynamics.rk4_scalar at 600 Hz) with a
first-order yaw-rate loop (K_wz, tau_wz) in front of its yaw integrator. Poses: PoseStamped at
120 Hz with mocap noise. Independent of mavtool's identification code and of mavtool.sim.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from mavtool.vehicle.dynamics import attitude_matrix, rk4_scalar
from mavtool.vehicle.params import BebopParams

CMD = "/bebop/cmd_vel"
BODY = "/vrpn_client_node/bebop/pose"
H = 1.0 / 600.0  # integration step: 40 per command period, 5 per mocap sample
CMD_EVERY = 40
MOCAP_EVERY = 5
TIMEOUT = 0.2
FIELD = {"theta": 0, "phi": 1, "vz": 2, "wz": 3}  # cmd_vel column: linear.x, linear.y, linear.z, angular.z
CHANNELS = ("vz", "phi", "theta", "wz")
T0_NS = 1_700_000_000 * 10**9


@dataclasses.dataclass(frozen=True)
class Flight:
    t_cmd: np.ndarray  # (n,) s
    cmd: np.ndarray  # (n, 4) normalised cmd_vel (linear.x, linear.y, linear.z, angular.z)
    t: np.ndarray  # (m,) s, mocap stamps
    x: np.ndarray  # (m, 10) true state: 9 model states + yaw rate
    T_W_B: np.ndarray  # (m, 4, 4) measured poses


def truth_model(seed: int) -> tuple[BebopParams, float, float]:
    """A model away from Table A-3 (so a fit returning the defaults fails): BebopParams, K_wz, tau_wz."""
    rng = np.random.default_rng(seed + 100)
    b = BebopParams()
    m = dataclasses.replace(b, **{f: getattr(b, f) * rng.uniform(0.85, 1.15)
                                  for f in ("k_vz", "k_phi", "k_theta", "tau_vz", "tau_phi", "tau_theta", "a_x", "a_y")})
    return m, float(rng.uniform(0.9, 1.1)), float(rng.uniform(0.08, 0.15))


def fly(channels: tuple[str, ...], seed: int, model: BebopParams, k_wz: float, tau_wz: float, delay: dict[str, float],
        excite_s: float = 10.0, lead_s: float = 1.0, hover_s: float = 3.0, u_max: tuple[float, ...] | None = None,
        brake: float = 0.25, noise: bool = True) -> Flight:
    """Fly the commands of ``channels`` (each +-1 bang-bang, independent), then hover."""
    from mavtool.vehicle.params import BEBOP_LIMITS

    lim = np.asarray(u_max if u_max is not None else BEBOP_LIMITS.u_max)
    rng = np.random.default_rng(seed)
    n_cmd = round(excite_s * 15)
    cmd = np.zeros((n_cmd, 4))
    for c in channels:
        holds = rng.integers(1, 9, n_cmd)
        signs = np.where(rng.random(n_cmd) < 0.5, -1.0, 1.0)
        cmd[:, FIELD[c]] = np.repeat(signs, holds)[:n_cmd]
    k0 = round(lead_s / H)
    k_cmd = k0 + CMD_EVERY * np.arange(n_cmd)
    t_cmd = k_cmd * H
    n_steps = k0 + CMD_EVERY * n_cmd + round(hover_s / H)
    # model inputs of the commands: phi_d = -linear.y tilt, theta_d = linear.x tilt, vz, wz
    u_cmd = np.stack([-cmd[:, 1] * lim[0], cmd[:, 0] * lim[1], cmd[:, 2] * lim[2], cmd[:, 3] * lim[3]], axis=1)
    d_steps = {c: round(delay[c] / H) for c in CHANNELS}
    col = {"phi": 0, "theta": 1, "vz": 2, "wz": 3}
    to_steps = round(TIMEOUT / H)
    # per step and channel: the index of the command acting (-1: hover), with the delay and the timeout
    acting = {}
    steps = np.arange(n_steps)
    for c in CHANNELS:
        ks = steps - d_steps[c]
        j = np.searchsorted(k_cmd, ks, side="right") - 1
        live = (j >= 0) & (ks - k_cmd[np.clip(j, 0, None)] <= to_steps)
        acting[c] = np.where(live, j, -1).tolist()
    x = [0.0, 0.0, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    wz = 0.0
    a_wz = math.exp(-H / tau_wz)
    X = np.empty((n_steps // MOCAP_EVERY + 1, 10))
    X[0] = [*x, wz]
    ucl = u_cmd.tolist()
    for k in range(n_steps):  # the recurrence of the flight (one state after the other)
        c_, s_ = math.cos(x[8]), math.sin(x[8])
        v_fwd, v_left = c_ * x[3] + s_ * x[4], -s_ * x[3] + c_ * x[4]
        hover = [brake * v_left, -brake * v_fwd, 0.0, 0.0]  # autopilot braking: tilt against the velocity
        u = [ucl[acting[c][k]][col[c]] if acting[c][k] >= 0 else hover[col[c]] for c in ("phi", "theta", "vz", "wz")]
        wz_next = a_wz * wz + (1 - a_wz) * k_wz * u[3]
        x = rk4_scalar(x, [u[0], u[1], u[2], 0.5 * (wz + wz_next)], H, model)
        wz = wz_next
        if (k + 1) % MOCAP_EVERY == 0:
            X[(k + 1) // MOCAP_EVERY] = [*x, wz]
    t = np.arange(len(X)) * H * MOCAP_EVERY
    R = attitude_matrix(X[:, 6], X[:, 7], X[:, 8])
    T = np.broadcast_to(np.eye(4), (len(X), 4, 4)).copy()
    T[:, :3, :3] = R
    T[:, :3, 3] = X[:, :3]
    if noise:
        nrng = np.random.default_rng(seed + 7)
        T[:, :3, 3] += 3e-4 * nrng.standard_normal((len(X), 3))
        from scipy.spatial.transform import Rotation

        T[:, :3, :3] = R @ Rotation.from_rotvec(np.deg2rad(0.05) * nrng.standard_normal((len(X), 3))).as_matrix()
    return Flight(t_cmd, cmd, t, X, T)


def write_flight(path: Path, f: Flight) -> Path:
    """The flight as an MCAP log: cmd_vel (Twist) and the body's PoseStamped."""
    from mavtool.io import rosmsg as rm
    from mavtool.io.serialize import TYPESTORE
    from mavtool.io.writer import LogWriter

    Tw, V = TYPESTORE.types["geometry_msgs/msg/Twist"], TYPESTORE.types["geometry_msgs/msg/Vector3"]
    tn = T0_NS + np.rint(f.t * 1e9).astype(np.int64)
    with LogWriter(path) as w:
        w.add_topic(CMD, "geometry_msgs/msg/Twist")
        w.add_topic(BODY, "geometry_msgs/msg/PoseStamped")
        w.write_fixed_batch(BODY, tn, tn, rm.WORLD, rm.pose_values(f.T_W_B))
        for t, c in zip((T0_NS + np.rint(f.t_cmd * 1e9).astype(np.int64)).tolist(), f.cmd.tolist(), strict=True):
            w.write(CMD, int(t), Tw(linear=V(x=c[0], y=c[1], z=c[2]), angular=V(x=0.0, y=0.0, z=c[3])))
    return path


def flight_log(path: Path, channels: tuple[str, ...], seed: int, delay_s: float = 0.06, model_seed: int = 0,
               **kw: Any) -> tuple[Path, dict[str, Any]]:
    """Write a flight of ``channels`` (commands from ``seed``) of the truth model of ``model_seed``; returns (log, truth)."""
    model, k_wz, tau_wz = truth_model(model_seed)
    delay = dict.fromkeys(CHANNELS, delay_s)
    model = dataclasses.replace(model, **{f"delay_{c}": delay_s for c in CHANNELS})
    write_flight(path, fly(channels, seed, model, k_wz, tau_wz, delay, **kw))
    truth = {**model.table_a3(), "K_wz": k_wz, "tau_wz": tau_wz, "delay": delay}
    return path, truth


def test_flight_follows_the_closed_form_of_a_delayed_first_order_loop() -> None:
    """The roll of a flight is the closed-form ZOH response of tau phi' = K phi_d(t - d) - phi."""
    model, k_wz, tau_wz = truth_model(1)
    d = 0.06
    f = fly(("phi", "wz"), 1, model, k_wz, tau_wz, dict.fromkeys(CHANNELS, d), excite_s=3.0, hover_s=0.0, noise=False)
    tilt = np.deg2rad(12.0)
    # switching times of the delayed roll command and its values (hover before: 0 while at rest)
    s = np.concatenate([[0.0], f.t_cmd + d])
    v = np.concatenate([[0.0], -f.cmd[:, 1] * tilt])
    vw = np.concatenate([[0.0], f.cmd[:, 3] * np.deg2rad(90.0)])
    sel = (f.t > f.t_cmd[0] + d) & (f.t < f.t_cmd[-1] + d + TIMEOUT)
    for tau, K, vals, got in ((model.tau_phi, model.k_phi, v, f.x[:, 6]), (tau_wz, k_wz, vw, f.x[:, 9])):
        y_sw = np.zeros(len(s))
        for i in range(1, len(s)):  # exact response at each switch (150 switches)
            y_sw[i] = vals[i - 1] * K + (y_sw[i - 1] - vals[i - 1] * K) * math.exp(-(s[i] - s[i - 1]) / tau)
        j = np.searchsorted(s, f.t[sel], side="right") - 1
        expect = vals[j] * K + (y_sw[j] - vals[j] * K) * np.exp(-(f.t[sel] - s[j]) / tau)
        np.testing.assert_allclose(got[sel], expect, atol=2e-5 * float(np.abs(expect).max()))
    # no command on the other channels: vz and pitch stay at hover
    assert float(np.abs(f.x[:, 5]).max()) < 1e-12
