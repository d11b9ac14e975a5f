"""Detections and tracks as visualization_msgs/MarkerArray, and the ``--mcap-out`` writer.

Per depth frame the MCAP gets, at the depth stamp:
- ``/detect/depth``: the depth image (sensor_msgs/Image, frame ``camera_depth_optical_frame``),
- ``/tf``: T_W_C of that image (world -> camera_depth_optical_frame),
- ``/detect/markers``: ns ``detections`` CUBE per detection (blue), ns ``tracks`` SPHERE
  ellipsoid per track (semi-axes sqrt(3)/2 (l, w, h), yaw; orange), ns ``velocity``
  ARROW from the track centre along 1 s of its velocity, ns ``ids`` TEXT with the track
  id; a DELETEALL marker first so that old objects disappear.
Viewable in Foxglove's 3D panel (fixed frame ``world``). Positions m, velocities m/s in W.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mavtool.detect.cubes import Cubes
from mavtool.detect.ellipsoid import SQRT3_2
from mavtool.detect.markers import (
    CAMERA_FRAME,
    DEPTH_TOPIC,
    MARKER_TOPIC,
    TF_TOPIC,
    _marker,
    _types,
    camera_tf,
)
from mavtool.geometry import FloatArray
from mavtool.track.tracker import Track


def frame_markers(stamp_ns: int, cubes: Cubes, tracks: list[Track]) -> Any:
    """The MarkerArray of one frame (see the module docstring)."""
    T = _types()
    M = T["visualization_msgs/msg/Marker"]
    zero = np.zeros(3)
    out = [_marker(T, stamp_ns, "", 0, M.CUBE, zero, 0.0, np.ones(3), (0, 0, 0, 0), action=M.DELETEALL)]
    for i in range(len(cubes)):
        out.append(_marker(T, stamp_ns, "detections", i, M.CUBE, cubes.p_W[i], float(cubes.yaw[i]), cubes.size[i],
                           (0.2, 0.4, 1.0, 0.4)))
    for tk in tracks:
        out.append(_marker(T, stamp_ns, "tracks", tk.id, M.SPHERE, tk.p, tk.yaw, 2.0 * SQRT3_2 * tk.size,
                           (1.0, 0.6, 0.1, 0.35)))
        out.append(_marker(T, stamp_ns, "velocity", tk.id, M.ARROW, zero, 0.0, np.array([0.05, 0.1, 0.1]),
                           (1.0, 0.1, 0.1, 1.0), points=[tk.p, tk.p + tk.v]))
        out.append(_marker(T, stamp_ns, "ids", tk.id, M.TEXT_VIEW_FACING, tk.p + [0, 0, 0.6 * tk.size[2] + 0.2], 0.0,
                           np.array([0.2, 0.2, 0.2]), (1, 1, 1, 1), text=str(tk.id)))
    return T["visualization_msgs/msg/MarkerArray"](markers=out)


class MarkerLog:
    """Writes the ``--mcap-out`` file frame by frame (atomically, at :meth:`close`)."""

    def __init__(self, path: str | Path) -> None:
        from mavtool.io.writer import LogWriter

        self.writer = LogWriter(path, "mcap")
        self.writer.add_topic(DEPTH_TOPIC, "sensor_msgs/msg/Image")
        self.writer.add_topic(MARKER_TOPIC, "visualization_msgs/msg/MarkerArray")
        self.writer.add_topic(TF_TOPIC, "tf2_msgs/msg/TFMessage")

    def add(self, stamp_ns: int, depth: np.ndarray, T_W_C: FloatArray | None, cubes: Cubes, tracks: list[Track]) -> None:
        from mavtool.io.images import encode_image

        enc = "16UC1" if depth.dtype == np.uint16 else "32FC1"
        self.writer.write(DEPTH_TOPIC, stamp_ns, encode_image(depth, enc, stamp_ns=stamp_ns, frame_id=CAMERA_FRAME))
        if T_W_C is not None:
            self.writer.write(TF_TOPIC, stamp_ns, camera_tf(stamp_ns, T_W_C))
        self.writer.write(MARKER_TOPIC, stamp_ns, frame_markers(stamp_ns, cubes, tracks))

    def close(self) -> None:
        self.writer.close()

    def abort(self) -> None:
        self.writer.abort()
