"""SO(3)/SE(3) exp/log and on-manifold averaging (mavtool.lie), against closed forms and scipy."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mavtool.geometry import rotation_angle, se3, se3_inverse
from mavtool.lie import blend, online_estimates, se3_exp, se3_log, se3_mean, so3_exp, so3_log, so3_mean


def _rotvecs(rng: np.random.Generator, n: int) -> np.ndarray:
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = np.concatenate([rng.uniform(0, np.pi - 1e-6, n - 4), [0.0, 1e-9, 1e-5, np.pi - 1e-5]])
    return axis * angle[:, None]


def test_so3_exp_log_match_scipy_and_round_trip() -> None:
    rng = np.random.default_rng(1)
    phi = _rotvecs(rng, 200)
    R = so3_exp(phi)
    np.testing.assert_allclose(R, Rotation.from_rotvec(phi).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(so3_log(R), phi, atol=1e-7)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)


def test_so3_log_at_pi() -> None:
    for axis in (np.array([1.0, 0, 0]), np.array([0, 1.0, 1.0]) / np.sqrt(2), np.array([1.0, -2.0, 3.0]) / np.sqrt(14)):
        R = Rotation.from_rotvec(np.pi * axis).as_matrix()
        phi = so3_log(R[None])[0]
        assert np.linalg.norm(phi) == pytest.approx(np.pi, abs=1e-9)
        np.testing.assert_allclose(so3_exp(phi), R, atol=1e-9)


def test_se3_exp_log_round_trip_and_closed_form() -> None:
    rng = np.random.default_rng(2)
    xi = np.concatenate([rng.normal(size=(100, 3)), _rotvecs(rng, 100) * 0.9], axis=1)
    T = se3_exp(xi)
    np.testing.assert_allclose(se3_log(T), xi, atol=1e-7)
    # pure translation and screw about z: closed forms
    np.testing.assert_allclose(se3_exp(np.array([1.0, 2.0, 3.0, 0, 0, 0]))[:3, 3], [1, 2, 3])
    th = np.pi / 2  # rotate 90 deg about z while moving rho = (1, 0, 0): t = V rho = (sin/th, (1-cos)/th, 0)
    T1 = se3_exp(np.array([1.0, 0, 0, 0, 0, th]))
    np.testing.assert_allclose(T1[:3, 3], [np.sin(th) / th, (1 - np.cos(th)) / th, 0], atol=1e-12)


def test_so3_mean_recovers_centre_and_rejects_outliers() -> None:
    rng = np.random.default_rng(3)
    R0 = Rotation.from_rotvec([0.3, -1.2, 2.0]).as_matrix()
    noise = rng.normal(scale=np.deg2rad(1.0), size=(400, 3))
    R = R0 @ so3_exp(noise)
    R[:40] = R0 @ so3_exp(rng.normal(scale=1.0, size=(40, 3)))  # 10 % gross outliers
    m = so3_mean(R)
    err = np.rad2deg(rotation_angle(R0.T @ m.mean))
    assert err < 0.2  # 1 deg noise / sqrt(360) ~ 0.05 deg per axis
    plain = so3_mean(R, huber_k=None)
    assert np.rad2deg(rotation_angle(R0.T @ plain.mean)) > err
    assert m.weights[:40].mean() < 0.5 * m.weights[40:].mean()


def test_se3_mean_and_covariance_scale() -> None:
    rng = np.random.default_rng(4)
    T0 = se3(Rotation.from_rotvec([0.1, 0.2, -0.3]).as_matrix(), np.array([0.05, -0.02, 0.1]))
    n, s_t, s_r = 2000, 0.002, np.deg2rad(0.5)
    T = np.empty((n, 4, 4))
    T[:] = T0
    T[:, :3, :3] = T0[:3, :3] @ so3_exp(rng.normal(scale=s_r, size=(n, 3)))
    T[:, :3, 3] += rng.normal(scale=s_t, size=(n, 3))
    m = se3_mean(T, huber_k=None)
    np.testing.assert_allclose(m.mean[:3, 3], T0[:3, 3], atol=4 * s_t / np.sqrt(n))
    # covariance of the mean = sigma^2 / n per axis
    np.testing.assert_allclose(np.sqrt(np.diag(m.cov)[:3]), s_t / np.sqrt(n), rtol=0.1)
    np.testing.assert_allclose(np.sqrt(np.diag(m.cov)[3:]), s_r / np.sqrt(n), rtol=0.1)
    assert np.allclose(m.mean[:3, :3] @ m.mean[:3, :3].T, np.eye(3), atol=1e-12)


def test_blend_stays_rigid_and_is_geodesic() -> None:
    T_a = np.eye(4)
    T_b = se3(Rotation.from_rotvec([0, 0, 2.0]).as_matrix(), np.array([1.0, 0, 0]))
    T_h = blend(T_a, T_b, 0.25)
    assert np.rad2deg(rotation_angle(T_h[:3, :3])) == pytest.approx(np.rad2deg(0.5))
    np.testing.assert_allclose(T_h[:3, 3], [0.25, 0, 0])
    # the matrix blend of the thesis's Eq. A-5 is no rotation; ours is
    M = 0.75 * T_a + 0.25 * T_b
    assert abs(np.linalg.det(M[:3, :3]) - 1) > 0.05
    assert np.linalg.det(T_h[:3, :3]) == pytest.approx(1.0)


def test_online_estimate_converges_geometrically() -> None:
    T_true = se3(Rotation.from_rotvec([0.2, 0.1, 0.4]).as_matrix(), np.array([0.0, 0.05, -0.06]))
    T = np.broadcast_to(T_true, (300, 4, 4)).copy()
    est = online_estimates(T, 0.01, T0=np.eye(4))
    # error after k updates is (1 - alpha)^(k+1) of the start error, for translation and angle
    k = 299
    err_t = np.linalg.norm(est[k, :3, 3] - T_true[:3, 3])
    assert err_t == pytest.approx(0.99 ** (k + 1) * np.linalg.norm(T_true[:3, 3]), rel=1e-9)
    ang = rotation_angle(se3_inverse(T_true)[:3, :3] @ est[k, :3, :3])
    assert ang == pytest.approx(0.99 ** (k + 1) * rotation_angle(T_true[:3, :3]), rel=1e-6)
