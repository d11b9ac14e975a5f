"""Trajectory alignment (thesis Eq. 4-3): the transform that best maps estimated positions
onto ground-truth positions in the least-squares sense, computed in closed form over the
first ``n`` associated positions (thesis default for VO: N = 100; VSLAM: all).

Methods: ``se3`` (Umeyama 1991 without scale), ``sim3`` (with scale), ``scale`` (only the
Umeyama scale, about the origin), ``posyaw`` (rotation about the gravity axis z and
translation: the 4-DoF alignment of visual-inertial odometry), ``none``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from mavtool.geometry import FloatArray, yaw_matrix

AlignMethod = Literal["none", "se3", "sim3", "scale", "posyaw"]
ALIGN_METHODS: tuple[str, ...] = ("none", "se3", "sim3", "scale", "posyaw")

#: the fewest associated poses each method is defined on: a rotation in 3-D (se3, sim3) needs
#: three points off one line (two fix it only up to a turn about the line through them); a yaw
#: about z (posyaw) and a scale need two distinct points
ALIGN_MIN_POSES: dict[str, int] = {"none": 0, "se3": 3, "sim3": 3, "scale": 2, "posyaw": 2}


@dataclass(frozen=True)
class Alignment:
    """p_W = s R p_est + t maps estimate positions into the ground-truth world frame."""

    method: str
    n: int
    R: FloatArray = field(default_factory=lambda: np.eye(3))
    t: FloatArray = field(default_factory=lambda: np.zeros(3))
    s: float = 1.0

    def to_dict(self) -> dict[str, object]:
        return {"method": self.method, "n": self.n, "rotation": self.R.tolist(), "translation": self.t.tolist(), "scale": self.s}


def umeyama(x: FloatArray, y: FloatArray, with_scale: bool) -> tuple[FloatArray, FloatArray, float]:
    """Least-squares (R, t, s) with y ~ s R x + t for (n, 3) point sets (Umeyama 1991)."""
    mx, my = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - mx, y - my
    n = len(x)
    cov = yc.T @ xc / n
    U, D, Vt = np.linalg.svd(cov)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1.0
    R = U @ S @ Vt
    s = float(np.trace(np.diag(D) @ S) / (np.sum(xc * xc) / n)) if with_scale else 1.0
    t = my - s * R @ mx
    return R, t, s


def yaw_translation(x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Least-squares rotation about z and translation with y ~ R_z x + t."""
    mx, my = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - mx, y - my
    a = np.sum(xc[:, 0] * yc[:, 1] - xc[:, 1] * yc[:, 0])
    b = np.sum(xc[:, 0] * yc[:, 0] + xc[:, 1] * yc[:, 1])
    R = yaw_matrix(float(np.arctan2(a, b)))
    return R, my - R @ mx


def align(p_est: FloatArray, p_ref: FloatArray, method: AlignMethod = "se3", n: int | None = 100) -> Alignment:
    """Alignment of ``p_est`` to ``p_ref`` (associated, (m, 3)) over the first ``n`` pairs (None: all)."""
    m = len(p_est)
    k = m if n is None or n <= 0 else min(n, m)
    if method == "none":
        return Alignment("none", 0)
    need = ALIGN_MIN_POSES[method]
    if k < need:
        raise ValueError(f"{method} alignment needs at least {need} associated poses, got {k}")
    x, y = p_est[:k], p_ref[:k]
    if method == "posyaw":
        R, t = yaw_translation(x, y)
        return Alignment(method, k, R, t, 1.0)
    R, t, s = umeyama(x, y, with_scale=method in ("sim3", "scale"))
    if method == "scale":
        return Alignment(method, k, np.eye(3), np.zeros(3), s)
    return Alignment(method, k, R, t, s)
