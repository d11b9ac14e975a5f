"""Grid detection: per-cell maximum and minimum, strongest first, distance to tracked features."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mavtool.errors import ParamError
from mavtool.vio.features import corners, detect_on_grid, detection_mask
from mavtool.vio.frontend_params import FrontEndParams
from tests.vio.synthetic_images import texture

H, W = 240, 424
P = FrontEndParams(grid_rows=4, grid_cols=5, min_per_cell=6, max_per_cell=10)


def _cells(uv: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """Counts per cell (rows, cols), written out here: cell of pixel u is floor(u / (W / cols))."""
    counts = np.zeros((rows, cols), int)
    for u, v in uv:
        counts[min(int(v // (H / rows)), rows - 1), min(int(u // (W / cols)), cols - 1)] += 1
    return counts


@pytest.mark.parametrize("detector", ["fast", "gftt"])
def test_each_cell_gets_its_maximum_on_rich_texture(detector: str) -> None:
    p = dataclasses.replace(P, detector=detector)  # type: ignore[arg-type]
    img = texture(H, W, seed=3)
    uv = detect_on_grid(img, np.zeros((0, 2)), p)
    assert (_cells(uv, 4, 5) == 10).all()


def test_kept_corners_are_the_strongest_of_their_cell() -> None:
    img = texture(H, W, seed=4)
    mask = detection_mask((H, W), np.zeros((0, 2)), P.min_distance, P.border)
    cand, resp = corners(img, mask, P)
    uv = detect_on_grid(img, np.zeros((0, 2)), P)
    expected = []
    for r in range(4):
        for c in range(5):
            inside = [(s, tuple(x)) for x, s in zip(cand, resp, strict=True)
                      if min(int(x[1] // (H / 4)), 3) == r and min(int(x[0] // (W / 5)), 4) == c]
            inside.sort(key=lambda e: -e[0])
            expected += [e[1] for e in inside[:10]]
    assert sorted(map(tuple, uv)) == sorted(expected)


def test_tops_up_only_cells_below_minimum_and_keeps_away_from_tracked() -> None:
    img = texture(H, W, seed=5)
    cw = W / 5
    # three tracked features in cell (0, 0) (below the minimum 6), eight in cell (0, 1)
    tracked = np.array([[20.0 + 15 * i, 30.0] for i in range(3)] + [[cw + 10 + 8 * i, 40.0] for i in range(8)])
    uv = detect_on_grid(img, tracked, P)
    counts = _cells(uv, 4, 5)
    assert counts[0, 0] == 10 - 3
    assert counts[0, 1] == 0
    assert counts[1:, :].min() == 10
    cheb = np.abs(uv[:, None, :] - tracked[None, :, :]).max(axis=2)
    assert cheb.min() > P.min_distance - 0.5
    assert (uv[:, 0] >= P.border).all() and (uv[:, 0] < W - P.border).all()
    assert (uv[:, 1] >= P.border).all() and (uv[:, 1] < H - P.border).all()


def test_full_cells_detect_nothing() -> None:
    img = texture(H, W, seed=6)
    first = detect_on_grid(img, np.zeros((0, 2)), P)
    again = detect_on_grid(img, first, P)
    assert again.shape == (0, 2)


def test_min_above_max_is_a_param_error() -> None:
    with pytest.raises(ParamError, match="min_per_cell"):
        FrontEndParams(min_per_cell=11, max_per_cell=10)


def test_no_new_corner_near_a_tracked_feature() -> None:
    img = texture(H, W, seed=7)
    first = detect_on_grid(img, np.zeros((0, 2)), P)
    # every third corner is tracked, 2 px off the corner itself: the corners stay in the image
    tracked = first[::3] + 2.0
    uv = detect_on_grid(img, tracked, P)
    assert uv.shape[0] > 50
    cheb = np.abs(uv[:, None, :] - tracked[None, :, :]).max(axis=2)
    assert cheb.min() > P.min_distance - 0.5


def test_prune_per_cell_keeps_the_longest_tracks() -> None:
    from mavtool.vio.features import prune_per_cell

    shape = (240, 424)
    p = dataclasses.replace(P, grid_rows=2, grid_cols=2, max_tracked_per_cell=2)
    # cell 0 (top left): ids 7, 3, 9; cell 1 (top right): 5; cell 3 (bottom right): 8, 1, 4, 2
    uv = np.array([[10, 10], [20, 30], [100, 50], [300, 40], [400, 200], [300, 150], [250, 230], [220, 121]], float)
    ids = np.array([7, 3, 9, 5, 8, 1, 4, 2])
    keep = prune_per_cell(uv, ids, shape, p)
    assert sorted(ids[keep].tolist()) == [1, 2, 3, 5, 7]
    assert prune_per_cell(uv, ids, shape, dataclasses.replace(p, max_tracked_per_cell=0)).all()
