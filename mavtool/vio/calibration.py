"""Stereo camera + IMU calibration of the VIO: two camera models, extrinsics and the time shift.

Frames (docs/methods.md §0): I the IMU, C1 the left and C2 the right imager (optical axes:
x right, y down, z forward). ``T_I_C1`` is the left camera's pose in the IMU frame (maps C1
points into I), ``T_C1_C2`` the right camera's pose in the left one (m). Time: Kalibr's
convention ``t_imu = t_cam + time_shift`` (``timeshift_cam_imu``, s), so an image stamped
``t`` in the camera clock was exposed at ``t + time_shift`` in the IMU clock.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavtool.errors import BadInput
from mavtool.geometry import FloatArray
from mavtool.io.extrinsics import check_rigid
from mavtool.vio.stereo_model import StereoRig
from mavtool.vio.undistort import CameraModel


@dataclass(frozen=True)
class StereoCalibration:
    """Everything the VIO needs to know about its sensors.

    ``left`` / ``right``: the camera models (intrinsics, distortion, image size);
    ``T_I_C1`` (4, 4) and ``T_C1_C2`` (4, 4): extrinsics, m; ``time_shift``: s, ``t_imu = t_cam
    + time_shift``; ``source``: where the calibration came from (``"log"``, ``"kalibr"``,
    ``"truth"``, ``"euroc"``), reported in the JSON. Built checked: rigid extrinsics, a
    non-zero baseline, finite time shift (BadInput naming ``source``).
    """

    left: CameraModel
    right: CameraModel
    T_I_C1: FloatArray
    T_C1_C2: FloatArray
    time_shift: float = 0.0
    source: str = ""

    def __post_init__(self) -> None:
        src = self.source or None
        object.__setattr__(self, "T_I_C1", check_rigid(self.T_I_C1, src, "T_I_C1 (left camera in the IMU frame)").copy())
        object.__setattr__(self, "T_C1_C2", check_rigid(self.T_C1_C2, src, "T_C1_C2 (right camera in the left one)").copy())
        if not np.isfinite(self.time_shift):
            raise BadInput(self.source or None, f"camera-IMU time shift {self.time_shift} is not finite")
        object.__setattr__(self, "time_shift", float(self.time_shift))
        if np.linalg.norm(self.T_C1_C2[:3, 3]) < 1e-3:
            raise BadInput(self.source or None, "the stereo baseline |p_C1_C2| is below 1 mm: not a stereo pair")

    @property
    def baseline(self) -> float:
        """|p_C1_C2|, m."""
        return float(np.linalg.norm(self.T_C1_C2[:3, 3]))

    @property
    def T_C2_C1(self) -> FloatArray:
        """The left camera's pose in the right one (maps C1 points into C2), 4x4."""
        R, p = self.T_C1_C2[:3, :3], self.T_C1_C2[:3, 3]
        T = np.eye(4)
        T[:3, :3] = R.T
        T[:3, 3] = -R.T @ p
        return T

    def rig(self) -> StereoRig:
        """The measurement model's view of the extrinsics."""
        return StereoRig(self.T_I_C1[:3, :3].copy(), self.T_I_C1[:3, 3].copy(),
                         self.T_C1_C2[:3, :3].copy(), self.T_C1_C2[:3, 3].copy())
