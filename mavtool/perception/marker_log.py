"""Detections and tracks of one frame as the plain arrays of the ``--mcap-out`` MarkerArray log
(:mod:`mavtool.io.detection_log` writes them)."""

from __future__ import annotations

import numpy as np

from mavtool.detect.cubes import Cubes
from mavtool.detect.ellipsoid import SQRT3_2
from mavtool.io.rosmsg import MarkedBoxes, MarkedTracks
from mavtool.track.tracker import Track


def marked(cubes: Cubes, tracks: list[Track]) -> tuple[MarkedBoxes, MarkedTracks]:
    """The frame's detections (centres p_W m, yaw rad, sizes m) and tracks (ids, p_W, v_W m/s,
    yaw, sizes, and the diameters sqrt(3) (l, w, h) of the ellipsoid around each box)."""
    x = np.array([tk.x for tk in tracks], dtype=np.float64).reshape(-1, 9)
    yaw = np.array([tk.yaw for tk in tracks], dtype=np.float64)
    boxes = MarkedBoxes(cubes.p_W, cubes.yaw, cubes.size)
    return boxes, MarkedTracks([tk.id for tk in tracks], x[:, :3], x[:, 3:6], yaw, x[:, 6:], 2.0 * SQRT3_2 * x[:, 6:])
