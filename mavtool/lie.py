"""SO(3) / SE(3) exponential and logarithm maps and averaging on the manifold (vectorised).

Conventions: rotations are (..., 3, 3) matrices, rotation vectors (..., 3) in radians
(axis * angle); poses are (..., 4, 4) homogeneous matrices ``T_A_B``. SE(3) tangent vectors
are ordered ``xi = (rho, phi)``: translation part first (metres), rotation part last (rad),
with ``Exp(xi) = [[Exp_SO3(phi), V(phi) rho], [0, 1]]``.

Averaging (:func:`so3_mean`, :func:`se3_mean`) uses the "split" metric that docs/methods.md §8 asks
for: the rotation is the (weighted, optionally Huber-robust) Karcher mean on SO(3) and the
translation the (weighted) arithmetic mean, so the result is always a rigid transform;
a blend of matrices like Eq. A-5 of the thesis would not be. :func:`blend` is the online
update ``T <- T (+) alpha (T_new (-) T)`` of the same metric.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mavtool.geometry import FloatArray, rotation_angle, se3, skew

_SMALL = 1e-8


def so3_exp(phi: FloatArray) -> FloatArray:
    """Rotation vectors (..., 3) [rad] -> rotation matrices (..., 3, 3) (Rodrigues)."""
    phi = np.asarray(phi, dtype=np.float64)
    th = np.linalg.norm(phi, axis=-1)[..., None, None]
    K = skew(phi)
    th2 = th * th
    small = th < 1e-4
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(small, 1.0 - th2 / 6.0 + th2 * th2 / 120.0, np.sin(th) / th)
        b = np.where(small, 0.5 - th2 / 24.0 + th2 * th2 / 720.0, (1.0 - np.cos(th)) / th2)
    return np.eye(3) + a * K + b * (K @ K)


def so3_log(R: FloatArray) -> FloatArray:
    """Rotation matrices (..., 3, 3) -> rotation vectors (..., 3) [rad], angle in [0, pi].

    Accurate near 0 (skew part) and near pi (from the symmetric part R + R^T).
    """
    R = np.asarray(R, dtype=np.float64)
    th = rotation_angle(R)
    w = 0.5 * np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], axis=-1)
    s = np.sin(th)
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(th < 1e-6, 1.0 + th * th / 6.0, th / s)
    out = w * scale[..., None]
    near_pi = th > np.pi - 1e-3
    if np.any(near_pi):
        Rp = R[near_pi]
        tp = th[near_pi]
        # R = I + (1 - cos) a a^T + sin [a]x  ->  a a^T = (R + R^T)/2 - cos I, over (1 - cos)
        B = (0.5 * (Rp + np.swapaxes(Rp, -1, -2)) - np.cos(tp)[:, None, None] * np.eye(3)) / (1.0 - np.cos(tp))[:, None, None]
        k = np.argmax(np.diagonal(B, axis1=-2, axis2=-1), axis=-1)
        col = B[np.arange(len(k)), :, k]
        axis = col / np.sqrt(np.maximum(col[np.arange(len(k)), k], 1e-300))[:, None]
        wp = w[near_pi]
        sign = np.where(np.einsum("ni,ni->n", axis, wp) < 0, -1.0, 1.0)
        out[near_pi] = axis * (sign * tp)[:, None]
    return out


def so3_left_jacobian(phi: FloatArray) -> FloatArray:
    """J_l(phi) (..., 3, 3): Exp(phi + d) ~= Exp(J_l(phi) d) Exp(phi) for small d; also maps rho to
    the translation of Exp((rho, phi))."""
    phi = np.asarray(phi, dtype=np.float64)
    th = np.linalg.norm(phi, axis=-1)[..., None, None]
    K = skew(phi)
    th2 = th * th
    small = th < 1e-4
    with np.errstate(divide="ignore", invalid="ignore"):
        b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(th)) / th2)
        c = np.where(small, 1.0 / 6.0 - th2 / 120.0, (th - np.sin(th)) / (th2 * th))
    return np.eye(3) + b * K + c * (K @ K)


def so3_right_jacobian(phi: FloatArray) -> FloatArray:
    """J_r(phi) (..., 3, 3): Exp(phi + d) ~= Exp(phi) Exp(J_r(phi) d) for small d (J_r(phi) = J_l(-phi))."""
    return so3_left_jacobian(-np.asarray(phi, dtype=np.float64))


def se3_exp(xi: FloatArray) -> FloatArray:
    """Tangent vectors (..., 6) = (rho [m], phi [rad]) -> poses (..., 4, 4)."""
    xi = np.asarray(xi, dtype=np.float64)
    rho, phi = xi[..., :3], xi[..., 3:]
    t = np.einsum("...ij,...j->...i", so3_left_jacobian(phi), rho)
    return se3(so3_exp(phi), t)


def se3_log(T: FloatArray) -> FloatArray:
    """Poses (..., 4, 4) -> tangent vectors (..., 6) = (rho [m], phi [rad])."""
    T = np.asarray(T, dtype=np.float64)
    phi = so3_log(T[..., :3, :3])
    rho = np.linalg.solve(so3_left_jacobian(phi), T[..., :3, 3][..., None])[..., 0]
    return np.concatenate([rho, phi], axis=-1)


def project_to_so3(M: FloatArray) -> FloatArray:
    """Nearest rotation matrices (Frobenius) to (..., 3, 3) matrices, by SVD."""
    U, _, Vt = np.linalg.svd(np.asarray(M, dtype=np.float64))
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.broadcast_to(np.eye(3), U.shape).copy()
    D[..., 2, 2] = d
    out: FloatArray = U @ D @ Vt
    return out


@dataclass(frozen=True)
class RobustMean:
    """Result of :func:`so3_mean` / :func:`se3_mean`.

    Attributes:
        mean: (3, 3) rotation or (4, 4) pose.
        weights: (n,) final weights of the samples (sum 1).
        residuals: (n, 3) rotation residuals Log(R_mean^T R_i) [rad] in the mean's frame, or
            (n, 6) for poses: translation t_i - t_mean [m] (in the parent frame), then rotation.
        cov: (3, 3) or (6, 6) covariance of the mean (weighted sample covariance / effective n).
        iterations: Gauss-Newton iterations used.
    """

    mean: FloatArray
    weights: FloatArray
    residuals: FloatArray
    cov: FloatArray
    iterations: int


def _huber_weights(r: FloatArray, k: float) -> FloatArray:
    """Huber IRLS weights of residual norms ``r`` with threshold ``k`` (same units)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(r <= k, 1.0, k / r)


