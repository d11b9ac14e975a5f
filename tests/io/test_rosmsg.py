"""io.rosmsg: marker arrays from plain arrays, checked field by field (and readable by rosbags)."""

from __future__ import annotations

import math

import numpy as np

from mavtool.io import rosmsg as rm
from mavtool.io.serialize import TYPESTORE

MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"


def test_detection_markers_from_arrays() -> None:
    boxes = rm.MarkedBoxes(p_W=np.array([[1.0, 2.0, 0.5]]), yaw=np.array([0.3]), size=np.array([[0.4, 0.5, 1.7]]))
    tracks = rm.MarkedTracks(ids=[7, 9], p_W=np.array([[3.0, 0.0, 1.0], [4.0, 1.0, 0.8]]),
                             v_W=np.array([[1.0, 0.0, 0.0], [0.0, -0.5, 0.0]]), yaw=np.array([0.0, math.pi / 2]),
                             size=np.array([[0.5, 0.5, 1.8], [0.6, 0.4, 1.6]]), diameters=np.array([[1.0, 1.1, 1.2], [2.0, 2.1, 2.2]]))
    msg = rm.detection_markers(1_500_000_123, boxes, tracks)
    ms = msg.markers
    assert [(m.ns, m.id, m.type) for m in ms] == [("", 0, 1), ("detections", 0, 1), ("tracks", 7, 2), ("velocity", 7, 0),
                                                   ("ids", 7, 9), ("tracks", 9, 2), ("velocity", 9, 0), ("ids", 9, 9)]
    assert ms[0].action == 3 and all(m.action == 0 for m in ms[1:])  # DELETEALL first
    assert all(m.header.frame_id == "world" and (m.header.stamp.sec, m.header.stamp.nanosec) == (1, 500_000_123) for m in ms)
    det = ms[1]
    assert (det.pose.position.x, det.pose.position.y, det.pose.position.z) == (1.0, 2.0, 0.5)
    assert det.pose.orientation.z == math.sin(0.15) and det.pose.orientation.w == math.cos(0.15)
    assert (det.scale.x, det.scale.y, det.scale.z) == (0.4, 0.5, 1.7)
    sphere, arrow, text = ms[5], ms[6], ms[7]
    assert (sphere.scale.x, sphere.scale.y, sphere.scale.z) == (2.0, 2.1, 2.2)
    assert abs(sphere.pose.orientation.z - math.sqrt(0.5)) < 1e-15
    assert [(p.x, p.y, p.z) for p in arrow.points] == [(4.0, 1.0, 0.8), (4.0, 0.5, 0.8)]
    assert text.text == "9" and text.pose.position.z == 0.8 + 0.6 * 1.6 + 0.2
    raw = bytes(TYPESTORE.serialize_cdr(msg, MARKER_ARRAY))
    assert len(TYPESTORE.deserialize_cdr(raw, MARKER_ARRAY).markers) == 8


def test_obstacle_markers_and_ellipsoids() -> None:
    msg = rm.obstacle_markers(5, [3, 4], np.array([[1.0, 2.0, 3.0], [0.0, 0.0, 0.9]]), np.array([0.0, 1.0]),
                              np.array([[1.0, 1.0, 2.0], [0.5, 0.6, 1.8]]))
    assert [(m.ns, m.id, m.type, m.action) for m in msg.markers] == [("obstacles", 3, 1, 0), ("obstacles", 4, 1, 0)]
    assert msg.markers[1].pose.orientation.z == math.sin(0.5) and msg.markers[1].scale.z == 1.8
    e = rm.ellipsoid_marker(2_000_000_000, 5, np.array([1.0, 1.0, 1.0]), (0.3, 0.4, 0.9), 0.0)
    assert (e.type, e.scale.x, e.scale.y, e.scale.z) == (2, 0.6, 0.8, 1.8)
    assert (e.lifetime.sec, e.lifetime.nanosec) == (0, 200_000_000) and e.texture.header.stamp.sec == 2


def test_yaw_path_stamps() -> None:
    p = np.arange(9.0).reshape(3, 3)
    path = rm.yaw_path(1_000, p, np.array([0.0, 0.2, 0.4]), 0.1)
    stamps = [ps.header.stamp.nanosec for ps in path.poses]
    assert stamps == [1_000, 100_001_000, 200_001_000]
    assert path.poses[2].pose.position.x == 6.0 and path.poses[1].pose.orientation.z == math.sin(0.1)
