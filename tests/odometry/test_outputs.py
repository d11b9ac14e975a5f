"""The outputs of ``mavtool vio`` on a VioResult built by hand: the TUM file, the covariance
conversions to ROS order, and the MCAP's Odometry and Path read back."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mavtool.odometry.outputs import (
    IMU_FRAME,
    ODOMETRY_TOPIC,
    PATH_TOPIC,
    WORLD_FRAME,
    angular_rate_I,
    pose_covariance_ros,
    render_summary,
    twist_ros,
    vio_document,
    write_odometry_mcap,
    write_tum,
)
from tests.odometry.hand_result import C_THX_PY, DT, P_POS, P_THETA, P_VEL, RADIUS, RATE, circle_result, rot_z


def expected_pose_cov_frame0() -> np.ndarray:
    """Frame 0 has R_W_I = Rz(90 deg): I's x is W's y, I's y is W's -x. In ROS order (dp_W, dtheta_W):
    the position block as is, the orientation variances about x and y swap, and the (dtheta_x in I,
    dp_y) covariance becomes (dp_y, dtheta about W's y)."""
    a1, a2, a3 = P_THETA
    e = np.diag([*P_POS, a2, a1, a3])
    e[1, 4] = e[4, 1] = C_THX_PY
    return e


def test_pose_covariance_in_ros_order_against_a_hand_written_matrix() -> None:
    res = circle_result()
    cov = pose_covariance_ros(res.R_W_I, res.cov_pose)
    np.testing.assert_allclose(cov[0], expected_pose_cov_frame0(), atol=1e-15)


def test_pose_covariance_is_the_covariance_of_the_world_frame_error() -> None:
    """Samples of the right-perturbation error (dtheta_I, dp_W) with cov_pose, turned into
    (dp_W, Log(R_true R_W_I^T)): their sample covariance matches the conversion."""
    from mavtool.lie import so3_exp, so3_log

    res = circle_result(n=5)
    k = 3
    rng = np.random.default_rng(0)
    x = rng.multivariate_normal(np.zeros(6), res.cov_pose[k], size=100_000)
    R_true = res.R_W_I[k] @ so3_exp(x[:, :3])
    th_W = so3_log(R_true @ res.R_W_I[k].T)
    sample = np.cov(np.column_stack([x[:, 3:], th_W]).T)
    want = pose_covariance_ros(res.R_W_I, res.cov_pose)[k]
    d = np.sqrt(np.diag(want))
    # in units of the standard deviations: a sample correlation's error is ~ 1/sqrt(n) = 0.003
    np.testing.assert_allclose(sample / np.outer(d, d), want / np.outer(d, d), atol=0.015)


def test_twist_in_the_child_frame() -> None:
    res = circle_result()
    v_I, omega, cov = twist_ros(res)
    speed = RADIUS * RATE
    np.testing.assert_allclose(v_I, np.tile([speed, 0.0, 0.0], (len(res), 1)), atol=1e-12)
    np.testing.assert_allclose(omega, np.tile([0.0, 0.0, RATE], (len(res), 1)), atol=1e-12)  # uniform yaw rate
    a1, a2, a3 = P_THETA
    b1, b2, b3 = P_VEL
    # frame 0, R = Rz(90): R^T diag(b) R swaps b1, b2; [v_I]x P_theta [v_I]x^T = speed^2 diag(0, a3, a2)
    np.testing.assert_allclose(cov[0, :3, :3], np.diag([b2, b1 + speed**2 * a3, b3 + speed**2 * a2]), atol=1e-15)
    # frame 0 is an end: one-sided, 2 (P_1 + D P_0 D^T) / DT^2 with D = Rz(-RATE DT)
    c, s = np.cos(-RATE * DT), np.sin(-RATE * DT)
    dpd = np.array([[a1 * c * c + a2 * s * s, (a1 - a2) * c * s, 0.0],
                    [(a1 - a2) * c * s, a1 * s * s + a2 * c * c, 0.0],
                    [0.0, 0.0, a3]])
    np.testing.assert_allclose(cov[0, 3:, 3:], 2.0 * (np.diag(P_THETA) + dpd) / DT**2, rtol=1e-12)
    assert np.all(cov[:, :3, 3:] == 0) and np.all(cov[:, 3:, :3] == 0)


def test_angular_rate_interior_frames_and_a_single_frame() -> None:
    t = DT * np.arange(6, dtype=np.float64)
    R = rot_z(0.3 * t)
    P = np.broadcast_to(np.diag([1e-4, 1e-4, 4e-4]), (6, 3, 3))  # equal about x, y: D P D^T = P
    omega, cov = angular_rate_I(t, R, P)
    np.testing.assert_allclose(omega[:, 2], 0.3, rtol=1e-12)
    np.testing.assert_allclose(cov[2], 2.0 * 2.0 * P[2] / (2 * DT) ** 2, rtol=1e-12, atol=1e-15)  # central: dt = 2 DT
    one_w, one_cov = angular_rate_I(t[:1], R[:1], P[:1])
    assert np.all(one_w == 0) and one_cov[0, 0, 0] == -1.0
    with pytest.raises(ValueError, match="increase"):
        angular_rate_I(np.zeros(3), R[:3], P[:3])


def test_tum_file_reads_back_as_the_estimate(tmp_path: Path) -> None:
    from mavtool.io.trajfile import read_tum

    res = circle_result(t0=1_700_000_000.0)  # epoch stamps keep their nanoseconds
    back = read_tum(write_tum(tmp_path / "est.txt", res))
    np.testing.assert_allclose(back.t, res.t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(back.p_W, res.p_W_I, atol=1e-12)
    np.testing.assert_allclose(back.R_W_X, res.R_W_I, atol=1e-12)


def test_mcap_odometry_and_path_read_back(tmp_path: Path) -> None:
    from mavtool.io.log import open_log
    from mavtool.io.trajsource import load_trajectory

    res = circle_result(t0=5.0)
    path = write_odometry_mcap(tmp_path / "vio.mcap", res)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left
    with open_log(path) as log:
        assert log.topics[ODOMETRY_TOPIC].count == len(res) and log.topics[PATH_TOPIC].count == 1
        assert log.topics[ODOMETRY_TOPIC].msgtype == "nav_msgs/msg/Odometry"
        odo = [m.decode() for m in log.messages([ODOMETRY_TOPIC])]
        (pth,) = [m.decode() for m in log.messages([PATH_TOPIC])]
    m = odo[3]
    assert m.header.frame_id == WORLD_FRAME and m.child_frame_id == IMU_FRAME
    assert m.header.stamp.sec == 5 and m.header.stamp.nanosec == 200_000_000  # 5 + 3/15 s
    p = m.pose.pose.position
    np.testing.assert_allclose([p.x, p.y, p.z], res.p_W_I[3], atol=1e-12)
    q = m.pose.pose.orientation
    yaw = RATE * res.t[3] + np.pi / 2
    want = np.array([0, 0, np.sin(yaw / 2), np.cos(yaw / 2)])
    np.testing.assert_allclose([q.x, q.y, q.z, q.w], want * np.sign(want[3]), atol=1e-12)  # q and -q: w >= 0
    np.testing.assert_allclose([m.twist.twist.linear.x, m.twist.twist.linear.y], [RADIUS * RATE, 0.0], atol=1e-12)
    np.testing.assert_allclose(m.twist.twist.angular.z, RATE, rtol=1e-12)
    # frame 0 of a run starting at t = 0 has R = Rz(90): the hand-written matrix
    res0 = circle_result()
    with open_log(write_odometry_mcap(tmp_path / "vio0.mcap", res0)) as log:
        first = next(iter(log.messages([ODOMETRY_TOPIC]))).decode()
    np.testing.assert_allclose(np.asarray(first.pose.covariance).reshape(6, 6), expected_pose_cov_frame0(), atol=1e-15)
    assert len(pth.poses) == len(res) and pth.header.frame_id == WORLD_FRAME
    assert (pth.header.stamp.sec, pth.header.stamp.nanosec) == (odo[-1].header.stamp.sec, odo[-1].header.stamp.nanosec)
    last = pth.poses[-1].pose.position
    np.testing.assert_allclose([last.x, last.y, last.z], res.p_W_I[-1], atol=1e-12)
    # vio-eval reads the Odometry topic back as the same trajectory
    traj = load_trajectory(f"{path}:{ODOMETRY_TOPIC}")
    np.testing.assert_allclose(traj.p_W, res.p_W_I, atol=1e-12)
    np.testing.assert_allclose(traj.t, res.t, atol=1e-9)


def test_json_document_keys_and_summary_table() -> None:
    from mavtool.io.output import to_jsonable

    res = circle_result()
    doc = vio_document(res, input_info={"path": "x.mcap"}, realtime_info={"factor": 2.0}, eval_doc=None,
                       outputs={"out": None})
    json.dumps(to_jsonable(doc))
    assert {"frames", "resets", "runtime_ms", "features", "params", "input", "realtime", "eval", "outputs"} <= set(doc)
    assert doc["frames"] == 30 and doc["eval"] is None and doc["resets"][0]["frame"] == 15
    text = render_summary(res, "mavtool vio: x.mcap", 2.0)
    row = {ln.split("  ")[0].strip(): ln.split()[-1] for ln in text.splitlines() if "  " in ln}
    assert row["frames"] == "30" and row["resets"] == "1" and row["init method"] == "truth"
    assert row["features tracked (median)"] == "114.5"  # 100 + k, k = 0..29
    assert "reset at frame 15" in text
