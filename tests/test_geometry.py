"""Geometry helpers against scipy's Rotation and closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mavtool.geometry import (
    matrix_to_quat_wxyz,
    quat_wxyz_to_matrix,
    rotation_angle,
    se3,
    se3_inverse,
    skew,
    yaw_matrix,
)


def random_rotations(n: int, seed: int = 0) -> Rotation:
    rots = Rotation.random(n, random_state=seed)
    # include the hard cases: identity, 180 deg about each axis, near-180
    extra = Rotation.from_rotvec([[0, 0, 0], [np.pi, 0, 0], [0, np.pi, 0], [0, 0, np.pi], [np.pi - 1e-9, 0, 0], [1e-12, 0, 0]])
    return Rotation.concatenate([rots, extra])


def test_quaternion_matrix_round_trip_matches_scipy() -> None:
    r = random_rotations(500)
    q_scipy = r.as_quat(canonical=True, scalar_first=True)
    R = r.as_matrix()
    np.testing.assert_allclose(quat_wxyz_to_matrix(q_scipy), R, atol=1e-14)
    q = matrix_to_quat_wxyz(R)
    # same rotation (q and -q are the same rotation; both canonical w >= 0 except w == 0 ties)
    np.testing.assert_allclose(quat_wxyz_to_matrix(q), R, atol=1e-14)
    agree = np.minimum(np.abs(q - q_scipy).max(axis=1), np.abs(q + q_scipy).max(axis=1))
    assert agree.max() < 1e-12
    assert (q[:, 0] >= 0).all()


def test_quaternion_normalised_and_broadcast() -> None:
    q = np.array([[2.0, 0, 0, 0], [0, 0, 0, 3.0]])
    R = quat_wxyz_to_matrix(q)
    np.testing.assert_allclose(R[0], np.eye(3))
    np.testing.assert_allclose(R[1], np.diag([-1.0, -1.0, 1.0]), atol=1e-15)
    assert quat_wxyz_to_matrix(np.zeros((2, 3, 4)) + [1, 0, 0, 0]).shape == (2, 3, 3, 3)


def test_rotation_angle_small_and_large() -> None:
    angles = np.array([0.0, 1e-9, 1e-4, 0.5, 3.0, np.pi])
    R = Rotation.from_rotvec(angles[:, None] * np.array([[0.6, 0.8, 0.0]])).as_matrix()
    np.testing.assert_allclose(rotation_angle(R), angles, rtol=1e-9, atol=1e-15)


def test_se3_inverse_and_yaw() -> None:
    R = Rotation.random(10, random_state=1).as_matrix()
    t = np.random.default_rng(0).normal(size=(10, 3))
    T = se3(R, t)
    np.testing.assert_allclose(se3_inverse(T) @ T, np.broadcast_to(np.eye(4), (10, 4, 4)), atol=1e-14)
    np.testing.assert_allclose(yaw_matrix(0.3), Rotation.from_euler("z", 0.3).as_matrix(), atol=1e-15)
    v, w = np.array([1.0, 2.0, 3.0]), np.array([-0.5, 0.1, 2.0])
    np.testing.assert_allclose(skew(v) @ w, np.cross(v, w))


@pytest.mark.parametrize("seed", [0, 1])
def test_matrix_to_quat_of_orthonormalised_noisy_matrix(seed: int) -> None:
    R = Rotation.random(50, random_state=seed).as_matrix()
    q = matrix_to_quat_wxyz(R)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
