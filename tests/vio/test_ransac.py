"""Two-point RANSAC with the gyro rotation: exact inliers, planted outliers rejected."""

from __future__ import annotations

import numpy as np

from mavtool.lie import so3_exp
from mavtool.vio.ransac import two_point_ransac

F = 212.0  # focal, px


def _scene(n: int, t: np.ndarray, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    p1 = np.stack([rng.uniform(-2, 2, n), rng.uniform(-1.5, 1.5, n), rng.uniform(2, 8, n)], axis=1)
    R = so3_exp(np.array([0.03, -0.05, 0.02]))
    p2 = p1 @ R.T + t
    return p1[:, :2] / p1[:, 2:], p2[:, :2] / p2[:, 2:], R


def test_clean_data_all_inliers() -> None:
    x1, x2, R = _scene(150, np.array([0.1, -0.02, 0.05]))
    assert two_point_ransac(x1, x2, R, 1.0 / F).all()


def test_pure_rotation_all_inliers() -> None:
    x1, x2, R = _scene(100, np.zeros(3))
    assert two_point_ransac(x1, x2, R, 1.0 / F).all()


def test_planted_outliers_rejected() -> None:
    x1, x2, R = _scene(200, np.array([0.08, 0.01, 0.03]), seed=2)
    rng = np.random.default_rng(7)
    bad = rng.choice(200, 40, replace=False)
    ang = rng.uniform(0, 2 * np.pi, 40)
    r = rng.uniform(10, 30, 40) / F
    x2 = x2.copy()
    x2[bad] += np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
    mask = two_point_ransac(x1, x2, R, 1.0 / F, iterations=200, seed=0)
    good = np.setdiff1d(np.arange(200), bad)
    assert mask[good].all()
    assert (~mask[bad]).mean() >= 0.95


def test_wrong_rotation_prior_rejects_points() -> None:
    # the gyro prior is used: a rotation 3 deg off leaves far fewer points consistent
    x1, x2, R = _scene(150, np.array([0.1, -0.02, 0.05]))
    wrong = R @ so3_exp(np.array([0.0, 0.0, np.deg2rad(3.0)]))
    assert two_point_ransac(x1, x2, wrong, 1.0 / F).mean() < 0.5


def test_same_seed_same_mask() -> None:
    x1, x2, R = _scene(80, np.array([0.05, 0.0, 0.0]))
    x2 = x2 + np.random.default_rng(3).normal(0, 3 / F, x2.shape)
    a = two_point_ransac(x1, x2, R, 1.0 / F, seed=5)
    b = two_point_ransac(x1, x2, R, 1.0 / F, seed=5)
    assert (a == b).all()
