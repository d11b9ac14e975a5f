"""mocap_optitrack's /<body>/pose topics (PoseStamped at >= 60 Hz) are mocap bodies: on a written log."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mavtool.errors import BadInput
from mavtool.io import rosmsg as rm
from mavtool.io.log import open_log
from mavtool.io.roles import MOCAP_MIN_RATE_HZ, log_topic_role, pick_topic, role_topics, topic_rate_hz
from mavtool.io.writer import LogWriter

T0 = 1_700_000_000_000_000_000


def _log(path: Path, pose_topics: dict[str, float], seconds: float = 2.0) -> Path:
    """A log with a PoseStamped topic per entry (name -> rate Hz) over ``seconds`` and a cmd_vel topic."""
    with LogWriter(path) as w:
        for name, rate in pose_topics.items():
            w.add_topic(name, "geometry_msgs/msg/PoseStamped")
            n = int(seconds * rate) + 1
            t_ns = T0 + np.rint(np.arange(n) / rate * 1e9).astype(np.int64)
            w.write_fixed_batch(name, t_ns, t_ns, "world", rm.pose_values(np.broadcast_to(np.eye(4), (n, 4, 4)).copy()))
    return path


def test_body_pose_at_mocap_rate_is_the_mocap_pose(tmp_path: Path) -> None:
    log_path = _log(tmp_path / "a.mcap", {"/bebop/pose": 120.0, "/orb_slam/pose": 20.0, "/a/b/pose": 120.0})
    with open_log(log_path) as log:
        # (n - 1) / span of the written stamps: exactly the rates written
        assert topic_rate_hz(log.topics["/bebop/pose"]) == pytest.approx(120.0, rel=1e-9)
        assert topic_rate_hz(log.topics["/orb_slam/pose"]) == pytest.approx(20.0, rel=1e-9)
        assert log_topic_role("/bebop/pose", log.topics["/bebop/pose"]) == "mocap_pose"
        assert log_topic_role("/orb_slam/pose", log.topics["/orb_slam/pose"]) == "pose"  # below 60 Hz: an estimator
        assert log_topic_role("/a/b/pose", log.topics["/a/b/pose"]) == "pose"  # not one level under the root
        assert role_topics(log, "mocap_pose") == ["/bebop/pose"]
        assert pick_topic(log, "mocap_pose", None, param="body", what="mocap pose") == "/bebop/pose"


def test_rate_threshold(tmp_path: Path) -> None:
    just = _log(tmp_path / "b.mcap", {"/rb1/pose": MOCAP_MIN_RATE_HZ})
    below = _log(tmp_path / "c.mcap", {"/rb1/pose": MOCAP_MIN_RATE_HZ - 5.0})
    with open_log(just) as log:
        assert role_topics(log, "mocap_pose") == ["/rb1/pose"]
    with open_log(below) as log:
        assert role_topics(log, "mocap_pose") == []


def test_hint_lists_the_pose_topics_with_their_rates(tmp_path: Path) -> None:
    log_path = _log(tmp_path / "d.mcap", {"/orb_slam/pose": 20.0, "/svo/pose": 30.0})
    with open_log(log_path) as log, pytest.raises(BadInput) as e:
        pick_topic(log, "mocap_pose", None, param="body", what="mocap pose")
    text = e.value.render(lambda n: "--" + n)
    assert "mocap pose topics in the log: none; other candidates: /orb_slam/pose (PoseStamped, 20 Hz), " \
           "/svo/pose (PoseStamped, 30 Hz)" in text
    assert text.endswith("; give --body")


def test_no_topic_of_the_type_says_what_the_log_lacks(tmp_path: Path) -> None:
    log_path = _log(tmp_path / "e.mcap", {"/bebop/pose": 120.0})
    with open_log(log_path) as log, pytest.raises(BadInput) as e:
        pick_topic(log, "depth", None, param="depth_topic", what="depth image")
    text = e.value.render(lambda n: "--" + n.replace("_", "-"))
    assert text.endswith("(its topics: /bebop/pose); give --depth-topic")
    assert "the log has no topic of type sensor_msgs/msg/CompressedImage or sensor_msgs/msg/Image" in text
    assert "(its topics: /bebop/pose)" in text


def test_topic_role_with_a_rate() -> None:
    from mavtool.io.roles import span_rate_hz, topic_role

    assert topic_role("/bebop/pose", "geometry_msgs/PoseStamped", 120.0) == "mocap_pose"
    assert topic_role("/bebop/pose", "geometry_msgs/msg/PoseStamped") == "pose"  # rate unknown
    assert topic_role("/bebop/pose", "geometry_msgs/msg/PoseWithCovarianceStamped", 120.0) == "pose"  # not mocap_optitrack's type
    assert topic_role("/vrpn_client_node/bebop/pose", "geometry_msgs/msg/PoseStamped") == "mocap_pose"
    assert span_rate_hz(121, 0, 1_000_000_000) == 120.0
    assert span_rate_hz(1, 0, 1_000_000_000) is None and span_rate_hz(5, 10, 10) is None
