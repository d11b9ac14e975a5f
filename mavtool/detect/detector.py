"""One depth frame -> obstacle cubes in the world: the whole detection of SPEC §4."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mavtool.detect.camera import PinholeCamera
from mavtool.detect.cubes import (
    Cubes,
    body_covariances,
    body_cubes,
    box_rows,
    inflate_truncated,
    to_world,
    truncated_edges,
)
from mavtool.detect.occlusion import inflate_occluded_depth, occluded_sides
from mavtool.detect.params import DetectParams
from mavtool.detect.range_window import column_depths, mode_depth, window_radius, windowed_counts, with_depths
from mavtool.detect.segments import (
    UBoxes,
    long_runs,
    poi_mask,
    poi_runs,
    segment_clusters,
    thresholds,
    ubox_from_counts,
)
from mavtool.detect.udepth import udepth_map
from mavtool.geometry import FloatArray


class DepthError(ValueError):
    """A depth image that cannot be used (wrong type or size); the message is one line."""


@dataclass(frozen=True)
class FrameDetections:
    """Result of one frame: the cubes, and ``empty`` when the frame had no valid depth."""

    cubes: Cubes
    empty: bool
    n_valid: int


def check_depth(depth: NDArray[np.generic], camera: PinholeCamera) -> None:
    """Raise :class:`DepthError` unless ``depth`` is a (height, width) uint16/float image."""
    if depth.ndim != 2:
        raise DepthError(f"depth image has shape {depth.shape}, expected 2-D (one channel)")
    if depth.dtype not in (np.uint16, np.float32, np.float64):
        raise DepthError(f"depth image has dtype {depth.dtype}, expected uint16 (16UC1) or float32 (32FC1)")
    if depth.shape != (camera.height, camera.width):
        raise DepthError(
            f"depth image is {depth.shape[1]}x{depth.shape[0]} but the camera is {camera.width}x{camera.height}"
        )


def uboxes(counts: NDArray[np.integer], fx: float, params: DetectParams) -> UBoxes:
    """:func:`uboxes_fixed_bins`, with ``poi_window`` > 0 on the counts summed over the
    range-dependent depth window of :mod:`mavtool.detect.range_window` and the boxes' bins
    taken from their columns' depth modes (:func:`~mavtool.detect.range_window.mode_depth`)."""
    radius = window_radius(fx, params)
    return windowed_uboxes(windowed_counts(counts, radius) if radius.any() else counts, fx, params)


def windowed_uboxes(counts_w: NDArray[np.integer], fx: float, params: DetectParams) -> UBoxes:
    """:func:`uboxes` from the windowed map ``counts_w`` (= the U-map where r_k = 0 everywhere)."""
    radius = window_radius(fx, params)
    boxes = uboxes_fixed_bins(counts_w, fx, params)
    return mode_depth(counts_w, boxes, fx, params, radius) if radius.any() and len(boxes) else boxes


def uboxes_fixed_bins(counts: NDArray[np.integer], fx: float, params: DetectParams) -> UBoxes:
    """U-map boxes of one U-depth map: :func:`~mavtool.detect.segments.ubox_from_counts`,
    and with ``seed_span`` also the clusters seen corner-on.

    Deviation from SPEC §4.2 (with ``seed_span``, the default): a cluster of POI runs that
    holds no line segment is still an obstacle when its column span exceeds
    T_LINE = f T_w / d at its nearest bin. A box seen corner-on (a walker walking
    diagonally to the view) leaves a diagonal streak in the U-map, a few columns per
    depth bin, that no single bin row makes longer than T_LINE: SPEC's rule loses it
    for seconds while it is in full view. The near edge d_t is then the nearest run of
    the streak (its corner).
    """
    if not (params.seed_span and params.grow_clusters):
        return ubox_from_counts(counts, fx, params)
    runs = poi_runs(poi_mask(counts, fx, params), params)
    if len(runs) == 0:
        return ubox_from_counts(counts, fx, params)
    long = long_runs(runs, fx, params)
    lab = segment_clusters(runs, params, (counts.shape[0], counts.shape[1]))
    m = int(lab.max()) + 1
    big = np.iinfo(np.int64).max
    k_all = np.full(m, big)
    k_seed = np.full(m, big)
    k_far = np.full(m, -1)
    c_left = np.full(m, big)
    c_right = np.full(m, -1)
    np.minimum.at(k_all, lab, runs.row)
    np.minimum.at(k_seed, lab[long], runs.row[long])
    np.maximum.at(k_far, lab, runs.row)
    np.minimum.at(c_left, lab, runs.start)
    np.maximum.at(c_right, lab, runs.end)
    t_line = thresholds(fx, params).t_line
    has_seed = k_seed < big
    spans = ~has_seed & (c_right - c_left + 1 > t_line[k_all])
    keep = has_seed | spans
    # near edge: of the line segments when the cluster has any (as cluster_boxes), else of all runs
    k_near = np.where(has_seed, k_seed, k_all)
    return UBoxes(k_near[keep], k_far[keep], c_left[keep], c_right[keep])


