"""MSCKF update: residual Jacobians, null space, 95 % gate, QR compression, EKF, a small full example."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mavtool.vio.stereo_model import StereoRig
from mavtool.vio.triangulate import triangulate
from mavtool.vio.update import (
    FeatureResidual,
    compress,
    ekf_update,
    feature_residual,
    gate,
    gate_threshold,
    left_null_space,
    mahalanobis,
    project_out_feature,
    stack,
)

RIG = StereoRig(
    R_I_C1=Rotation.from_euler("xyz", [-90, 0, -90], degrees=True).as_matrix(),
    p_I_C1=np.array([0.02, -0.01, 0.005]),
    R_C1_C2=Rotation.from_rotvec([0.002, 0.001, -0.003]).as_matrix(),
    p_C1_C2=np.array([0.05, 0.0, 0.0]),
)
IMU_DIM = 15  # an IMU block before the clones, untouched by the camera


def _exp(phi: np.ndarray) -> np.ndarray:
    return Rotation.from_rotvec(phi).as_matrix()


def _cam_of_imu(R_W_I: np.ndarray, p_W_I: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    R1 = R_W_I @ RIG.R_I_C1
    p1 = p_W_I + R_W_I @ RIG.p_I_C1
    return R1, p1, R1 @ RIG.R_C1_C2, p1 + R1 @ RIG.p_C1_C2


def _observe(R_W_I: np.ndarray, p_W_I: np.ndarray, p_W: np.ndarray) -> np.ndarray:
    """(k, 4) observations of one point from k IMU clones, written here from the frames."""
    R1, p1, R2, p2 = _cam_of_imu(R_W_I, p_W_I)
    a = np.einsum("kji,kj->ki", R1, p_W - p1)
    b = np.einsum("kji,kj->ki", R2, p_W - p2)
    return np.column_stack([a[:, :2] / a[:, 2:], b[:, :2] / b[:, 2:]])


def _window(k: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """IMU clones whose left cameras look at a region around (0, 0, 5)."""
    c = np.column_stack([np.linspace(-0.6, 0.6, k), rng.uniform(-0.2, 0.2, k), rng.uniform(-0.2, 0.2, k)])
    zc = np.array([0.0, 0.0, 5.0]) + rng.normal(scale=0.3, size=(k, 3)) - c
    zc /= np.linalg.norm(zc, axis=1, keepdims=True)
    xc = np.cross(rng.normal(size=(k, 3)), zc)
    xc /= np.linalg.norm(xc, axis=1, keepdims=True)
    R_W_C = np.stack([xc, np.cross(zc, xc), zc], axis=-1)
    R_W_I = R_W_C @ RIG.R_I_C1.T
    return R_W_I, c - np.einsum("kij,j->ki", R_W_I, RIG.p_I_C1)


def _perturb(R: np.ndarray, p: np.ndarray, offsets: np.ndarray, dx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The convention: R <- R Exp(dtheta), p <- p + dp, at each clone's slots."""
    th = np.stack([dx[o:o + 3] for o in offsets])
    dp = np.stack([dx[o + 3:o + 6] for o in offsets])
    return R @ _exp(th), p + dp


