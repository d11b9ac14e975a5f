"""OptiTrack / vrpn_client_ros model: 150 Hz rigid-body poses with sub-millimetre noise.

- The MAV's rigid body is the marker frame M. Mocap reports T_W_M = T_W_C T_C_M, with
  T_M_C the marker-to-camera offset. The thesis calibrates T_M_C (App. A-3) but does not
  print its value, so a realistic one is chosen here and recorded in the static truth:
  the marker constellation's centroid sits 6.2 cm above, 4.5 cm behind and 1.0 cm left of
  the left infrared camera, with M's axes close to the body FLU axes (a 3 deg yaw and a
  1.5 deg roll from Motive's rigid-body initialisation, which "varies each time").
- Each obstacle is its own rigid body whose frame O is at the box centre with z up and
  the box's yaw (``/vrpn_client_node/<name>/pose``).
- Noise: independent Gaussian position noise (default 0.3 mm per axis) and a small
  rotation noise (0.05 deg per axis, applied on the right: R_meas = R Exp(n)), white
  from sample to sample. Stamps are true time (the mocap clock is synced to true time).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from mavtool.camera import R_B_C
from mavtool.params import Params

FloatArray = NDArray[np.float64]

@dataclass(frozen=True)
class MocapParams(Params):
    """Rate (Hz, > 0), noise std (m, rad; >= 0) and the marker-to-camera offset T_M_C
    (translation m, rpy rad of M in B; any finite values)."""

    LIMITS: ClassVar[Mapping[str, str]] = {
        "rate_hz": "> 0", "position_noise_m": ">= 0", "rotation_noise_rad": ">= 0", "p_C_M": "any", "rpy_B_M": "any",
    }

    rate_hz: float = 150.0
    position_noise_m: float = 3e-4
    rotation_noise_rad: float = float(np.deg2rad(0.05))
    p_C_M: tuple[float, float, float] = (-0.010, -0.062, -0.045)
    """Origin of M in the optical frame C (m; x right, y down, z forward): 1 cm left, 6.2 cm up, 4.5 cm back."""
    rpy_B_M: tuple[float, float, float] = (float(np.deg2rad(1.5)), 0.0, float(np.deg2rad(3.0)))

    def T_C_M(self) -> FloatArray:
        """Pose of the marker frame M in the camera frame C (4x4)."""
        R_B_M = Rotation.from_euler("xyz", self.rpy_B_M).as_matrix()
        R_C_M = R_B_C.T @ R_B_M
        T = np.eye(4)
        T[:3, :3] = R_C_M
        T[:3, 3] = self.p_C_M
        return T

    def T_M_C(self) -> FloatArray:
        """Pose of the camera C in the marker frame M (4x4), the quantity App. A-3 calibrates."""
        T = self.T_C_M()
        R, p = T[:3, :3], T[:3, 3]
        out = np.eye(4)
        out[:3, :3] = R.T
        out[:3, 3] = -R.T @ p
        return out


def stamps(rate_hz: float, t0: float, t1: float) -> FloatArray:
    """Mocap sample times in [t0, t1) (s) on the global grid k / rate."""
    k0 = int(np.ceil(t0 * rate_hz - 1e-9))
    k1 = int(np.ceil(t1 * rate_hz - 1e-9))
    return np.arange(k0, k1, dtype=np.float64) / rate_hz


def noisy_poses(T_W_X: FloatArray, params: MocapParams, rng: np.random.Generator) -> FloatArray:
    """(n, 4, 4) poses with the mocap noise applied (position additive in W, rotation on the right)."""
    n = T_W_X.shape[0]
    dp = rng.standard_normal((n, 3)) * params.position_noise_m
    dr = rng.standard_normal((n, 3)) * params.rotation_noise_rad
    out = T_W_X.copy()
    out[:, :3, 3] += dp
    out[:, :3, :3] = T_W_X[:, :3, :3] @ Rotation.from_rotvec(dr).as_matrix()
    return out
