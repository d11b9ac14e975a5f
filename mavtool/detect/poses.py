"""Camera poses T_W_C at depth stamps, from a pose source and a fixed extrinsic.

A pose source is a trajectory T_W_X (mocap marker M, a VIO body frame, or the camera
itself) and the camera's fixed pose T_X_C in X; T_W_C(t) = T_W_X(t) T_X_C with T_W_X
interpolated at t (positions linearly, rotations by slerp). Stamps outside the
trajectory (beyond ``tolerance``) have no pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from os import PathLike

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from mavtool.geometry import FloatArray, se3
from mavtool.io.extrinsics import read_transform
from mavtool.trajectory import Trajectory


@dataclass(frozen=True)
class CameraPoses:
    """A pose source: ``traj`` (T_W_X), the extrinsic ``T_X_C`` (4x4) and a description."""

    traj: Trajectory
    T_X_C: FloatArray
    description: str
    tolerance: float = 0.02

    def __post_init__(self) -> None:
        if len(self.traj) < 1:
            raise ValueError("empty pose trajectory")
        # built once: interpolating one stamp per depth frame must not rebuild them
        slerp = Slerp(self.traj.t, Rotation.from_matrix(self.traj.R_W_X)) if len(self.traj) > 1 else None
        object.__setattr__(self, "_slerp", slerp)

    def at(self, t: FloatArray) -> tuple[FloatArray, np.ndarray]:
        """T_W_C (n, 4, 4) at stamps ``t`` (n,) seconds and a validity mask (n,)."""
        t = np.asarray(t, dtype=np.float64)
        tt = self.traj.t
        valid = (t >= tt[0] - self.tolerance) & (t <= tt[-1] + self.tolerance)
        tc = np.clip(t, tt[0], tt[-1])
        p = np.stack([np.interp(tc, tt, self.traj.p_W[:, i]) for i in range(3)], axis=-1)
        slerp = getattr(self, "_slerp", None)
        if slerp is None:
            R = np.repeat(self.traj.R_W_X[:1], len(t), axis=0)
        else:
            R = slerp(tc).as_matrix()
        T_W_X = se3(R, p)
        return T_W_X @ self.T_X_C, valid


#: keys under which a camera extrinsic may stand in a transform file
TRANSFORM_KEYS = ("T_M_C", "T_X_C", "T_B_C", "T_I_C")


def read_camera_extrinsic(path: str | PathLike[str]) -> FloatArray:
    """The camera extrinsic (e.g. T_M_C from ``mavtool calib-mocap``) in a YAML or JSON file."""
    return read_transform(path, TRANSFORM_KEYS)
