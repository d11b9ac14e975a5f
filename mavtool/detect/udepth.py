"""The U-depth map: per-column histograms of depth (SPEC §4.1).

Rows of the map are depth bins (bin k covers [k b, (k+1) b) metres, b = bin size),
columns are image columns. The whole map is one ``np.bincount`` over the fused index
``bin * W + column``; invalid pixels (0, NaN, negative, beyond range) land in bin 0 or in
a discard bin ``n_bins`` and are not counted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mavtool.detect.params import DetectParams

IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class UDepth:
    """A U-depth map and the per-pixel U-map cell it came from.

    Attributes:
        counts: (n_bins, W) int, number of pixels of column u with depth in bin k.
            Rows below ``min_depth`` are zero.
        scaled: (H, W) float32 depth in bin units, d / b, clipped to [0, n_bins] (see
            :func:`depth_scaled`): pixel (r, u) is in bin k iff k <= scaled[r, u] < k + 1.
        n_valid: number of pixels with a valid depth.
    """

    counts: IntArray
    scaled: NDArray[np.float32]
    n_valid: int


def depth_bins(depth: NDArray[np.generic], params: DetectParams) -> IntArray:
    """Bin index of every pixel, (H, W) intp in [0, n_bins] (see :func:`depth_scaled`)."""
    return depth_scaled(depth, params).astype(np.intp)


def depth_scaled(depth: NDArray[np.generic], params: DetectParams) -> NDArray[np.float32]:
    """Depth of every pixel in bin units, d / b; its integer part is the pixel's bin.

    Args:
        depth: (H, W) uint16 in units of ``params.depth_scale`` metres (0 = no data), or
            float32/float64 metres (0 or NaN = no data).
    Returns:
        (H, W) float32 in [0, n_bins]. Pixels in bins below ``k_min`` (no data, or nearer
        than ``min_depth``) or in bin ``n_bins`` (at or beyond ``max_depth``) are invalid.
    """
    n = float(params.n_bins)
    if depth.dtype == np.uint16:
        # integer units: floor((d + 1/2) / units) equals floor(d / units) with a safe margin
        x = depth.astype(np.float32)
        x += np.float32(0.5)
        x *= np.float32(params.depth_scale / params.bin_size)
        np.clip(x, 0.0, n, out=x)  # far -> discard bin n_bins
    else:
        x = np.multiply(depth, np.float32(1.0 / params.bin_size), dtype=np.float32)
        # NaN and negative -> bin 0 (invalid); far and +inf -> discard bin n_bins.
        # (array operands: numpy's scalar fmin/fmax path is several times slower)
        w = depth.shape[-1]
        np.fmax(x, np.zeros(w, dtype=np.float32), out=x)
        np.fmin(x, np.full(w, n, dtype=np.float32), out=x)
    return x


def k_min(params: DetectParams) -> int:
    """First valid depth bin (bins below it are nearer than ``min_depth``; bin 0 = no data)."""
    return max(1, int(np.floor(params.min_depth / params.bin_size + 1e-9)))


def udepth_map(depth: NDArray[np.generic], params: DetectParams) -> UDepth:
    """U-depth map of one depth image (see :func:`depth_bins` for the input)."""
    w = depth.shape[1]
    n = params.n_bins
    x = depth_scaled(depth, params)
    # the fused index is built in intp: bincount would otherwise copy it to intp
    b = x.astype(np.intp)
    b *= w  # in place: the fused index of every pixel, bin * W + column
    b += np.arange(w, dtype=np.intp)
    counts = np.bincount(b.ravel(), minlength=(n + 1) * w).reshape(n + 1, w)[:n]
    k0 = k_min(params)
    valid = int(counts[k0:].sum())
    counts[:k0] = 0
    return UDepth(counts, x, valid)
