"""One-channel identification logs with the real structure (mavtool.sim.sysid_channel, synth sysid --channel)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from mavtool.cli import cli
from mavtool.sim.sysid_channel import CMD_FIELD, ChannelLogParams, bang_bang, fly_channel
from mavtool.vehicle.params import BebopParams, InputLimits

QUIET = ChannelLogParams(sigma_acc=0.0, sigma_att_rate=0.0)
D = 0.06
MODEL = BebopParams(delay_vz=D, delay_phi=D, delay_theta=D, delay_wz=D)
LIMITS = InputLimits(max_tilt_deg=10.0, max_vz=0.8, max_yaw_rate_deg=60.0)


def _cmd_at(t: np.ndarray, t_cmd: np.ndarray, values: np.ndarray, t_stop: float) -> np.ndarray:
    """The command acting at t (no delay): the last message, until the driver zeroes it at t_stop."""
    k = np.searchsorted(t_cmd, t + 1e-9, side="right") - 1
    return np.where((k >= 0) & (t < t_stop - 1e-9), values[np.maximum(k, 0)], 0.0)


def _away(ti: np.ndarray, f: dict, h: float) -> np.ndarray:
    """Samples more than 1.5 steps from a delayed switching instant (the derivative jumps there)."""
    sw = np.concatenate([f["t_cmd"] + D, [f["t_stop"] + D]])
    return np.min(np.abs(ti[:, None] - sw[None, :]), axis=1) > 1.5 * h


def _ddt(y: np.ndarray, h: float) -> np.ndarray:
    """Central differences (interior samples)."""
    return (y[2:] - y[:-2]) / (2 * h)


@pytest.mark.parametrize("channel", ["phi", "theta"])
def test_attitude_follows_the_delayed_scaled_command_then_the_brake(channel: str) -> None:
    """d(att)/dt = (K att_d(t) - att) / tau with att_d the command of d earlier times the max tilt while
    commanded, and the braking law theta_d = -k_b v_fwd, phi_d = k_b v_left once the zero command acts."""
    f = fly_channel(channel, 4, 3.0, 2.0, MODEL, LIMITS, QUIET)
    t, X, h = f["t_x"], f["x"], 1.0 / QUIET.sim_rate_hz
    tilt = math.radians(LIMITS.max_tilt_deg)
    i_att = 6 if channel == "phi" else 7
    K, tau = (MODEL.k_phi, MODEL.tau_phi) if channel == "phi" else (MODEL.k_theta, MODEL.tau_theta)
    field = f["cmd"][:, CMD_FIELD[channel]]
    assert set(np.unique(field)) == {-1.0, 1.0}
    sign = -1.0 if channel == "phi" else 1.0  # linear.y = -phi_d / tilt, linear.x = theta_d / tilt
    ti = t[1:-1]
    att_d = sign * tilt * _cmd_at(ti - D, f["t_cmd"], field, f["t_stop"])
    psi = X[1:-1, 8]
    v_fwd = np.cos(psi) * X[1:-1, 3] + np.sin(psi) * X[1:-1, 4]
    v_left = -np.sin(psi) * X[1:-1, 3] + np.cos(psi) * X[1:-1, 4]
    braking = ti >= f["t_stop"] + D
    brake = np.clip(v_left * QUIET.brake_gain if channel == "phi" else -v_fwd * QUIET.brake_gain, -tilt, tilt)
    att_d = np.where(braking, brake, att_d)
    away = _away(ti, f, h)
    resid = _ddt(X[:, i_att], h) - (K * att_d - X[1:-1, i_att]) / tau
    # the on-board braking set-point is held over each 1/600 s step: |resid| ~ K k_b |a| h / tau < 1e-3 in the
    # hover; a wrong sign, delay or tilt scaling leaves residuals of 0.1-1 rad/s
    assert np.max(np.abs(resid[away & ~braking])) < 1e-4
    assert np.max(np.abs(resid[away & braking])) < 2e-3
    assert np.max(np.abs(X[:, i_att])) > 0.9 * K * tilt * (1 - math.exp(-0.3 / tau))  # excited
    assert np.hypot(X[-1, 3], X[-1, 4]) < 0.2 * np.max(np.hypot(X[:, 3], X[:, 4]))  # braked in the hover


def test_vertical_and_yaw_channels() -> None:
    """vz: dvz/dt = (K_vz vz_max cmd(t - d) - vz) / tau_vz; wz: r = dpsi/dt, dr/dt = (K_wz wz_max cmd(t - d) - r) / tau_wz."""
    h = 1.0 / QUIET.sim_rate_hz
    f = fly_channel("vz", 5, 3.0, 1.0, MODEL, LIMITS, QUIET)
    t, X = f["t_x"], f["x"]
    ti = t[1:-1]
    vz_d = LIMITS.max_vz * _cmd_at(ti - D, f["t_cmd"], f["cmd"][:, 2], f["t_stop"])
    away = _away(ti, f, h)
    resid = _ddt(X[:, 5], h) - (MODEL.k_vz * vz_d - X[1:-1, 5]) / MODEL.tau_vz
    assert np.max(np.abs(resid[away])) < 1e-4
    g = fly_channel("wz", 5, 3.0, 1.0, MODEL, LIMITS, QUIET)
    r = g["r"]
    away = _away(ti, g, h)
    assert np.max(np.abs(_ddt(g["x"][:, 8], h) - r[1:-1])[away]) < 1e-4
    wz_d = math.radians(LIMITS.max_yaw_rate_deg) * _cmd_at(ti - D, g["t_cmd"], g["cmd"][:, 3], g["t_stop"])
    resid = _ddt(r, h) - (QUIET.k_wz * wz_d - r[1:-1]) / QUIET.tau_wz
    assert np.max(np.abs(resid[away])) < 1e-3
    assert np.all(g["cmd"][:, [0, 1, 2]] == 0.0) and np.all(f["cmd"][:, [0, 1, 3]] == 0.0)


def test_bang_bang_doublets_stay_bounded() -> None:
    rng = np.random.default_rng(0)
    lo, hi, rate = 0.3, 0.8, 15.0
    u = bang_bang(rng, 3000, rate, (lo, hi))
    assert set(np.unique(u)) == {-1.0, 1.0}
    runs = np.diff(np.flatnonzero(np.diff(np.concatenate([[0.0], u, [0.0]]))))[1:-1]  # interior hold lengths
    assert runs.min() >= round(lo * rate) and runs.max() <= 2 * round(hi * rate)
    # each doublet integrates to zero: the running sum stays within one half-doublet
    assert np.max(np.abs(np.cumsum(u))) <= round(hi * rate)


def test_synth_writes_the_structure(tmp_path: Path) -> None:
    from mavtool.io.log import open_log
    from mavtool.io.roles import role_topics

    out = tmp_path / "theta.mcap"
    r = CliRunner().invoke(cli, ["synth", "sysid", "--channel", "theta", "--excite-s", "2", "--hover-s", "1", "--seed", "2",
                                 "--max-tilt-deg", "10", "--out", str(out), "--quiet"])
    assert r.exit_code == 0, r.output
    truth = json.loads(out.with_name("theta.mcap.truth.json").read_text())
    assert truth["channel"] == "theta"
    assert truth["model"]["delay_theta"] == 0.06 and truth["model"]["delay_vz"] == 0.06  # 60 ms by default
    assert truth["input_limits"] == {"max_tilt_deg": 10.0, "max_vz": 1.0, "max_yaw_rate_deg": 90.0}
    assert truth["spans"]["excite"][1] == pytest.approx(29 / 15 + 0.2)  # last message at 29/15 s, then the timeout
    assert truth["spans"]["hover"][1] == 3.0
    with open_log(out) as log:
        assert log.topics["/bebop/cmd_vel"].count == 30
        assert log.topics["/bebop/pose"].count == 361
        assert log.topics["/bebop/pose"].msgtype == "geometry_msgs/msg/PoseStamped"
        assert role_topics(log, "mocap_pose") == ["/bebop/pose"]
        cmds = [m.decode() for m in log.messages(["/bebop/cmd_vel"])]
    assert {abs(c.linear.x) for c in cmds} == {1.0}
    assert all(c.linear.y == c.linear.z == c.angular.z == 0.0 for c in cmds)


@pytest.mark.parametrize(("flag", "value"), [("--max-tilt-deg", "0"), ("--max-tilt-deg", "36"), ("--max-vz", "6.5"),
                                             ("--max-yaw-rate-deg", "400"), ("--delay-ms", "-1")])
def test_scaling_outside_physical_ranges_is_a_usage_error(tmp_path: Path, flag: str, value: str) -> None:
    r = CliRunner().invoke(cli, ["synth", "sysid", "--channel", "vz", flag, value, "--out", str(tmp_path / "x.mcap")])
    assert r.exit_code == 2 and flag in r.stderr
    assert not (tmp_path / "x.mcap").exists()
