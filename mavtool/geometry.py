"""Rigid-body geometry on stacks of poses (numpy arrays).

Conventions (SPEC.md): ``T_A_B`` is the pose of frame B in frame A, a 4x4 homogeneous
matrix mapping points from B to A. Quaternions are Hamilton, stored (w, x, y, z) here;
scipy's ``Rotation`` does the conversions (scalar-first).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

FloatArray = NDArray[np.float64]


def quat_wxyz_to_matrix(q_wxyz: FloatArray) -> FloatArray:
    """(..., 4) unit quaternions (w, x, y, z) -> (..., 3, 3) rotation matrices (normalises)."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    flat = q.reshape(-1, 4)
    R = Rotation.from_quat(flat, scalar_first=True).as_matrix()
    return R.reshape(*q.shape[:-1], 3, 3)


def matrix_to_quat_wxyz(R: FloatArray) -> FloatArray:
    """(..., 3, 3) rotation matrices -> (..., 4) quaternions (w, x, y, z) with w >= 0."""
    R = np.asarray(R, dtype=np.float64)
    q = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat(canonical=True, scalar_first=True)
    return q.reshape(*R.shape[:-2], 4)


def se3(R: FloatArray, t: FloatArray) -> FloatArray:
    """Stack rotations (..., 3, 3) and translations (..., 3) into (..., 4, 4) poses."""
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    shape = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    T = np.zeros((*shape, 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def se3_inverse(T: FloatArray) -> FloatArray:
    """Inverse of (..., 4, 4) rigid transforms."""
    R = T[..., :3, :3]
    Rt = np.swapaxes(R, -1, -2)
    return se3(Rt, -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3]))


def rotation_angle(R: FloatArray) -> FloatArray:
    """Rotation angle in radians, in [0, pi], of (..., 3, 3) rotation matrices.

    Uses atan2 of the skew part and the trace, accurate for small and large angles.
    """
    R = np.asarray(R, dtype=np.float64)
    tr = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]
    w = np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], axis=-1
    )
    return np.arctan2(0.5 * np.linalg.norm(w, axis=-1), 0.5 * (tr - 1.0))


def yaw_matrix(psi: float | FloatArray) -> FloatArray:
    """Rotation about +z by ``psi`` radians, shape (..., 3, 3)."""
    psi = np.asarray(psi, dtype=np.float64)
    c, s = np.cos(psi), np.sin(psi)
    R = np.zeros((*psi.shape, 3, 3))
    R[..., 0, 0], R[..., 0, 1] = c, -s
    R[..., 1, 0], R[..., 1, 1] = s, c
    R[..., 2, 2] = 1.0
    return R


def skew(v: FloatArray) -> FloatArray:
    """(..., 3) vectors -> (..., 3, 3) cross-product matrices."""
    v = np.asarray(v, dtype=np.float64)
    S = np.zeros((*v.shape[:-1], 3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S