def detect_frame(
    depth: NDArray[np.generic],
    camera: PinholeCamera,
    params: DetectParams,
    T_W_C: FloatArray | None = None,
) -> FrameDetections:
    """Detect obstacles in one depth image.

    Args:
        depth: (H, W) uint16 (``params.depth_scale`` m per unit) or float metres; 0 and
            NaN are no data.
        camera: intrinsics matching the image.
        T_W_C: 4x4 pose of the optical frame in the world; without it the world
            quantities equal the body-frame ones (yaw 0) and no floor is removed.
    Returns:
        the cubes; a frame without any valid pixel is flagged ``empty``. Boxes cut by the
        image border or by a nearer obstacle get a larger lateral covariance
        (:func:`~mavtool.detect.cubes.inflate_truncated`, ``edge_sigma``), and boxes cut by a
        nearer obstacle a larger length variance (:mod:`~mavtool.detect.occlusion`). With
        ``column_depths`` d_t, d_b are the column-centroid depths of
        :func:`~mavtool.detect.range_window.column_depths`.
    """
    check_depth(depth, camera)
    ud = udepth_map(depth, params)
    if ud.n_valid == 0:
        return FrameDetections(Cubes.empty(), True, 0)
    radius = window_radius(camera.fx, params)
    counts_w = windowed_counts(ud.counts, radius) if radius.any() else ud.counts
    boxes = windowed_uboxes(counts_w, camera.fx, params)
    if len(boxes) == 0:
        return FrameDetections(Cubes.empty(), False, ud.n_valid)
    r0, r1 = box_rows(ud, boxes, camera, params, T_W_C)
    ok = r0 >= 0
    boxes = UBoxes(boxes.k_near[ok], boxes.k_far[ok], boxes.c_left[ok], boxes.c_right[ok])
    p_B, size, px, d_t, d_b = body_cubes(boxes, r0[ok], r1[ok], camera, params)
    if params.column_depths:
        d_b_bins = d_b
        d_t, d_b = column_depths(ud.counts, boxes, camera.fx, params, counts_w)
        p_B, size = with_depths(p_B, size, d_b_bins, d_t, d_b, params)
    cov_p_B, cov_s, cov_ps = body_covariances(p_B, size, camera, params)
    if params.edge_sigma > 0 or params.occluded_depth_sigma > 0:
        truncated = truncated_edges(px, d_t, camera)
        if params.edge_sigma > 0:
            cov_p_B, cov_s, cov_ps = inflate_truncated(cov_p_B, cov_s, cov_ps, truncated, params)
        if params.occluded_depth_sigma > 0:
            occ = occluded_sides(px, d_t, camera, truncated=truncated)
            cov_p_B, cov_s, cov_ps = inflate_occluded_depth(cov_p_B, cov_s, cov_ps, occ, params)
    if T_W_C is None:
        p_W, cov_W, cov_s_H, yaw = p_B, cov_p_B + params.sigma_mav**2 * np.eye(3), cov_s, 0.0
    else:
        p_W, cov_W, cov_s_H, cov_ps, yaw = to_world(p_B, cov_p_B, cov_s, cov_ps, T_W_C, params)
    cubes = Cubes(p_B, size, cov_p_B, cov_s_H, cov_ps, p_W, cov_W, np.full(len(p_B), yaw), px, d_t, d_b)
    return FrameDetections(cubes, False, ud.n_valid)
