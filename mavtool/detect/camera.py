"""Pinhole depth camera and the fixed rotation between the camera's optical and body axes.

Frames: C is the camera optical frame (x right, y down, z forward); B is the camera-
centred body frame of SPEC §4.3 (FLU: x forward, y left, z up), in which the cube is
computed. ``R_B_C`` maps optical-frame vectors into B: x_B = z_C, y_B = -x_C, z_B = -y_C.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mavtool.geometry import FloatArray

#: rotation of the optical frame C in the body frame B (columns: C's axes in B)
R_B_C: FloatArray = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
R_C_B: FloatArray = R_B_C.T.copy()


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics in pixels; pixel centres at integer coordinates (OpenCV convention)."""

    fx: float = 212.13645
    fy: float = 211.83443
    cx: float = 212.85793
    cy: float = 119.22672
    width: int = 424
    height: int = 240

    @classmethod
    def from_camera_info(cls, msg: Any) -> PinholeCamera:
        """From a decoded sensor_msgs/CameraInfo (ROS 1 ``K`` or ROS 2 ``k``)."""
        K = getattr(msg, "k", None)
        if K is None:
            K = msg.K
        K = np.asarray(K, dtype=np.float64).reshape(3, 3)
        return cls(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), int(msg.width), int(msg.height))


#: RealSense D435i left infrared / depth intrinsics at 424x240 (SPEC §1, Table A-2)
D435I_DEPTH = PinholeCamera()
