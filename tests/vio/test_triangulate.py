"""Triangulation: exact points from exact stereo observations, noise within its covariance, rejections."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from mavtool.errors import ParamError
from mavtool.vio.triangulate import (
    BEHIND,
    LARGE_RESIDUAL,
    LOW_PARALLAX,
    OK,
    TOO_FEW,
    TriangulationParams,
    triangulate,
    triangulate_batch,
)

R_C1_C2 = Rotation.from_rotvec([0.002, -0.003, 0.001]).as_matrix()
p_C1_C2 = np.array([0.05, 0.0005, 0.0])


def _look_at(centres: np.ndarray, target: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Left-camera rotations R_W_C (k, 3, 3) whose optical axis z points at ``target``."""
    zc = target - centres
    zc /= np.linalg.norm(zc, axis=1, keepdims=True)
    up = rng.normal(size=centres.shape)
    xc = np.cross(up, zc)
    xc /= np.linalg.norm(xc, axis=1, keepdims=True)
    yc = np.cross(zc, xc)
    return np.stack([xc, yc, zc], axis=-1)


def _observe(R_W_C: np.ndarray, p_W_C: np.ndarray, p_W: np.ndarray) -> np.ndarray:
    """(u1, v1, u2, v2) per camera, written from p_C = R^T (p_W - c)."""
    a = np.einsum("kji,kj->ki", R_W_C, p_W - p_W_C)
    b = (a - p_C1_C2) @ R_C1_C2  # R_C1_C2^T (a - t), row-wise
    return np.column_stack([a[:, :2] / a[:, 2:], b[:, :2] / b[:, 2:]])


@pytest.mark.parametrize("m", [3, 5, 10])
def test_exact_points_from_random_clones(m: int) -> None:
    rng = np.random.default_rng(m)
    for _ in range(10):
        p_W = rng.uniform(-1, 1, 3) + np.array([0.0, 0.0, 5.0])
        centres = rng.uniform(-1.0, 1.0, (m, 3))
        R = _look_at(centres, p_W + rng.normal(scale=0.5, size=3), rng)
        z = _observe(R, centres, p_W)
        p_est, status = triangulate(R, centres, R_C1_C2, p_C1_C2, z)
        assert status == OK
        np.testing.assert_allclose(p_est, p_W, atol=1e-8)


def test_batch_with_masks_matches_truth() -> None:
    rng = np.random.default_rng(11)
    k, n = 10, 40
    centres = rng.uniform(-1.0, 1.0, (k, 3))
    R = _look_at(centres, np.array([0.0, 0.0, 6.0]), rng)
    pts = rng.uniform(-1.5, 1.5, (n, 3)) + np.array([0.0, 0.0, 6.0])
    z = np.stack([_observe(R, centres, p) for p in pts])
    seen = rng.random((n, k)) < 0.5
    seen[:, rng.integers(0, k)] = True
    z[~seen] = 123.0  # not seen: must be ignored
    res = triangulate_batch(R, centres, R_C1_C2, p_C1_C2, z, seen)
    assert res.ok.all(), res.status
    np.testing.assert_allclose(res.p_W, pts, atol=1e-8)
    np.testing.assert_array_equal(res.anchor, np.argmax(seen, axis=1))


def test_noisy_error_within_its_covariance() -> None:
    """Monte Carlo: NEES of the error against sigma^2 (J^T J)^-1 (J by central differences) ~ chi2(3)."""
    rng = np.random.default_rng(3)
    m, trials, sigma = 4, 400, 1e-3
    p_W = np.array([0.3, -0.2, 4.0])
    centres = rng.uniform(-0.5, 0.5, (m, 3))
    R = _look_at(centres, p_W, rng)
    z0 = _observe(R, centres, p_W)
    J = np.zeros((4 * m, 3))
    for i in range(3):
        e = np.zeros(3)
        e[i] = 1e-6
        J[:, i] = (_observe(R, centres, p_W + e) - _observe(R, centres, p_W - e)).ravel() / 2e-6
    cov = sigma**2 * np.linalg.inv(J.T @ J)
    z = z0[None] + rng.normal(scale=sigma, size=(trials, m, 4))
    res = triangulate_batch(R, centres, R_C1_C2, p_C1_C2, z, np.ones((trials, m), bool))
    assert res.ok.all()
    err = res.p_W - p_W
    nees = np.einsum("ni,ij,nj->n", err, np.linalg.inv(cov), err)
    lo, hi = chi2.ppf(0.005, 3 * trials) / trials, chi2.ppf(0.995, 3 * trials) / trials
    assert lo <= nees.mean() <= hi
    assert np.all(res.rms < 3 * sigma)
    # the estimate minimises the reprojection error: no small step lowers it
    for i in range(20):
        cost = np.sum((_observe(R, centres, res.p_W[i]) - z[i]) ** 2)
        for step in np.vstack([np.eye(3), -np.eye(3)]) * 1e-4:
            assert np.sum((_observe(R, centres, res.p_W[i] + step) - z[i]) ** 2) >= cost


