"""Partly visible and corner-on obstacles: what the detector hands the tracker.

Truncated box edges (image border, nearer obstacle) and their covariance model, the
tracker placing a partly hidden obstacle from its visible edge, and clusters seen
corner-on (no line segment) kept by their column span.
"""

from __future__ import annotations

import numpy as np

from mavtool.camera import D435I_DEPTH
from mavtool.detect.cubes import inflate_truncated, truncated_edges
from mavtool.detect.detector import uboxes
from mavtool.detect.params import DetectParams
from mavtool.track import kalman


def test_truncated_edges_at_the_border_and_behind_a_nearer_box() -> None:
    cam = D435I_DEPTH
    px = np.array([
        [-0.5, 60.5, 20.5, 200.5],  # touches the left image border
        [100.5, 150.5, 10.5, 200.5],  # near obstacle
        [150.5, 190.5, 30.5, 180.5],  # farther, its left edge is the near one's right edge
        [300.5, 350.5, 10.5, cam.height - 0.5],  # touches the bottom border
    ])
    d_near = np.array([3.0, 2.0, 3.5, 2.5])
    tr = truncated_edges(px, d_near, cam)
    assert tr.tolist() == [
        [True, False, False, False],
        [False, False, False, False],  # the farther box does not truncate the nearer one
        [True, False, False, False],
        [False, False, False, True],
    ]


def test_inflation_closed_form() -> None:
    par = DetectParams(edge_sigma=1.0)
    z = np.zeros((3, 3, 3))
    tr = np.array([[True, False, False, False], [False, True, False, False], [True, True, True, False]])
    cp, cs, cps = inflate_truncated(z, z, z, tr, par)
    assert np.allclose([cp[0, 1, 1], cs[0, 1, 1], cps[0, 1, 1]], [0.25, 1.0, 0.5])
    assert np.allclose([cp[1, 1, 1], cs[1, 1, 1], cps[1, 1, 1]], [0.25, 1.0, -0.5])
    assert np.allclose([cp[2, 1, 1], cs[2, 1, 1], cps[2, 1, 1]], [0.5, 2.0, 0.0])
    assert np.allclose([cp[2, 2, 2], cs[2, 2, 2], cps[2, 2, 2]], [0.25, 1.0, 0.5])
    assert np.allclose(cp[:, 0, 0], 0.0) and np.allclose(cps[:, 0, 0], 0.0)


def test_partly_hidden_obstacle_is_placed_from_its_visible_edge() -> None:
    # track: centre y = 0, width 0.8 m known well. Detection: hidden a = 0.6 m behind its
    # left (+y) edge, so y_vis = -0.3 and w_vis = 0.2 (the right edge -0.4 is right).
    par = DetectParams(edge_sigma=1.0)
    x = np.array([3.0, 0.0, 0.9, 0.0, 0.0, 0.0, 0.8, 0.8, 1.8])
    P = np.diag([0.3**2] * 3 + [0.5**2] * 3 + [0.01**2] * 3)
    base = 1e-4 * np.eye(3)[None]
    z = np.array([3.0, -0.3, 0.9, 0.8, 0.2, 1.8])
    tr = np.array([[True, False, False, False]])
    cp, cs, cps = inflate_truncated(base, base, np.zeros((1, 3, 3)), tr, par)

    def post_y(cross: np.ndarray) -> float:
        R = np.zeros((6, 6))
        R[:3, :3], R[3:, 3:], R[:3, 3:], R[3:, :3] = cp[0], cs[0], cross, cross.T
        x1, _ = kalman.update(x, P, z, R)
        return float(x1[1])

    assert abs(post_y(cps[0])) < 0.02  # the correlated model recovers the true centre
    # without the correlation it is pulled toward the visible part: scalar Kalman gain on y
    assert np.isclose(post_y(np.zeros((3, 3))), -0.3 * 0.09 / (0.09 + 0.25 + 1e-4))


def test_corner_on_streak_is_kept_by_its_span() -> None:
    par = DetectParams()
    counts = np.zeros((par.n_bins, 424), dtype=np.int32)
    # a box seen corner-on: bins 40..50 (2.0-2.55 m), 4 columns per bin, 100 px each
    for i, k in enumerate(range(40, 51)):
        counts[k, 150 + 4 * i : 154 + 4 * i] = 100
    b = uboxes(counts, D435I_DEPTH.fx, par)
    assert len(b) == 1
    assert (int(b.k_near[0]), int(b.k_far[0]), int(b.c_left[0]), int(b.c_right[0])) == (40, 50, 150, 193)
    # the thesis's rule alone (a run longer than T_LINE ~ 21 columns) finds nothing
    assert len(uboxes(counts, D435I_DEPTH.fx, DetectParams(seed_span=False))) == 0
    # a streak narrower than T_LINE in total is still noise
    small = np.zeros_like(counts)
    small[40:44, 150:154] = 100
    assert len(uboxes(small, D435I_DEPTH.fx, par)) == 0
