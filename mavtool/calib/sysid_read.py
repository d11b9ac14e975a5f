"""Reading an identification log: velocity commands and mocap poses of the body (``mavtool sysid``).

Commands: geometry_msgs Twist / TwistStamped in the bebop_autonomy convention (normalised,
:mod:`mavtool.vehicle.cmd_vel`), stamped by their header when they have one, else by their
log time, held from their stamp on; poses: the mocap body (marker frame taken as the body
frame B, FLU). Units: s, m, rad.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mavtool.calib.numerics import check_positions
from mavtool.errors import BadInput
from mavtool.geometry import FloatArray
from mavtool.vehicle.cmd_vel import cmd_vel_to_inputs
from mavtool.vehicle.params import BEBOP_LIMITS

#: |normalised command| above which a cmd_vel value is not a bebop_autonomy command
MAX_COMMAND = 10.0


@dataclass(frozen=True)
class SysidInputs:
    """Commands (model inputs, held from their stamp on) and body poses."""

    t_cmd: FloatArray
    u: FloatArray
    """(n, 4) phi_d, theta_d, vz_d, wz_d."""
    t: FloatArray
    p_W: FloatArray
    R_W_B: FloatArray


def read_sysid_inputs(path: str | Path, cmd_topic: str | None = None, body: str | None = None,
                      u_max: Sequence[float] = BEBOP_LIMITS.u_max) -> tuple[SysidInputs, str, str]:
    """Commands and body poses from a log; returns (inputs, cmd topic, body topic).

    ``cmd_topic`` / ``body``: the command and the mocap pose topic (default: the log's one topic
    of that role); ``u_max``: what a normalised command of 1 means (rad, rad, m/s, rad/s).

    Raises:
        BadInput: missing / ambiguous topics (hint naming ``cmd_topic`` / ``body``), wrong types,
            NaN, stamps going backwards, commands that are not normalised.
    """
    from mavtool.io.log import open_log
    from mavtool.io.poses import read_pose_topic
    from mavtool.io.roles import TWIST_TYPES, pick_topic
    from mavtool.io.stamps import ns_to_s, stamp_ns

    p = Path(path)
    with open_log(p) as log:
        cmd_topic = pick_topic(log, "cmd_vel", cmd_topic, param="cmd_topic", what="cmd_vel", types=TWIST_TYPES)
        body = pick_topic(log, "mocap_pose", body, param="body", what="mocap pose")
        t_ns, vals = [], []
        for m in log.messages([cmd_topic]):
            msg = m.decode()
            tw = msg.twist if hasattr(msg, "twist") else msg
            t_ns.append(stamp_ns(msg.header) if hasattr(msg, "header") else m.log_time_ns)
            vals.append((tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.z))
    if not vals:
        raise BadInput(p, "command topic has no messages", cmd_topic)
    cmd = np.asarray(vals, dtype=np.float64)
    if not np.all(np.isfinite(cmd)):
        raise BadInput(p, f"NaN or infinite command at message index {int(np.argmax(~np.isfinite(cmd).all(1)))}", cmd_topic)
    tc = np.asarray(t_ns, dtype=np.int64)
    if np.any(np.diff(tc) < 0):
        raise BadInput(p, f"command stamps go backwards at message index {int(np.argmax(np.diff(tc) < 0)) + 1}", cmd_topic)
    big = np.abs(cmd) > MAX_COMMAND
    if np.any(big):
        i = int(np.argmax(big.any(axis=1)))
        raise BadInput(p, f"command {float(np.abs(cmd[i]).max()):.3g} at message index {i}: bebop_autonomy commands are "
                          f"normalised to [-1, 1] (refusing above {MAX_COMMAND:g})", cmd_topic)
    traj = read_pose_topic(p, body)
    check_positions(p, body, traj.t, traj.p_W)
    return SysidInputs(np.asarray(ns_to_s(tc)), cmd_vel_to_inputs(cmd, u_max), traj.t, traj.p_W, traj.R_W_X), cmd_topic, body
