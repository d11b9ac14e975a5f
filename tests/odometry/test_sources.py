"""odometry.sources: the VIO input of small logs written here, a short synthetic log, the real EuRoC excerpt."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mavtool.errors import BadInput
from mavtool.geometry import se3_inverse
from mavtool.io import rosmsg as rm
from mavtool.io.log import open_log
from mavtool.io.writer import Format
from mavtool.odometry.sources import TruthStates, open_vio_input
from mavtool.sim.generate import SynthOptions, synthesize
from mavtool.sim.scenarios import get_scenario
from tests.odometry.small_logs import (
    ACCEL,
    CAM,
    GYRO,
    INFO1,
    LEFT,
    RIGHT,
    T0,
    T_INFRA1_OPT,
    T_INFRA2_OPT,
    T_LINK_GYRO,
    T_LINK_INFRA1,
    T_LINK_INFRA2,
    SmallLog,
)

CAMCHAIN = """cam0:
  T_cam_imu:
  - [0.0, -1.0, 0.0, 0.01]
  - [0.0, 0.0, -1.0, 0.02]
  - [1.0, 0.0, 0.0, -0.03]
  - [0.0, 0.0, 0.0, 1.0]
  camera_model: pinhole
  distortion_coeffs: [0.1, 0.01, 0.001, 0.0001]
  distortion_model: equidistant
  intrinsics: [40.0, 41.0, 23.5, 15.5]
  resolution: [48, 32]
  rostopic: /camera/infra1/image_rect_raw
  timeshift_cam_imu: 0.0042
cam1:
  T_cn_cnm1:
  - [1.0, 0.0, 0.0, -0.05]
  - [0.0, 1.0, 0.0, 0.0]
  - [0.0, 0.0, 1.0, 0.001]
  - [0.0, 0.0, 0.0, 1.0]
  camera_model: pinhole
  distortion_coeffs: [0.1, 0.01, 0.001, 0.0001]
  distortion_model: equidistant
  intrinsics: [40.0, 41.0, 23.5, 15.5]
  resolution: [48, 32]
  rostopic: /camera/infra2/image_rect_raw
