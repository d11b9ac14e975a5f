"""Footprints of tracks in the ground plane: fragments of a tracked obstacle and duplicate tracks.

A track's footprint is the disc of radius min(l, w) / 2 (half its smaller horizontal size)
around its horizontal centre, in the world frame W, m. Two obstacles never stand that close
unless they overlap in space, so a detection inside a footprint is a piece of that obstacle
and a track inside another's is a duplicate (docs/methods.md §5 has no rule for either).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from mavtool.geometry import FloatArray
from mavtool.track.steps import distances as fast_distances

Distances = Callable[[FloatArray, FloatArray], FloatArray]


def horizontal_radius(size: FloatArray) -> FloatArray:
    """(m,) half the smaller horizontal size min(l, w) / 2 of sizes (m, >= 2), m."""
    out: FloatArray = 0.5 * np.minimum(size[:, 0], size[:, 1])
    return out


def inside_any(q: FloatArray, c: FloatArray, size: FloatArray, distances: Distances = fast_distances) -> NDArray[np.bool_]:
    """(n,) whether each horizontal point q (n, 2) lies within half the smaller horizontal
    size (l, w) of any track (centres c (m, 2), sizes (m, 2)), m: a fragment of that obstacle.
    ``distances``: the (n, m) Euclidean distances of two sets of points."""
    out: NDArray[np.bool_] = np.any(distances(q, c) < horizontal_radius(size)[None, :], axis=1)
    return out


def duplicates(
    c: FloatArray, size: FloatArray, hits: NDArray[np.integer], distances: Distances = fast_distances
) -> NDArray[np.bool_]:
    """(m,) tracks that duplicate an older one: horizontal centre c (m, 2) within half the
    smaller horizontal size of both tracks of a track with more hits (ties: the lower index
    stays)."""
    m = len(c)
    r = horizontal_radius(size)
    close = distances(c, c) < np.minimum(r[:, None], r[None, :])
    # j is older than i: more hits, or as many and a lower index; as one integer key
    # (hits (m + 1) - index, exact), older[i, j] = key[j] > key[i]
    key = hits * (m + 1) - np.arange(m)
    older = key[None, :] > key[:, None]
    out: NDArray[np.bool_] = np.any(close & older, axis=1)
    return out
