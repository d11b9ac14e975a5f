"""The ``--mcap-out`` log of a detection run: depth images, camera poses and marker arrays.

Per depth frame the MCAP gets, at the depth stamp (int ns):

- ``/detect/depth``: the depth image (sensor_msgs/Image, frame ``camera_depth_optical_frame``),
- ``/tf``: T_W_C of that image (world -> camera_depth_optical_frame), when known,
- ``/detect/markers``: the detections and tracks (:func:`mavtool.io.rosmsg.detection_markers`).

Viewable in Foxglove's 3D panel (fixed frame ``world``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mavtool.geometry import FloatArray
from mavtool.io.rosmsg import (
    DEPTH_FRAME,
    WORLD,
    MarkedBoxes,
    MarkedTracks,
    detection_markers,
    tf_message,
    transform_stamped,
)

DEPTH_TOPIC = "/detect/depth"
MARKER_TOPIC = "/detect/markers"
TF_TOPIC = "/tf"


class MarkerLog:
    """Writes the ``--mcap-out`` file frame by frame (atomically, at :meth:`close`)."""

    def __init__(self, path: str | Path) -> None:
        from mavtool.io.writer import LogWriter

        self.writer = LogWriter(path, "mcap")
        self.writer.add_topic(DEPTH_TOPIC, "sensor_msgs/msg/Image")
        self.writer.add_topic(MARKER_TOPIC, "visualization_msgs/msg/MarkerArray")
        self.writer.add_topic(TF_TOPIC, "tf2_msgs/msg/TFMessage")

    def add(self, stamp_ns: int, depth: np.ndarray, T_W_C: FloatArray | None, boxes: MarkedBoxes, tracks: MarkedTracks) -> None:
        """One frame: the depth image (uint16 mm or float32 m), T_W_C (4x4) or None, what to draw."""
        from mavtool.io.image_encode import encode_image

        enc = "16UC1" if depth.dtype == np.uint16 else "32FC1"
        self.writer.write(DEPTH_TOPIC, stamp_ns, encode_image(depth, enc, stamp_ns=stamp_ns, frame_id=DEPTH_FRAME))
        if T_W_C is not None:
            self.writer.write(TF_TOPIC, stamp_ns, tf_message([transform_stamped(stamp_ns, WORLD, DEPTH_FRAME, T_W_C)]))
        self.writer.write(MARKER_TOPIC, stamp_ns, detection_markers(stamp_ns, boxes, tracks))

    def close(self) -> None:
        self.writer.close()

    def abort(self) -> None:
        self.writer.abort()