"""
IMU_YAML = """accelerometer_noise_density: 0.0021
accelerometer_random_walk: 0.00031
gyroscope_noise_density: 0.00017
gyroscope_random_walk: 0.0000019
update_rate: 400.0
rostopic: /camera/imu
"""


def _bad(path: Path, match: str, **kw: object) -> BadInput:
    with pytest.raises(BadInput, match=match) as err:
        open_vio_input(path, **kw)  # type: ignore[arg-type]
    text = str(err.value)
    assert "\n" not in text and str(path) in text, text
    return err.value


# ------------------------------------------------------------------------------ small logs


def test_small_log_calibration_chained_through_tf_static(tmp_path: Path) -> None:
    spec = SmallLog()
    inp = open_vio_input(spec.write(tmp_path / "a.mcap"))
    c = inp.calibration
    T_L_C1 = T_LINK_INFRA1 @ T_INFRA1_OPT
    assert np.allclose(c.T_I_C1, se3_inverse(T_LINK_GYRO) @ T_L_C1, atol=1e-12)
    assert np.allclose(c.T_C1_C2, se3_inverse(T_L_C1) @ T_LINK_INFRA2 @ T_INFRA2_OPT, atol=1e-12)
    assert c.source == "log" and c.time_shift == 0.0
    assert (c.left.camera.width, c.left.camera.height, c.left.camera.fx, c.left.camera.cy) == (48, 32, 40.0, 15.5)
    assert c.left.model == "radtan" and c.left.coeffs == (0.01, -0.002, 0.0003, 0.0001)
    assert inp.topics == {"left": LEFT, "right": RIGHT, "accel": ACCEL, "gyro": GYRO, "left_camera_info": INFO1,
                          "right_camera_info": "/camera/infra2/camera_info", "tf_static": "/tf_static"}
    assert inp.truth is None and inp.imu_params is None
    summary = json.loads(json.dumps(inp.summary()))
    assert summary["stereo_pairs"] == 8 and summary["dropped_unpaired"] == 0 and summary["imu_samples"] == 399
    assert summary["imu_rate_hz"] == pytest.approx(400.0, rel=1e-6) and summary["topics"] == inp.topics
    assert summary["calibration"]["source"] == "log" and summary["calibration"]["left"]["fy"] == 41.0
    assert summary["imu_noise"] is None and summary["truth"] is False


def test_small_log_pairs_in_stamp_order_and_unmatched_dropped(tmp_path: Path) -> None:
    spec = SmallLog(right_stamp_offset_ns={2: 1, 5: -1})  # two right images 1 ns off their left one
    inp = open_vio_input(spec.write(tmp_path / "a.mcap"))
    keep = [k for k in range(spec.n_frames) if k not in (2, 5)]
    stamps = spec.image_stamps()[keep]
    assert inp.stereo.dropped_unpaired == 4 and len(inp.stereo) == len(keep)
    assert np.array_equal(inp.stereo.stamps, stamps // 10**9 + (stamps % 10**9) * 1e-9)
    lefts = spec.left_images()
    got = list(inp.stereo.pairs())
    assert [g[0] for g in got] == inp.stereo.stamps.tolist()
    for (_, a, b), k in zip(got, keep, strict=True):
        assert a.dtype == np.uint8 and a.shape == (32, 48)
        assert np.array_equal(a, lefts[k]) and np.array_equal(b, lefts[k][::-1])
    later = list(inp.stereo.pairs(start=3))
    assert [g[0] for g in later] == inp.stereo.stamps[3:].tolist()
    assert np.array_equal(later[0][1], lefts[keep[3]])
    assert list(inp.stereo.pairs(start=len(keep))) == []


@pytest.mark.parametrize("fmt", ["ros1", "ros2"])
def test_small_log_ros_bags(tmp_path: Path, fmt: Format) -> None:
    spec = SmallLog(fmt=fmt)
    inp = open_vio_input(spec.write(tmp_path / ("a.bag" if fmt == "ros1" else "a")))
    pairs = list(inp.stereo.pairs())
    assert len(inp.stereo) == len(pairs) == 8 and np.array_equal(pairs[-1][1], spec.left_images()[-1])
    assert len(inp.imu.t) == 399


def test_compressed_png_images(tmp_path: Path) -> None:
    spec = SmallLog(compressed=True)
    inp = open_vio_input(spec.write(tmp_path / "a.mcap"), calib=None)
    assert inp.topics["left"] == f"{LEFT}/compressed"
    pairs = list(inp.stereo.pairs())
    assert len(pairs) == 8 and np.array_equal(pairs[4][1], spec.left_images()[4])
    assert np.array_equal(pairs[4][2], spec.left_images()[4][::-1])


def test_small_log_ros2_sqlite3(tmp_path: Path) -> None:
    """A rosbag2 sqlite3 bag: its pairs are read ahead in a thread, away from the thread that opened it."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from mavtool.io.serialize import TYPESTORE

    spec = SmallLog()
    src, out = spec.write(tmp_path / "a.mcap"), tmp_path / "sq"
    with open_log(src) as log, Writer(out, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        conns = {n: w.add_connection(n, i.msgtype, typestore=TYPESTORE) for n, i in log.topics.items()}
        for m in log.messages():
            w.write(conns[m.topic], m.log_time_ns, m.raw)
    pairs = list(open_vio_input(out).stereo.pairs())
    assert len(pairs) == 8 and np.array_equal(pairs[3][1], spec.left_images()[3])


def test_pairs_closed_early_stop_their_reader(tmp_path: Path) -> None:
    import threading

    inp = open_vio_input(SmallLog(n_frames=40).write(tmp_path / "a.mcap"))
    before = threading.active_count()
    it = inp.stereo.pairs()
    next(it)
    assert threading.active_count() == before + 1  # the read-ahead thread
    it.close()  # type: ignore[attr-defined]
    assert threading.active_count() == before


def test_accel_rotated_into_the_gyro_frame(tmp_path: Path) -> None:
    from tests.odometry.small_logs import rigid

    T_link_accel = T_LINK_GYRO @ rigid((0.0, 0.0, 0.5), (0.001, 0.0, 0.0))  # accel frame: gyro frame turned 0.5 rad
    spec = SmallLog(T_link_accel=T_link_accel)
    inp = open_vio_input(spec.write(tmp_path / "a.mcap"))
    plain = open_vio_input(SmallLog().write(tmp_path / "b.mcap"))
    from mavtool.lie import so3_exp

    assert np.allclose(inp.imu.a, plain.imu.a @ so3_exp(np.array([0.0, 0.0, 0.5])).T, atol=1e-12)
    assert np.array_equal(inp.imu.w, plain.imu.w)


def test_imu_on_gyro_stamps_with_accel_interpolated(tmp_path: Path) -> None:
    spec = SmallLog()
    imu = open_vio_input(spec.write(tmp_path / "a.mcap")).imu
    ta, tg = spec.accel_stamps(), spec.gyro_stamps()
    inside = tg <= ta[-1]  # the last gyro samples come after the last accelerometer one
    assert np.array_equal(imu.t, tg[inside] // 10**9 + (tg[inside] % 10**9) * 1e-9)
    k = np.arange(400)[inside]
    assert np.allclose(imu.w, np.array([0.01, 0.02, -0.03]) + 1e-4 * k[:, None], atol=1e-15)
    # the accelerometer is linear in time here (0.001 per 4 ms sample): its interpolation is exact
    frac = (tg[inside] - T0) / 4e6
    assert np.allclose(imu.a, np.array([0.1, -9.8, 0.2]) + 0.001 * frac[:, None], atol=1e-12)


def test_united_copy_topic_held_accelerometer_dropped(tmp_path: Path) -> None:
    """realsense-ros ``copy``: each accelerometer value repeats at the gyro stamps until the next one;
    it counts at its first appearance, and is interpolated onto the gyro stamps from there."""
    spec = SmallLog(united_copy=True)
    imu = open_vio_input(spec.write(tmp_path / "a.mcap")).imu
    ta, tg = spec.accel_stamps(), spec.gyro_stamps()
    acc = np.tile([0.1, -9.8, 0.2], (len(ta), 1)) + 0.001 * np.arange(len(ta))[:, None]
    first = tg[np.searchsorted(tg, ta)[1:]]  # first gyro stamp at or after each accelerometer sample but the first
    t_first = (first - T0).astype(float)
    inside = (tg >= first[0]) & (tg <= first[-1])
    expect = np.stack([np.interp((tg[inside] - T0).astype(float), t_first, acc[1:, j]) for j in range(3)], axis=1)
    assert np.array_equal(imu.t, tg[inside] // 10**9 + (tg[inside] % 10**9) * 1e-9)
    assert np.allclose(imu.a, expect, atol=1e-12)


def test_kalibr_calibration_and_imu_yaml(tmp_path: Path) -> None:
    log = SmallLog().write(tmp_path / "a.mcap")
    (tmp_path / "chain.yaml").write_text(CAMCHAIN)
    (tmp_path / "imu.yaml").write_text(IMU_YAML)
    inp = open_vio_input(log, calib=str(tmp_path / "chain.yaml"), imu_calib=str(tmp_path / "imu.yaml"))
    c = inp.calibration
    T_cam_imu = np.array([[0, -1, 0, 0.01], [0, 0, -1, 0.02], [1, 0, 0, -0.03], [0, 0, 0, 1.0]])
    assert np.allclose(c.T_I_C1, np.linalg.inv(T_cam_imu), atol=1e-15)
    assert np.allclose(c.T_C1_C2[:3, 3], [0.05, 0.0, -0.001], atol=1e-15)
    assert c.source == "kalibr" and c.time_shift == 0.0042
    assert c.left.model == "equidistant" and c.left.coeffs == (0.1, 0.01, 0.001, 0.0001)
    assert inp.imu_params is not None
    p = inp.imu_params
    assert (p.accel_white, p.accel_walk, p.gyro_white, p.gyro_walk) == (0.0021, 0.00031, 0.00017, 0.0000019)
    assert "left_camera_info" not in inp.topics
    assert open_vio_input(log, calib=str(tmp_path / "chain.yaml"), time_shift=-0.001).calibration.time_shift == -0.001


def test_kalibr_resolution_must_match_the_images(tmp_path: Path) -> None:
    log = SmallLog().write(tmp_path / "a.mcap")
    (tmp_path / "chain.yaml").write_text(CAMCHAIN.replace("resolution: [48, 32]", "resolution: [64, 32]", 1))
    _bad(log, rf"{LEFT}: image is 48x32, the kalibr calibration says 64x32", calib=str(tmp_path / "chain.yaml"))


def test_equidistant_camera_info(tmp_path: Path) -> None:
    spec = SmallLog(distortion_model="equidistant", distortion=(0.2, -0.1, 0.05, -0.01))
    c = open_vio_input(spec.write(tmp_path / "a.mcap")).calibration
    assert c.left.model == c.right.model == "equidistant" and c.left.coeffs == (0.2, -0.1, 0.05, -0.01)


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        (SmallLog(right=False), "no stereo pair: no right infrared image topic"),
        (SmallLog(left=False), "no stereo pair: no left infrared image topic"),
        (SmallLog(right_stamp_offset_ns={k: 1000 for k in range(8)}), "no stereo pair: no left .* share a header stamp"),
        (SmallLog(camera_info=False), f"{LEFT}: no camera_info beside the image topic.*; give calib="),
        (SmallLog(tf_links=("infra1", "gyro", "accel")), r"missing extrinsics in /tf_static \(left -> right camera\).*calib="),
        (SmallLog(tf_links=("infra2", "gyro", "accel")), r"missing extrinsics in /tf_static \(IMU -> left camera\)"),
        (SmallLog(tf_links=()), r"missing extrinsics in /tf_static|no /tf_static"),
        (SmallLog(image_size=(40, 30)), f"{RIGHT}: image is 40x30, camera_info says 48x32"),
        (SmallLog(encoding="mono16"), f"{LEFT}: image encoding 'mono16' does not match camera_info"),
        (SmallLog(distortion_model="kannala_brandt8"), "distortion model 'kannala_brandt8' is unknown"),
        (SmallLog(distortion=(0.01, -0.002, 0.0003, 0.0001, 0.02)), "distortion terms beyond"),
        (SmallLog(gyro_stamps_ns=np.concatenate([T0 + np.arange(200) * 2_500_000, T0 + 600_000_000 + np.arange(100) * 2_500_000])),
         rf"{GYRO}: gyro gap of 0.1025 s after the sample at 1700000000.497500 s"),
        (SmallLog(gyro_stamps_ns=T0 + np.array([0, 2, 1, 3, 4, 5]) * 2_500_000), f"{GYRO}: time goes backwards at sample 2"),
        (SmallLog(left_stamps_ns=T0 + np.array([0, 2, 1, 3]) * 66_666_667, n_frames=4),
         f"{LEFT}: image header stamps go backwards at image 2"),
        (SmallLog(accel_values=np.where(np.arange(250)[:, None] == 17, np.nan, np.tile([0.1, -9.8, 0.2], (250, 1)))),
         f"{ACCEL}: accel sample 17 .* is NaN"),
    ],
    ids=["one-infrared-topic", "no-left", "no-equal-stamps", "no-camera-info", "no-stereo-extrinsics",
         "no-imu-extrinsics", "no-tf", "image-size", "image-encoding", "unknown-distortion", "higher-distortion",
         "imu-gap", "imu-backwards", "image-backwards", "imu-nan"],
)
def test_bad_input(tmp_path: Path, spec: SmallLog, match: str) -> None:
    _bad(spec.write(tmp_path / "bad.mcap"), match)


def test_no_tf_static_topic(tmp_path: Path) -> None:
    log = SmallLog().write(tmp_path / "a.mcap")
    # the same log without its /tf_static topic
    out = tmp_path / "b.mcap"
    from mavtool.io.writer import LogWriter

    with open_log(log) as src, LogWriter(out) as w:
        for name, info in src.topics.items():
            if name != "/tf_static":
                w.add_topic(name, info.msgtype)
        for m in src.messages([t for t in src.topics if t != "/tf_static"]):
            w.write(m.topic, m.log_time_ns, m.raw)
    err = _bad(out, r"no /tf_static topic: the extrinsics \(IMU -> left camera\) are unknown")
    assert err.hint == "give {calib}"


def test_calib_file_problems(tmp_path: Path) -> None:
    log = SmallLog().write(tmp_path / "a.mcap")
    with pytest.raises(BadInput, match="no such Kalibr camchain") as err:  # the error names the calib file
        open_vio_input(log, calib=str(tmp_path / "calib_missing.yaml"))
    assert err.value.path == str(tmp_path / "calib_missing.yaml")
    (tmp_path / "imu.yaml").write_text(IMU_YAML)
    with pytest.raises(BadInput, match=r"imu\.yaml: no 'cam0' in the Kalibr camchain"):
        open_vio_input(log, calib=str(tmp_path / "imu.yaml"))
    _bad(log, "no synthetic truth", calib="truth")


def test_missing_path() -> None:
    with pytest.raises(BadInput, match="no such file"):
        open_vio_input("/nonexistent/log.mcap")


# ------------------------------------------------------------------------------ a synthetic log


@pytest.fixture(scope="module")
def synth_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("vio") / "lab.mcap"
    synthesize(get_scenario("vio-lab"), out, SynthOptions(duration_s=1.0, seed=0, depth_rate_hz=5.0, show_progress=False))
    return out


def _sidecar(log: Path) -> dict:
    return json.loads(Path(str(log) + ".truth.json").read_text())


def test_synthetic_log_calibration_equals_the_truth(synth_log: Path) -> None:
    truth = _sidecar(synth_log)
    from_log = open_vio_input(synth_log).calibration
    from_truth = open_vio_input(synth_log, calib="truth").calibration
    for c in (from_log, from_truth):
        assert np.abs(c.T_I_C1 - np.array(truth["T_I_C"])).max() < 1e-9
        assert np.abs(c.T_C1_C2 - np.array(truth["cameras"]["T_C1_C2"])).max() < 1e-9
        for cam, name in ((c.left, "infra1"), (c.right, "infra2")):
            t = truth["cameras"][name]
            assert (cam.camera.width, cam.camera.height) == (t["width"], t["height"])
            assert np.allclose([cam.camera.fx, cam.camera.fy, cam.camera.cx, cam.camera.cy],
                               [t["fx"], t["fy"], t["cx"], t["cy"]], rtol=0, atol=1e-12)
            assert list(cam.coeffs) == t["distortion"]
    assert from_log.time_shift == 0.0 and from_log.source == "log"
    assert from_truth.time_shift == truth["timeshift_cam_imu_s"] and from_truth.source == "truth"


def test_synthetic_log_truth_imu_params(synth_log: Path) -> None:
    imu = _sidecar(synth_log)["imu"]
    inp = open_vio_input(synth_log, calib="truth", time_shift=0.0)
    assert inp.calibration.time_shift == 0.0
    p = inp.imu_params
    assert p is not None
    assert (p.accel_white, p.accel_walk, p.gyro_white, p.gyro_walk) == (
        imu["accelerometer_noise_density"], imu["accelerometer_random_walk"], imu["gyroscope_noise_density"],
        imu["gyroscope_random_walk"])


def test_synthetic_log_stereo_and_truth_states(synth_log: Path) -> None:
    inp = open_vio_input(synth_log)
    with open_log(synth_log) as log:
        left = [m.decode() for m in log.messages([LEFT])]
        states = [m.decode() for m in log.messages(["/truth/imu_state"])]
    assert len(inp.stereo) == len(left) == 15 and inp.stereo.dropped_unpaired == 0
    assert inp.stereo.stamps.tolist() == [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in left]
    _, a, _ = next(iter(inp.stereo.pairs()))
    assert np.array_equal(a, np.asarray(left[0].data, np.uint8).reshape(left[0].height, left[0].width))
    assert inp.topics["truth"] == "/truth/imu_state"
    truth = inp.truth
    assert truth is not None and len(truth.t) == len(states)
    k = 40
    m = states[k]
    R, p, v = truth.at(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)
    pos, q = m.pose.pose.position, m.pose.pose.orientation
    assert np.allclose(p, [pos.x, pos.y, pos.z], atol=1e-9)
    assert np.allclose(v, [m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.linear.z], atol=1e-12)
    from mavtool.geometry import quat_wxyz_to_matrix

    assert np.allclose(R, quat_wxyz_to_matrix(np.array([q.w, q.x, q.y, q.z])), atol=1e-12)
    # v is the world-frame velocity: it equals the finite difference of the positions
    dp = np.gradient(truth.p_W_I, truth.t, axis=0)
    assert np.abs(dp[5:-5] - truth.v_W[5:-5]).max() < 0.02 * max(1.0, np.abs(truth.v_W).max())


def test_united_imu_topic_taken_as_is(tmp_path: Path) -> None:
    out = tmp_path / "united.mcap"
    synthesize(get_scenario("vio-lab"), out, SynthOptions(duration_s=0.3, seed=1, imu_mode="united", depth_rate_hz=5.0,
                                                           show_progress=False))
    inp = open_vio_input(out)
    assert inp.topics["imu"] == "/camera/imu" and "accel" not in inp.topics
    with open_log(out) as log:
        msgs = [m.decode() for m in log.messages(["/camera/imu"])]
    a = np.array([[m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z] for m in msgs])
    w = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for m in msgs])
    assert np.array_equal(inp.imu.a, a) and np.array_equal(inp.imu.w, w)


