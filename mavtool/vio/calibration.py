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
from mavtool.vio.stereo_model import StereoRig
from mavtool.vio.undistort import CameraModel

#: a hand-written extrinsic's rotation rounded to ~5 decimals still passes
ORTHONORMAL_ATOL = 1e-4


def _rigid(T: FloatArray, name: str, source: str) -> FloatArray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise BadInput(source or None, f"{name} is not a finite 4x4 matrix")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=ORTHONORMAL_ATOL) or np.linalg.det(R) <= 0 \
            or not np.allclose(T[3], (0.0, 0.0, 0.0, 1.0)):
        raise BadInput(source or None, f"{name} is not a rigid transform")
    return T.copy()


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
        object.__setattr__(self, "T_I_C1", _rigid(self.T_I_C1, "T_I_C1 (left camera in the IMU frame)", self.source))
        object.__setattr__(self, "T_C1_C2", _rigid(self.T_C1_C2, "T_C1_C2 (right camera in the left one)", self.source))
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
