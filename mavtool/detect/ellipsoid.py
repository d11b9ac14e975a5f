"""Cube -> bounding ellipsoid for the planner (paper Eq. 5, docs/methods.md §4.7).

The ellipsoid through the eight corners of a cube with the same axis ratios has
semi-axes (a, b, c) = sqrt(3)/2 (l, w, h); its orientation is the cube's yaw in W.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavtool.geometry import FloatArray, yaw_matrix

SQRT3_2 = float(np.sqrt(3.0) / 2.0)


@dataclass(frozen=True)
class Ellipsoids:
    """Stacked ellipsoids: centres (n, 3) m, semi-axes (n, 3) m, orientations R_W_O (n, 3, 3)."""

    centre: FloatArray
    semi_axes: FloatArray
    R_W_O: FloatArray

    def contains(self, p_W: FloatArray) -> FloatArray:
        """(n, m) bool: is point m inside ellipsoid n (points (m, 3) in W)."""
        d = np.asarray(p_W)[None, :, :] - self.centre[:, None, :]
        local = np.einsum("nji,nmj->nmi", self.R_W_O, d)
        return np.sum((local / self.semi_axes[:, None, :]) ** 2, axis=-1) <= 1.0


def cube_to_ellipsoid(p_W: FloatArray, size: FloatArray, yaw: FloatArray) -> Ellipsoids:
    """Ellipsoids around cubes of centre ``p_W`` (n, 3), size (l, w, h) (n, 3), yaw (n,)."""
    p = np.atleast_2d(np.asarray(p_W, dtype=np.float64))
    s = np.atleast_2d(np.asarray(size, dtype=np.float64))
    return Ellipsoids(p, SQRT3_2 * s, yaw_matrix(np.atleast_1d(np.asarray(yaw, dtype=np.float64))))
