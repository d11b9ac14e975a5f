"""MSCKF measurement update: feature residuals, left-null-space projection, gating, QR, EKF.

Error state: a vector of dimension ``dim``; clone c occupies the six slots
``offset[c] .. offset[c] + 5`` ordered ``(dtheta, dp)`` with ``R_true = R_est @ so3_exp(dtheta)``
and ``p_true = p_est + dp`` (docs/methods.md §9, :mod:`mavtool.vio.stereo_model`).
Measurement noise is white, ``sigma`` (normalised image coordinates) on every coordinate.

For one feature with estimate ``p_W`` the stacked residual ``r = z - h(x, p_W)`` is linearised
as ``r = H_x dx + H_f dp_f + n``; ``A`` (orthonormal basis of the left null space of ``H_f``)
removes the point: ``r_o = A^T r = A^T H_x dx + A^T n`` with noise still ``sigma^2 I``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import cho_factor, cho_solve
from scipy.stats import chi2

from mavtool.geometry import FloatArray
from mavtool.vio.stereo_model import StereoRig, predict

GATE_PROBABILITY = 0.95


@dataclass(frozen=True)
class FeatureResidual:
    """Linearised residual of one feature: ``r`` (4m,), ``H_x`` (4m, dim), ``H_f`` (4m, 3)."""

    r: FloatArray
    H_x: FloatArray
    H_f: FloatArray


def feature_residual(
    rig: StereoRig,
    R_W_I: FloatArray,
    p_W_I: FloatArray,
    offsets: NDArray[np.int64],
    dim: int,
    p_W: FloatArray,
    z: FloatArray,
    clone: NDArray[np.int64],
) -> FeatureResidual:
    """Residual and Jacobians of one feature.

    ``R_W_I`` (K, 3, 3), ``p_W_I`` (K, 3) [m] the window's clone IMU poses; ``offsets`` (K,) each
    clone's first error-state slot; ``dim`` the error-state dimension; ``p_W`` (3,) [m] the
    triangulated point; ``z`` (m, 4) its observations ``(u1, v1, u2, v2)`` made by the clones
    ``clone`` (m,). Rows are ordered observation by observation, (u1, v1, u2, v2) each.
    """
    clone = np.asarray(clone, dtype=np.int64)
    m = len(clone)
    pred = predict(rig, np.asarray(R_W_I)[clone], np.asarray(p_W_I)[clone], np.broadcast_to(p_W, (m, 3)))
    r = (np.asarray(z, dtype=np.float64) - pred.z).reshape(-1)
    H_x = np.zeros((4 * m, dim))
    rows = np.arange(4 * m).reshape(m, 4)[:, :, None]
    cols = (np.asarray(offsets, dtype=np.int64)[clone][:, None] + np.arange(6))[:, None, :]
    H_x[rows, cols] = pred.H_pose
    return FeatureResidual(r=r, H_x=H_x, H_f=pred.H_point.reshape(-1, 3))


def left_null_space(H_f: FloatArray) -> FloatArray:
    """Orthonormal basis ``A`` (n, n - rank) of the left null space of ``H_f`` (n, k), full QR.

    ``A^T H_f = 0`` and ``A^T A = I``; ``H_f`` is taken to have full column rank (a triangulated
    point with parallax).
    """
    H_f = np.asarray(H_f, dtype=np.float64)
    Q, _ = np.linalg.qr(H_f, mode="complete")
    return Q[:, H_f.shape[1]:]


def project_out_feature(res: FeatureResidual) -> tuple[FloatArray, FloatArray]:
    """``(r_o, H_o) = (A^T r, A^T H_x)``: the residual freed of the point error (4m - 3 rows)."""
    A = left_null_space(res.H_f)
    return A.T @ res.r, A.T @ res.H_x


def gate_threshold(dof: int, probability: float = GATE_PROBABILITY) -> float:
    """The chi-square gate: the ``probability`` quantile (95 %, not 5 %) with ``dof`` degrees of freedom."""
    return float(chi2.ppf(probability, dof))


def mahalanobis(r: FloatArray, H: FloatArray, P: FloatArray, sigma: float) -> float:
    """``r^T (H P H^T + sigma^2 I)^-1 r``."""
    S = H @ P @ H.T + sigma**2 * np.eye(len(r))
    return float(r @ cho_solve(cho_factor(S), r))


def gate(r: FloatArray, H: FloatArray, P: FloatArray, sigma: float, probability: float = GATE_PROBABILITY) -> bool:
    """True when the residual is consistent: Mahalanobis distance <= the chi-square quantile (dof = rows)."""
    return mahalanobis(r, H, P, sigma) <= gate_threshold(len(r), probability)


def stack(parts: Sequence[tuple[FloatArray, FloatArray]]) -> tuple[FloatArray, FloatArray]:
    """Stack several features' ``(r_o, H_o)`` into one residual and one Jacobian."""
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts], axis=0)


