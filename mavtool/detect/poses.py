"""Camera poses T_W_C at depth stamps, from a pose source and a fixed extrinsic.

A pose source is a trajectory T_W_X (mocap marker M, a VIO body frame, or the camera
itself) and the camera's fixed pose T_X_C in X; T_W_C(t) = T_W_X(t) T_X_C with T_W_X
interpolated at t (positions linearly, rotations by slerp). Stamps outside the
trajectory (beyond ``tolerance``) have no pose.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from os import PathLike

import numpy as np

from mavtool.geometry import FloatArray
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


#: keys under which a camera extrinsic may stand in a transform file
TRANSFORM_KEYS = ("T_M_C", "T_X_C", "T_B_C", "T_I_C")


def read_camera_extrinsic(path: str | PathLike[str]) -> FloatArray:
    """The camera extrinsic (e.g. T_M_C from ``mavtool calib-mocap``) in a YAML or JSON file."""
    return read_transform(path, TRANSFORM_KEYS)
