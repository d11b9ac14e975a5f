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
    Q1, T_H = np.linalg.qr(H, mode="reduced")
    return Q1.T @ r, T_H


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
