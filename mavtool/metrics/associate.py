"""Data association of an estimate with its ground truth.

- ``nearest``: the rule of evo 1.38.1. Take every stamp of the trajectory with fewer
  poses (the estimate when both have the same count) and pair it with the nearest stamp
  of the other, if the two differ by at most ``max_diff`` seconds after adding
  ``t_offset`` to the estimate's stamps. Pairs are not one-to-one: two stamps of the
  shorter trajectory may take the same stamp of the longer one.
- ``interpolate``: the reference is interpolated at each estimate stamp inside its time
  span (positions linear, rotations by slerp); reference gaps longer than ``max_gap``
  seconds are not bridged.
- Unstamped trajectories (KITTI without times) pair by index.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from mavtool.geometry import FloatArray, matrix_to_quat_wxyz
from mavtool.trajectory import Trajectory

SyncMethod = Literal["nearest", "interpolate"]


@dataclass(frozen=True)
class Associated:
    """The matched pairs: ``ref`` and ``est`` have equal length, pose i of one with pose i of the other."""

    ref: Trajectory
    est: Trajectory
    idx_est: NDArray[np.intp]
    method: str


def nearest_indices(t_short: FloatArray, t_long: FloatArray, max_diff: float) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """For each stamp of ``t_short``, the index of the nearest stamp of ``t_long`` within ``max_diff``.

    Both arrays non-decreasing. Ties (equal distance, or a repeated stamp in ``t_long``)
    go to the earliest index, as ``argmin`` over the distances would. Returns (indices
    into t_short, indices into t_long) of the matched pairs.
    """
    j = np.searchsorted(t_long, t_short, side="left")
    lo = np.clip(j - 1, 0, len(t_long) - 1)
    lo = np.searchsorted(t_long, t_long[lo], side="left")  # first of a run of repeated stamps
    hi = np.clip(j, 0, len(t_long) - 1)
    d_lo = np.abs(t_long[lo] - t_short)
    d_hi = np.abs(t_long[hi] - t_short)
    best = np.where(d_lo <= d_hi, lo, hi)
    d = np.minimum(d_lo, d_hi)
    ok = d <= max_diff
    return np.flatnonzero(ok), best[ok]


def associate(
    ref: Trajectory,
    est: Trajectory,
    max_diff: float = 0.01,
    t_offset: float = 0.0,
    method: SyncMethod = "nearest",
    max_gap: float = 1.0,
) -> Associated:
    """Pair the poses of ``est`` with those of ``ref`` (see the module docstring)."""
    if not (ref.stamped and est.stamped):
        n = min(len(ref), len(est))
        idx = np.arange(n)
        return Associated(ref.take(idx), est.take(idx), idx, "index")
    t_est = est.t + t_offset
    if method == "interpolate":
        return _interpolate(ref, est, t_est, max_gap)
    if len(est) > len(ref):
        i_ref, i_est = nearest_indices(ref.t, t_est, max_diff)
    else:
        i_est, i_ref = nearest_indices(t_est, ref.t, max_diff)
    return Associated(ref.take(i_ref), est.take(i_est), i_est, "nearest")


def _interpolate(ref: Trajectory, est: Trajectory, t_est: FloatArray, max_gap: float) -> Associated:
    from mavtool.lie import interpolate_poses

    _, first = np.unique(ref.t, return_index=True)  # one pose per stamp
    if len(first) < len(ref):
        ref = ref.take(first)
    T, ok = interpolate_poses(ref.t, ref.T_W_X, t_est, max_gap)
    keep = np.flatnonzero(ok)
    R = T[keep, :3, :3]
    ref_i = Trajectory(t_est[keep].copy(), T[keep, :3, 3].copy(), matrix_to_quat_wxyz(R), ref.name, True, R)
    return Associated(ref_i, est.take(keep), keep, "interpolate")
