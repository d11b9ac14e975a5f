"""What ``mavtool vio`` writes: the TUM trajectory, the MCAP with nav_msgs/Odometry and Path,
the ``--json`` document and the printed summary table.

Frames as :mod:`mavtool.vio.result`: W the world (the filter's gauge), I the IMU; stamps in the
IMU clock (s). ``VioResult.cov_pose`` is the covariance of the right-perturbation error
``(dtheta [rad, in I], dp [m, in W])``, with ``R_true = R_W_I Exp(dtheta)``.

Odometry messages (``/vio/odometry``, frame_id ``world``, child_frame_id ``imu``):

- ``pose``: T_W_I. Its covariance is in the parent frame W for both parts, as the message
  definition gives the pose in ``header.frame_id`` (robot_localization reads it so too): ROS
  order ``(dp_W, dtheta_W)`` with the left-perturbation angle ``dtheta_W = R_W_I dtheta``
  (``R_true = Exp(dtheta_W) R_W_I``), so rotation about the world's x, y, z (z: yaw). The
  position block is ``cov_pose``'s as is, the rotation block ``R P_thth R^T``, the cross
  block ``P_p,th R^T``.
- ``twist``: in the child frame I. ``linear = R_W_I^T v_W``, its covariance
  ``R^T P_v R + [v_I]x P_thth [v_I]x^T`` (first order; the result holds no velocity-orientation
  cross-covariance, so the two terms add as if independent). ``angular``: the central
  difference of the estimated orientations, ``Log(R_a^T R_b) / (t_b - t_a)`` over the frames
  before and after (one-sided at the ends); its covariance is the bound
  ``2 (P_b + D P_a D^T) / dt^2`` (D = R_b^T R_a; ``Cov(x - y) <= 2 (Cov x + Cov y)`` whatever
  the unknown correlation of the two frames' errors). A single frame has no rate: zero, with
  covariance[0] = -1 (ROS's "not estimated").
- linear/angular cross blocks of the twist covariance are zero (not estimated).

``/vio/path``: one nav_msgs/Path of every T_W_I, stamped at the last frame.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from mavtool.geometry import FloatArray, skew
from mavtool.lie import so3_log
from mavtool.vio.result import VioResult

#: topics and frames of the ``--mcap-out`` log
ODOMETRY_TOPIC = "/vio/odometry"
PATH_TOPIC = "/vio/path"
WORLD_FRAME = "world"
IMU_FRAME = "imu"


def stamps_ns(t: FloatArray) -> np.ndarray:
    """Stamps (s) as int64 nanoseconds, rounded."""
    return np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)


def pose_covariance_ros(R_W_I: FloatArray, cov_pose: FloatArray) -> FloatArray:
    """(N, 6, 6) pose covariance in ROS order ``(dp_W, dtheta_W)`` from ``cov_pose`` (N, 6, 6)
    of ``(dtheta_I, dp_W)`` (see the module docstring): ``J C J^T``, ``J = [[0, I], [R_W_I, 0]]``."""
    n = len(R_W_I)
    J = np.zeros((n, 6, 6))
    J[:, :3, 3:] = np.eye(3)
    J[:, 3:, :3] = R_W_I
    out = J @ cov_pose @ np.swapaxes(J, -1, -2)
    return 0.5 * (out + np.swapaxes(out, -1, -2))


def angular_rate_I(t: FloatArray, R_W_I: FloatArray, cov_theta_I: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Angular rate in I (N, 3) rad/s from the orientations by central differences (one-sided at
    the ends), and the bound on its covariance (N, 3, 3) (rad/s)^2 of the module docstring.

    ``cov_theta_I`` (N, 3, 3): the covariance of each frame's orientation error dtheta (in I).
    Fewer than two frames: zeros, covariance[0, 0] = -1 ("not estimated").
    """
    n = len(t)
    if n < 2:
        cov = np.zeros((n, 3, 3))
        cov[:, 0, 0] = -1.0
        return np.zeros((n, 3)), cov
    k = np.arange(n)
    a, b = np.maximum(k - 1, 0), np.minimum(k + 1, n - 1)
    dt = t[b] - t[a]
    if not np.all(dt > 0):
        raise ValueError("VIO stamps must increase to difference the orientations")
    D = np.swapaxes(R_W_I[b], -1, -2) @ R_W_I[a]  # R_b^T R_a = R_Ib_Ia
    omega = so3_log(np.swapaxes(D, -1, -2)) / dt[:, None]
    cov = 2.0 * (cov_theta_I[b] + D @ cov_theta_I[a] @ np.swapaxes(D, -1, -2)) / (dt * dt)[:, None, None]
    return omega, 0.5 * (cov + np.swapaxes(cov, -1, -2))


