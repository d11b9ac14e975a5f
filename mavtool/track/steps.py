"""The replaceable numeric steps of the tracker, passed to :class:`~mavtool.track.tracker.Tracker`.

:class:`TrackKernels` holds the functions the tracker (and its IMM bank,
:class:`~mavtool.track.velocity.ImmBank`) calls for the Kalman filter, the gates, the
assignment and its bookkeeping; the default is the shipped fast set. A caller (a test)
passes another set, e.g. straightforward references, to compare the tracks they give.

The fast bookkeeping steps are here too: each gives the numbers of the obvious numpy call
named in its docstring, cheaper (a frame has few tracks, so the per-call cost of numpy
dominates). Units: positions m, in the world frame W.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mavtool.geometry import FloatArray
from mavtool.track import kalman
from mavtool.track.assignment import assign, gate_threshold


def distances(a: FloatArray, b: FloatArray) -> FloatArray:
    """(n, m) Euclidean distances of the rows of a (n, k) and b (m, k); the same numbers as
    ``np.linalg.norm(a[:, None] - b[None], axis=-1)`` without its overhead."""
    d = a[:, None, :] - b[None, :, :]
    out: FloatArray = np.sqrt(np.add.reduce(d * d, axis=-1))
    return out


def camera_distance(p_W: FloatArray, p_W_cam: FloatArray) -> FloatArray:
    """(n,) distances of points p_W (n, 3) from the camera at p_W_cam (3,), m
    (``np.linalg.norm(p_W - p_W_cam, axis=1)``'s numbers)."""
    d = p_W - p_W_cam
    out: FloatArray = np.sqrt(np.add.reduce(d * d, axis=1))
    return out


def drop_far_spawns(
    new: NDArray[np.intp], z: FloatArray, p_W_cam: FloatArray, max_distance: float
) -> tuple[NDArray[np.intp], int]:
    """Detections ``new`` (indices into z) that would start tracks, without those farther than
    ``max_distance`` from the camera, and how many were dropped.

    Such a track would be deleted in the same step (the deletion's distance test on the same
    numbers), and, coming after every existing track, it could only make a *later* new track
    a duplicate; so the far ones are dropped only when they all come after the near ones,
    and the caller still uses up their ids: the tracks and ids are exactly those of spawning
    and deleting them. Otherwise nothing is dropped. (The reference: drop none.)
    """
    far = ~(camera_distance(z[new, :3], p_W_cam) <= max_distance)
    if not far.any():
        return new, 0
    first_far = int(np.argmax(far))
    if not far[first_far:].all():
        return new, 0
    return new[:first_far], len(new) - first_far


def surely_outside(y: FloatArray, S: FloatArray, gate: float) -> NDArray[np.bool_]:
    """Where y^T S^-1 y (S SPD, (..., k, k); y (..., k)) is certainly not below ``gate``,
    without factorising S: y^T S^-1 y >= |y|^2 / lambda_max(S) >= |y|^2 / trace(S), here
    with a factor 2 of margin, far above the rounding of either side. Where this is True, the
    Mahalanobis test against ``gate`` gives False for certain. (The reference: nowhere.)"""
    out: NDArray[np.bool_] = np.add.reduce(y * y, axis=-1) > 2.0 * gate * np.trace(S, axis1=-2, axis2=-1)
    return out


def unused_mask(n: int, used: NDArray[np.integer]) -> NDArray[np.bool_]:
    """(n,) True for the indices 0..n-1 not in ``used`` (``~np.isin(np.arange(n), used)``)."""
    mask = np.ones(n, dtype=bool)
    mask[used] = False
    return mask


def unused(n: int, used: NDArray[np.integer]) -> NDArray[np.intp]:
    """Sorted indices 0..n-1 not in ``used`` (``np.setdiff1d(np.arange(n), used)``, cheaper)."""
    return np.flatnonzero(unused_mask(n, used))


@dataclass(frozen=True)
class TrackKernels:
    """The numeric steps of the tracker (defaults: the shipped fast ones).

    Attributes:
        predict: (x (n, 9), P (n, 9, 9), dt s, accel_psd, size_psd) -> predicted x, P
            (:func:`mavtool.track.kalman.predict`).
        innovation: (x, P, z (nd, 6), R (nd, 6, 6)) -> y (nt, nd, 6), S (nt, nd, 6, 6), all pairs.
        update_many: (x (m, 9), P, z (m, 6), R) -> updated x, P (Joseph form).
        mahalanobis2_log_det: (y, S) -> y^T S^-1 y and log |S| over the leading axes.
        gate_threshold: (probability, dof) -> chi-square gate on the Mahalanobis distance squared.
        assign: (d2 (nt, nd), log|S| (nt, nd), gate) -> (m, 2) optimal gated (track, detection) pairs.
        distances, camera_distance, drop_far_spawns, surely_outside, unused, unused_mask:
            the bookkeeping steps of this module.
    """

    predict: Callable[[FloatArray, FloatArray, float, float, float], tuple[FloatArray, FloatArray]] = kalman.predict
    innovation: Callable[[FloatArray, FloatArray, FloatArray, FloatArray], tuple[FloatArray, FloatArray]] = (
        kalman.innovation)
    update_many: Callable[[FloatArray, FloatArray, FloatArray, FloatArray], tuple[FloatArray, FloatArray]] = (
        kalman.update_many)
    mahalanobis2_log_det: Callable[[FloatArray, FloatArray], tuple[FloatArray, FloatArray]] = (
        kalman.mahalanobis2_log_det)
    gate_threshold: Callable[[float, int], float] = gate_threshold
    assign: Callable[[FloatArray, FloatArray, float], NDArray[np.int64]] = assign
    distances: Callable[[FloatArray, FloatArray], FloatArray] = distances
    camera_distance: Callable[[FloatArray, FloatArray], FloatArray] = camera_distance
    drop_far_spawns: Callable[
        [NDArray[np.intp], FloatArray, FloatArray, float], tuple[NDArray[np.intp], int]] = drop_far_spawns
    surely_outside: Callable[[FloatArray, FloatArray, float], NDArray[np.bool_]] = surely_outside
    unused: Callable[[int, NDArray[np.integer]], NDArray[np.intp]] = unused
    unused_mask: Callable[[int, NDArray[np.integer]], NDArray[np.bool_]] = unused_mask


#: the shipped fast kernels (the default of every tracker)
FAST_TRACK_KERNELS = TrackKernels()
