"""Range-dependent POI window, column-centroid depths and the occluded-box covariance.

Expected values are closed forms (the stereo error formula, sums by explicit loops, the
centroid of a two-bin split, a Gaussian surface's mean depth), not measured outputs.
"""

from __future__ import annotations

import numpy as np

from mavtool.camera import PinholeCamera
from mavtool.detect.cubes import body_cubes
from mavtool.detect.detector import uboxes
from mavtool.detect.occlusion import inflate_occluded_depth, occluded_sides
from mavtool.detect.params import DetectParams
from mavtool.detect.range_window import column_depths, window_radius, windowed_counts
from mavtool.detect.segments import UBoxes

CAM = PinholeCamera(424, 240, 212.13645, 211.83443, 212.85793, 119.22672)  # the synthetic D435i depth camera


def test_window_radius_follows_the_stereo_error() -> None:
    # bin 90: centre 4.525 m, sigma_q = 4.525^2 0.08 / (212.13645 0.05) = 0.15443 m = 3.09 bins
    r = window_radius(CAM.fx, DetectParams(poi_window=0.5))
    assert r[90] == 1 and r[30] == 0  # 0.5 * 3.09 -> 1; at 1.525 m sigma_q = 0.35 bin -> 0
    assert window_radius(CAM.fx, DetectParams(poi_window=1.0))[90] == 3
    assert not window_radius(CAM.fx, DetectParams(poi_window=0.0)).any()
    assert np.all(np.diff(r) >= 0)  # grows with depth


def test_windowed_counts_equal_explicit_sums() -> None:
    rng = np.random.default_rng(1)
    counts = rng.integers(0, 20, size=(100, 7))
    radius = rng.integers(0, 4, size=100)
    out = windowed_counts(counts, radius)
    for k in range(100):
        lo, hi = max(k - radius[k], 0), min(k + radius[k] + 1, 100)
        assert np.array_equal(out[k], counts[lo:hi].sum(axis=0))


def far_surface_counts(depth_m: float, sigma_m: float, n_px: int, cols: slice, seed: int = 0) -> np.ndarray:
    """(100, 424) U-map of a flat surface at ``depth_m`` seen by columns ``cols`` with n_px
    pixels each, i.i.d. Gaussian depth noise (pixels beyond the 5 m map are dropped)."""
    rng = np.random.default_rng(seed)
    counts = np.zeros((100, CAM.width), dtype=np.int64)
    c = np.arange(CAM.width)[cols]
    d = depth_m + sigma_m * rng.standard_normal((n_px, len(c)))
    k = np.floor(d / 0.05).astype(np.int64)
    inside = k < 100
    np.add.at(counts, (k[inside], np.broadcast_to(c, k.shape)[inside]), 1)
    return counts


def test_window_finds_a_far_surface_spread_over_several_bins() -> None:
    # a 1.8 m tall surface at 4.52 m: 84 px per column; stereo sigma 0.15 m = 3 bins, so the
    # fullest bin holds on average 84 * 0.05 / (0.15 sqrt(2 pi)) = 11 px < T_POI = f 0.3 / 4.5 = 14 px
    # (a few bins pass by chance, too few in a row for a line segment)
    counts = far_surface_counts(4.52, 0.15, 84, slice(150, 200))
    assert len(uboxes(counts, CAM.fx, DetectParams(poi_window=0.0))) == 0
    boxes = uboxes(counts, CAM.fx, DetectParams())
    assert len(boxes) == 1
    assert boxes.c_left[0] == 150 and boxes.c_right[0] == 199
    # its bins are the columns' modes, near the surface's bin 90, not the window-dilated extent
    assert 86 <= boxes.k_near[0] <= boxes.k_far[0] <= 94


