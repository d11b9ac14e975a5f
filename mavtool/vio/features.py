"""Grid feature detection: FAST or Shi-Tomasi corners bucketed into a rows x cols grid.

The image is split into ``grid_rows x grid_cols`` equal cells. Cells holding fewer than
``min_per_cell`` tracked features are topped up with the strongest new corners, up to
``max_per_cell`` features in the cell (tracked ones count); corners within ``min_distance``
pixels of a tracked feature or ``border`` pixels of the image edge are not taken. The
detector does not run when no cell is below its minimum. The
selection is one lexicographic sort of the candidates by (cell, -response) and a rank
within each cell, no loop over cells or points.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from mavtool.vio.frontend_params import FrontEndParams

FloatArray = NDArray[np.float64]


def cell_index(uv: NDArray[np.floating], shape: tuple[int, int], rows: int, cols: int) -> NDArray[np.int64]:
    """(n, 2) pixels (u, v) in an image of ``shape`` (height, width) -> (n,) cell index row * cols + col."""
    h, w = shape
    uv = np.asarray(uv, np.float64).reshape(-1, 2)
    c = np.clip(np.floor(uv[:, 0] * cols / w), 0, cols - 1).astype(np.int64)
    r = np.clip(np.floor(uv[:, 1] * rows / h), 0, rows - 1).astype(np.int64)
    return r * cols + c


def detection_mask(shape: tuple[int, int], tracked_uv: NDArray[np.floating], min_distance: int, border: int) -> NDArray[np.uint8]:
    """uint8 mask (255: a corner may be detected here) without the border and the squares of
    side 2 min_distance + 1 around tracked features."""
    h, w = shape
    mask = np.zeros((h, w), np.uint8)
    if h > 2 * border and w > 2 * border:
        mask[border:h - border, border:w - border] = 255
    uv = np.rint(np.asarray(tracked_uv, np.float64).reshape(-1, 2)).astype(np.int64)
    ok = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    if min_distance > 0 and np.any(ok):
        blocked = np.zeros((h, w), np.uint8)
        blocked[uv[ok, 1], uv[ok, 0]] = 255
        k = 2 * min_distance + 1
        grown = cv2.dilate(blocked, np.ones((k, k), np.uint8))
        mask[np.asarray(grown) > 0] = 0
    return mask


def corners(image: NDArray[np.uint8], mask: NDArray[np.uint8], params: FrontEndParams) -> tuple[FloatArray, FloatArray]:
    """Candidate corners of ``image`` inside ``mask``: (n, 2) pixels and (n,) responses."""
    if params.detector == "fast":
        fast = cv2.FastFeatureDetector.create(threshold=int(params.fast_threshold), nonmaxSuppression=True)
        kps = fast.detect(image, mask)
        if not kps:
            return np.zeros((0, 2)), np.zeros(0)
        uv = np.array([k.pt for k in kps], np.float64)
        resp = np.array([k.response for k in kps], np.float64)
        return uv, resp
    found = cv2.goodFeaturesToTrack(image, maxCorners=0, qualityLevel=params.gftt_quality,
                                    minDistance=max(1, params.min_distance), mask=mask, blockSize=3)
    if found is None:
        return np.zeros((0, 2)), np.zeros(0)
    uv = found.reshape(-1, 2).astype(np.float64)
    eig = cv2.cornerMinEigenVal(image, 3)
    ij = np.rint(uv).astype(np.int64)
    return uv, eig[ij[:, 1], ij[:, 0]].astype(np.float64)


def select_per_cell(uv: FloatArray, response: FloatArray, tracked_uv: NDArray[np.floating], shape: tuple[int, int],
                    params: FrontEndParams) -> NDArray[np.int64]:
    """Indices of the candidates kept: the strongest ones of the cells with fewer than
    ``min_per_cell`` tracked features, up to ``max_per_cell`` features per cell in all."""
    rows, cols = params.grid_rows, params.grid_cols
    n_cells = rows * cols
    have = np.bincount(cell_index(tracked_uv, shape, rows, cols), minlength=n_cells)
    room = np.where(have < params.min_per_cell, np.maximum(params.max_per_cell - have, 0), 0)
    if uv.shape[0] == 0:
        return np.zeros(0, np.int64)
    cell = cell_index(uv, shape, rows, cols)
    order = np.lexsort((-response, cell))
    cs = cell[order]
    first = np.searchsorted(cs, cs, side="left")
    rank = np.arange(cs.size) - first
    keep = order[rank < room[cs]]
    return np.sort(keep)


def detect_on_grid(image: NDArray[np.uint8], tracked_uv: NDArray[np.floating], params: FrontEndParams) -> FloatArray:
    """New features (m, 2) pixels (float64) topping up the grid cells of ``image`` below
    ``min_per_cell``, away from the ``tracked_uv`` (n, 2) features."""
    shape = (int(image.shape[0]), int(image.shape[1]))
    have = np.bincount(cell_index(tracked_uv, shape, params.grid_rows, params.grid_cols),
                       minlength=params.grid_rows * params.grid_cols)
    if not np.any(have < params.min_per_cell):
        return np.zeros((0, 2))
    mask = detection_mask(shape, tracked_uv, params.min_distance, params.border)
    # only the cells that need new features are searched
    h, w = shape
    rr = np.minimum(np.arange(h) * params.grid_rows // h, params.grid_rows - 1)
    cc = np.minimum(np.arange(w) * params.grid_cols // w, params.grid_cols - 1)
    needed = (have < params.min_per_cell).reshape(params.grid_rows, params.grid_cols)
    mask[~needed[rr[:, None], cc[None, :]]] = 0
    # the detector runs on the bounding box of those cells (plus the corner test's 3 px radius)
    rows_in, cols_in = np.flatnonzero(needed.any(axis=1)), np.flatnonzero(needed.any(axis=0))
    y0 = max(0, rows_in[0] * h // params.grid_rows - 3)
    y1 = min(h, -(-(rows_in[-1] + 1) * h // params.grid_rows) + 3)
    x0 = max(0, cols_in[0] * w // params.grid_cols - 3)
    x1 = min(w, -(-(cols_in[-1] + 1) * w // params.grid_cols) + 3)
    uv, resp = corners(np.ascontiguousarray(image[y0:y1, x0:x1]), np.ascontiguousarray(mask[y0:y1, x0:x1]), params)
    uv = uv + (x0, y0)
    return uv[select_per_cell(uv, resp, tracked_uv, shape, params)]


def prune_per_cell(uv: NDArray[np.floating], ids: NDArray[np.int64], shape: tuple[int, int], params: FrontEndParams) -> NDArray[np.bool_]:
    """(n,) mask of the tracked features kept: at most ``max_tracked_per_cell`` per grid cell, the
    longest-tracked first (smallest id); 0 keeps all. Tracks gather where the image content moves
    to, and every one costs KLT, RANSAC and update time."""
    n = int(np.asarray(ids).size)
    cap = params.max_tracked_per_cell
    if cap <= 0 or n == 0:
        return np.ones(n, bool)
    cell = cell_index(uv, shape, params.grid_rows, params.grid_cols)
    order = np.lexsort((np.asarray(ids), cell))
    cs = cell[order]
    rank = np.arange(n) - np.searchsorted(cs, cs, side="left")
    keep = np.zeros(n, bool)
    keep[order[rank < cap]] = True
    return keep

