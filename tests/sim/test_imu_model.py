"""IMU model: noise-free output integrates to the truth, injected noise has the declared densities,
the vectorised message layout is byte-identical to rosbags' serialisers."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from mavtool.io.log import open_log
from mavtool.io.serialize import ROS1_TYPESTORE, TYPESTORE, fixed_layout_payloads
from mavtool.sim.generate import EPOCH_NS, SynthOptions, synthesize
from mavtool.sim.imu_model import ImuNoise, ImuSimulator
from mavtool.sim.scenarios import get_scenario

T = TYPESTORE.types


def _header(ns: int, frame: str) -> object:
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9), frame_id=frame
    )


def _v3(v: np.ndarray) -> object:
    return T["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _pose(v: np.ndarray) -> object:
    return T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=float(v[0]), y=float(v[1]), z=float(v[2])),
        orientation=T["geometry_msgs/msg/Quaternion"](x=float(v[3]), y=float(v[4]), z=float(v[5]), w=float(v[6])),
    )


@pytest.mark.parametrize("msgtype", ["sensor_msgs/msg/Imu", "geometry_msgs/msg/PoseStamped", "nav_msgs/msg/Odometry", "geometry_msgs/msg/AccelStamped"])
@pytest.mark.parametrize("frame", ["world", "camera_imu_frame", "ab"])
def test_fixed_layout_is_byte_identical_to_rosbags(msgtype: str, frame: str) -> None:
    rng = np.random.default_rng(3)
    m = {"sensor_msgs/msg/Imu": 37, "geometry_msgs/msg/PoseStamped": 7, "nav_msgs/msg/Odometry": 85, "geometry_msgs/msg/AccelStamped": 6}[msgtype]
    n = 5
    vals = rng.standard_normal((n, m))
    stamps = np.array([0, 1, 1_700_000_000_123_456_789, 999_999_999, 5 * 10**9 + 7], dtype=np.int64)
    child = "imu_child" if msgtype == "nav_msgs/msg/Odometry" else None
    cdr = fixed_layout_payloads("cdr", stamps, frame, vals, child)
    ros1 = fixed_layout_payloads("ros1", stamps, frame, vals, child)
    for i in range(n):
        v, h = vals[i], _header(int(stamps[i]), frame)
        if msgtype == "sensor_msgs/msg/Imu":
            msg = T[msgtype](
                header=h,
                orientation=T["geometry_msgs/msg/Quaternion"](x=v[0], y=v[1], z=v[2], w=v[3]),
                orientation_covariance=v[4:13],
                angular_velocity=_v3(v[13:16]),
                angular_velocity_covariance=v[16:25],
                linear_acceleration=_v3(v[25:28]),
                linear_acceleration_covariance=v[28:37],
            )
        elif msgtype == "geometry_msgs/msg/PoseStamped":
            msg = T[msgtype](header=h, pose=_pose(v))
        elif msgtype == "geometry_msgs/msg/AccelStamped":
            msg = T[msgtype](header=h, accel=T["geometry_msgs/msg/Accel"](linear=_v3(v[:3]), angular=_v3(v[3:])))
        else:
            msg = T[msgtype](
                header=h,
                child_frame_id=child,
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(v[:7]), covariance=v[7:43]),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](linear=_v3(v[43:46]), angular=_v3(v[46:49])), covariance=v[49:85]
                ),
            )
        ref = bytes(TYPESTORE.serialize_cdr(msg, msgtype))
        assert cdr[i].tobytes() == ref
        # ROS 1: decode with the Noetic typestore and compare the fields
        assert ros1[i].tobytes() == bytes(TYPESTORE.cdr_to_ros1(ref, msgtype))
        back = ROS1_TYPESTORE.deserialize_ros1(ros1[i].tobytes(), msgtype)
        assert back.header.stamp.sec == stamps[i] // 10**9 and back.header.frame_id == frame


def _quat_mul(q: np.ndarray, r: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = q
    w2, x2, y2, z2 = r
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def _imu_only(scene_name: str, noise: ImuNoise | None = None):
    scene = get_scenario(scene_name)
    rig = replace(scene.rig, ir_rate_hz=None, depth_rate_hz=None, mocap=None)
    if noise is not None:
        rig = replace(rig, imu=replace(rig.imu, noise=noise))
    return scene.with_(rig=rig)


def _read(log, topic: str) -> tuple[np.ndarray, list]:
    """(header stamps in s since the generator's epoch, decoded messages)."""
    msgs = [m.decode() for m in log.messages([topic])]
    ns = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msgs], dtype=np.int64)
    return (ns - EPOCH_NS) * 1e-9, msgs


