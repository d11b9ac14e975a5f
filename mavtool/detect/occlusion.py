"""Depth uncertainty of obstacles partly hidden behind a nearer one.

:func:`~mavtool.detect.cubes.inflate_truncated` models the unseen lateral extent of a box
cut by a nearer obstacle. Its depth is just as unsure: of a walker seen corner-on, the
visible part behind the edge of the occluder often lacks its nearest corner, so its near
edge d_t is too far and the length l = 2 (d_b - d_t) of docs/methods.md §4.3 shrinks, down to a few
cm, while x_B = d_b (the depth of its widest, still visible corner) stays right. With
the x-l correlation of :func:`~mavtool.detect.cubes.body_covariances` (both from d_b) a
tracker reads that short l as a far edge error and drags x_B away (on the synthetic
pedestrians logs a walker being hidden got 2 m/s of range velocity). Such boxes get an
extra error of std ``occluded_depth_sigma`` on d_t only: var l += 4 s^2, x and cov(x, l)
unchanged (in B, x forward; sizes along B's axes). Boxes cut only by the image border keep
their covariance.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mavtool.camera import PinholeCamera
from mavtool.detect.cubes import truncated_edges
from mavtool.detect.params import DetectParams
from mavtool.geometry import FloatArray


def occluded_sides(
    px: FloatArray, d_near: FloatArray, camera: PinholeCamera, gap_px: float = 2.0,
    truncated: NDArray[np.bool_] | None = None,
) -> NDArray[np.bool_]:
    """(n,) boxes whose left or right edge is cut by a nearer obstacle (not the image border):
    the lateral flags of :func:`~mavtool.detect.cubes.truncated_edges` (``truncated``, if
    already computed with the same arguments) minus the border ones."""
    lr = (truncated_edges(px, d_near, camera, gap_px) if truncated is None else truncated)[:, :2]
    border = np.stack([px[:, 0] <= -0.5 + gap_px, px[:, 1] >= camera.width - 0.5 - gap_px], axis=1)
    out: NDArray[np.bool_] = np.any(lr & ~border, axis=1)
    return out


def inflate_occluded_depth(
    cov_p_B: FloatArray, cov_s: FloatArray, cov_ps: FloatArray, occluded: NDArray[np.bool_], params: DetectParams
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Covariances (B) with the near-edge error of the occluded boxes added (module docstring);
    the position covariance and the position-size cross-covariance are returned unchanged."""
    s2 = params.occluded_depth_sigma**2 * occluded.astype(np.float64)
    cov_sz = cov_s.copy()
    cov_sz[:, 0, 0] += 4.0 * s2
    return cov_p_B, cov_sz, cov_ps
