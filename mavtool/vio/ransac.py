"""Two-point RANSAC on the translation direction with a known rotation (Troiani et al. 2014).

Normalised coordinates ``x1`` (previous frame) and ``x2`` (current frame) of one point, its
positions ``p2 = R_21 p1 + t`` with ``R_21`` known (the gyro). With ``y1 = R_21 (x1, 1)`` and
``x2 = (x2, 1)`` the epipolar constraint ``x2^T [t]x y1 = 0`` reads ``t . (y1 x x2) = 0``: each
correspondence gives one plane of ``t``, two give ``t ~ a_1 x a_2`` with ``a_i = y1_i x x2_i``.
The residual of a point is the distance of ``x2`` from the epipolar line ``l = t x y1`` in the
normalised image plane, ``|x2 . l| / sqrt(l_x^2 + l_y^2)``. The line passes through the
rotation-compensated ``y1``, so a point that did not move after rotation compensation is an
inlier of every hypothesis (pure rotation keeps everything consistent with the gyro).

Hypotheses are scored :data:`CHUNK` at a time until, with the best inlier ratio w so far,
(1 - w^2)^k <= 1 - :data:`CONFIDENCE` after k of them (at most ``iterations``). The best
hypothesis (most inliers) is refined by least squares over its inliers (the right singular
vector of the stacked ``a_i`` with the smallest singular value) and the inliers are recounted
once.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


#: hypotheses scored at a time, and the probability of having drawn one all-inlier pair before stopping
CHUNK = 16
CONFIDENCE = 0.999


def _homogeneous(x: NDArray[np.floating]) -> FloatArray:
    x = np.asarray(x, np.float64).reshape(-1, 2)
    return np.concatenate([x, np.ones((x.shape[0], 1))], axis=1)


def epipolar_distance(t: FloatArray, y1: FloatArray, x2: FloatArray) -> FloatArray:
    """Distances (k, n) of ``x2`` (n, 3) from the epipolar lines ``t_k x y1`` for (k, 3) translations.

    ``x2 . (t x y1) = t . (y1 x x2)``, so the numerators are one matrix product; the line's first
    two components ``(t x y1)_x, (t x y1)_y`` are outer products.
    """
    num = np.abs(t @ np.cross(y1, x2).T)
    lx = np.outer(t[:, 1], y1[:, 2]) - np.outer(t[:, 2], y1[:, 1])
    ly = np.outer(t[:, 2], y1[:, 0]) - np.outer(t[:, 0], y1[:, 2])
    den = np.hypot(lx, ly)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = num / den
    return np.where(den > 1e-15, d, 0.0)


def two_point_ransac(x1: NDArray[np.floating], x2: NDArray[np.floating], R_21: FloatArray, threshold: float,
                     iterations: int = 200, seed: int = 0) -> BoolArray:
    """Inlier mask (n,) of the correspondences ``x1`` -> ``x2`` ((n, 2) normalised coordinates)
    given the rotation ``R_21`` of frame 1 in frame 2 (``p2 = R_21 p1 + t``).

    ``threshold``: largest distance from the epipolar line, normalised units (pixels / focal).
    Fewer than 3 correspondences are all inliers. Sampling: ``iterations`` distinct pairs drawn
    with ``np.random.default_rng(seed)``.
    """
    y1 = _homogeneous(x1) @ np.asarray(R_21, np.float64).T
    h2 = _homogeneous(x2)
    n = y1.shape[0]
    if n < 3:
        return np.ones(n, bool)
    a = np.cross(y1, h2)
    rng = np.random.default_rng(seed)
    i = rng.integers(0, n, size=iterations)
    j = (i + rng.integers(1, n, size=iterations)) % n
    t = np.cross(a[i], a[j])
    norm = np.linalg.norm(t, axis=1)
    t = t[norm > 1e-12] / norm[norm > 1e-12, None]
    if t.shape[0] == 0:
        # every pair degenerate: no point moved after rotation compensation
        return np.linalg.norm(y1[:, :2] / y1[:, 2:3] - h2[:, :2], axis=1) < threshold
    # hypotheses in chunks, stopping once the best inlier ratio w makes another all-inlier pair
    # unlikely to be missed: (1 - w^2)^k <= 1 - CONFIDENCE after k hypotheses
    best = np.zeros(n, bool)
    done = 0
    while done < t.shape[0]:
        inl = epipolar_distance(t[done:done + CHUNK], y1, h2) < threshold
        done += inl.shape[0]
        cand = inl[int(np.argmax(inl.sum(axis=1)))]
        if cand.sum() > best.sum():
            best = cand
        w = best.mean()
        if w >= 1.0 or (w > 0.0 and done >= np.log(1.0 - CONFIDENCE) / np.log(1.0 - w * w)):
            break
    if best.sum() >= 2:
        _, _, vt = np.linalg.svd(a[best], full_matrices=False)
        refined = epipolar_distance(vt[-1][None, :], y1, h2)[0] < threshold
        if refined.sum() >= best.sum():
            best = refined
    return best
