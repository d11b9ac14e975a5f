"""Camera poses T_W_C at depth stamps, from a pose source and a fixed extrinsic.

A pose source is a trajectory T_W_X (mocap marker M, a VIO body frame, or the camera
itself) and the camera's fixed pose T_X_C in X; T_W_C(t) = T_W_X(t) T_X_C with T_W_X
interpolated at t (positions linearly, rotations by slerp). Stamps outside the
trajectory (beyond ``tolerance``) have no pose.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from os import PathLike

import numpy as np

from mavtool.geometry import FloatArray, quat_wxyz_to_matrix, se3
from mavtool.io.extrinsics import read_transform
from mavtool.lie import interpolate_poses
from mavtool.trajectory import Trajectory


@dataclass(frozen=True)
class CameraPoses:
    """A pose source: ``traj`` (T_W_X), the extrinsic ``T_X_C`` (4x4) and a description."""

    traj: Trajectory
    T_X_C: FloatArray
    description: str
    tolerance: float = 0.02
    _t: FloatArray = field(init=False, repr=False, compare=False)
    _T: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if len(self.traj) < 1:
            raise ValueError("empty pose trajectory")
        _, first = np.unique(self.traj.t, return_index=True)  # one pose per stamp
        object.__setattr__(self, "_t", self.traj.t[first])
        object.__setattr__(self, "_T", self.traj.T_W_X[first])

    def span(self) -> tuple[float, float] | None:
        """First and last stamp of the trajectory, s."""
        return float(self._t[0]), float(self._t[-1])

    def at(self, t: FloatArray) -> tuple[FloatArray, np.ndarray]:
        """T_W_C (n, 4, 4) at stamps ``t`` (n,) seconds and a validity mask (n,).

        Stamps up to ``tolerance`` outside the trajectory take its first / last pose.
        """
        t = np.asarray(t, dtype=np.float64)
        tt: FloatArray = self._t
        valid = (t >= tt[0] - self.tolerance) & (t <= tt[-1] + self.tolerance)
        tc = np.clip(t, tt[0], tt[-1])
        T_W_X, _ = interpolate_poses(tt, self._T, tc, np.inf)
        if len(tt) == 1:
            T_W_X = np.broadcast_to(self._T[0], (len(t), 4, 4))
        return T_W_X @ self.T_X_C, valid


class StreamingCameraPoses:
    """Camera poses from a pose topic read in the same pass as the depth images.

    Samples of T_W_X arrive in time order through :meth:`add`; :meth:`at` interpolates at a
    depth stamp once a sample at or after it has arrived (``last_t``), like
    :class:`CameraPoses` over the whole trajectory.
    """

    def __init__(self, T_X_C: FloatArray, description: str, tolerance: float = 0.02) -> None:
        self.T_X_C = T_X_C
        self.description = description
        self.tolerance = tolerance
        self._n = 0
        self._t = np.empty(1024)
        self._T = np.empty((1024, 4, 4))
        # samples given as position + quaternion (:meth:`add_pq`) are turned into matrices
        # together when needed: rows _n_T.._n of _pq hold (p_W_X, q_W_X wxyz) not yet in _T
        self._pq = np.empty((1024, 7))
        self._n_T = 0

    def span(self) -> tuple[float, float] | None:
        """First and last stamp of the samples so far, s (None before the first)."""
        return (float(self._t[0]), float(self._t[self._n - 1])) if self._n else None

    @property
    def last_t(self) -> float:
        """Stamp of the newest sample, s (-inf before the first)."""
        return float(self._t[self._n - 1]) if self._n else -np.inf

    def _slot(self, t: float) -> int:
        """Index for a sample at ``t``: a repeated stamp replaces the newest sample."""
        if self._n and t == self._t[self._n - 1]:
            self._n -= 1
            self._n_T = min(self._n_T, self._n)
        elif self._n and t < self._t[self._n - 1]:
            raise ValueError(f"pose stamps go backwards ({self._t[self._n - 1] - t:.6f} s)")
        if self._n == len(self._t):
            self._t = np.concatenate([self._t, np.empty_like(self._t)])
            self._T = np.concatenate([self._T, np.empty_like(self._T)])
            self._pq = np.concatenate([self._pq, np.empty_like(self._pq)])
        return self._n

    def add(self, t: float, T_W_X: FloatArray) -> None:
        """Append the sample T_W_X at ``t`` seconds; a repeated stamp replaces the previous sample."""
        self._convert()
        i = self._slot(t)
        self._t[i] = t
        self._T[i] = T_W_X
        self._n = self._n_T = i + 1

    def add_pq(self, t: float, p_W_X: FloatArray | Sequence[float], q_W_X: FloatArray | Sequence[float]) -> None:
        """Append the sample at ``t`` seconds given as position p_W_X (3,) m and quaternion
        q_W_X (4,) (w, x, y, z; normalised here), like ``add(t, se3(quat_wxyz_to_matrix(q), p))``."""
        i = self._slot(t)
        self._t[i] = t
        self._pq[i, :3] = p_W_X
        self._pq[i, 3:] = q_W_X
        self._n = i + 1

    def _convert(self) -> None:
        """Matrices of the samples added with :meth:`add_pq` since the last conversion."""
        a, b = self._n_T, self._n
        if b > a:
            pq = self._pq[a:b]
            self._T[a:b] = se3(quat_wxyz_to_matrix(pq[:, 3:]), pq[:, :3])
            self._n_T = b

    def at(self, t: FloatArray) -> tuple[FloatArray, np.ndarray]:
        """T_W_C (n, 4, 4) at stamps ``t`` (n,) seconds and a validity mask (n,)."""
        t = np.asarray(t, dtype=np.float64)
        if self._n == 0:
            return np.broadcast_to(np.eye(4), (len(t), 4, 4)).copy(), np.zeros(len(t), dtype=bool)
        self._convert()
        tt, TT = self._t[: self._n], self._T[: self._n]
        valid = (t >= tt[0] - self.tolerance) & (t <= tt[-1] + self.tolerance)
        if self._n == 1:
            return np.broadcast_to(TT[0] @ self.T_X_C, (len(t), 4, 4)).copy(), valid
        T_W_X, _ = interpolate_poses(tt, TT, np.clip(t, tt[0], tt[-1]), np.inf)
        return T_W_X @ self.T_X_C, valid


#: keys under which a camera extrinsic may stand in a transform file
TRANSFORM_KEYS = ("T_M_C", "T_X_C", "T_B_C", "T_I_C")


def read_camera_extrinsic(path: str | PathLike[str]) -> FloatArray:
    """The camera extrinsic (e.g. T_M_C from ``mavtool calib-mocap``) in a YAML or JSON file."""
    return read_transform(path, TRANSFORM_KEYS)

