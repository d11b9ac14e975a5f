"""Camera poses T_W_C at depth stamps, from a pose source and a fixed extrinsic.

A pose source is a trajectory T_W_X (mocap marker M, a VIO body frame, or the camera
itself) and the camera's fixed pose T_X_C in X; T_W_C(t) = T_W_X(t) T_X_C with T_W_X
interpolated at t (positions linearly, rotations by slerp). Stamps outside the
trajectory (beyond ``tolerance``) have no pose.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from os import PathLike
from typing import Any

import numpy as np
import yaml
from scipy.spatial.transform import Rotation, Slerp

from mavtool.errors import BadInput
from mavtool.geometry import FloatArray, se3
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


def parse_transform(data: Any, source: str, keys: tuple[str, ...] = ("T_M_C", "T_X_C", "T_B_C", "T_I_C")) -> FloatArray:
    """A 4x4 transform from a nested list, or from the first of ``keys`` in a mapping."""
    if isinstance(data, dict):
        for k in keys:
            if k in data:
                return parse_transform(data[k], source, ())
        raise BadInput(source, f"no transform found (expected a 4x4 matrix or one of the keys {', '.join(keys)})")
    try:
        T = np.asarray(data, dtype=np.float64)
    except (TypeError, ValueError):
        raise BadInput(source, "transform is not a 4x4 matrix of numbers") from None
    if T.shape == (3, 4):
        T = np.vstack([T, [0.0, 0.0, 0.0, 1.0]])
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise BadInput(source, f"transform must be a finite 4x4 matrix, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise BadInput(source, "transform's rotation part is not a rotation matrix")
    return T


def read_transform(path: str | PathLike[str]) -> FloatArray:
    """A 4x4 transform from a YAML or JSON file (matrix, or mapping with T_M_C / T_X_C...)."""
    try:
        with open(path) as fh:
            text = fh.read()
    except OSError as exc:
        raise BadInput(path, f"cannot read transform file: {exc.strerror}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError:
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError:
            raise BadInput(path, "transform file is neither JSON nor YAML") from None
    return parse_transform(data, str(path))
