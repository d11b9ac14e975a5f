"""T_M_C from per-frame measurements: mocap interpolation, Eq. A-3/A-4 per frame, the online
estimate of Eq. A-5 on SE(3) and the robust batch mean (App. A-3, docs/methods.md §8).

Frames: W mocap world, M the MAV's marker frame, C the camera (optical), L the landmark,
P the pattern. Per frame ``T_M_C = (T_W_M)^-1 T_W_L T_L_P (T_C_P)^-1``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavtool.geometry import FloatArray, matrix_to_quat_wxyz, rotation_angle, se3_inverse
from mavtool.lie import RobustMean, online_estimates, se3_mean
from mavtool.stats import summary


def per_frame_T_M_C(T_W_M: FloatArray, T_W_L: FloatArray, T_L_P: FloatArray, T_C_P: FloatArray) -> FloatArray:
    """(n, 4, 4) measurements ``T_M_C = (T_W_M)^-1 T_W_L T_L_P (T_C_P)^-1``."""
    return se3_inverse(T_W_M) @ T_W_L @ T_L_P @ se3_inverse(T_C_P)


@dataclass(frozen=True)
class PoseEstimate:
    """A pose with its uncertainty: T (4, 4), 1-sigma std of the estimate per axis
    (translation m, rotation deg, rotation in the estimate's own frame)."""

    T: FloatArray
    translation_std_m: FloatArray
    rotation_std_deg: FloatArray

    def to_dict(self) -> dict[str, object]:
        return {
            "matrix": self.T,
            "quaternion_wxyz": matrix_to_quat_wxyz(self.T[:3, :3]),
            "translation_m": self.T[:3, 3],
            "rotation_std_deg": self.rotation_std_deg,
            "translation_std_m": self.translation_std_m,
        }


@dataclass(frozen=True)
class BatchResult:
    """Robust batch mean of the per-frame T_M_C and its per-frame residuals."""

    estimate: PoseEstimate
    weights: FloatArray
    residual_translation_m: FloatArray
    """(n,) |t_i - t_mean| (m)."""
    residual_rotation_deg: FloatArray
    """(n,) angle of R_mean^T R_i (deg)."""
    mean: RobustMean


def batch_estimate(T_M_C: FloatArray, huber_k: float = 1.345) -> BatchResult:
    """Robust (Huber) mean on SE(3) of per-frame measurements (n, 4, 4), with covariance."""
    m = se3_mean(T_M_C, huber_k=huber_k)
    sd = np.sqrt(np.clip(np.diag(m.cov), 0.0, None))
    est = PoseEstimate(m.mean, sd[:3], np.rad2deg(sd[3:]))
    return BatchResult(
        est, m.weights, np.linalg.norm(m.residuals[:, :3], axis=1), np.rad2deg(np.linalg.norm(m.residuals[:, 3:], axis=1)), m
    )


@dataclass(frozen=True)
class OnlineResult:
    """The running estimate of Eq. A-5 (on SE(3)) after each frame."""

    t: FloatArray
    """(n,) image stamps (s)."""
    T: FloatArray
    """(n, 4, 4) estimate after each frame."""
    alpha: float


def online_estimate(t: FloatArray, T_M_C: FloatArray, alpha: float, T0: FloatArray | None = None) -> OnlineResult:
    """Eq. A-5 done on the manifold: T <- T Exp(alpha Log(T^-1 T_new)) in the split metric
    (:func:`mavtool.lie.blend`), started at the first measurement (or blended from ``T0``)."""
    return OnlineResult(np.asarray(t, dtype=np.float64), online_estimates(T_M_C, alpha, T0), alpha)


def pose_errors(T_est: FloatArray, T_ref: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(translation error m, rotation error deg) of poses (..., 4, 4) against a reference."""
    dt = np.linalg.norm(T_est[..., :3, 3] - T_ref[..., :3, 3], axis=-1)
    dr = np.rad2deg(rotation_angle(np.swapaxes(T_ref[..., :3, :3], -1, -2) @ T_est[..., :3, :3]))
    return dt, dr


def stats(x: FloatArray) -> dict[str, float | None]:
    """mean, median, rmse, std, p95, max of a sample (NaN for an empty one)."""
    return summary(x, ("mean", "median", "rmse", "std", "p95", "max"))