# ------------------------------------------------------------------------------ TruthStates


def test_truth_states_of_a_log_nanoseconds_apart(tmp_path: Path) -> None:
    """Two truth states 14 ns apart share one float64 second near the epoch: the first is kept."""
    ts = T0 + np.array([0, 10_000_000, 10_000_014, 20_000_000])
    truth = open_vio_input(SmallLog(truth_stamps_ns=ts).write(tmp_path / "a.mcap")).truth
    assert truth is not None and len(truth.t) == 3
    assert truth.p_W_I[:, 0].tolist() == [0.0, 0.1, 0.30000000000000004] and truth.v_W[:, 0].tolist() == [0.0, 1.0, 3.0]
    _, p, v = truth.at(float(truth.t[0] + truth.t[1]) / 2)
    assert np.allclose(p, [0.05, 0, 0], atol=1e-6) and np.allclose(v, [0.5, 0, 0], atol=1e-5)
    _bad(SmallLog(truth_stamps_ns=ts[[0, 2, 1, 3]]).write(tmp_path / "b.mcap"),
         "/truth/imu_state: truth stamps do not increase at message 2")



def test_truth_states_interpolate_and_refuse_outside() -> None:
    from mavtool.lie import so3_exp

    t = np.array([0.0, 1.0])
    R = np.stack([np.eye(3), so3_exp(np.array([0.0, 0.0, 0.4]))])
    ts = TruthStates(t, R, np.array([[0.0, 0, 0], [2.0, 0, 0]]), np.array([[0.0, 1, 0], [0.0, 3, 0]]), "x")
    R_h, p_h, v_h = ts.at(0.25)
    assert np.allclose(R_h, so3_exp(np.array([0.0, 0.0, 0.1])), atol=1e-12)
    assert np.allclose(p_h, [0.5, 0, 0]) and np.allclose(v_h, [0, 1.5, 0])
    with pytest.raises(BadInput, match=r"not t = 1\.500000 s"):
        ts.at(1.5)
    with pytest.raises(BadInput, match="do not increase"):
        TruthStates(t[::-1].copy(), R, np.zeros((2, 3)), np.zeros((2, 3)))


