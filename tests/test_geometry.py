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


def _rodrigues(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations by ``angle`` (rad) about unit ``axis``: I + sin a [u]x + (1 - cos a) [u]x^2."""
    ux = np.zeros((len(axis), 3, 3))
    ux[:, 0, 1], ux[:, 0, 2], ux[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    ux -= ux.transpose(0, 2, 1)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * ux + (1 - c) * ux @ ux


@pytest.mark.parametrize("seed", [0, 1])
def test_matrix_to_quat_of_orthonormalised_noisy_matrix(seed: int) -> None:
    """q = (cos a/2, sin a/2 u) with w >= 0 for rotations by a about u (angles up to pi, where the
    trace branch fails); a matrix with 1e-7 noise, orthonormalised by SVD, gives it within 1e-6."""
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=(50, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = np.concatenate([rng.uniform(0, np.pi, 44), [0.0, 1e-9, np.pi - 1e-9, np.pi - 1e-3, 3.0, 2.5]])
    expected = np.concatenate([np.cos(angle / 2)[:, None], np.sin(angle / 2)[:, None] * axis], axis=1)
    R = _rodrigues(axis, angle)
    q = matrix_to_quat_wxyz(R)
    assert np.all(q[:, 0] >= 0)
    close = angle < np.pi - 1e-6  # at a = pi, q and -q both have w = 0
    np.testing.assert_allclose(q[close], expected[close], atol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(q[~close] * expected[~close], axis=1)), 1.0, atol=1e-12)
    U, _, Vt = np.linalg.svd(R + rng.normal(scale=1e-7, size=R.shape))
    R_orth = U @ Vt
    q_n = matrix_to_quat_wxyz(R_orth)
    np.testing.assert_allclose(np.abs(np.sum(q_n * expected, axis=1)), 1.0, atol=1e-6)
    np.testing.assert_allclose(q_n[angle < 3.0], expected[angle < 3.0], atol=1e-6)  # away from pi: the sign too