def compress(r: FloatArray, H: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Thin-QR compression ``H = Q1 T_H`` -> ``(Q1^T r, T_H)`` when H has more rows than columns.

    Q1 has orthonormal columns, so the compressed noise is still ``sigma^2 I`` and the EKF
    update is unchanged; with fewer rows than columns ``(r, H)`` comes back as it is.
    """
    if H.shape[0] <= H.shape[1]:
        return r, H
    n = H.shape[1]
    # the triangular factor of [H r] holds T_H and Q1^T r: no need to form Q1
    R_aug: FloatArray = np.linalg.qr(np.concatenate([H, r[:, None]], axis=1), mode="r")  # type: ignore[assignment]
    return R_aug[:n, n].copy(), R_aug[:n, :n].copy()


def ekf_update(P: FloatArray, r: FloatArray, H: FloatArray, sigma: float) -> tuple[FloatArray, FloatArray]:
    """EKF update with noise ``sigma^2 I`` -> ``(dx, P_new)``.

    ``S = H P H^T + sigma^2 I``, ``K = P H^T S^-1``, ``dx = K r``, Joseph form
    ``P_new = (I - K H) P (I - K H)^T + sigma^2 K K^T``, symmetrised.
    """
    P = np.asarray(P, dtype=np.float64)
    S = H @ P @ H.T + sigma**2 * np.eye(len(r))
    K = cho_solve(cho_factor(S), H @ P).T
    dx = K @ r
    IKH = np.eye(len(P)) - K @ H
    P_new = IKH @ P @ IKH.T + sigma**2 * (K @ K.T)
    return dx, 0.5 * (P_new + P_new.T)


@dataclass(frozen=True)
class ProjectedFeatures:
    """N features freed of their point errors, padded to the K clones of the window.

    ``r`` (N, 4K - 3) and ``H`` (N, 4K - 3, 6K) (columns: the clones' (dtheta, dp), oldest first);
    ``dof`` (N,) the rows carrying information, ``4 m - 3`` for m sightings. Rows of clones that
    did not see a feature are zero in ``r`` and ``H`` and only add noise: the Mahalanobis distance
    and the EKF update are those of the unpadded residual.
    """

    r: FloatArray
    H: FloatArray
    dof: NDArray[np.int64]


def project_features(
    rig: StereoRig,
    R_lin: FloatArray,
    p_lin: FloatArray,
    R_est: FloatArray,
    p_est: FloatArray,
    p_W: FloatArray,
    z: FloatArray,
    seen: NDArray[np.bool_],
    p_W_lin: FloatArray | None = None,
) -> ProjectedFeatures:
    """Residuals of N features at the clone estimates, Jacobians at the linearisation points.

    ``R_est`` (K, 3, 3), ``p_est`` (K, 3) the clones' current estimates and ``p_W`` (N, 3) [m] the
    triangulated points (residuals); ``R_lin``, ``p_lin`` the clones' linearisation points and
    ``p_W_lin`` the points' (first estimates with FEJ; None: ``p_W``); ``z`` (N, K, 4); ``seen``
    (N, K). The left null space of each feature's point Jacobian comes from a batched complete QR.
    """
    N, K = seen.shape
    mask = np.asarray(seen, dtype=np.float64)
    idx = np.broadcast_to(np.arange(K), (N, K)).reshape(-1)
    pts = np.repeat(np.asarray(p_W, dtype=np.float64), K, axis=0)
    est = predict(rig, np.asarray(R_est)[idx], np.asarray(p_est)[idx], pts)
    if R_lin is R_est and p_lin is p_est and p_W_lin is None:
        lin = est
    else:
        pts_lin = pts if p_W_lin is None else np.repeat(np.asarray(p_W_lin, dtype=np.float64), K, axis=0)
        lin = predict(rig, np.asarray(R_lin)[idx], np.asarray(p_lin)[idx], pts_lin)
    r = (np.nan_to_num(np.asarray(z, dtype=np.float64)) - est.z.reshape(N, K, 4)) * mask[..., None]
    H_pose = lin.H_pose.reshape(N, K, 4, 6) * mask[..., None, None]
    H_point = (lin.H_point.reshape(N, K, 4, 3) * mask[..., None, None]).reshape(N, 4 * K, 3)
    Q, _ = np.linalg.qr(H_point, mode="complete")
    A_T = np.swapaxes(Q[:, :, 3:], 1, 2)  # (N, M, 4K), M = 4K - 3
    M = A_T.shape[1]
    r_o = (A_T @ r.reshape(N, 4 * K, 1))[..., 0]
    # H_x is block diagonal in the clones: A^T H_x = [A_k^T H_pose,k]_k, one (M, 4) x (4, 6) per clone
    A_k = np.swapaxes(A_T.reshape(N, M, K, 4), 1, 2)  # (N, K, M, 4)
    H_o = np.swapaxes(A_k @ H_pose, 1, 2).reshape(N, M, 6 * K)
    dof = (4 * seen.sum(axis=1) - 3).astype(np.int64)
    return ProjectedFeatures(r_o, H_o, dof)


def feature_distances(feats: ProjectedFeatures, P_clones: FloatArray, sigma: float) -> FloatArray:
    """(N,) Mahalanobis distances ``r^T (H P H^T + sigma^2 I)^-1 r`` (``P_clones``: the clones' block)."""
    n_rows = feats.r.shape[1]
    S = feats.H @ P_clones @ np.swapaxes(feats.H, 1, 2) + sigma**2 * np.eye(n_rows)
    d2: FloatArray = np.einsum("ni,ni->n", feats.r, np.linalg.solve(S, feats.r[..., None])[..., 0])
    return d2


def gate_features(feats: ProjectedFeatures, P_clones: FloatArray, sigma: float,
                  probability: float = GATE_PROBABILITY) -> NDArray[np.bool_]:
    """(N,) features within the chi-square ``probability`` quantile of their ``dof``."""
    d2 = feature_distances(feats, P_clones, sigma)
    return d2 <= chi2.ppf(probability, np.maximum(feats.dof, 1))
