"""Stereo observation model: values against a reference written here, Jacobians by central differences."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from mavtool.vio.stereo_model import StereoRig, camera_poses, predict

RNG = np.random.default_rng(7)
R_I_C1 = Rotation.from_euler("xyz", [-90, 0, -90], degrees=True).as_matrix() @ Rotation.from_rotvec([0.02, -0.01, 0.03]).as_matrix()
RIG = StereoRig(
    R_I_C1=R_I_C1,
    p_I_C1=np.array([0.01, 0.02, -0.005]),
    R_C1_C2=Rotation.from_rotvec([0.003, -0.004, 0.002]).as_matrix(),
    p_C1_C2=np.array([0.05, 0.001, -0.0005]),
)


def _exp(phi: np.ndarray) -> np.ndarray:
    return Rotation.from_rotvec(phi).as_matrix()


def _reference(R_W_I: np.ndarray, p_W_I: np.ndarray, p_W: np.ndarray) -> np.ndarray:
    """(u1, v1, u2, v2) by 4x4 transforms: T_C_W = (T_W_I T_I_C)^-1."""
    T_W_I = np.eye(4)
    T_W_I[:3, :3], T_W_I[:3, 3] = R_W_I, p_W_I
    T_I_C1 = np.eye(4)
    T_I_C1[:3, :3], T_I_C1[:3, 3] = RIG.R_I_C1, RIG.p_I_C1
    T_C1_C2 = np.eye(4)
    T_C1_C2[:3, :3], T_C1_C2[:3, 3] = RIG.R_C1_C2, RIG.p_C1_C2
    ph = np.append(p_W, 1.0)
    a = np.linalg.inv(T_W_I @ T_I_C1) @ ph
    b = np.linalg.inv(T_W_I @ T_I_C1 @ T_C1_C2) @ ph
    return np.array([a[0] / a[2], a[1] / a[2], b[0] / b[2], b[1] / b[2]])


def _scene(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    R_W_I = _exp(RNG.normal(scale=1.0, size=(n, 3)))
    p_W_I = RNG.normal(scale=2.0, size=(n, 3))
    # a point 1..6 m in front of the left camera
    R_W_C, p_W_C, _, _ = camera_poses(RIG, R_W_I, p_W_I)
    p_C = np.column_stack([RNG.uniform(-1, 1, n), RNG.uniform(-1, 1, n), RNG.uniform(1, 6, n)])
    p_W = p_W_C + np.einsum("nij,nj->ni", R_W_C, p_C)
    return R_W_I, p_W_I, p_W


def test_prediction_matches_homogeneous_transforms() -> None:
    R_W_I, p_W_I, p_W = _scene(20)
    pred = predict(RIG, R_W_I, p_W_I, p_W)
    ref = np.array([_reference(R_W_I[i], p_W_I[i], p_W[i]) for i in range(20)])
    np.testing.assert_allclose(pred.z, ref, atol=1e-12)
    assert np.all(pred.depth1 > 0.9) and np.all(pred.depth2 > 0.8)


def test_jacobians_against_central_differences() -> None:
    n, eps = 15, 1e-6
    R_W_I, p_W_I, p_W = _scene(n)
    pred = predict(RIG, R_W_I, p_W_I, p_W)
    for i in range(n):
        Hn_pose = np.zeros((4, 6))
        Hn_point = np.zeros((4, 3))
        for k in range(3):
            e = np.zeros(3)
            e[k] = eps
            # R_true = R_est @ Exp(dtheta), p_true = p_est + dp
            Hn_pose[:, k] = (_reference(R_W_I[i] @ _exp(e), p_W_I[i], p_W[i]) - _reference(R_W_I[i] @ _exp(-e), p_W_I[i], p_W[i])) / (2 * eps)
            Hn_pose[:, 3 + k] = (_reference(R_W_I[i], p_W_I[i] + e, p_W[i]) - _reference(R_W_I[i], p_W_I[i] - e, p_W[i])) / (2 * eps)
            Hn_point[:, k] = (_reference(R_W_I[i], p_W_I[i], p_W[i] + e) - _reference(R_W_I[i], p_W_I[i], p_W[i] - e)) / (2 * eps)
        np.testing.assert_allclose(pred.H_pose[i], Hn_pose, atol=1e-7)
        np.testing.assert_allclose(pred.H_point[i], Hn_point, atol=1e-7)


def test_left_perturbation_would_not_match() -> None:
    """The side of the perturbation matters: a left one (Exp(dtheta) @ R) gives other columns."""
    R_W_I, p_W_I, p_W = _scene(1)
    pred = predict(RIG, R_W_I, p_W_I, p_W)
    eps = 1e-6
    e = np.array([eps, 0.0, 0.0])
    left = (_reference(_exp(e) @ R_W_I[0], p_W_I[0], p_W[0]) - _reference(_exp(-e) @ R_W_I[0], p_W_I[0], p_W[0])) / (2 * eps)
    assert np.max(np.abs(left - pred.H_pose[0, :, 0])) > 1e-3


def test_camera_poses_chain_extrinsics() -> None:
    R_W_I, p_W_I, _ = _scene(3)
    R1, p1, R2, p2 = camera_poses(RIG, R_W_I, p_W_I)
    for i in range(3):
        np.testing.assert_allclose(R1[i], R_W_I[i] @ RIG.R_I_C1, atol=1e-14)
        np.testing.assert_allclose(p2[i], p_W_I[i] + R_W_I[i] @ (RIG.p_I_C1 + RIG.R_I_C1 @ RIG.p_C1_C2), atol=1e-14)
        np.testing.assert_allclose(R2[i], R_W_I[i] @ RIG.R_I_C1 @ RIG.R_C1_C2, atol=1e-14)
        np.testing.assert_allclose(p1[i], p_W_I[i] + R_W_I[i] @ RIG.p_I_C1, atol=1e-14)