def _mad_scale(r: FloatArray) -> float:
    """Robust scale (1.4826 * median absolute value) of residual norms; floor avoids 0."""
    return float(max(1.4826 * np.median(r), 1e-12))


def so3_mean(
    R: FloatArray, weights: FloatArray | None = None, huber_k: float | None = 1.345, max_iter: int = 50, tol: float = 1e-12
) -> RobustMean:
    """Weighted Karcher mean of rotations (n, 3, 3) with optional Huber down-weighting.

    ``huber_k``: threshold in units of the robust scale (MAD) of the residual angles;
    None for the plain (least-squares) Karcher mean. Iterates R <- R Exp(sum w_i Log(R^T R_i)).
    """
    R = np.asarray(R, dtype=np.float64)
    n = len(R)
    if n == 0:
        raise ValueError("so3_mean of no rotations")
    w0 = np.ones(n) if weights is None else np.asarray(weights, dtype=np.float64)
    # start from the chordal mean (projection of the arithmetic mean), close for spread < 90 deg
    Rm = project_to_so3(np.einsum("n,nij->ij", w0, R))
    w = w0 / w0.sum()
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 (the count is reported)
        res = so3_log(np.einsum("ji,njk->nik", Rm, R))
        if huber_k is not None and n > 2:
            rn = np.linalg.norm(res, axis=1)
            w = w0 * _huber_weights(rn, huber_k * _mad_scale(rn))
        w = w / w.sum()
        step = w @ res
        Rm = Rm @ so3_exp(step)
        if float(step @ step) < tol:
            break
    res = so3_log(np.einsum("ji,njk->nik", Rm, R))
    cov = _mean_cov(res, w)
    return RobustMean(Rm, w, res, cov, it)


def se3_mean(
    T: FloatArray, weights: FloatArray | None = None, huber_k: float | None = 1.345, max_iter: int = 50
) -> RobustMean:
    """Robust mean of poses (n, 4, 4) in the split metric: Karcher mean of the rotations and
    the weighted mean of the translations, both with Huber weights on the normalised joint
    residual (rotation / its MAD scale and translation / its MAD scale)."""
    T = np.asarray(T, dtype=np.float64)
    n = len(T)
    if n == 0:
        raise ValueError("se3_mean of no poses")
    w0 = np.ones(n) if weights is None else np.asarray(weights, dtype=np.float64)
    w = w0 / w0.sum()
    t = T[:, :3, 3]
    rot = so3_mean(T[:, :3, :3], w0, huber_k=None, max_iter=max_iter)
    Rm, tm = rot.mean, w @ t
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 (the count is reported)
        res_r = so3_log(np.einsum("ji,njk->nik", Rm, T[:, :3, :3]))
        res_t = t - tm
        if huber_k is not None and n > 2:
            rr, rt = np.linalg.norm(res_r, axis=1), np.linalg.norm(res_t, axis=1)
            z = np.hypot(rr / _mad_scale(rr), rt / _mad_scale(rt)) / np.sqrt(2.0)
            w = w0 * _huber_weights(z, huber_k)
        w = w / w.sum()
        step = w @ res_r
        Rm = Rm @ so3_exp(step)
        tm_new = w @ t
        moved = float(step @ step) + float(np.sum((tm_new - tm) ** 2))
        tm = tm_new
        if moved < 1e-14:
            break
    res = np.concatenate([t - tm, so3_log(np.einsum("ji,njk->nik", Rm, T[:, :3, :3]))], axis=1)
    return RobustMean(se3(Rm, tm), w, res, _mean_cov(res, w), it)