def _case(k: int = 5, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    rng = np.random.default_rng(seed)
    R, p = _window(k, rng)
    offsets = IMU_DIM + 6 * np.arange(k)
    return R, p, offsets, IMU_DIM + 6 * k


def test_feature_jacobians_against_central_differences() -> None:
    R, p, offsets, dim = _case()
    clone = np.array([0, 2, 3, 4])
    p_W = np.array([0.2, -0.1, 4.5])
    z = _observe(R[clone], p[clone], p_W) + 1e-3
    res = feature_residual(RIG, R, p, offsets, dim, p_W, z, clone)
    eps = 1e-6

    def r_of(dx: np.ndarray, dpf: np.ndarray) -> np.ndarray:
        Rp, pp = _perturb(R, p, offsets, dx)
        return (z - _observe(Rp[clone], pp[clone], p_W + dpf)).ravel()

    np.testing.assert_allclose(res.r, r_of(np.zeros(dim), np.zeros(3)), atol=1e-14)
    Hx = np.zeros((16, dim))
    for j in range(dim):
        e = np.zeros(dim)
        e[j] = eps
        Hx[:, j] = (r_of(e, np.zeros(3)) - r_of(-e, np.zeros(3))) / (2 * eps)
    Hf = np.column_stack([(r_of(np.zeros(dim), e) - r_of(np.zeros(dim), -e)) / (2 * eps) for e in np.eye(3) * eps])
    # r = z - h: the residual Jacobians are minus the measurement Jacobians
    np.testing.assert_allclose(-res.H_x, Hx, atol=1e-7)
    np.testing.assert_allclose(-res.H_f, Hf, atol=1e-7)
    assert not res.H_x[:, :IMU_DIM].any() and not res.H_x[:, offsets[1]:offsets[1] + 6].any()


def test_null_space_is_orthonormal_and_annihilates_the_point() -> None:
    R, p, offsets, dim = _case(6, seed=1)
    clone = np.arange(6)
    p_W = np.array([0.1, 0.3, 5.2])
    res = feature_residual(RIG, R, p, offsets, dim, p_W, _observe(R, p, p_W), clone)
    A = left_null_space(res.H_f)
    assert A.shape == (24, 21)
    assert np.max(np.abs(A.T @ res.H_f)) < 1e-10
    np.testing.assert_allclose(A.T @ A, np.eye(21), atol=1e-12)
    r_o, H_o = project_out_feature(res)
    np.testing.assert_allclose(H_o, A.T @ res.H_x, atol=1e-15)
    # a point error moves r along H_f only (to first order): r_o does not see it
    res2 = feature_residual(RIG, R, p, offsets, dim, p_W + np.array([1e-5, -2e-5, 3e-5]), _observe(R, p, p_W), clone)
    assert np.max(np.abs(A.T @ res2.r - r_o)) < 1e-9
    assert np.max(np.abs(res2.r - res.r)) > 1e-7


@pytest.mark.parametrize(("dof", "value"), [(1, 3.841458820694124), (5, 11.070497693516351), (10, 18.307038053275146), (21, 32.670573340917308)])
def test_gate_is_the_95_percent_quantile(dof: int, value: float) -> None:
    """Tabulated chi-square 95 % points (not the 5 % ones: 0.00393, 1.1455, 3.9403, 11.591)."""
    assert gate_threshold(dof) == pytest.approx(value, rel=1e-12)


def test_gate_accepts_95_percent_of_consistent_residuals() -> None:
    rng = np.random.default_rng(2024)
    d, n, trials, sigma = 7, 12, 4000, 0.01
    H = rng.normal(size=(d, n))
    L = rng.normal(scale=0.05, size=(n, n))
    P = L @ L.T + 1e-4 * np.eye(n)
    x = rng.multivariate_normal(np.zeros(n), P, size=trials)
    r = x @ H.T + rng.normal(scale=sigma, size=(trials, d))
    acc = np.array([gate(ri, H, P, sigma) for ri in r])
    half = 3.3 * np.sqrt(0.95 * 0.05 / trials)  # ~1e-3 two-sided binomial bound
    assert abs(acc.mean() - 0.95) <= half
    # the boundary: a residual exactly at the threshold passes, a bit beyond fails
    S = H @ P @ H.T + sigma**2 * np.eye(d)
    u = rng.normal(size=d)
    u *= np.sqrt(gate_threshold(d) / (u @ np.linalg.solve(S, u)))
    assert mahalanobis(u, H, P, sigma) == pytest.approx(gate_threshold(d), rel=1e-10)
    assert gate(u * (1 - 1e-6), H, P, sigma) and not gate(u * (1 + 1e-6), H, P, sigma)


def test_ekf_update_equals_information_form() -> None:
    rng = np.random.default_rng(4)
    n, d, sigma = 9, 6, 0.05
    L = rng.normal(size=(n, n))
    P = L @ L.T + np.eye(n)
    H = rng.normal(size=(d, n))
    r = rng.normal(size=d)
    dx, P_new = ekf_update(P, r, H, sigma)
    P_ref = np.linalg.inv(np.linalg.inv(P) + H.T @ H / sigma**2)
    np.testing.assert_allclose(P_new, P_ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(dx, P_ref @ H.T @ r / sigma**2, rtol=1e-9, atol=1e-12)
    assert np.array_equal(P_new, P_new.T)


def test_qr_compression_preserves_the_update() -> None:
    rng = np.random.default_rng(5)
    dim, rows, sigma = 30, 80, 0.003
    H = rng.normal(size=(rows, dim))
    H[:, :IMU_DIM] = 0.0  # the columns a camera never sees
    r = rng.normal(scale=0.01, size=rows)
    L = rng.normal(scale=0.1, size=(dim, dim))
    P = L @ L.T + 1e-3 * np.eye(dim)
    r_n, T_H = compress(r, H)
    assert T_H.shape == (dim, dim) and np.allclose(np.tril(T_H, -1), 0.0)
    dx0, P0 = ekf_update(P, r, H, sigma)
    dx1, P1 = ekf_update(P, r_n, T_H, sigma)
    np.testing.assert_allclose(dx1, dx0, atol=1e-9)
    np.testing.assert_allclose(P1, P0, atol=1e-9)
    r2, H2 = compress(r[:20], H[:20])
    assert np.array_equal(r2, r[:20])
    assert H2.shape == (20, dim)


def test_stack_concatenates_rows() -> None:
    a = (np.ones(3), np.ones((3, 4)))
    b = (2 * np.ones(5), 2 * np.ones((5, 4)))
    r, H = stack([a, b])
    assert r.shape == (8,) and H.shape == (8, 4)
    assert r[3] == 2 and H[2, 0] == 1


def _full_example(eps: float, seed: int = 6) -> tuple[np.ndarray, np.ndarray, int]:
    """True window, estimate off by a known error of size ``eps``, exact stereo observations."""
    rng = np.random.default_rng(seed)
    k = 5
    R_t, p_t, offsets, dim = _case(k, seed)
    dx_true = np.zeros(dim)
    dx_true[offsets[1]:] = rng.normal(scale=eps, size=6 * (k - 1))  # clone 0 holds the gauge
    # R_true = R_est Exp(dtheta) -> R_est = R_true Exp(-dtheta); p_est = p_true - dp
    R_e, p_e = _perturb(R_t, p_t, offsets, -dx_true)
    prior = np.full(dim, 1e-2**2)
    prior[offsets[0]:offsets[0] + 6] = 1e-14
    P = np.diag(prior)
    sigma = 1e-7
    parts = []
    pts = rng.uniform(-2, 2, (60, 3)) + np.array([0.0, 0.0, 5.0])
    for p_W in pts:
        z = _observe(R_t, p_t, p_W)
        R1, p1, _, _ = _cam_of_imu(R_e, p_e)
        p_hat, status = triangulate(R1, p1, RIG.R_C1_C2, RIG.p_C1_C2, z)
        assert status == "ok"
        res = feature_residual(RIG, R_e, p_e, offsets, dim, p_hat, z, np.arange(k))
        r_o, H_o = project_out_feature(res)
        parts.append((r_o, H_o))
    r, H = compress(*stack(parts))
    assert H.shape == (dim, dim)
    dx, P_new = ekf_update(P, r, H, sigma)
    assert np.all(np.diag(P_new) <= prior + 1e-18)
    return dx, dx_true, dim


def test_full_example_recovers_a_known_state_error() -> None:
    """Noise-free data: dx -> the true error, the residual error being second order in it."""
    errs = []
    for eps in (1e-3, 1e-4, 1e-5):
        dx, dx_true, _ = _full_example(eps)
        assert np.max(np.abs(dx[:IMU_DIM])) == 0.0
        errs.append(np.max(np.abs(dx - dx_true)) / np.max(np.abs(dx_true)))
    assert errs[0] < 0.02
    assert errs[1] < 0.15 * errs[0] and errs[2] < 0.15 * errs[1]
    assert errs[2] < 2e-4


def test_feature_residual_rows_follow_observations() -> None:
    R, p, offsets, dim = _case()
    p_W = np.array([0.0, 0.0, 5.0])
    clone = np.array([3, 1])
    z = _observe(R[clone], p[clone], p_W)
    res = feature_residual(RIG, R, p, offsets, dim, p_W, z, clone)
    assert isinstance(res, FeatureResidual) and res.H_x.shape == (8, dim)
    assert res.H_x[:4, offsets[3]:offsets[3] + 6].any() and not res.H_x[:4, offsets[1]:offsets[1] + 6].any()
    assert res.H_x[4:, offsets[1]:offsets[1] + 6].any()
    np.testing.assert_allclose(res.r, 0.0, atol=1e-14)


def test_batched_projection_matches_feature_by_feature() -> None:
    """project_features (padded, batched QR) carries the same information as project_out_feature:
    equal H^T H, H^T r and r^T r per feature (the null-space basis itself is not unique), and
    gate_features decides as the per-feature Mahalanobis distance does."""
    from mavtool.vio.update import feature_distances, gate_features, project_features

    rng = np.random.default_rng(11)
    K = 6
    R_W_I, p_W_I = _window(K, rng)
    pts = np.array([0.0, 0.0, 5.0]) + rng.normal(scale=0.8, size=(5, 3))
    seen = rng.random((5, K)) < 0.7
    seen[:, :2] = True
    z = np.stack([_observe(R_W_I, p_W_I, p) for p in pts]) + rng.normal(scale=1e-3, size=(5, K, 4))
    # linearisation points slightly away from the estimates (first estimates)
    R_lin = np.stack([R @ _exp(rng.normal(scale=1e-3, size=3)) for R in R_W_I])
    p_lin = p_W_I + rng.normal(scale=1e-3, size=(K, 3))
    batched = project_features(RIG, R_lin, p_lin, R_W_I, p_W_I, pts, z, seen)
    dim = 6 * K
    offsets = np.arange(K, dtype=np.int64) * 6
    P = np.diag(rng.uniform(1e-5, 1e-3, dim))
    sigma = 2e-3
    for f in range(5):
        c = np.flatnonzero(seen[f])
        est = feature_residual(RIG, R_W_I, p_W_I, offsets, dim, pts[f], z[f, c], c)
        lin = feature_residual(RIG, R_lin, p_lin, offsets, dim, pts[f], z[f, c], c)
        r_o, H_o = project_out_feature(FeatureResidual(est.r, lin.H_x, lin.H_f))
        r_b, H_b = batched.r[f], batched.H[f]
        assert batched.dof[f] == 4 * c.size - 3 == r_o.size
        assert np.allclose(H_b.T @ H_b, H_o.T @ H_o, atol=1e-9)
        assert np.allclose(H_b.T @ r_b, H_o.T @ r_o, atol=1e-9)
        assert np.isclose(r_b @ r_b, r_o @ r_o, rtol=1e-9)
        d2 = mahalanobis(r_o, H_o, P, sigma)
        assert np.isclose(feature_distances(batched, P, sigma)[f], d2, rtol=1e-8)
    # the gate: each feature against the 95 % quantile of its own dof
    d2 = feature_distances(batched, P, sigma)
    for scale in (0.5, 1.0, 2.0):
        expected = d2 * scale**2 <= np.array([gate_threshold(int(k)) for k in batched.dof])
        scaled = dataclasses.replace(batched, r=batched.r * scale)
        assert np.array_equal(gate_features(scaled, P, sigma), expected)