# ------------------------------------------------------------------------------ real data


def test_euroc_v1_01_micro(shared_data: Path) -> None:
    folder = shared_data / "euroc" / "V1_01_easy_micro"
    if not folder.is_dir():
        pytest.skip("EuRoC V1_01_easy_micro excerpt absent")
    inp = open_vio_input(folder)
    assert len(inp.stereo) == 95 and inp.stereo.dropped_unpaired == 0
    c = inp.calibration
    # the numbers of mav0/cam0/sensor.yaml, cam1/sensor.yaml (imu0's T_BS is the identity)
    T_B_C0 = np.array([[0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975],
                       [0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768],
                       [-0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949], [0, 0, 0, 1.0]])
    T_B_C1 = np.array([[0.0125552670891, -0.999755099723, 0.0182237714554, -0.0198435579556],
                       [0.999598781151, 0.0130119051815, 0.0251588363115, 0.0453689425024],
                       [-0.0253898008918, 0.0179005838253, 0.999517347078, 0.00786212447038], [0, 0, 0, 1.0]])
    assert np.abs(c.T_I_C1 - T_B_C0).max() < 1e-12
    assert np.abs(c.T_C1_C2 - np.linalg.inv(T_B_C0) @ T_B_C1).max() < 1e-9
    L, Rc = c.left.camera, c.right.camera
    assert (L.width, L.height, L.fx, L.fy, L.cx, L.cy) == (752, 480, 458.654, 457.296, 367.215, 248.375)
    assert (Rc.fx, Rc.fy, Rc.cx, Rc.cy) == (457.587, 456.134, 379.999, 255.238)
    assert c.left.coeffs == (-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05)
    assert c.right.coeffs == (-0.28368365, 0.07451284, -0.00010473, -3.55590700e-05)
    assert c.left.model == "radtan" and c.time_shift == 0.0 and c.source == "euroc"
    p = inp.imu_params
    assert p is not None and (p.gyro_white, p.gyro_walk, p.accel_white, p.accel_walk) == (1.6968e-04, 1.9393e-05,
                                                                                          2.0e-3, 3.0e-3)
    assert len(inp.imu.t) == 4001 and inp.imu.t[0] == 1403715273.262142976
    assert np.allclose(inp.imu.a[0], [9.0874956666666655, 0.13075533333333333, -3.6938381666666662], atol=1e-12)
    pairs = list(inp.stereo.pairs())
    assert len(pairs) == 95 and pairs[0][1].shape == (480, 752) and pairs[0][1].dtype == np.uint8
    assert [p[0] for p in pairs] == inp.stereo.stamps.tolist()
    tail = list(inp.stereo.pairs(start=90))
    assert [p[0] for p in tail] == inp.stereo.stamps[90:].tolist() and np.array_equal(tail[0][2], pairs[90][2])
    truth = inp.truth
    assert truth is not None and truth.t[0] == inp.stereo.stamps[0]
    # first ground-truth row: p, v as in the csv
    assert np.allclose(truth.p_W_I[0], [0.878895, 2.1834, 0.948427]) and np.allclose(
        truth.v_W[0], [0.00157587, 0.00179383, -0.00231615])
    # the same folder given as its mav0
    inner = open_vio_input(folder / "mav0")
    assert len(inner.stereo) == 95 and inner.topics == inp.topics and np.array_equal(inner.calibration.T_C1_C2, c.T_C1_C2)