def test_column_depths_centroid_of_a_two_bin_split() -> None:
    # noiseless near surface (r = 0): 70 % of each column's 60 pixels in bin 60, 30 % in bin 61
    counts = np.zeros((100, CAM.width), dtype=np.int64)
    counts[60, 100:140] = 42
    counts[61, 100:140] = 18
    boxes = UBoxes(np.array([60]), np.array([61]), np.array([100]), np.array([139]))
    d_t, d_b = column_depths(counts, boxes, CAM.fx, DetectParams())
    # centroid 60 + 0.3 bins: d_t = 60.3 b, d_b = 61.3 b (the bin edges 60 b, 62 b otherwise)
    assert np.allclose(d_t, 60.3 * 0.05) and np.allclose(d_b, 61.3 * 0.05)


def test_column_depths_of_a_far_noisy_surface_are_centred_on_it() -> None:
    depth = 4.517  # not at a bin edge or centre
    par = DetectParams()
    mid = []
    for seed in range(5):
        counts = far_surface_counts(depth, 0.15, 84, slice(150, 200), seed=seed)
        boxes = uboxes(counts, CAM.fx, par)
        assert len(boxes) == 1
        d_t, d_b = column_depths(counts, boxes, CAM.fx, par)
        # a flat surface: d_t ~ depth - b/2, d_b ~ depth + b/2 (pixels count at their bin's near edge)
        mid.append(0.5 * (d_t[0] + d_b[0]) - depth)
        assert d_b[0] - d_t[0] < 0.3  # the spread of 50 column centroids, not the +-3 sigma noise band
    assert np.all(np.abs(mid) < 0.04) and abs(np.mean(mid)) < 0.02


def test_body_cubes_with_column_depths_scale_the_lateral_quantities() -> None:
    # columns 180..219, rows 100..159 (edges 179.5..219.5, 99.5..159.5), bins 39..39 (d_b 2 m);
    # with the column depths d_t = 3.5, d_b = 4 m every lateral quantity is the one at 2 m
    # times 4 / 2, and x = d_b, l = 2 (d_b - d_t)
    boxes = UBoxes(np.array([39]), np.array([39]), np.array([180]), np.array([219]))
    rows = (np.array([100]), np.array([159]))
    p2, s2, *_ = body_cubes(boxes, *rows, CAM, DetectParams())
    p4, s4, _, d_t, d_b = body_cubes(boxes, *rows, CAM, DetectParams(), (np.array([3.5]), np.array([4.0])))
    assert np.allclose(p4[:, 1:], 2.0 * p2[:, 1:]) and np.allclose(s4[:, 1:], 2.0 * s2[:, 1:])
    assert np.allclose(p4[:, 0], 4.0) and np.allclose(s4[:, 0], 1.0) and d_t[0] == 3.5 and d_b[0] == 4.0
    assert np.allclose(s2[:, 1], 40 * 2.0 / CAM.fx)  # 40 columns wide at 2 m


def test_occluded_sides_and_their_length_variance() -> None:
    # box 0 nearer (d_t 2 m) ends at u = 200.5, box 1 (4 m) starts there; box 2 on the left border
    px = np.array([[150.5, 200.5, 20.5, 200.5], [200.5, 240.5, 30.5, 190.5], [-0.5, 40.5, 30.5, 190.5]])
    d_near = np.array([2.0, 4.0, 3.0])
    occ = occluded_sides(px, d_near, CAM)
    assert occ.tolist() == [False, True, False]
    eye = np.tile(np.eye(3), (3, 1, 1))
    cov_p, cov_s, cov_ps = inflate_occluded_depth(eye, eye, 0.5 * eye, occ, DetectParams(occluded_depth_sigma=0.5))
    assert np.array_equal(cov_p, eye) and np.array_equal(cov_ps, 0.5 * eye)  # x and cov(x, l) unchanged
    assert np.allclose(cov_s[:, 0, 0], [1.0, 1.0 + 4 * 0.25, 1.0]) and np.allclose(cov_s[:, 1:, 1:], eye[:, 1:, 1:])
