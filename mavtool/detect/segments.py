"""Points of interest, line segments and U-map boxes (SPEC §4.2).

A bin (k, u) of the U-depth map is a point of interest (POI) when its count exceeds
T_POI = f T_h / d_k, the pixel height of an obstacle T_h tall at the bin's centre depth
d_k = (k + 1/2) b. POIs of one bin row are joined into horizontal line segments (gaps
of up to ``segment_gap`` columns are bridged); segments shorter than
T_LINE = f T_w / d_k columns are dropped. Kept segments touching across adjacent depth
bins (8-connectivity in the map, or ``cluster_bin_gap`` bins apart) form one cluster,
whose bounding rectangle is a U-map box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mavtool.detect.params import DetectParams

IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Segments:
    """Line segments of POIs: bin row, first and last column (inclusive)."""

    row: IntArray
    start: IntArray
    end: IntArray

    def __len__(self) -> int:
        return len(self.row)


@dataclass(frozen=True)
class UBoxes:
    """U-map boxes as index ranges (all inclusive), one entry per cluster.

    ``k_near``/``k_far`` are the nearest/farthest depth bins, ``c_left``/``c_right``
    the first/last image columns. In metres and pixels (SPEC §4.2 corners):
    d_t = k_near b, d_b = (k_far + 1) b, u_l = c_left - 1/2, u_r = c_right + 1/2.
    """

    k_near: IntArray
    k_far: IntArray
    c_left: IntArray
    c_right: IntArray

    def __len__(self) -> int:
        return len(self.k_near)


def bin_centres(params: DetectParams) -> NDArray[np.float64]:
    """(n_bins,) centre depth of each bin, m."""
    centres: NDArray[np.float64] = (np.arange(params.n_bins, dtype=np.float64) + 0.5) * params.bin_size
    return centres


def poi_mask(counts: NDArray[np.integer], fx: float, params: DetectParams) -> NDArray[np.bool_]:
    """(n_bins, W) True where the U-map count exceeds T_POI = f T_h / d_bin."""
    t_poi = fx * params.t_h / bin_centres(params)
    # integer counts: count > t iff count > floor(t), an integer comparison (cheaper)
    if counts.dtype.kind in "iu":
        mask: NDArray[np.bool_] = counts > np.floor(t_poi).astype(np.int64)[:, None]
    else:
        mask = counts > t_poi[:, None]
    return mask


def poi_runs(poi: NDArray[np.bool_], params: DetectParams) -> Segments:
    """All horizontal runs of POIs of each bin row (gaps of ``segment_gap`` bridged)."""
    n, w = poi.shape
    padded = np.zeros((n, w + 2), dtype=bool)
    padded[:, 1:-1] = poi
    # changes between neighbouring cells; in each row they alternate run start, one past its end
    flips = np.flatnonzero(padded[:, 1:] != padded[:, :-1])
    starts, ends = flips[0::2], flips[1::2]  # in the (w + 1)-wide rows of changes
    row = starts // (w + 1)
    start = starts % (w + 1)
    end = ends % (w + 1) - 1
    if len(row) and params.segment_gap > 0:
        same_row = row[1:] == row[:-1]
        bridged = same_row & (start[1:] - end[:-1] - 1 <= params.segment_gap)
        first = np.concatenate([[True], ~bridged])
        last = np.concatenate([~bridged, [True]])
        row, start, end = row[first], start[first], end[last]
    return Segments(row, start, end)


def long_runs(runs: Segments, fx: float, params: DetectParams) -> NDArray[np.bool_]:
    """Which runs are line segments: longer than T_LINE = f T_w / d_bin columns."""
    t_line = fx * params.t_w / bin_centres(params)
    keep: NDArray[np.bool_] = (runs.end - runs.start + 1) > t_line[runs.row]
    return keep


def line_segments(poi: NDArray[np.bool_], fx: float, params: DetectParams) -> Segments:
    """Horizontal runs of POIs longer than T_LINE = f T_w / d_bin (gaps bridged)."""
    runs = poi_runs(poi, params)
    keep = long_runs(runs, fx, params)
    return Segments(runs.row[keep], runs.start[keep], runs.end[keep])


def segment_mask(seg: Segments, shape: tuple[int, int]) -> NDArray[np.bool_]:
    """Paint the segments into an (n_bins, W) boolean map (difference array + cumsum)."""
    n, w = shape
    diff = np.zeros((n, w + 1), dtype=np.int16)
    # runs of one row are separated by at least one empty column: all positions differ
    diff[seg.row, seg.start] = 1
    diff[seg.row, seg.end + 1] = -1
    mask: NDArray[np.bool_] = np.cumsum(diff, axis=1, dtype=np.int16)[:, :w] > 0
    return mask


def neighbour_pairs(seg: Segments, gap: int) -> tuple[IntArray, IntArray]:
    """All pairs (i, j), i < j, of segments whose bins differ by 1..``gap`` and whose column
    ranges touch or overlap (start_j <= end_i + 1 and start_i <= end_j + 1).

    Segments must be sorted by (row, start) and not overlap within a row (as from
    :func:`poi_runs`); then the ends of one row are sorted too and the partners of segment
    i in a given row are one contiguous range, found by two ``searchsorted`` calls.
    """
    m = len(seg)
    key_s = seg.row * (1 << 20) + seg.start  # (row, start) and (row, end) as sortable keys
    key_e = seg.row * (1 << 20) + seg.end
    ii: list[IntArray] = []
    jj: list[IntArray] = []
    idx = np.arange(m, dtype=np.int64)
    for dr in range(1, gap + 1):
        row = seg.row + dr
        # partners j in bin row + dr: end_j >= start_i - 1 and start_j <= end_i + 1
        lo = np.searchsorted(key_e, row * (1 << 20) + seg.start - 1, side="left")
        hi = np.searchsorted(key_s, row * (1 << 20) + seg.end + 1, side="right")
        n = np.maximum(hi - lo, 0)
        if not n.any():
            continue
        i = np.repeat(idx, n)
        offs = np.arange(int(n.sum()), dtype=np.int64) - np.repeat(np.cumsum(n) - n, n)
        ii.append(i)
        jj.append(lo[i] + offs)
    if not ii:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(ii), np.concatenate(jj)


def components(m: int, i: IntArray, j: IntArray) -> IntArray:
    """Connected components of the graph on m nodes with edges (i, j): the label of each
    node is the smallest node of its component (min-label propagation with pointer jumping)."""
    lab = np.arange(m, dtype=np.int64)
    if len(i) == 0:
        return lab
    while True:
        new = lab.copy()
        np.minimum.at(new, lab[i], lab[j])
        np.minimum.at(new, lab[j], lab[i])
        while True:  # pointer jumping: follow labels to their roots
            nxt = new[new]
            if np.array_equal(nxt, new):
                break
            new = nxt
        if np.array_equal(new, lab):
            return lab
        lab = new


def segment_clusters(seg: Segments, params: DetectParams, shape: tuple[int, int] | None = None) -> NDArray[np.int64]:
    """Cluster label (0..m-1) of every segment.

    Segments are neighbours when their bins differ by at most ``cluster_bin_gap`` and
    their column ranges touch or overlap (8-connectivity in the U-map; segments of one bin
    row never touch, runs being separated by empty columns). Clusters are the connected
    components of that graph, numbered in the order of their first segment in (bin, column)
    order: the labels ``scipy.ndimage.label`` gives the painted map (first cell of each
    segment), without painting it. ``shape`` is accepted for compatibility and unused.
    """
    m = len(seg)
    if m == 0:
        return np.zeros(0, dtype=np.int64)
    key = seg.row * (1 << 20) + seg.start
    sorted_ = bool(np.all(key[1:] > key[:-1]))  # as poi_runs makes them
    order = np.arange(m) if sorted_ else np.lexsort((seg.start, seg.row))
    s = seg if sorted_ else Segments(seg.row[order], seg.start[order], seg.end[order])
    i, j = neighbour_pairs(s, max(int(params.cluster_bin_gap), 1))
    root = components(m, i, j)
    # dense labels in the order of the roots (each component's first segment)
    is_root = root == np.arange(m)
    dense = (np.cumsum(is_root) - 1)[root].astype(np.int64)
    if sorted_:
        return dense
    out = np.empty(m, dtype=np.int64)
    out[order] = dense
    return out


def cluster_boxes(
    seg: Segments,
    params: DetectParams,
    seeds: NDArray[np.bool_] | None = None,
    shape: tuple[int, int] | None = None,
) -> UBoxes:
    """Group segments of adjacent depth bins into clusters and return their boxes.

    With ``seeds`` (a mask over ``seg``), only clusters holding at least one seed segment
    are kept (see :func:`ubox_from_counts`).
    """
    lab = segment_clusters(seg, params, shape)
    if seeds is None:
        seeds = np.ones(len(seg), dtype=bool)
    if len(lab) and not seeds.all():
        keep_label = np.zeros(int(lab.max()) + 1, dtype=bool)
        keep_label[lab[seeds]] = True
        keep = keep_label[lab]
        seg, seeds = Segments(seg.row[keep], seg.start[keep], seg.end[keep]), seeds[keep]
        lab = np.unique(lab[keep], return_inverse=True)[1].astype(np.int64)
    if len(lab) == 0:
        empty = np.zeros(0, dtype=np.int64)
        return UBoxes(empty, empty, empty, empty)
    m = int(lab.max()) + 1
    big = np.iinfo(np.int64).max
    k_near = np.full(m, big)
    c_left = np.full(m, big)
    k_far = np.full(m, -1)
    c_right = np.full(m, -1)
    # the near edge comes from the line segments only: short runs in nearer bins are the
    # noise tail of the front surface, not its depth
    np.minimum.at(k_near, lab[seeds], seg.row[seeds])
    np.maximum.at(k_far, lab, seg.row)
    np.minimum.at(c_left, lab, seg.start)
    np.maximum.at(c_right, lab, seg.end)
    return UBoxes(k_near, k_far, c_left, c_right)


def ubox_from_counts(counts: NDArray[np.integer], fx: float, params: DetectParams) -> UBoxes:
    """POIs -> segments -> clusters -> U-map boxes for one U-depth map.

    With ``grow_clusters`` (default) a cluster also takes the shorter POI runs connected
    to its line segments: the oblique side of an obstacle leaves a diagonal streak of
    short runs in the U-map (few columns per depth bin) that no single bin row makes
    longer than T_LINE. A cluster still needs one segment longer than T_LINE, and its
    near edge d_t is the nearest of its segments (not of the added runs).
    Without it, only the segments longer than T_LINE are grouped (SPEC §4.2 literally).
    """
    poi = poi_mask(counts, fx, params)
    runs = poi_runs(poi, params)
    long = long_runs(runs, fx, params)
    shape = (counts.shape[0], counts.shape[1])
    if params.grow_clusters:
        return cluster_boxes(runs, params, seeds=long, shape=shape)
    return cluster_boxes(Segments(runs.row[long], runs.start[long], runs.end[long]), params, shape=shape)