def _rig_looking_forward(m: int) -> tuple[np.ndarray, np.ndarray]:
    centres = np.column_stack([np.linspace(-0.3, 0.3, m), np.zeros(m), np.zeros(m)])
    return np.repeat(np.eye(3)[None], m, axis=0), centres


def test_point_behind_the_cameras_is_rejected() -> None:
    R, centres = _rig_looking_forward(4)
    p_W = np.array([0.1, 0.2, -4.0])
    p_est, status = triangulate(R, centres, R_C1_C2, p_C1_C2, _observe(R, centres, p_W))
    assert status == BEHIND
    assert np.isnan(p_est).all()


def test_far_point_has_no_parallax() -> None:
    R, centres = _rig_looking_forward(3)
    p_W = np.array([10.0, 5.0, 3000.0])
    _, status = triangulate(R, centres, R_C1_C2, p_C1_C2, _observe(R, centres, p_W))
    assert status == LOW_PARALLAX
    # the same point 3 m away is fine
    _, status = triangulate(R, centres, R_C1_C2, p_C1_C2, _observe(R, centres, p_W / 1000.0))
    assert status == OK


def test_pure_rotation_with_tiny_baseline_has_no_parallax() -> None:
    """Clones rotating about one centre, a 1 mm stereo baseline: parallax 0.25 mrad < 10 mrad."""
    rng = np.random.default_rng(5)
    p_W = np.array([0.0, 0.0, 4.0])
    centres = np.zeros((5, 3))
    R = _look_at(centres + 1e-9, p_W + rng.normal(scale=0.3, size=3), rng)
    t_small = np.array([0.001, 0.0, 0.0])
    a = np.einsum("kji,kj->ki", R, p_W - centres)
    b = (a - t_small) @ R_C1_C2
    z = np.column_stack([a[:, :2] / a[:, 2:], b[:, :2] / b[:, 2:]])
    _, status = triangulate(R, centres, R_C1_C2, t_small, z)
    assert status == LOW_PARALLAX


def test_outlier_gives_large_residual_and_empty_gives_too_few() -> None:
    R, centres = _rig_looking_forward(4)
    p_W = np.array([0.1, 0.2, 3.0])
    z = _observe(R, centres, p_W)
    z[2, :2] += 0.05
    _, status = triangulate(R, centres, R_C1_C2, p_C1_C2, z)
    assert status == LARGE_RESIDUAL
    res = triangulate_batch(R, centres, R_C1_C2, p_C1_C2, z[None], np.zeros((1, 4), bool))
    assert res.status == (TOO_FEW,) and not res.ok[0]


def test_params_are_checked() -> None:
    with pytest.raises(ParamError, match="min_parallax"):
        TriangulationParams(min_parallax=0.0)
    with pytest.raises(ParamError, match="max_iter"):
        TriangulationParams(max_iter=0)


def test_bad_features_do_not_spoil_a_batch() -> None:
    R, centres = _rig_looking_forward(4)
    good = np.array([0.2, -0.1, 3.0])
    z = np.stack([_observe(R, centres, good), _observe(R, centres, np.array([0.0, 0.0, -3.0])), np.zeros((4, 4))])
    seen = np.ones((3, 4), bool)
    seen[2] = False
    res = triangulate_batch(R, centres, R_C1_C2, p_C1_C2, z, seen)
    assert res.status == (OK, BEHIND, TOO_FEW)
    np.testing.assert_allclose(res.p_W[0], good, atol=1e-8)
