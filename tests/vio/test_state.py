"""Error-state convention, clone augmentation and marginalisation (mavtool.vio.state)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from mavtool.vio.state import ImuState, augment, boxminus, boxplus, clone_jacobian, clone_of, remove_clones


def _state(rng: np.random.Generator) -> ImuState:
    R = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    return ImuState(1.5, R, rng.normal(size=3) * 0.01, rng.normal(size=3), rng.normal(size=3) * 0.1, rng.normal(size=3))


def test_boxplus_is_right_perturbation_and_round_trips() -> None:
    rng = np.random.default_rng(0)
    x = _state(rng)
    dx = rng.normal(size=15) * 0.3
    y = boxplus(x, dx)
    # right (local) perturbation written with scipy: R_true = R @ Exp(dtheta)
    np.testing.assert_allclose(y.R, x.R @ Rotation.from_rotvec(dx[0:3]).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(y.p, x.p + dx[12:15], atol=1e-15)
    np.testing.assert_allclose(y.v, x.v + dx[6:9], atol=1e-15)
    np.testing.assert_allclose(boxminus(y, x), dx, atol=1e-12)
    np.testing.assert_allclose(boxminus(boxplus(x, boxminus(y, x)), y), np.zeros(15), atol=1e-12)


def test_clone_jacobian_against_numerical_differentiation() -> None:
    rng = np.random.default_rng(1)
    x = _state(rng)
    n = 15 + 12  # two clones already in the state
    J = clone_jacobian(n)
    eps = 1e-6
    Jn = np.zeros((6, n))
    c0 = clone_of(x)
    for j in range(15):
        e = np.zeros(15)
        e[j] = eps
        cp, cm = clone_of(boxplus(x, e)), clone_of(boxplus(x, -e))
        rot = (Rotation.from_matrix(c0.R.T @ cp.R).as_rotvec() - Rotation.from_matrix(c0.R.T @ cm.R).as_rotvec()) / (2 * eps)
        Jn[0:3, j] = rot
        Jn[3:6, j] = (cp.p - cm.p) / (2 * eps)
    np.testing.assert_allclose(J, Jn, atol=1e-8)


def test_augment_then_remove_restores_the_covariance() -> None:
    rng = np.random.default_rng(2)
    A = rng.normal(size=(21, 21))
    P = A @ A.T
    Pa = augment(P)
    assert Pa.shape == (27, 27)
    # new clone = (theta, p) of the IMU: its block and cross terms are copies of those rows
    idx = [0, 1, 2, 12, 13, 14]
    np.testing.assert_allclose(Pa[21:, 21:], P[np.ix_(idx, idx)], atol=1e-12)
    np.testing.assert_allclose(Pa[21:, :21], P[idx, :], atol=1e-12)
    np.testing.assert_allclose(remove_clones(Pa, [1]), P, atol=1e-12)
    # dropping the first clone keeps the IMU block and the new clone
    keep = list(range(15)) + list(range(21, 27))
    np.testing.assert_allclose(remove_clones(Pa, [0]), Pa[np.ix_(keep, keep)], atol=0)
