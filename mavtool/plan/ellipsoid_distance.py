"""Exact Euclidean distance from points to the surface of yawed ellipsoids (Fig. 6 metric).

In the ellipsoid's own frame O (centre c, axes x_o, y_o rotated by ``yaw`` about world z,
z_o = world z) a point y has its closest surface point
``x_i = a_i^2 y_i / (a_i^2 + t)`` where ``t`` is the root of
``g(t) = sum_i (a_i y_i / (a_i^2 + t))^2 - 1`` (Lagrange condition). ``g`` is strictly
decreasing on ``t > -min_i a_i^2``: an outside point has its root in ``(0, a_max |y|]``,
an inside point in ``(-a_min^2, 0)``. Both are found by bisection (vectorised over all
points at once, a fixed number of halvings: accurate to float64 rounding). The inside
search runs on ``log(a_min^2 + t)`` so that points on the plane of the smallest axis
(where the root crowds ``-a_min^2``) are resolved too; those get their exact
coordinate ``y_min`` replaced by a tiny offset (1e-9 a_min), which moves the result by
about that much.

The distance is signed: positive outside, negative inside (penetration depth).
This is the geometric distance, not the algebraic value ``sqrt(y^T A y) - 1``.
"""

from __future__ import annotations

import numpy as np

from mavtool.geometry import FloatArray

_ITER_OUT = 100
_ITER_IN = 110


def to_local(p_W: FloatArray, center_W: FloatArray, yaw: FloatArray | float) -> FloatArray:
    """Points (n, 3) in W -> the ellipsoid frame O (yaw about world z, origin at the centre)."""
    d = np.asarray(p_W, dtype=np.float64) - np.asarray(center_W, dtype=np.float64)
    yaw = np.asarray(yaw, dtype=np.float64)
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1], d[..., 2]], axis=-1)


def _g(denom: FloatArray, a: FloatArray, y: FloatArray) -> FloatArray:
    """sum_i (a_i y_i / denom_i)^2 - 1 with denom_i = a_i^2 + t."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.asarray(np.sum((a * y / denom) ** 2, axis=-1) - 1.0)


def closest_point_local(y: FloatArray, semi_axes: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Closest surface points (n, 3) and signed distances (n,) for points ``y`` (n, 3) in frame O."""
    y = np.asarray(y, dtype=np.float64)
    a = np.broadcast_to(np.asarray(semi_axes, dtype=np.float64), y.shape)
    sgn = np.where(y < 0, -1.0, 1.0)
    ay = np.abs(y)  # work in the positive octant, restore signs at the end
    inside = np.sum((ay / a) ** 2, axis=-1) < 1.0
    i_min = np.argmin(a, axis=-1)
    a_min = np.take_along_axis(a, i_min[..., None], axis=-1)[..., 0]
    # offset points on the plane of the smallest axis (only matters inside)
    y_min = np.take_along_axis(ay, i_min[..., None], axis=-1)[..., 0]
    tiny = 1e-9 * a_min
    bump = inside & (y_min < tiny)
    if np.any(bump):
        ay = ay.copy()
        idx = np.nonzero(bump)
        ay[(*idx, i_min[idx])] = tiny[idx]
    # outside: t in (0, a_max |y|]
    lo = np.zeros(y.shape[:-1])
    hi = np.max(a, axis=-1) * np.linalg.norm(ay, axis=-1)
    for _ in range(_ITER_OUT):
        mid = 0.5 * (lo + hi)
        pos = _g(a * a + mid[..., None], a, ay) > 0
        lo = np.where(pos, mid, lo)
        hi = np.where(pos, hi, mid)
    t_out = 0.5 * (lo + hi)
    # inside: s = a_min^2 + t in (0, a_min^2), bisection on log s
    log_lo = np.full(y.shape[:-1], np.log(1e-300))
    log_hi = np.log(a_min * a_min)
    a2_rel = a * a - (a_min * a_min)[..., None]  # exact 0 on the smallest axis
    for _ in range(_ITER_IN):
        mid = 0.5 * (log_lo + log_hi)
        pos = _g(a2_rel + np.exp(mid)[..., None], a, ay) > 0
        log_lo = np.where(pos, mid, log_lo)
        log_hi = np.where(pos, log_hi, mid)
    s_in = np.exp(0.5 * (log_lo + log_hi))
    denom = np.where(inside[..., None], a2_rel + s_in[..., None], a * a + t_out[..., None])
    x = a * a * ay / denom
    dist = np.linalg.norm(x - ay, axis=-1)
    return sgn * x, np.where(inside, -dist, dist)


def point_ellipsoid_distance(
    p_W: FloatArray, center_W: FloatArray, semi_axes: FloatArray, yaw: FloatArray | float = 0.0
) -> FloatArray:
    """Signed distance (m) from points ``p_W`` (..., 3) to the surfaces of ellipsoids.

    Args:
        p_W: query points in W (m), shape (..., 3).
        center_W: ellipsoid centres in W (m), broadcastable to ``p_W``.
        semi_axes: (a, b, c) along x_o, y_o, z (m), broadcastable to ``p_W``.
        yaw: orientation of x_o from W's x axis (rad), broadcastable to ``p_W[..., 0]``.
    """
    p_W = np.asarray(p_W, dtype=np.float64)
    center_W = np.broadcast_to(np.asarray(center_W, dtype=np.float64), p_W.shape)
    y = to_local(p_W, center_W, yaw)
    _, d = closest_point_local(y, np.broadcast_to(np.asarray(semi_axes, dtype=np.float64), y.shape))
    return d