def twist_ros(result: VioResult) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(v_I, omega_I, cov_twist)``: the twist in the child frame I, (N, 3) m/s, (N, 3) rad/s,
    and its covariance (N, 6, 6) in ROS order (linear, angular), as the module docstring derives."""
    R = result.R_W_I
    Rt = np.swapaxes(R, -1, -2)
    v_I = np.einsum("nij,nj->ni", Rt, result.v_W)
    P_th = result.cov_pose[:, :3, :3]
    S = skew(v_I)
    cov_v = Rt @ result.cov_vel @ R + S @ P_th @ np.swapaxes(S, -1, -2)
    omega, cov_w = angular_rate_I(result.t, R, P_th)
    cov = np.zeros((len(result), 6, 6))
    cov[:, :3, :3] = 0.5 * (cov_v + np.swapaxes(cov_v, -1, -2))
    cov[:, 3:, 3:] = cov_w
    return v_I, omega, cov


def odometry_values(result: VioResult) -> FloatArray:
    """(N, 85) fields of the nav_msgs/Odometry messages of ``result`` (module docstring)."""
    from mavtool.io.rosmsg import odometry_covariance_values

    v_I, omega_I, cov_twist = twist_ros(result)
    return odometry_covariance_values(result.T_W_I(), pose_covariance_ros(result.R_W_I, result.cov_pose),
                                      v_I, omega_I, cov_twist)


def write_tum(path: str | os.PathLike[str], result: VioResult) -> Path:
    """The estimate T_W_I as a TUM file (stamps s in the IMU clock, m, quaternion x y z w), atomically."""
    from mavtool.io.trajfile import write_tum as write

    write(path, result.trajectory())
    return Path(path)


def write_odometry_mcap(path: str | os.PathLike[str], result: VioResult) -> Path:
    """An MCAP log with nav_msgs/Odometry on ``/vio/odometry`` per frame and one nav_msgs/Path of
    the whole estimate on ``/vio/path`` (at the last frame), written atomically; log time = stamp."""
    from mavtool.io import rosmsg as rm
    from mavtool.io.writer import LogWriter

    ns = stamps_ns(result.t)
    T = result.T_W_I()
    with LogWriter(path, "mcap") as w:
        w.add_topic(ODOMETRY_TOPIC, "nav_msgs/msg/Odometry")
        w.add_topic(PATH_TOPIC, "nav_msgs/msg/Path")
        w.write_fixed_batch(ODOMETRY_TOPIC, ns, ns, WORLD_FRAME, odometry_values(result), IMU_FRAME)
        if len(ns):
            poses = [rm.pose_stamped_se3(int(s), WORLD_FRAME, T[k]) for k, s in enumerate(ns.tolist())]
            w.write(PATH_TOPIC, int(ns[-1]), rm.path(int(ns[-1]), WORLD_FRAME, poses))
        w.add_metadata("mavtool.vio", {"frames": str(len(result)), "pose_covariance": "parent frame (dp_W, dtheta_W)",
                                       "twist": "child frame"})
    return Path(path)


def realtime(duration_s: float | None, wall_s: float) -> dict[str, float | None]:
    """``{"log_duration_s", "wall_s", "factor"}``: the real-time factor is log duration / wall time."""
    factor = duration_s / wall_s if duration_s is not None and wall_s > 0 else None
    return {"log_duration_s": duration_s, "wall_s": wall_s, "factor": factor}


def vio_document(result: VioResult, *, input_info: Mapping[str, Any], realtime_info: Mapping[str, Any],
                 eval_doc: Mapping[str, Any] | None, outputs: Mapping[str, Any]) -> dict[str, Any]:
    """The ``--json`` document: :meth:`VioResult.to_dict` with ``input``, ``realtime``, ``eval``
    (None without ``--eval``) and ``outputs`` (None for an output not asked for)."""
    doc = result.to_dict()
    doc["input"] = dict(input_info)
    doc["realtime"] = dict(realtime_info)
    doc["eval"] = dict(eval_doc) if eval_doc is not None else None
    doc["outputs"] = dict(outputs)
    return doc


def summary_rows(result: VioResult, realtime_factor: float | None) -> list[list[object]]:
    """The rows of the printed summary: frames, resets, init, features, runtime, real-time factor."""
    rt = result.runtime_ms()
    features = result.to_dict()["features"]
    rows: list[list[object]] = [
        ["frames", len(result)],
        ["resets", len(result.resets)],
        ["init method", str(result.init.get("method", "")) or None],
        ["features tracked (median)", features["tracked_median"]],
        ["features used (median)", features["used_median"]],
        ["runtime per pair median [ms]", rt["median"]],
        ["runtime per pair p95 [ms]", rt["p95"]],
        ["  front end median [ms]", rt["front_end_median"]],
        ["  filter median [ms]", rt["filter_median"]],
        ["  front end p95 [ms]", rt["front_end_p95"]],
        ["  filter p95 [ms]", rt["filter_p95"]],
        ["real-time factor", realtime_factor],
    ]
    return rows


def render_summary(result: VioResult, title: str, realtime_factor: float | None) -> str:
    """The summary table as text (the resets, when any, listed below it)."""
    from mavtool.table import render_table

    text = render_table(["", "value"], summary_rows(result, realtime_factor), title=title)
    lines = [f"reset at frame {r.frame} (t = {r.t:.3f} s): {r.reason}" for r in result.resets]
    return "\n".join([text, *lines])
