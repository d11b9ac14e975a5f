"""Rigid-body geometry on stacks of poses (numpy arrays).

Conventions (docs/methods.md §0): ``T_A_B`` is the pose of frame B in frame A, a 4x4 homogeneous
matrix mapping points from B to A. Quaternions are Hamilton, stored (w, x, y, z) here.

The quaternion conversions are written out in numpy rather than taken from
``scipy.spatial.transform``: importing that costs ~0.3 s per process, which is most of a
``mavtool vio-eval`` run. They are tested against scipy.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def quat_wxyz_to_matrix(q_wxyz: FloatArray) -> FloatArray:
    """(..., 4) quaternions (w, x, y, z), normalised here -> (..., 3, 3) rotation matrices."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty((*q.shape[:-1], 3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def matrix_to_quat_wxyz(R: FloatArray) -> FloatArray:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions (w, x, y, z) with w >= 0.

    Shepperd's method: each row is computed from the largest of 1 + trace and the
    diagonal terms, which keeps it accurate for every angle.
    """
    R = np.asarray(R, dtype=np.float64)
    m = R.reshape(-1, 3, 3)
    d0, d1, d2 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    cand = np.stack([1 + d0 + d1 + d2, 1 + d0 - d1 - d2, 1 - d0 + d1 - d2, 1 - d0 - d1 + d2], axis=1)
    k = np.argmax(cand, axis=1)
    s = np.sqrt(np.maximum(cand[np.arange(len(m)), k], 1e-300))  # = 4 |q_k| / 2 ... 2 |q_k|
    a21, a12 = m[:, 2, 1], m[:, 1, 2]
    a02, a20 = m[:, 0, 2], m[:, 2, 0]
    a10, a01 = m[:, 1, 0], m[:, 0, 1]
    q = np.empty((len(m), 4))
    rows = [
        np.stack([s, (a21 - a12) / s, (a02 - a20) / s, (a10 - a01) / s], axis=1),
        np.stack([(a21 - a12) / s, s, (a01 + a10) / s, (a02 + a20) / s], axis=1),
        np.stack([(a02 - a20) / s, (a01 + a10) / s, s, (a12 + a21) / s], axis=1),
        np.stack([(a10 - a01) / s, (a02 + a20) / s, (a12 + a21) / s, s], axis=1),
    ]
    for i in range(4):
        sel = k == i
        q[sel] = rows[i][sel]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1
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
