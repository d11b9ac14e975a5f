"""Image rows of the U-map boxes: the height of each obstacle from the depth image (docs/methods.md §4.4).

For box i the pixels of its columns [c_left, c_right] whose depth bin lies in
[k_near, k_near + 2 (k_far + 1 - k_near)), i.e. depth in [d_t, d_t + l), are its band;
the rows holding enough band pixels give h_t = r0 - 1/2 and h_b = r1 + 1/2
(:mod:`mavtool.detect.cubes`). Frames: C optical (x right, y down, z forward), W world (z up).

Floor handling (docs/methods.md §4.4, Fig. 5-7b): with a camera pose, the depth-band pixels whose
world height is below ``floor_z + floor_margin`` are dropped before the rows are taken,
so floor seen between or beside the obstacle cannot drag the bottom facade down. Rows
with fewer band pixels than ``row_min_fraction`` of the box width are ignored (flying
pixels at depth edges), and of the runs of remaining rows (gaps up to ``row_gap``
bridged) only the one with the most band pixels is kept: a ceiling or floor patch at
the obstacle's depth but separated from it in the image does not stretch the box
(see :func:`main_row_runs`). Without a pose no floor is removed.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from mavtool.camera import PinholeCamera
from mavtool.detect.params import DetectParams
from mavtool.detect.segments import UBoxes
from mavtool.detect.udepth import UDepth, depth_units
from mavtool.geometry import FloatArray


@lru_cache(maxsize=8)
def pixel_rays(camera: PinholeCamera) -> tuple[FloatArray, FloatArray]:
    """Normalised pinhole coordinates of the pixel centres: x_n (W,) = (u - c_x) / f_x and
    y_n (H,) = (v - c_y) / f_y (read-only, cached per camera)."""
    xn = (np.arange(camera.width, dtype=np.float64) - camera.cx) / camera.fx
    yn = (np.arange(camera.height, dtype=np.float64) - camera.cy) / camera.fy
    xn.setflags(write=False)
    yn.setflags(write=False)
    return xn, yn


def floor_free_bins(
    ud: UDepth, camera: PinholeCamera, params: DetectParams, T_W_C: FloatArray | None = None
) -> NDArray[np.uint16]:
    """The pixel bins of ``ud`` with the floor pixels moved to bins >= ``n_bins`` (discarded).

    With ``T_W_C`` and ``remove_floor`` a pixel at depth d = s b (s in bin units, as
    :func:`~mavtool.detect.udepth.depth_units`) on the ray with world direction r is floor
    when z_W = t_z + d r_z < floor_z + floor_margin, i.e. s (b r_z) < floor_z + margin - t_z
    (float32, b r_z = g_row + g_col per pixel). When the camera is above
    ``floor_z + floor_margin`` (the right side is then <= 0), rows that meet the floor only
    beyond ``max_depth`` (or not at all: rays level or up) hold no floor pixel that a band
    could hold, so only the other rows are tested. Pixels without data (bin 0) or beyond
    ``max_depth`` (bin n_bins) may be marked either way: no band holds them.
    Without a pose (or with ``remove_floor`` off) the bins are returned unchanged.
    """
    return floor_free_bins_many([ud], camera, params, [T_W_C])[0]


def floor_free_bins_many(
    uds: Sequence[UDepth], camera: PinholeCamera, params: DetectParams, T_W_Cs: Sequence[FloatArray | None]
) -> list[NDArray[np.uint16]]:
    """:func:`floor_free_bins` of many frames (each frame's bins equal those of it alone): the
    rays' heights and the rows to test for all posed frames at once, then each frame's pixel
    pass. Frames without a pose (None) keep their bins."""
    out = [ud.bins for ud in uds]
    posed = [i for i, T in enumerate(T_W_Cs) if T is not None] if params.remove_floor else []
    if not posed:
        return out
    T = np.stack([np.asarray(T_W_Cs[i], dtype=np.float64) for i in posed])
    b = params.bin_size
    rhs = ((params.floor_z + params.floor_margin) - T[:, 2, 3]).astype(np.float32)
    xn, yn = pixel_rays(camera)
    g_row = (b * (T[:, 2, 1, None] * yn + T[:, 2, 2, None])).astype(np.float32)  # (P, H)
    g_col = ((b * T[:, 2, 0])[:, None] * xn).astype(np.float32)  # (P, W)
    # float32 rounding is monotone: the row's smallest b r_z is g_row + min(g_col), and with
    # rhs <= 0 no pixel nearer than n_bins (every pixel a band can hold) of a row whose
    # (g_row + min g_col) n_bins >= rhs is floor: only the other rows (a contiguous range,
    # g_row being linear in the row) are tested
    g_min = g_row + g_col.min(axis=1)[:, None]
    low = (g_min * np.float32(params.n_bins) < rhs[:, None]) | (rhs > 0)[:, None]
    any_low = low.any(axis=1)
    r0 = np.argmax(low, axis=1)
    r1 = low.shape[1] - np.argmax(low[:, ::-1], axis=1)
    import cv2  # the masked move in one pass (np.copyto with where= is several times slower)

    for j, i in enumerate(posed):
        if not any_low[j]:
            continue
        a, z = int(r0[j]), int(r1[j])
        g = g_row[j, a:z, None] + g_col[j, None, :]
        g *= depth_units(uds[i].depth[a:z], params)
        bins = uds[i].bins.copy()
        rows = bins[a:z]
        # floor pixels: bin + n_bins >= n_bins (uint16, saturating), outside every band
        cv2.add(rows, float(params.n_bins), dst=rows, mask=cv2.compare(g, float(rhs[j]), cv2.CMP_LT))  # type: ignore[call-overload]
        out[i] = bins
    return out


def box_rows(
    uds: Sequence[UDepth],
    boxes: UBoxes,
    camera: PinholeCamera,
    params: DetectParams,
    T_W_Cs: Sequence[FloatArray | None] | None = None,
    free_bins: Sequence[NDArray[np.uint16]] | None = None,
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """First and last depth-image row of each box (-1, -1 when none is left).

    ``uds`` are the U-depth maps of the frames the boxes name (``boxes.frame``; one map for
    boxes without frames), ``T_W_Cs`` their camera poses (None: no pose). For box i the
    pixels of its frame's columns [c_left, c_right] whose depth bin lies in
    [k_near, k_near + 2 (k_far + 1 - k_near)), i.e. depth in [d_t, d_t + l), are kept,
    with a pose and ``remove_floor`` after the floor pixels are dropped
    (:func:`floor_free_bins`, once per frame, or given as ``free_bins``, one per map of
    ``uds``); the rows are those of :func:`main_row_runs` (once for all boxes).
    """
    import cv2  # a band test and a row sum per box in one pass each over its columns

    n_box = len(boxes)
    frame = boxes.frames().tolist()
    bins_of: dict[int, NDArray[np.uint16]] = {}
    for f in frame:
        if f in bins_of:
            continue
        if free_bins is not None:
            bins_of[f] = free_bins[f]
        else:
            bins_of[f] = floor_free_bins(uds[f], camera, params, None if T_W_Cs is None else T_W_Cs[f])
    per_row = np.zeros((n_box, camera.height), dtype=np.int64)
    band_end = np.minimum(boxes.k_near + 2 * (boxes.k_far + 1 - boxes.k_near), params.n_bins) - 1
    rows = zip(frame, boxes.c_left.tolist(), boxes.c_right.tolist(), boxes.k_near.tolist(), band_end.tolist(), strict=True)
    for i, (f, c0, c1, k0, k1) in enumerate(rows):  # one iteration per obstacle, vectorised over its pixels
        band = cv2.inRange(bins_of[f][:, c0:c1 + 1], k0, k1)
        per_row[i] = cv2.reduce(band, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S)[:, 0]
    per_row //= 255  # inRange marks band pixels 255
    need = np.maximum(1, np.ceil(params.row_min_fraction * (boxes.c_right - boxes.c_left + 1))).astype(np.int64)
    return main_row_runs(per_row, need, params.row_gap)


def main_row_run(per_row: NDArray[np.integer], need: int, gap: int) -> tuple[int, int] | None:
    """First and last row of the run of rows (count >= need, gaps <= ``gap`` bridged)
    holding the most band pixels; None when no row qualifies.

    Band pixels that are not vertically connected to the obstacle (a ceiling or a floor
    patch at the same depth, seen above or below it across rows of other depths) form
    other runs and are left out.
    """
    first, last = main_row_runs(np.asarray(per_row)[None, :], np.array([need]), gap)
    return None if first[0] < 0 else (int(first[0]), int(last[0]))


def main_row_runs(
    per_row: NDArray[np.integer], need: NDArray[np.integer], gap: int
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """:func:`main_row_run` for n boxes at once: per_row (n, H), need (n,) -> first, last (n,)
    (-1 where no row qualifies)."""
    n, h = per_row.shape
    first = np.full(n, -1, dtype=np.int64)
    last = np.full(n, -1, dtype=np.int64)
    idx = np.flatnonzero(np.asarray(per_row) >= np.asarray(need)[:, None])  # qualifying rows, box-major
    if len(idx) == 0:
        return first, last
    box, row = np.divmod(idx, h)
    start = np.ones(len(idx), dtype=bool)  # a run starts at a new box or after more than gap rows
    start[1:] = (box[1:] != box[:-1]) | (row[1:] - row[:-1] > gap + 1)
    run_first = np.flatnonzero(start)
    run_last = np.append(run_first[1:], len(idx)) - 1
    weight = np.add.reduceat(np.asarray(per_row).ravel()[idx], run_first)  # band pixels per run
    run_box = box[run_first]
    # each box's heaviest run, the first of equal ones: sort by box, -weight, run order
    order = np.lexsort((np.arange(len(run_first)), -weight, run_box))
    head = np.ones(len(order), dtype=bool)
    head[1:] = run_box[order[1:]] != run_box[order[:-1]]
    best = order[head]
    first[run_box[best]] = row[run_first[best]]
    last[run_box[best]] = row[run_last[best]]
    return first, last