def test_euroc_with_kalibr_files(shared_data: Path, tmp_path: Path) -> None:
    from tests.io.test_kalibr import CAMCHAIN as EUROC_CAMCHAIN
    from tests.io.test_kalibr import IMU as EUROC_IMU

    folder = shared_data / "euroc" / "V1_01_easy_micro"
    if not folder.is_dir():
        pytest.skip("EuRoC V1_01_easy_micro excerpt absent")
    (tmp_path / "chain.yaml").write_text(EUROC_CAMCHAIN.replace("0.0059", "0.0"))
    (tmp_path / "imu.yaml").write_text(EUROC_IMU.replace("2.0000e-3", "2.5e-3"))
    inp = open_vio_input(folder, calib=str(tmp_path / "chain.yaml"), imu_calib=str(tmp_path / "imu.yaml"), time_shift=0.001)
    c = inp.calibration
    assert c.source == "kalibr" and c.time_shift == 0.001 and c.right.model == "equidistant"
    # that camchain holds EuRoC's cam0 extrinsics, inverted by hand to 1e-6
    T_B_C0 = [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975]
    assert np.allclose(c.T_I_C1[0], T_B_C0, atol=2e-6)
    assert inp.imu_params is not None and inp.imu_params.accel_white == 2.5e-3
    assert len(inp.stereo) == 95


def test_real_logs_without_stereo_are_bad_input(shared_data: Path) -> None:
    logs = shared_data / "logs"
    if not logs.is_dir():
        pytest.skip("shared logs absent")
    for name in ("ros1/example.bag", "damaged/trunc.bag", "damaged/unindexed.bag", "damaged/trunc.mcap",
                 "ros1/empty-file.bag", "ros1/no-messages.bag"):
        p = logs / name
        if p.exists():
            with pytest.raises(BadInput) as err:
                open_vio_input(p)
            assert "\n" not in str(err.value) and str(p) in str(err.value)
    assert rm.IMU_FRAME and CAM.width == 48