def test_noise_free_imu_integrates_to_truth(tmp_path: Path) -> None:
    """Integrate the logged accelerometer and gyroscope (their own jittered clocks, 250 / 400 Hz)
    with RK4 from the true initial state: position drift < 1 mm over 10 s of the vio-lab flight."""
    scene = _imu_only("vio-lab", ImuNoise.noise_free())
    out = tmp_path / "imu.mcap"
    synthesize(scene, out, SynthOptions(duration_s=10.5, show_progress=False))
    with open_log(out) as log:
        ta, acc_msgs = _read(log, "/camera/accel/sample")
        tg, gyr_msgs = _read(log, "/camera/gyro/sample")
        ts, st_msgs = _read(log, "/truth/imu_state")
    acc = np.array([[m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z] for m in acc_msgs])
    gyr = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for m in gyr_msgs])
    p_true = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z] for m in st_msgs])
    v_true = np.array([[m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.linear.z] for m in st_msgs])
    q_true = np.array(
        [[m.pose.pose.orientation.w, m.pose.pose.orientation.x, m.pose.pose.orientation.y, m.pose.pose.orientation.z] for m in st_msgs]
    )
    assert np.max(np.linalg.norm(v_true, axis=1)) > 1.0  # a real flight, not a hover
    f_acc, f_gyr = CubicSpline(ta, acc), CubicSpline(tg, gyr)
    g = np.array([0.0, 0.0, -9.81])
    k0 = int(np.searchsorted(ts, 0.2))
    t0 = ts[k0]
    q, v, p = q_true[k0].copy(), v_true[k0].copy(), p_true[k0].copy()

    h = 0.0025
    n = round(10.0 / h)
    grid = t0 + 0.5 * h * np.arange(2 * n + 1)  # every RK4 evaluation time
    A, Wg = f_acc(grid), f_gyr(grid)

    def quat_R(q: np.ndarray) -> np.ndarray:
        w, x, y, z = q
        return np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )

    def deriv(k: int, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        dq = 0.5 * _quat_mul(q, np.concatenate([[0.0], Wg[k]]))
        return dq, quat_R(q / np.linalg.norm(q)) @ A[k] + g, v

    for i in range(n):
        k1 = deriv(2 * i, q, v)
        k2 = deriv(2 * i + 1, q + h / 2 * k1[0], v + h / 2 * k1[1])
        k3 = deriv(2 * i + 1, q + h / 2 * k2[0], v + h / 2 * k2[1])
        k4 = deriv(2 * i + 2, q + h * k3[0], v + h * k3[1])
        p = p + h / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        v = v + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        q = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        q /= np.linalg.norm(q)
    t_end = t0 + n * h
    j = int(np.argmin(np.abs(ts - t_end)))
    # the truth stamp nearest t_end is within half a sample; move it with the true velocity
    p_ref = p_true[j] + v_true[j] * (t_end - ts[j])
    assert np.linalg.norm(p - p_ref) < 1e-3


def _oadev(y: np.ndarray, rate: float, tau: float) -> np.ndarray:
    """Overlapping Allan deviation of rate samples y (n, k) at averaging time tau (s)."""
    m = round(tau * rate)
    theta = np.concatenate([np.zeros((1, y.shape[1])), np.cumsum(y, axis=0)]) / rate
    d = theta[2 * m :] - 2 * theta[m:-m] + theta[: -2 * m]
    return np.sqrt((d**2).sum(axis=0) / (2 * (m / rate) ** 2 * d.shape[0]))


def test_injected_noise_has_declared_densities() -> None:
    """1 h imu-static through the same simulator the log writer uses: ADEV(1 s) of white noise
    within 3 % of the Table A-1 densities (with the small random-walk share K^2 tau / 3)."""
    scene = get_scenario("imu-static")
    imu = scene.rig.imu
    sim = ImuSimulator(scene.mav, imu, 3600.0, np.random.SeedSequence(11).spawn(4)[0])
    acc, gyr = [], []
    for w in range(120):
        win = sim.window(30.0 * w, 30.0 * (w + 1))
        acc.append(win.accel)
        gyr.append(win.gyro)
    a, g = np.concatenate(acc), np.concatenate(gyr)
    assert len(a) == pytest.approx(3600 * 250, rel=1e-3) and len(g) == pytest.approx(3600 * 400, rel=1e-3)
    n = imu.noise
    for y, rate, N, K in ((a, 250.0, n.accel_white, n.accel_walk), (g, 400.0, n.gyro_white, n.gyro_walk)):
        adev = _oadev(y, rate, 1.0)
        expected = np.sqrt(N**2 + K**2 / 3.0)
        assert np.all(np.abs(adev / expected - 1.0) < 0.03), (adev, expected)
        # the random walk shows at long tau: ADEV(300 s) ~ K sqrt(tau / 3) within a factor 1.6
        adev_long = _oadev(y, rate, 300.0)
        expected_long = np.sqrt(N**2 / 300.0 + K**2 * 300.0 / 3.0)
        assert np.all((adev_long / expected_long > 0.6) & (adev_long / expected_long < 1.6)), (adev_long, expected_long)


def test_log_imu_equals_simulator_output(tmp_path: Path) -> None:
    """The IMU messages in the log are exactly the simulator's samples (same seed)."""
    scene = _imu_only("imu-static")
    out = tmp_path / "s.mcap"
    synthesize(scene, out, SynthOptions(duration_s=40.0, seed=5, show_progress=False))
    sim = ImuSimulator(scene.mav, scene.rig.imu, 40.0, np.random.SeedSequence(5).spawn(4)[0])
    w1, w2 = sim.window(0.0, 30.0), sim.window(30.0, 40.0)
    acc = np.concatenate([w1.accel, w2.accel])
    t_acc = np.concatenate([w1.t_accel, w2.t_accel])
    with open_log(out) as log:
        t, msgs = _read(log, "/camera/accel/sample")
        _, bias_msgs = _read(log, "/truth/imu_bias")
    got = np.array([[m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z] for m in msgs])
    np.testing.assert_allclose(t, t_acc, atol=1e-9)
    np.testing.assert_array_equal(got, acc)
    assert len(bias_msgs) >= 40  # decimated to ~1 Hz for imu-static


def test_bias_random_walk_increments() -> None:
    """True bias increments over irregular steps are N(0, K^2 dt) (exact Brownian discretisation)."""
    scene = get_scenario("imu-static")
    sim = ImuSimulator(scene.mav, scene.rig.imu, 600.0, np.random.SeedSequence(2))
    w = sim.window(0.0, 600.0)
    dt = np.diff(w.bias.t)
    for b, K in ((w.bias.b_a, scene.rig.imu.noise.accel_walk), (w.bias.b_g, scene.rig.imu.noise.gyro_walk)):
        z = np.diff(b, axis=0) / (K * np.sqrt(dt))[:, None]
        assert abs(z.std() - 1.0) < 0.01 and abs(z.mean()) < 0.01
