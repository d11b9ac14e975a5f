"""Stereo observation model of a world point seen from an IMU pose clone, with Jacobians.

Frames (docs/methods.md §0): W world, I the IMU, C1 the left and C2 the right imager
(optical axes). A clone is the IMU pose ``(R_W_I, p_W_I)``; the cameras follow from the
fixed extrinsics ``T_I_C1`` and ``T_C1_C2``. An observation is the pair of undistorted
normalised image coordinates ``z = (u1, v1, u2, v2)`` (x/z, y/z in each camera, no unit).

Error state of a clone: ``(dtheta, dp)`` with ``R_true = R_est @ so3_exp(dtheta)``
(right / local perturbation, rad) and ``p_true = p_est + dp`` (m, in W); Jacobians with
respect to the clone are (..., 4, 6) in that column order. All functions are vectorised
over a leading axis of observations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavtool.geometry import FloatArray, skew


@dataclass(frozen=True)
class StereoRig:
    """Fixed stereo extrinsics: ``T_I_C1`` (left camera in the IMU frame) and ``T_C1_C2``.

    ``R_I_C1`` (3, 3), ``p_I_C1`` (3,) [m]; ``R_C1_C2`` (3, 3), ``p_C1_C2`` (3,) [m] (the right
    camera's pose in the left one, e.g. ``p_C1_C2 = (0.05, 0, 0)`` for a 5 cm baseline).
    """

    R_I_C1: FloatArray
    p_I_C1: FloatArray
    R_C1_C2: FloatArray
    p_C1_C2: FloatArray


@dataclass(frozen=True)
class StereoPrediction:
    """Predicted observations and their Jacobians for n observations.

    ``z`` (n, 4) normalised coords (u1, v1, u2, v2); ``depth1``, ``depth2`` (n,) [m] the point's z
    in C1 and C2; ``H_pose`` (n, 4, 6) w.r.t. the clone's (dtheta, dp); ``H_point`` (n, 4, 3)
    w.r.t. ``p_W``.
    """

    z: FloatArray
    depth1: FloatArray
    depth2: FloatArray
    H_pose: FloatArray
    H_point: FloatArray


def camera_poses(rig: StereoRig, R_W_I: FloatArray, p_W_I: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """IMU poses (..., 3, 3), (..., 3) -> ``(R_W_C1, p_W_C1, R_W_C2, p_W_C2)`` of both cameras."""
    R_W_I = np.asarray(R_W_I, dtype=np.float64)
    p_W_I = np.asarray(p_W_I, dtype=np.float64)
    R_W_C1 = R_W_I @ rig.R_I_C1
    p_W_C1 = p_W_I + R_W_I @ rig.p_I_C1
    R_W_C2 = R_W_C1 @ rig.R_C1_C2
    p_W_C2 = p_W_C1 + R_W_C1 @ rig.p_C1_C2
    return R_W_C1, p_W_C1, R_W_C2, p_W_C2


def _projection_jacobian(p_C: FloatArray) -> FloatArray:
    """d(x/z, y/z)/d(x, y, z) for points (n, 3) in a camera frame -> (n, 2, 3)."""
    x, y, z = p_C[:, 0], p_C[:, 1], p_C[:, 2]
    J = np.zeros((len(p_C), 2, 3))
    J[:, 0, 0] = 1.0 / z
    J[:, 1, 1] = 1.0 / z
    J[:, 0, 2] = -x / (z * z)
    J[:, 1, 2] = -y / (z * z)
    return J


def predict(rig: StereoRig, R_W_I: FloatArray, p_W_I: FloatArray, p_W: FloatArray) -> StereoPrediction:
    """Stereo observations of points ``p_W`` (n, 3) [m] from clones ``R_W_I`` (n, 3, 3), ``p_W_I`` (n, 3).

    ``p_I = R_W_I^T (p_W - p_W_I)``, ``p_C1 = R_I_C1^T (p_I - p_I_C1)``,
    ``p_C2 = R_C1_C2^T (p_C1 - p_C1_C2)``; with the right perturbation
    ``d p_I / d dtheta = [p_I]x``, ``d p_I / d dp = -R_W_I^T``, ``d p_I / d p_W = R_W_I^T``.
    """
    R_W_I = np.asarray(R_W_I, dtype=np.float64).reshape(-1, 3, 3)
    p_W_I = np.asarray(p_W_I, dtype=np.float64).reshape(-1, 3)
    p_W = np.asarray(p_W, dtype=np.float64).reshape(-1, 3)
    R_I_W = np.swapaxes(R_W_I, -1, -2)
    p_I = np.einsum("nij,nj->ni", R_I_W, p_W - p_W_I)
    R_C1_I = rig.R_I_C1.T
    R_C2_C1 = rig.R_C1_C2.T
    p_C1 = (p_I - rig.p_I_C1) @ R_C1_I.T
    p_C2 = (p_C1 - rig.p_C1_C2) @ R_C2_C1.T
    dpI_dx = np.concatenate([skew(p_I), -R_I_W], axis=-1)  # (n, 3, 6)
    dC1_dx = R_C1_I @ dpI_dx
    dC1_dp = R_C1_I @ R_I_W
    J1 = _projection_jacobian(p_C1)
    J2 = _projection_jacobian(p_C2)
    J2R = J2 @ R_C2_C1
    H_pose = np.concatenate([J1 @ dC1_dx, J2R @ dC1_dx], axis=1)
    H_point = np.concatenate([J1 @ dC1_dp, J2R @ dC1_dp], axis=1)
    z = np.concatenate([p_C1[:, :2] / p_C1[:, 2:3], p_C2[:, :2] / p_C2[:, 2:3]], axis=1)
    return StereoPrediction(z=z, depth1=p_C1[:, 2], depth2=p_C2[:, 2], H_pose=H_pose, H_point=H_point)
