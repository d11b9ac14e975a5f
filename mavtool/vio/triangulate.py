"""Multi-view stereo triangulation of features: linear guess, then Gauss-Newton in inverse depth.

A feature is seen by some of the K clones of a sliding window; each sighting gives the
undistorted normalised coordinates ``(u1, v1, u2, v2)`` in the left camera C1 and the right
camera C2 (docs/methods.md §9). Each sighting is two views (rays): C1 at ``(R_W_C1, p_W_C1)``
and C2 at ``T_W_C1 T_C1_C2``.

1. Linear guess: the point closest (least squares, perpendicular distance) to all rays,
   ``sum_j (I - d_j d_j^T) (p - c_j) = 0`` with unit ray directions ``d_j`` and centres ``c_j``.
2. Gauss-Newton (Levenberg-Marquardt damped) on the inverse-depth parameters
   ``(alpha, beta, rho)`` in the left camera A of the first clone that sees the feature:
   ``p_A = (alpha, beta, 1) / rho``; in a view j, ``h_j = R_j_A (alpha, beta, 1) + rho p_j_A``
   is ``p_j`` up to the factor ``rho`` and ``z_j = (h_x, h_y) / h_z``.
3. Acceptance: positive depth (at least ``min_depth``) in every view, parallax (the largest
   angle at the point between its ray from A and its ray from another view centre; pure
   rotation gives none) at least ``min_parallax``, and the RMS reprojection residual at most
   ``max_rms``. A rejected feature gets ``p_W = nan`` and the first failed check as reason.

Everything is vectorised over a batch of N features (padded to the window, with a mask).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mavtool.errors import ParamError
from mavtool.geometry import FloatArray

OK = "ok"
TOO_FEW = "too few observations"
DEGENERATE = "degenerate rays"
BEHIND = "behind the camera"
LOW_PARALLAX = "low parallax"
LARGE_RESIDUAL = "large residual"
NOT_CONVERGED = "not converged"


@dataclass(frozen=True)
class TriangulationParams:
    """Acceptance thresholds and solver settings.

    ``min_depth`` [m] smallest depth in any view; ``min_parallax`` [rad] smallest triangulation
    angle (0.01 rad: a 5 cm stereo baseline at 5 m); ``max_rms`` RMS reprojection residual in
    normalised coordinates (0.005: about 1 px at a 200 px focal length); ``max_iter`` Gauss-Newton
    iterations; ``tol`` relative step size that counts as converged.
    """

    min_depth: float = 0.1
    min_parallax: float = 0.01
    max_rms: float = 0.005
    max_iter: int = 5
    tol: float = 1e-6

    def __post_init__(self) -> None:
        for key in ("min_depth", "min_parallax", "max_rms", "tol"):
            if not float(getattr(self, key)) > 0.0:
                raise ParamError(f"triangulation.{key}", getattr(self, key), "a number > 0")
        if self.max_iter < 1:
            raise ParamError("triangulation.max_iter", self.max_iter, "an integer >= 1")


@dataclass(frozen=True)
class Triangulation:
    """Triangulated features (N of them).

    ``p_W`` (N, 3) [m] (nan when rejected); ``inv_depth`` (N, 3) ``(alpha, beta, rho [1/m])`` in
    the anchor camera; ``anchor`` (N,) index of the anchor clone; ``ok`` (N,) accepted;
    ``status`` the reason per feature (``"ok"`` or the first failed check); ``rms`` (N,) the
    reprojection RMS (normalised coords); ``parallax`` (N,) [rad].
    """

    p_W: FloatArray
    inv_depth: FloatArray
    anchor: NDArray[np.int64]
    ok: NDArray[np.bool_]
    status: tuple[str, ...]
    rms: FloatArray
    parallax: FloatArray


def _views(
    R_W_C1: FloatArray, p_W_C1: FloatArray, R_C1_C2: FloatArray, p_C1_C2: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Clone left-camera poses (K, 3, 3), (K, 3) -> the 2K views [C1_0, C2_0, C1_1, C2_1, ...]."""
    R_W_C2 = R_W_C1 @ R_C1_C2
    p_W_C2 = p_W_C1 + R_W_C1 @ p_C1_C2
    R = np.stack([R_W_C1, R_W_C2], axis=1).reshape(-1, 3, 3)
    p = np.stack([p_W_C1, p_W_C2], axis=1).reshape(-1, 3)
    return R, p


