"""Relative pose error (thesis Eq. 4-5).

For a pair of indices (i, j) of the associated trajectories, with P the (aligned)
estimate and Q the ground truth, both SE(3):
``E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j)``; the translational error is ||trans(E)|| in metres,
the rotational error the angle of rot(E) in degrees.

How pairs are picked (always on the estimate's associated poses, as evo does):
- ``f`` (frames): non-overlapping (0, d), (d, 2d), ...; with ``all_pairs`` (i, i + d) for every i.
- ``s`` (seconds, the thesis's 0.5 s sub-trajectories): from i, j is the first pose at least
  ``delta`` seconds later (minus 1 % tolerance for jitter); non-overlapping pairs continue
  from j, ``all_pairs`` starts one at every i.
- ``m`` (metres): as ``s`` with the travelled path length of the estimate instead of time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from mavtool.geometry import FloatArray, rotation_angle, se3_inverse
from mavtool.trajectory import Trajectory

RpeUnit = Literal["s", "m", "f"]

#: relative tolerance on the delta for the 's' and 'm' units
DELTA_TOL = 0.01


@dataclass(frozen=True)
class RpeSeries:
    """Per-pair errors and the pairs' indices into the associated trajectories."""

    i: NDArray[np.intp]
    j: NDArray[np.intp]
    trans: FloatArray
    rot_deg: FloatArray


def pairs(est: Trajectory, delta: float, unit: RpeUnit = "s", all_pairs: bool = False) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Index pairs (i, j) of ``est`` separated by ``delta`` in ``unit``."""
    n = len(est)
    if unit == "f":
        d = round(delta)
        if d < 1 or d != delta:
            raise ValueError(f"frame delta must be a whole number >= 1, got {delta}")
        if all_pairs:
            i = np.arange(max(n - d, 0))
            return i, i + d
        ids = np.arange(0, n, d)
        return ids[:-1], ids[1:]
    if delta <= 0:
        raise ValueError(f"delta must be positive, got {delta}")
    if unit == "s":
        axis = est.t - est.t[0]
    elif unit == "m":
        axis = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(est.p_W, axis=0), axis=1))])
    else:
        raise ValueError(f"unknown RPE unit {unit!r}")
    target = delta * (1.0 - DELTA_TOL)
    # first index j with axis[j] >= axis[i] + target, for every i (axis is non-decreasing)
    nxt = np.searchsorted(axis, axis + target, side="left")
    nxt = np.maximum(nxt, np.arange(n) + 1)
    if all_pairs:
        i = np.flatnonzero(nxt < n)
        return i, nxt[i]
    chain = []
    k = 0
    while k < n and nxt[k] < n:  # walks the pairs, not the samples: len(chain) = number of pairs
        chain.append(k)
        k = int(nxt[k])
    i = np.asarray(chain, dtype=np.intp)
    return i, nxt[i].astype(np.intp)


def rpe(ref: Trajectory, est: Trajectory, i: NDArray[np.intp], j: NDArray[np.intp]) -> RpeSeries:
    """RPE of the associated trajectories over the index pairs (i, j)."""
    Q, P = ref.T_W_X, est.T_W_X
    dQ = se3_inverse(Q[i]) @ Q[j]
    dP = se3_inverse(P[i]) @ P[j]
    E = se3_inverse(dQ) @ dP
    return RpeSeries(i, j, np.linalg.norm(E[:, :3, 3], axis=1), np.degrees(rotation_angle(E[:, :3, :3])))
