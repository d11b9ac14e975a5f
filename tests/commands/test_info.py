"""``mavtool info``: table, JSON, roles, rates from the index (no message iteration)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from mavtool.cli import cli
from mavtool.io.log import Log
from mavtool.io.log_info import log_summary
from tests.io.test_log_synthetic import KINDS, _records, write_log


@pytest.mark.parametrize("kind", KINDS)
def test_summary_uses_the_index_not_the_messages(tmp_path: Path, kind: str, monkeypatch: pytest.MonkeyPatch) -> None:
    recs = _records(kind)
    path = write_log(tmp_path / "log", kind, recs)

    def boom(*args: object, **kwargs: object) -> None:
        raise AssertionError("info must not iterate messages")

    monkeypatch.setattr(Log, "messages", boom)
    s = log_summary(path)
    by = {t["name"]: t for t in s["topics"]}
    assert by["/camera/imu"]["count"] == 40 and by["/camera/imu"]["rate_hz"] == pytest.approx(200.0)
    assert by["/vrpn_client_node/mav/pose"]["rate_hz"] == pytest.approx(50.0)
    assert by["/vrpn_client_node/mav/pose"]["role"] == "mocap_pose"
    assert by["/chatter"]["rate_hz"] is None and by["/chatter"]["span"] == 0
    assert s["start"] == pytest.approx(1000.001) and s["end"] == pytest.approx(1100.0)
    assert s["message_count"] == 51


def test_info_json_and_table_on_nav2(shared_data: Path, tmp_path: Path) -> None:
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    path = shared_data / "trajectories/nav2_turtlebot.mcap"
    out = tmp_path / "sub" / "info.json"
    res = CliRunner().invoke(cli, ["info", str(path), "--json", str(out)])
    assert res.exit_code == 0, res.output
    doc = json.loads(out.read_text())
    assert set(doc) >= {"path", "kind", "start", "end", "duration", "topics"}
    assert doc["kind"] == "mcap"
    # independent: log times straight from the records
    times: dict[str, list[int]] = {}
    topics: dict[int, str] = {}
    with path.open("rb") as f:
        for rec in StreamReader(f).records:
            if isinstance(rec, Channel):
                topics[rec.id] = rec.topic
            elif isinstance(rec, Message):
                times.setdefault(topics[rec.channel_id], []).append(rec.log_time)
    for t in doc["topics"]:
        ts = times[t["name"]]
        assert t["count"] == len(ts)
        assert t["first"] == pytest.approx(min(ts) * 1e-9, abs=1e-6) and t["last"] == pytest.approx(max(ts) * 1e-9, abs=1e-6)
        if len(ts) > 1:
            assert t["rate_hz"] == pytest.approx((len(ts) - 1) / ((max(ts) - min(ts)) * 1e-9), rel=1e-9)
    roles = {t["name"]: t["role"] for t in doc["topics"]}
    assert roles == {"/odom": "odometry", "/amcl_pose": "pose", "/tf": "tf", "/tf_static": "tf_static"}
    all_t = [x for ts in times.values() for x in ts]
    assert doc["duration"] == pytest.approx((max(all_t) - min(all_t)) * 1e-9, abs=1e-6)
    for word in ("/amcl_pose", "nav_msgs/msg/Odometry", "2639", "odometry", "header stamps", "rate Hz"):
        assert word in res.output


def test_info_roles_on_ros1_example(shared_data: Path) -> None:
    s = log_summary(shared_data / "logs/ros1/example.bag")
    roles = {t["name"]: t["role"] for t in s["topics"]}
    assert roles["/turtle1/cmd_vel"] == "cmd_vel" and roles["/tf"] == "tf" and roles["/tf_static"] == "tf_static"
    assert s["kind"] == "ros1" and s["message_count"] == 8647


def test_info_usage_errors_exit_2_and_a_missing_log_3(tmp_path: Path) -> None:
    res = CliRunner().invoke(cli, ["info", str(tmp_path / "missing.bag")])
    assert res.exit_code == 3 and res.stderr.strip() == f"mavtool: error: {tmp_path / 'missing.bag'}: LOG: no such file or folder"
    res = CliRunner().invoke(cli, ["info"])
    assert res.exit_code == 2


def test_info_bad_input_exit_3(tmp_path: Path) -> None:
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"\x01" * 100)
    proc = subprocess.run([sys.executable, "-m", "mavtool.cli", "info", str(bad)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 3 and "Traceback" not in proc.stderr
    assert proc.stderr.strip() == f"mavtool: error: {bad}: truncated MCAP file (no footer / end magic: the file ends early)"


def test_importing_info_does_not_import_heavy_modules() -> None:
    code = (
        "import sys, mavtool.cli, mavtool.commands.info, mavtool.io.log, mavtool.io.images, mavtool.io.poses; "
        "print(sorted(m for m in ('matplotlib', 'cv2', 'casadi') if m in sys.modules))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert proc.stdout.strip() == "[]"


@pytest.mark.parametrize(
    ("topic", "msgtype", "role"),
    [
        ("/camera/infra1/image_rect_raw", "sensor_msgs/msg/Image", "infra_left"),
        ("/camera/infra2/image_rect_raw", "sensor_msgs/Image", "infra_right"),
        ("/camera/depth/image_rect_raw", "sensor_msgs/msg/Image", "depth"),
        ("/camera/depth/image_rect_raw/compressedDepth", "sensor_msgs/msg/CompressedImage", "depth"),
        ("/camera/aligned_depth_to_color/image_raw", "sensor_msgs/msg/Image", "depth"),
        ("/camera/color/image_raw", "sensor_msgs/msg/Image", "image"),
        ("/cam0/image_raw", "sensor_msgs/msg/Image", "infra_left"),
        ("/camera/infra1/camera_info", "sensor_msgs/msg/CameraInfo", "camera_info"),
        ("/camera/accel/sample", "sensor_msgs/msg/Imu", "accel"),
        ("/camera/gyro/sample", "sensor_msgs/Imu", "gyro"),
        ("/camera/imu", "sensor_msgs/msg/Imu", "imu"),
        ("/vrpn_client_node/mav/pose", "geometry_msgs/msg/PoseStamped", "mocap_pose"),
        ("/mocap_node/mav/pose", "geometry_msgs/PoseStamped", "mocap_pose"),
        ("/mav/pose", "geometry_msgs/msg/PoseWithCovarianceStamped", "pose"),
        ("/vicon/mav/mav", "geometry_msgs/msg/TransformStamped", "mocap_pose"),
        ("/bebop/cmd_vel", "geometry_msgs/msg/Twist", "cmd_vel"),
        ("/mav/velocity", "geometry_msgs/msg/TwistStamped", "twist"),
        ("/odom", "nav_msgs/msg/Odometry", "odometry"),
        ("/tf", "tf2_msgs/msg/TFMessage", "tf"),
        ("/tf", "tf/tfMessage", "tf"),
        ("/tf_static", "tf2_msgs/msg/TFMessage", "tf_static"),
        ("/chatter", "std_msgs/msg/String", None),
        ("/camera/imu", "std_msgs/msg/String", None),  # type first: a name alone gives no role
    ],
)
def test_topic_roles(topic: str, msgtype: str, role: str | None) -> None:
    from mavtool.io.roles import topic_role

    assert topic_role(topic, msgtype) == role