def _linear_guess(R_W_V: FloatArray, p_W_V: FloatArray, obs: FloatArray, mask: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Least-squares point nearest to the masked rays -> (p_W (N, 3), conditioning (N,))."""
    d = np.einsum("vij,nvj->nvi", R_W_V, np.concatenate([obs, np.ones_like(obs[..., :1])], axis=-1))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    M = (np.eye(3) - d[..., :, None] * d[..., None, :]) * mask[..., None, None]  # (N, V, 3, 3)
    A = M.sum(axis=1)
    b = np.einsum("nvij,vj->ni", M, p_W_V)
    ev = np.linalg.eigvalsh(A)
    cond = ev[:, 0] / np.maximum(ev[:, -1], 1e-300)
    A_safe = np.where((cond > 1e-12)[:, None, None], A, np.eye(3))
    return np.linalg.solve(A_safe, b[..., None])[..., 0], cond


def _residuals(theta: FloatArray, R_V_A: FloatArray, p_V_A: FloatArray, obs: FloatArray, mask: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Masked residuals (N, V, 2), their Jacobians (N, V, 2, 3) w.r.t. theta, and h (N, V, 3)."""
    f = np.concatenate([theta[:, :2], np.ones_like(theta[:, :1])], axis=1)
    h = (R_V_A @ f[:, None, :, None])[..., 0] + theta[:, None, 2:3] * p_V_A
    hz = np.where(np.abs(h[..., 2]) > 1e-12, h[..., 2], 1e-12)
    pred = h[..., :2] / hz[..., None]
    r = (obs - pred) * mask[..., None]
    Jh = np.stack([R_V_A[..., :, 0], R_V_A[..., :, 1], p_V_A], axis=-1)  # (N, V, 3, 3)
    Jp = np.zeros((*h.shape[:2], 2, 3))
    Jp[..., 0, 0] = 1.0 / hz
    Jp[..., 1, 1] = 1.0 / hz
    Jp[..., 0, 2] = -h[..., 0] / hz**2
    Jp[..., 1, 2] = -h[..., 1] / hz**2
    J = (Jp @ Jh) * mask[..., None, None]
    return r, J, h


def triangulate_batch(
    R_W_C1: FloatArray,
    p_W_C1: FloatArray,
    R_C1_C2: FloatArray,
    p_C1_C2: FloatArray,
    z: FloatArray,
    seen: NDArray[np.bool_],
    params: TriangulationParams | None = None,
) -> Triangulation:
    """Triangulate N features from K clones.

    ``R_W_C1`` (K, 3, 3), ``p_W_C1`` (K, 3) [m] left-camera poses of the clones; ``R_C1_C2``,
    ``p_C1_C2`` the right camera in the left one; ``z`` (N, K, 4) observations
    ``(u1, v1, u2, v2)`` (ignored where not ``seen``); ``seen`` (N, K) which clones saw which
    feature. A feature needs at least one sighting (two views).
    """
    par = params or TriangulationParams()
    R_W_C1 = np.asarray(R_W_C1, dtype=np.float64).reshape(-1, 3, 3)
    p_W_C1 = np.asarray(p_W_C1, dtype=np.float64).reshape(-1, 3)
    seen = np.asarray(seen, dtype=bool)
    n, k = seen.shape
    R_W_V, p_W_V = _views(R_W_C1, p_W_C1, np.asarray(R_C1_C2, float), np.asarray(p_C1_C2, float))
    obs = np.nan_to_num(np.asarray(z, dtype=np.float64).reshape(n, k, 2, 2).reshape(n, 2 * k, 2))
    mask = np.repeat(seen, 2, axis=1).astype(np.float64)
    n_seen = seen.sum(axis=1)
    anchor = np.argmax(seen, axis=1)

    p_lin, cond = _linear_guess(R_W_V, p_W_V, obs, mask)
    R_W_A = R_W_C1[anchor]
    p_W_A = p_W_C1[anchor]
    R_A_W = np.swapaxes(R_W_A, -1, -2)
    R_V_A = np.einsum("vji,njk->nvik", R_W_V, R_W_A)  # R_W_V^T R_W_A
    p_V_A = np.einsum("vji,nvj->nvi", R_W_V, p_W_A[:, None, :] - p_W_V[None])
    p_A0 = np.einsum("nij,nj->ni", R_A_W, p_lin - p_W_A)
    z0 = np.where(np.abs(p_A0[:, 2]) > 1e-9, p_A0[:, 2], 1e-9)
    theta = np.stack([p_A0[:, 0] / z0, p_A0[:, 1] / z0, 1.0 / z0], axis=1)

    lam = np.full(n, 1e-6)
    r, J, h = _residuals(theta, R_V_A, p_V_A, obs, mask)
    cost = np.einsum("nvi,nvi->n", r, r)
    converged = np.zeros(n, dtype=bool)
    for _ in range(par.max_iter):
        Jf = J.reshape(n, -1, 3)
        JfT = np.swapaxes(Jf, 1, 2)
        JtJ = JfT @ Jf
        Jtr = (JfT @ r.reshape(n, -1, 1))[..., 0]
        A = JtJ + lam[:, None, None] * (np.eye(3) * np.diagonal(JtJ, axis1=1, axis2=2)[:, None, :] + 1e-12 * np.eye(3))
        fine = np.isfinite(A).all(axis=(1, 2)) & np.isfinite(Jtr).all(axis=1) & ~converged
        step = np.zeros_like(theta)
        step[fine] = np.linalg.solve(A[fine], Jtr[fine][..., None])[..., 0]
        cand = theta + step
        r_c, J_c, h_c = _residuals(cand, R_V_A, p_V_A, obs, mask)
        cost_c = np.einsum("nvi,nvi->n", r_c, r_c)
        better = (cost_c <= cost) & ~converged & np.all(np.isfinite(cand), axis=1)
        small = np.linalg.norm(step, axis=1) <= par.tol * (np.linalg.norm(theta, axis=1) + par.tol)
        theta = np.where(better[:, None], cand, theta)
        r = np.where(better[:, None, None], r_c, r)
        J = np.where(better[:, None, None, None], J_c, J)
        h = np.where(better[:, None, None], h_c, h)
        cost = np.where(better, cost_c, cost)
        lam = np.where(better, lam * 0.1, lam * 10.0)
        converged |= small | (cost <= 1e-30)
        if converged.all():
            break

    rho = theta[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        p_A = np.concatenate([theta[:, :2], np.ones((n, 1))], axis=1) / rho[:, None]
        depth = h[..., 2] / rho[:, None]
        p_W = p_W_A + np.einsum("nij,nj->ni", R_W_A, p_A)
        rays = p_W[:, None, :] - p_W_V[None]
        rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
        ray_a = rays[np.arange(n), 2 * anchor]
        cosang = np.where(mask > 0, np.einsum("nvi,ni->nv", rays, ray_a), 1.0)
        parallax = np.arccos(np.clip(np.min(cosang, axis=1), -1.0, 1.0))
    rms = np.sqrt(cost / np.maximum(2 * mask.sum(axis=1), 1))
    min_depth = np.min(np.where(mask > 0, depth, np.inf), axis=1)

    checks = [
        (n_seen < 1, TOO_FEW),
        (cond <= 1e-12, DEGENERATE),
        (~np.isfinite(p_W).all(axis=1) | ~np.isfinite(rms), NOT_CONVERGED),
        (~(min_depth >= par.min_depth), BEHIND),
        (~(parallax >= par.min_parallax), LOW_PARALLAX),
        (~(rms <= par.max_rms), LARGE_RESIDUAL),
    ]
    status = np.full(n, OK, dtype=object)
    for bad, reason in reversed(checks):
        status[bad] = reason
    ok = status == OK
    p_out = np.where(ok[:, None], p_W, np.nan)
    return Triangulation(
        p_W=p_out, inv_depth=theta, anchor=anchor.astype(np.int64), ok=ok.astype(bool),
        status=tuple(str(s) for s in status), rms=rms, parallax=parallax,
    )


def triangulate(
    R_W_C1: FloatArray,
    p_W_C1: FloatArray,
    R_C1_C2: FloatArray,
    p_C1_C2: FloatArray,
    z: FloatArray,
    params: TriangulationParams | None = None,
) -> tuple[FloatArray, str]:
    """One feature seen in m clones (left-camera poses (m, 3, 3), (m, 3); ``z`` (m, 4)) -> ``(p_W, status)``."""
    z = np.asarray(z, dtype=np.float64).reshape(1, -1, 4)
    res = triangulate_batch(R_W_C1, p_W_C1, R_C1_C2, p_C1_C2, z, np.ones(z.shape[:2], dtype=bool), params)
    return res.p_W[0], res.status[0]