def _mean_cov(res: FloatArray, w: FloatArray) -> FloatArray:
    """Covariance of a weighted mean: weighted sample covariance over the effective sample size."""
    d = res - w @ res
    cov_s = np.einsum("n,ni,nj->ij", w, d, d)
    n_eff = 1.0 / float(np.sum(w * w))
    if n_eff > 1.0:
        cov_s = cov_s * n_eff / (n_eff - 1.0)
    out: FloatArray = cov_s / n_eff
    return out


def blend(T_old: FloatArray, T_new: FloatArray, alpha: float) -> FloatArray:
    """Online update of Eq. A-5 on the manifold: translation (1 - alpha) t_old + alpha t_new,
    rotation R_old Exp(alpha Log(R_old^T R_new)) (slerp by ``alpha``). Works on stacks."""
    R0, R1 = T_old[..., :3, :3], T_new[..., :3, :3]
    d = so3_log(np.swapaxes(R0, -1, -2) @ R1)
    R = R0 @ so3_exp(alpha * d)
    t = (1.0 - alpha) * T_old[..., :3, 3] + alpha * T_new[..., :3, 3]
    return se3(R, t)


def online_estimates(T: FloatArray, alpha: float, T0: FloatArray | None = None) -> FloatArray:
    """The running estimate of Eq. A-5 after each of the poses (n, 4, 4): (n, 4, 4).

    The first estimate is ``T0`` blended with ``T[0]``, or ``T[0]`` itself when ``T0`` is None.
    The recursion is sequential in time (each step needs the previous estimate).
    """
    T = np.asarray(T, dtype=np.float64)
    out = np.empty_like(T)
    cur = T[0] if T0 is None else blend(np.asarray(T0, dtype=np.float64), T[0], alpha)
    out[0] = cur
    for i in range(1, len(T)):
        cur = blend(cur, T[i], alpha)
        out[i] = cur
    return out


def interpolate_poses(
    t_src: FloatArray, T_src: FloatArray, t: FloatArray, max_gap_s: float
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Poses (n, 4, 4) at times ``t`` (s) from a stamped series: linear position, slerp rotation.

    The one pose interpolation of mavtool (trajectory association, camera poses at depth
    stamps, TF chains, mocap at image stamps). ``t_src`` must not decrease.

    Returns (T (n, 4, 4), ok (n,) bool); ``ok`` is False where ``t`` is outside the series or
    its two neighbours are more than ``max_gap_s`` apart and it is not on a sample (the pose
    there is the identity).
    """
    t_src = np.asarray(t_src, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    out = np.broadcast_to(np.eye(4), (len(t), 4, 4)).copy()
    if len(t_src) < 2:
        return out, np.zeros(len(t), dtype=bool)
    k = np.clip(np.searchsorted(t_src, t, side="right") - 1, 0, len(t_src) - 2)
    t0, t1 = t_src[k], t_src[k + 1]
    ok = (t >= t_src[0]) & (t <= t_src[-1]) & (((t1 - t0 <= max_gap_s) & (t1 > t0)) | (t == t0) | (t == t1))
    s = np.where(ok, np.clip((t - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0, 1.0), 0.0)
    on_sample = ok & ((s == 0.0) | (s == 1.0))
    out[on_sample] = T_src[np.where(s == 1.0, k + 1, k)[on_sample]]
    mid = np.flatnonzero(ok & ~on_sample)  # exp/log only where the stamp falls between samples
    if len(mid):
        A, B, sm = T_src[k[mid]], T_src[k[mid] + 1], s[mid]
        R = A[:, :3, :3] @ so3_exp(sm[:, None] * so3_log(np.swapaxes(A[:, :3, :3], -1, -2) @ B[:, :3, :3]))
        p = (1 - sm)[:, None] * A[:, :3, 3] + sm[:, None] * B[:, :3, 3]
        out[mid] = se3(R, p)
    return out, ok
